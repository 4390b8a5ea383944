"""The model interface: a process that names its roles, and a builder of its Pyomo.DAE block.

A :class:`ProcessModel` is what the NMPC (:mod:`mdfpyomo.control.process_nmpc`),
the MHE (:mod:`mdfpyomo.estimation.process_mhe`), the simulated plant
(:mod:`mdfpyomo.process.plant`) and the flap links
(:mod:`mdfpyomo.control.links`) take.  As in do-mpc's ``Model`` the user names
the roles once; the package derives the rest: the steady-state target of
(17) (:mod:`mdfpyomo.process.steady_state`), the decisions, the arrival cost,
the held numbers of the kept NLP.

The builder ``build(b, time)`` adds to block ``b``, on the ContinuousSet
``time`` it is given (it never makes its own):

- a Var indexed by ``time`` for every manipulated input, disturbance and
  output (an output may also be an Expression indexed by ``time``);
- a scalar Var for every parameter (the package fixes, holds or frees it);
- the differential states with their ``DerivativeVar`` and an ODE
  constraint (ending ``_eqn``) that skips the first point
  (``Constraint.Skip``), so that the state at ``time.first()`` is free for
  the package to hold (NMPC) or estimate (MHE).

Which Vars are the differential states is read from the ``DerivativeVar``
components, so the user does not list them.  Every quantity is in the
units the user's block gives it; weights are per unit squared.

Dead time on an input: ``ManipulatedInput.delay`` samples; the block sees
the input of sample k - delay during sample k.  The package does the
shifting (past positions are held numbers of the NMPC, the logged inputs
in the MHE), so the block stays delay-free.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import pyomo.environ as pyo
from pyomo.dae import DerivativeVar


@dataclass(frozen=True)
class ManipulatedInput:
    """An input the controller moves, and the actuator that drives it.

    Attributes
    ----------
    name : its Var in the block (indexed by time).
    lb, ub : limits of the command and of the position, input units.
    du_max : rate limit per sample, input units.
    nominal : a resting value (the steady-state regulariser's reference).
    sticky : the actuator may stick (model (1)): the flap links act on it.
    f_s : the actuator's stiction band, input units (0: a perfect one).
    delay : dead time between the actuator and the process, samples.
    w_u : weight of the input rate in (17), 1/unit^2.
    w_reg : weight of (u_s - nominal)^2 in the steady-state target, 1/unit^2
        (0 unless the model has more inputs than set points).
    actuator : a name for the actuator (docs, logs).
    """

    name: str
    lb: float
    ub: float
    du_max: float
    nominal: float
    sticky: bool = False
    f_s: float = 0.0
    delay: int = 0
    w_u: float = 1.0
    w_reg: float = 0.0
    actuator: str = "valve"


@dataclass(frozen=True)
class ControlledOutput:
    """An output with a set point: tracked by (17) against its artificial steady state.

    Attributes
    ----------
    name : its Var or Expression in the block (indexed by time).
    setpoint : the default set point, output units.
    weight : w_y of (17), 1/unit^2.
    w_sp : weight of the offset cost |y_s - r| of (17), 1/unit.
    lb, ub : soft limits of the output over the horizon (None: none).
    """

    name: str
    setpoint: float
    weight: float = 1.0
    w_sp: float = 100.0
    lb: float | None = None
    ub: float | None = None


@dataclass(frozen=True)
class MeasuredOutput:
    """An output the plant measures, with its noise.

    Attributes
    ----------
    name : its Var or Expression in the block.
    noise : standard deviation of the measurement noise, output units.
    """

    name: str
    noise: float


@dataclass(frozen=True)
class Disturbance:
    """A disturbance entering the block.

    Attributes
    ----------
    name : its Var in the block (indexed by time).
    value : its nominal value, units of the Var.
    measured : measured (the MHE and NMPC read it) or estimated by the MHE.
    sigma_step : for an estimated one, the random-walk deviation per sample
        (the MHE's disturbance model for offset-free control).
    sigma_prior : its arrival-cost deviation at the window start.
    """

    name: str
    value: float
    measured: bool = False
    sigma_step: float = 0.05
    sigma_prior: float = 0.5


@dataclass(frozen=True)
class Parameter:
    """A scalar parameter of the block.

    Attributes
    ----------
    name : its scalar Var in the block.
    value : the value (the fit's estimate).
    estimate : the MHE estimates it (a random walk between executions).
    sigma : its standard error (the fit's interval), the MHE's prior deviation.
    lb, ub : bounds while estimated.
    """

    name: str
    value: float
    estimate: bool = False
    sigma: float = 0.0
    lb: float | None = None
    ub: float | None = None


@dataclass(frozen=True)
class ProcessModel:
    """A process that describes itself (module docstring).

    Attributes
    ----------
    name : a short name (titles, file names).
    build : ``build(b, time)`` adds the block's components (module docstring).
    inputs, controlled, measured, disturbances, parameters : the roles.
    sample_time : the controller's sample period, s.
    initial_states : a start for the states (name -> value) where a steady
        state is not an obvious start; optional.
    """

    name: str
    build: Callable
    inputs: tuple[ManipulatedInput, ...]
    controlled: tuple[ControlledOutput, ...]
    measured: tuple[MeasuredOutput, ...]
    disturbances: tuple[Disturbance, ...] = ()
    parameters: tuple[Parameter, ...] = ()
    sample_time: float = 5.0
    initial_states: dict = field(default_factory=dict)

    def __post_init__(self):
        names = [r.name for r in self.inputs] + [r.name for r in self.disturbances] \
            + [r.name for r in self.parameters]
        dup = {n for n in names if names.count(n) > 1}
        if dup:
            raise ValueError(f"model {self.name!r}: a name has two roles: {sorted(dup)}")
        if not self.inputs or not self.controlled or not self.measured:
            raise ValueError(f"model {self.name!r} needs inputs, controlled and measured outputs")
        sticky = {r.f_s for r in self.inputs if r.sticky}
        if len(sticky) > 1:
            raise ValueError(f"model {self.name!r}: the sticky inputs must share one f_s "
                             f"(the links take one band), got {sorted(sticky)}")

    @property
    def input_names(self) -> tuple[str, ...]:
        """Names of the manipulated inputs, in order."""
        return tuple(r.name for r in self.inputs)

    @property
    def sticky_inputs(self) -> tuple[str, ...]:
        """Names of the inputs whose actuator may stick."""
        return tuple(r.name for r in self.inputs if r.sticky)

    @property
    def f_s(self) -> float:
        """The sticky inputs' band f_s (0 without one), input units."""
        return next((r.f_s for r in self.inputs if r.sticky), 0.0)

    @property
    def max_delay(self) -> int:
        """The longest input dead time, samples."""
        return max(r.delay for r in self.inputs)

    def input(self, name: str) -> ManipulatedInput:
        """The input called ``name``."""
        return next(r for r in self.inputs if r.name == name)

    @property
    def measured_disturbances(self) -> tuple[str, ...]:
        """Names of the measured disturbances."""
        return tuple(d.name for d in self.disturbances if d.measured)

    @property
    def estimated_disturbances(self) -> tuple[str, ...]:
        """Names of the disturbances the MHE estimates."""
        return tuple(d.name for d in self.disturbances if not d.measured)

    @property
    def estimated_parameters(self) -> tuple[str, ...]:
        """Names of the parameters the MHE estimates."""
        return tuple(p.name for p in self.parameters if p.estimate)

    def nominal_inputs(self) -> dict:
        """Input name -> nominal value."""
        return {r.name: r.nominal for r in self.inputs}

    def nominal_disturbances(self) -> dict:
        """Disturbance name -> nominal value."""
        return {d.name: d.value for d in self.disturbances}

    def parameter_values(self) -> dict:
        """Parameter name -> value."""
        return {p.name: p.value for p in self.parameters}

    def build_block(self, b, time) -> None:
        """Build the block on ``time``, fix its inputs, disturbances and parameters, and check
        that every role names a component."""
        self.build(b, time)
        for name in self.input_names + tuple(d.name for d in self.disturbances):
            var = _component(b, name, self.name, pyo.Var)
            for t in time:
                var[t].fix(self.nominal_inputs().get(name, self.nominal_disturbances().get(name)))
        for p in self.parameters:
            _component(b, p.name, self.name, pyo.Var).fix(p.value)
        for r in self.controlled + self.measured:
            _component(b, r.name, self.name, (pyo.Var, pyo.Expression))
        if not differential_states(b, time):
            raise ValueError(f"model {self.name!r}: its block has no DerivativeVar on time")


def _component(b, name: str, model: str, ctype):
    comp = b.component(name)
    types = ctype if isinstance(ctype, tuple) else (ctype,)
    if comp is None or comp.ctype not in types:
        raise ValueError(f"model {model!r}: its block has no {name!r} "
                         f"({' or '.join(t.__name__ for t in types)})")
    return comp


def differential_states(b, time) -> list:
    """The state Vars of block ``b`` that a DerivativeVar on ``time`` differentiates."""
    out = []
    # pyomo.dae files a DerivativeVar under Var once the block is discretised
    for dv in b.component_objects((pyo.Var, DerivativeVar), descend_into=True):
        if isinstance(dv, DerivativeVar) and any(s is time for s in dv.get_continuousset_list()):
            out.append(dv.get_state_var())
    return out


def state_names(b, time) -> tuple[str, ...]:
    """Local names of the differential states (:func:`differential_states`)."""
    return tuple(v.local_name for v in differential_states(b, time))
