"""mdfpyomo: stiction-aware nonlinear MPC of an MDF fibre dryer (Pyomo, Pyomo.DAE)."""

__version__ = "0.1.0"
