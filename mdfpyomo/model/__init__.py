"""Pyomo blocks of the grey-box dryer (paper eqs. (4)-(16)) and their uses."""

from mdfpyomo.model.dryer import DryerConfig, build_dryer
from mdfpyomo.model.steady_state import build_steady_state, solve_steady_state

__all__ = ["DryerConfig", "build_dryer", "build_steady_state", "solve_steady_state"]
