"""Initialisation of a dynamic dryer block from a steady state.

A freshly built horizon is put at the steady state of its first sample's
inputs: every time-indexed variable takes its steady value, the delay
history ``X_hist`` is the steady X, and the derivatives are zero.  From
there Ipopt only has to follow the input moves, which it does reliably
(tests/test_model.py runs 1800 s of steps from this start).
"""

from __future__ import annotations

import pyomo.environ as pyo

from mdfpyomo.model.dryer import DISTURBANCES, INPUTS, PARAMETER_VARS, DryerConfig
from mdfpyomo.model.steady_state import solve_steady_state, steady_values
from mdfpyomo.parameters import Parameters, with_overrides


def time_of(b):
    """The time set a dryer block was built on."""
    return b.T_t.index_set()


def first_inputs(b) -> dict[str, float]:
    """The inputs and disturbances of a dryer block at its first time point."""
    t0 = time_of(b).first()
    return {n: pyo.value(getattr(b, n)[t0]) for n in INPUTS + DISTURBANCES}


def initialize_from_steady_state(b, params: Parameters, cfg=None, fix_initial: bool = True):
    """Initialise dynamic block ``b`` at the steady state of its first inputs.

    Parameters
    ----------
    b : a dynamic dryer block whose inputs and disturbances are already set.
    params : parameter set (the block's parameter Vars override it).
    cfg : the block's DryerConfig.
    fix_initial : fix the states ``T_t``, ``X_f`` at the first point.

    Returns
    -------
    dict of the steady values used.
    """
    overrides = {n: pyo.value(getattr(b, n)) for n in PARAMETER_VARS}
    m = solve_steady_state(with_overrides(params, overrides), cfg or DryerConfig(),
                           inputs=first_inputs(b))
    values = steady_values(m.ss)
    apply_values(b, values)
    t0 = time_of(b).first()
    if fix_initial:
        b.T_t[t0].fix()
        b.X_f[t0].fix()
    return values


def apply_values(b, values: dict[str, float]) -> None:
    """Set every free time-indexed variable of ``b`` named in ``values``, at all points."""
    for name, v in values.items():
        var = getattr(b, name)
        if name in INPUTS + DISTURBANCES or var.ctype is not pyo.Var:
            continue
        for t in var.index_set():
            if not var[t].fixed:
                var[t].set_value(v)
    for t in time_of(b):
        b.X_hist[t].set_value(values["X"])
        b.dT_t_dt[t].set_value(0.0)
        b.dX_f_dt[t].set_value(0.0)
