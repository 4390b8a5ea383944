"""Steady state of the dryer: the block of :mod:`mdfpyomo.model.dryer` with
its derivatives set to zero (``0 = T_t_rhs``, ``0 = X_f_rhs``, no delay).

One set of equations serves both uses: :func:`build_steady_state` calls
``build_dryer`` on a one-point time set.
"""

from __future__ import annotations

import pyomo.environ as pyo

from mdfpyomo import solver
from mdfpyomo.model.dryer import DISTURBANCES, INPUTS, DryerConfig, build_dryer
from mdfpyomo.parameters import OperatingPoint, Parameters


def build_steady_state(b, params: Parameters, cfg: DryerConfig = DryerConfig()):
    """Add a steady-state dryer to block ``b`` (on its own one-point set ``b.time``).

    The inputs and disturbances are fixed at ``params.operating``.
    """
    b.time = pyo.Set(initialize=[0.0], ordered=True, doc="the single steady-state point")
    build_dryer(b, b.time, params.dryer, cfg)
    set_operating_point(b, params.operating)
    return b


def set_operating_point(b, op: OperatingPoint | dict, time=None) -> None:
    """Set the inputs and disturbances of a dryer block at every point of ``time``.

    Parameters
    ----------
    b : a dryer block.
    op : operating point, or a mapping with some of the names
        ``a_c, a_f, q_f, T_amb, W_amb, T_hot, X0`` (units as in the log).
    time : the points to set; all of the block's by default.
    """
    values = op if isinstance(op, dict) else {n: getattr(op, n) for n in INPUTS + DISTURBANCES}
    for name, v in values.items():
        var = getattr(b, name)
        for t in (time if time is not None else var.index_set()):
            var[t].set_value(float(v))


def solve_steady_state(params: Parameters, cfg: DryerConfig = DryerConfig(),
                       inputs: dict | None = None):
    """Solve the steady state at ``params.operating`` (or ``inputs``).

    Parameters
    ----------
    params : parameter set.
    cfg : block options.
    inputs : optional mapping overriding some inputs/disturbances.

    Returns
    -------
    A solved ConcreteModel whose block ``ss`` holds the steady state.
    """
    m = pyo.ConcreteModel()
    m.ss = pyo.Block()
    build_steady_state(m.ss, params, cfg)
    if inputs:
        set_operating_point(m.ss, inputs)
    m.obj = pyo.Objective(expr=0.0)
    solver.solve(m)
    return m


def steady_values(b, t=None) -> dict[str, float]:
    """Values at ``t`` (first point by default) of every time-indexed Var and
    Expression of a dryer block (the explicit quantities F_in, T_in ... too)."""
    t = b.time.first() if t is None else t
    out = {}
    for comp in b.component_objects((pyo.Var, pyo.Expression), descend_into=False):
        if comp.is_indexed() and t in comp.index_set():
            out[comp.local_name] = pyo.value(comp[t])
    return out
