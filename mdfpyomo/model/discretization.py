"""Time horizons on the 5 s sample grid and their collocation.

The paper (section II-B) discretises the dynamics by orthogonal collocation
with 2-degree polynomials on 5 s finite elements; here: Radau collocation,
2 points per element, one element per sample.  The ContinuousSet is created
with every sample boundary in it, so that element ends fall exactly on the
samples and the 25 s delay (5 elements) maps collocation points onto
collocation points.

Inputs are piecewise constant: the value of sample k holds on
(t_k, t_k+1]; the first point t_0 takes sample 0's value too.
"""

from __future__ import annotations

import math

import numpy as np
import pyomo.environ as pyo
from pyomo.dae import ContinuousSet
from pyomo.environ import units as u

from mdfpyomo.logs import SAMPLE_TIME

#: Collocation points per element.
NCP = 2


def make_horizon(m, n_samples: int, name: str = "time", t0: float = 0.0,
                 sample_time: float = SAMPLE_TIME) -> ContinuousSet:
    """Add a ContinuousSet ``[t0, t0 + n_samples * sample_time]`` to ``m``.

    Parameters
    ----------
    m : block that owns the set.
    n_samples : number of sample periods in the horizon (>= 1).
    name : component name.
    t0 : start time, s.
    sample_time : sample period, s.
    """
    if n_samples < 1:
        raise ValueError("a horizon needs at least one sample period")
    points = [t0 + k * sample_time for k in range(n_samples + 1)]
    m.add_component(name, ContinuousSet(initialize=points, doc="time, s"))
    return getattr(m, name)


def discretize(m, time: ContinuousSet, sample_time: float = SAMPLE_TIME, ncp: int = NCP):
    """Apply Radau collocation, one finite element per sample, to ``time``.

    pyomo.dae adds the new points to every time-indexed Var unfixed; a Var
    that was fixed at every point before (an input, a disturbance, the delay
    history) is fixed at the new points too, so that a built block keeps its
    degrees of freedom.
    """
    fixed = []
    for var in m.component_objects(pyo.Var, descend_into=True):
        if var.is_indexed() and var.index_set() is time and all(v.fixed for v in var.values()):
            fixed.append(var)
    nfe = int(round((time.last() - time.first()) / sample_time))
    pyo.TransformationFactory("dae.collocation").apply_to(
        m, wrt=time, nfe=nfe, ncp=ncp, scheme="LAGRANGE-RADAU")
    for var in fixed:
        var.fix()
    eliminate_derivatives(m, time)


def eliminate_derivatives(m, time: ContinuousSet) -> None:
    """Substitute pyomo.dae's collocation formula for every derivative w.r.t. ``time``.

    pyomo.dae writes dx/dt(t) as a variable with its own equation
    ``dxdt_disc_eq[t]: dxdt[t] == sum_j x(t_j) l_j'(t) / h``; here that sum
    takes the place of ``dxdt[t]`` in the model's ODE (e.g. ``wall_ode_eqn``)
    and the variable and its equation leave the NLP (same solution, one
    variable and one equation fewer per point and state).  At the first
    point, where no formula exists, the derivative stays a variable held
    by the ODE alone (which keeps every input of the first point, e.g. the
    delay history there, in the NLP).  The substituted derivative Vars
    keep stale values.  The sum carries no time unit (pyomo.dae's sets have
    none), so it is divided by seconds.
    """
    from pyomo.dae import DerivativeVar

    from mdfpyomo.model.elimination import substitute

    definitions = []
    # after discretisation pyomo.dae files its DerivativeVars under Var
    for dv in list(m.component_objects(pyo.Var, descend_into=True)):
        if not isinstance(dv, DerivativeVar) or not any(
                s is time for s in dv.get_continuousset_list()):
            continue
        disc = dv.parent_block().component(dv.local_name + "_disc_eq")
        for t, c in disc.items():
            lhs, rhs = c.expr.args
            if lhs is not dv[t]:
                raise RuntimeError(f"unexpected form of {c.name}")
            definitions.append((dv[t], rhs / u.s, c))
    substitute(m, definitions)


def sample_index(time, t: float, sample_time: float = SAMPLE_TIME) -> int:
    """Index of the sample whose input holds at time point ``t``."""
    rel = (t - time.first()) / sample_time
    return max(0, math.ceil(rel - 1e-9) - 1)


def sample_points(time, sample_time: float = SAMPLE_TIME) -> list[float]:
    """The points of ``time`` that are sample boundaries (element ends)."""
    t0 = time.first()
    return [t for t in time if abs((t - t0) / sample_time - round((t - t0) / sample_time)) < 1e-9]


def set_piecewise(var, values, time, sample_time: float = SAMPLE_TIME) -> None:
    """Set (and keep fixed state of) ``var[t]`` to ``values[sample_index(t)]``.

    ``values`` may be longer than the number of samples; extra values are
    ignored.
    """
    values = np.asarray(values, dtype=float)
    for t in time:
        var[t].set_value(float(values[min(sample_index(time, t, sample_time), len(values) - 1)]))


def piecewise_constant_eqns(b, var, time, name: str, sample_time: float = SAMPLE_TIME):
    """Add constraints that hold ``var`` constant inside each sample.

    For a decision variable indexed by ``time``: every point equals the
    element's last point (Radau); the value at t_0 equals sample 0's.
    """
    ends = {}
    for t in time:
        k = sample_index(time, t, sample_time)
        ends[k] = t  # iterating in order: the last point of each sample wins
    pairs = [(t, ends[sample_index(time, t, sample_time)]) for t in time]
    pairs = [(t, e) for t, e in pairs if t != e]

    def rule(b, i):
        t, e = pairs[i]
        return var[t] == var[e]

    b.add_component(name, pyo.Constraint(range(len(pairs)), rule=rule))


def assert_units_consistent_dae(block) -> None:
    """``assert_units_consistent`` for a collocated block.

    pyomo.dae writes its collocation equations (``*_disc_eq``) without the
    time units, because a ContinuousSet carries none (Pyomo's check_units
    says as much), so a DerivativeVar in K/s never matches them.  Every
    other constraint, expression and objective is checked.
    """
    from pyomo.util.check_units import assert_units_consistent

    for ctype in (pyo.Constraint, pyo.Expression, pyo.Objective):
        for comp in block.component_objects(ctype, active=True, descend_into=True):
            if not comp.local_name.endswith("_disc_eq"):
                assert_units_consistent(comp)
