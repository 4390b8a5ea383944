"""Steady state of the dryer: the block of :mod:`mdfpyomo.model.dryer` with
its derivatives set to zero (``0 = T_t_rhs``, ``0 = X_f_rhs``, no delay).

One set of equations serves both uses: :func:`build_steady_state` calls
``build_dryer`` on a one-point time set.
"""

from __future__ import annotations

import math

import pyomo.environ as pyo

from mdfpyomo import solver
from mdfpyomo.properties import enthalpy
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


def initial_guess(b) -> None:
    """Put the mixing-chamber variables at their explicit solution of (4), (5), (13), (14).

    These equations are explicit once the flaps are known; starting Ipopt
    from them leaves only the tube to iterate on.
    """
    for t in b.time:
        a_c, a_f = pyo.value(b.a_c[t]), pyo.value(b.a_f[t])
        F_in = pyo.value(b.K_f) * (1 - math.exp(-7.1 * (a_c + a_f) / 100))
        ratio = pyo.value(b.K_T) * math.sqrt(max(a_c, 1e-6) / max(a_f, 1e-6))
        F_amb = F_in / (1 + ratio)
        W = pyo.value(b.W_amb[t])
        H_in = (F_amb * enthalpy(pyo.value(b.T_amb[t]), W)
                + (F_in - F_amb) * enthalpy(pyo.value(b.T_hot[t]), W)) / F_in
        b.F_in[t].set_value(F_in)
        b.F_amb[t].set_value(F_amb)
        b.F_hot[t].set_value(F_in - F_amb)
        b.T_in[t].set_value((H_in - 2490 * W) / (1.006 + 1.86 * W))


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
    initial_guess(m.ss)
    m.obj = pyo.Objective(expr=0.0)
    solver.solve(m)
    return m


def steady_values(b, t=None) -> dict[str, float]:
    """Values of every time-indexed Var of a dryer block at ``t`` (first point by default)."""
    t = b.time.first() if t is None else t
    out = {}
    for var in b.component_objects(pyo.Var, descend_into=False):
        if var.is_indexed() and t in var.index_set():
            out[var.local_name] = pyo.value(var[t])
    return out
