"""The resting-point target that the plant's start and the NMPC's regulariser share.

Two flaps and one set point leave a curve of resting points; problem (17)'s
regulariser picks the one that minimises::

    w_T (T_in - T_in_ref)^2 + w_sum (a_c + a_f - sum_ref)^2

among the steady states with X_f = X_fR.  A closed loop starts the plant at
rest there (:meth:`mdfpyomo.plant.simulator.Plant.rest_flaps`), so that the
controller starts at rest too.  This module holds only the numbers, so that
the plant and the controllers can share them without importing each other.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class RestTarget:
    """A resting point's set point and the regulariser that picks it.

    Attributes
    ----------
    X_f : steady dry-fibre moisture to rest at, %.
    T_in_ref : the regulariser's T_in target, degC.
    sum_ref : its flap-sum target, %.
    w_T : its weight of (T_in - T_in_ref)^2, 1/K^2.
    w_sum : its weight of (a_c + a_f - sum_ref)^2, 1/%^2.
    """

    X_f: float
    T_in_ref: float
    sum_ref: float
    w_T: float
    w_sum: float
