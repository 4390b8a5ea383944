"""The MHE + NMPC on a live plant: OPC UA server and client on wall-clock time.

``mdfpyomo serve`` (:mod:`mdfpyomo.live.server`) serves a simulated plant
as an OPC UA server; ``mdfpyomo run`` (:mod:`mdfpyomo.live.client`) runs the
closed loop of ``mdfpyomo loop`` against any OPC UA server through a tag map
(:mod:`mdfpyomo.live.tags`); ``mdfpyomo certs`` (:mod:`mdfpyomo.live.certs`)
makes the certificates and users.  docs/deployment.md.
"""
