"""The steady-state target of (17) for any process: its own block with the derivatives at zero.

The user's builder is called on a two-point ContinuousSet {0, 1}; one
backward finite-difference element makes every DerivativeVar a Var with a
difference equation.  Then every derivative is fixed at 0 and its
difference equation deactivated, and every constraint at the first point is
deactivated, so that at the point ``1`` the block reads::

    0 = f(x_s, u_s, d, p),   0 = g(x_s, u_s, d, p),   y_s = h(x_s, u_s, d, p)

the model equations in steady state, f(x_s, u_s) = 0, h(x_s, u_s) = 0 of
(17).  The values at the point ``0`` are left out of every active equation
(they never reach an NLP).  No equation is written twice: the dynamic and
the steady block are the same builder's.
"""

from __future__ import annotations

import pyomo.environ as pyo
from pyomo.dae import ContinuousSet
from pyomo.dae.flatten import flatten_dae_components

from mdfpyomo import solver
from mdfpyomo.model.elimination import used_vars
from mdfpyomo.process.interface import ProcessModel, differential_states

#: The point of the steady-state block that holds the steady state.
POINT = 1.0


def build_steady_block(b, model: ProcessModel):
    """Add ``model``'s block in steady state to ``b`` (module docstring).

    The inputs, disturbances and parameters are fixed at their nominal
    values; the caller unfixes what it decides.  Returns ``b``.
    """
    b.time = ContinuousSet(initialize=[0.0, POINT], doc="0: unused, 1: the steady state")
    model.build_block(b, b.time)
    pyo.TransformationFactory("dae.finite_difference").apply_to(
        b, wrt=b.time, nfe=1, scheme="BACKWARD")
    for dv in b.component_objects(pyo.Var, descend_into=True):
        disc = dv.parent_block().component(dv.local_name + "_disc_eq")
        if disc is None:
            continue
        for v in dv.values():
            v.fix(0.0)
        disc.deactivate()
    t0 = b.time.first()
    _, indexed = flatten_dae_components(b, b.time, pyo.Constraint)
    for slice_ in indexed:
        try:
            c = slice_[t0]
        except KeyError:  # an ODE that skips the first point
            continue
        if c is not None and c.active:
            c.deactivate()
    return b


def steady_values(b, model: ProcessModel) -> dict:
    """Every role's value and every state's at the steady point of block ``b``."""
    names = (model.input_names + tuple(d.name for d in model.disturbances)
             + tuple(r.name for r in model.controlled + model.measured))
    out = {n: pyo.value(b.component(n)[POINT]) for n in dict.fromkeys(names)}
    for v in differential_states(b, b.time):
        out[v.local_name] = pyo.value(v[POINT])
    return out


def solve_steady(model: ProcessModel, inputs: dict | None = None,
                 disturbances: dict | None = None, parameters: dict | None = None) -> dict:
    """The steady state of ``model`` at given inputs (a square solve).

    Parameters
    ----------
    model : the process.
    inputs, disturbances, parameters : values overriding the nominal ones.

    Returns
    -------
    dict of every role's and state's steady value (:func:`steady_values`).  A state
    that no steady equation determines (an integrator's level) keeps its
    ``initial_states`` value; an integrator whose inputs do not balance has no
    steady state, and the equation that says so is then not solved (the
    values are a start, not a rest).
    """
    m = pyo.ConcreteModel(name=f"{model.name}-steady")
    m.ss = pyo.Block()
    build_steady_block(m.ss, model)
    for name, v in {**(inputs or {}), **(disturbances or {})}.items():
        m.ss.component(name)[POINT].fix(float(v))
    for name, v in (parameters or {}).items():
        m.ss.component(name).fix(float(v))
    for name, v in model.initial_states.items():
        m.ss.component(name)[POINT].set_value(float(v))
    m.obj = pyo.Objective(expr=0.0)
    # an integrating state appears in no steady equation once the inputs are fixed
    # (0 = K (u + d - u_bal) holds or not): it keeps its start
    if any(not v.fixed for v in used_vars(m)):
        solver.solve(m)
    return steady_values(m.ss, model)
