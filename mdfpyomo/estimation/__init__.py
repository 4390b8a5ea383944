"""Estimation: the offline least-squares fit of the grey-box model to plant
logs (:mod:`.fit`, :mod:`.covariance`, :mod:`.report`, the ``mdfpyomo fit``
command in :mod:`.cli`) and the moving-horizon estimator (:mod:`.mhe`).
"""
