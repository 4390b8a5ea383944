"""The loop that ``mdfpyomo stiction`` identifies, as a process model: FOPDT or integrator.

With the valve position ``valve`` (% of the OP span), the load ``load``
entering at the valve (same units) and the dead time of ``delay`` samples
(the package shifts the input, :mod:`mdfpyomo.process.interface`)::

    self-regulating (FOPDT):  T dPV/dt = K (valve + load) + c0 - PV     (PV_eqn)
    integrating:                dPV/dt = K (valve + load - u_bal)        (PV_eqn)

K in PV units per % (FOPDT) or PV units per % and second (integrating), T
in s, c0 in PV units, u_bal the valve position that balances the level, %.
The valve sticks by model (1) with band f_s (% of span).  The load is the
MHE's disturbance (a random walk): it carries what the model cannot explain
and makes the loop offset-free.

:class:`LoopModel` holds the numbers (what ``stiction --write-model`` writes
to TOML, :func:`write_loop_model`, and :func:`read_loop_model` reads);
:func:`loop_process` turns them into a :class:`~mdfpyomo.process.interface.ProcessModel`.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields
from pathlib import Path

import pyomo.environ as pyo
from pyomo.dae import DerivativeVar

from mdfpyomo.parameters import ParameterError
from mdfpyomo.process.interface import (ControlledOutput, Disturbance, ManipulatedInput,
                                        MeasuredOutput, Parameter, ProcessModel)

#: Process kinds (those of :mod:`mdfpyomo.loopid.identify`).
KINDS = ("fopdt", "integrating")


class LoopModelError(ParameterError):
    """A loop-model file that cannot be used (one line naming the file and the key)."""


@dataclass(frozen=True)
class LoopModel:
    """An identified loop (units as in the module docstring).

    Attributes
    ----------
    name : the loop's name (its tag or file).
    kind : ``fopdt`` or ``integrating``.
    K : process gain (PV/% or PV/(% s)).
    T : time constant, s (FOPDT; 0 for an integrator).
    c0 : PV at valve 0 % (FOPDT), PV units.
    u_bal : balancing valve position (integrator), %.
    delay : dead time, samples.
    sample_time : s.
    f_s : the valve's stiction band, % of the OP span.
    noise : measurement noise of PV (standard deviation), PV units.
    load_sigma : random-walk deviation of the load per sample, %.
    op_lo, op_hi : the OP range seen in the log, %.
    pv_lo, pv_hi : the PV range seen in the log, PV units.
    setpoint : the log's mean set point, PV units.
    op_nominal : the log's mean OP, %.
    source : where the numbers came from.
    pi_Kc, pi_Ti : the loop's own PI read from its log (% per PV unit, s), NaN if the
        log did not show one (the baseline then uses SIMC, :mod:`mdfpyomo.control.pi`).
    pi_source : how the PI was found (``log``), or empty.
    """

    name: str
    kind: str
    K: float
    T: float
    c0: float
    u_bal: float
    delay: int
    sample_time: float
    f_s: float
    noise: float
    load_sigma: float
    op_lo: float
    op_hi: float
    pv_lo: float
    pv_hi: float
    setpoint: float
    op_nominal: float
    source: str = ""
    pi_Kc: float = math.nan
    pi_Ti: float = math.nan
    pi_source: str = ""

    def __post_init__(self):
        if self.kind not in KINDS:
            raise LoopModelError(f"loop model {self.name!r}: kind {self.kind!r}, use "
                                 f"{' or '.join(KINDS)}")
        if self.kind == "fopdt" and not self.T > 0:
            raise LoopModelError(f"loop model {self.name!r}: T must be > 0 s, got {self.T}")
        if self.K == 0 or not math.isfinite(self.K):
            raise LoopModelError(f"loop model {self.name!r}: K must be finite and nonzero")
        if self.sample_time <= 0 or self.delay < 0:
            raise LoopModelError(f"loop model {self.name!r}: sample_time > 0 and delay >= 0")

    @property
    def pv_scale(self) -> float:
        """A PV scale for weights: the log's PV range, at least 20 noise deviations."""
        return max(self.pv_hi - self.pv_lo, 20.0 * self.noise, 1e-6)

    def steady_pv(self, valve: float, load: float = 0.0) -> float:
        """PV at rest with the valve at ``valve`` % (FOPDT only), PV units."""
        return self.K * (valve + load) + self.c0

    def valve_for(self, pv: float, load: float = 0.0) -> float:
        """The valve position that holds ``pv`` at rest, % (u_bal - load for an integrator)."""
        if self.kind == "integrating":
            return self.u_bal - load
        return (pv - self.c0) / self.K - load


def build_loop_block(b, time, lm: LoopModel) -> None:
    """The loop's Pyomo.DAE block (module docstring) on ``time``."""
    pv_units = pyo.units.dimensionless  # a log's PV units are not known to Pyomo
    b.valve = pyo.Var(time, units=pyo.units.percent, initialize=lm.op_nominal,
                      doc="valve position reaching the process, % of the OP span")
    b.load = pyo.Var(time, units=pyo.units.percent, initialize=0.0,
                     doc="load disturbance at the valve, %")
    b.PV = pyo.Var(time, units=pv_units, initialize=lm.setpoint, doc="process value, PV units")
    b.dPV_dt = DerivativeVar(b.PV, wrt=time, doc="dPV/dt, PV units/s")
    b.K = pyo.Var(initialize=lm.K, doc="process gain, PV/% (or PV/(% s))")
    if lm.kind == "fopdt":
        b.T = pyo.Var(initialize=lm.T, bounds=(1e-3, None), doc="time constant, s")
        b.c0 = pyo.Var(initialize=lm.c0, doc="PV at valve 0 %, PV units")

        def ode(b, t):
            if t == time.first():
                return pyo.Constraint.Skip
            return b.T * b.dPV_dt[t] == b.K * (b.valve[t] + b.load[t]) + b.c0 - b.PV[t]
    else:
        b.u_bal = pyo.Var(initialize=lm.u_bal, doc="balancing valve position, %")

        def ode(b, t):
            if t == time.first():
                return pyo.Constraint.Skip
            return b.dPV_dt[t] == b.K * (b.valve[t] + b.load[t] - b.u_bal)
    b.PV_eqn = pyo.Constraint(time, rule=ode, doc="the loop's process (module docstring)")


def loop_process(lm: LoopModel, setpoint: float | None = None) -> ProcessModel:
    """The :class:`ProcessModel` of an identified loop.

    The cost is written in valve equivalents, so that the dryer's tuning
    carries over to a loop of any units and gain: a PV error e costs as the
    valve move that causes it, (e / k_eff)^2, with k_eff = |K| for a FOPDT
    and |K| max(4 theta, 10 ts) for an integrator (the PV that a 1 % offset
    moves in that time).  Then w_y = 1 / k_eff^2, w_u = 0.5 per %^2 and
    w_sp = 200 / k_eff, the dryer's w_X, w_u and w_sp with 1 % of valve for
    1 point of X_f (docs/own-process.md).
    """
    lo, hi = 0.0, 100.0
    theta = lm.delay * lm.sample_time
    k_eff = abs(lm.K) * (1.0 if lm.kind == "fopdt" else max(4.0 * theta, 10.0 * lm.sample_time))
    params = [Parameter("K", lm.K)]
    if lm.kind == "fopdt":
        params += [Parameter("T", lm.T), Parameter("c0", lm.c0)]
    else:
        params += [Parameter("u_bal", lm.u_bal)]
    nominal = min(max(lm.op_nominal, lo), hi)
    return ProcessModel(
        name=lm.name,
        build=lambda b, time: build_loop_block(b, time, lm),
        inputs=(ManipulatedInput("valve", lo, hi, du_max=20.0, nominal=nominal, sticky=True,
                                 f_s=lm.f_s, delay=lm.delay, w_u=0.5,
                                 actuator="control valve"),),
        controlled=(ControlledOutput("PV", lm.setpoint if setpoint is None else setpoint,
                                     weight=1.0 / k_eff ** 2, w_sp=200.0 / k_eff),),
        measured=(MeasuredOutput("PV", max(lm.noise, 1e-6 * lm.pv_scale)),),
        disturbances=(Disturbance("load", 0.0, measured=False,
                                  sigma_step=max(lm.load_sigma, 0.02),
                                  sigma_prior=max(5 * lm.load_sigma, 0.5)),),
        parameters=tuple(params),
        sample_time=lm.sample_time,
        initial_states={"PV": lm.setpoint})


# ---------------------------------------------------------------------- TOML
_SECTIONS = {
    "loop": ("name", "kind", "sample_time", "source"),
    "process": ("K", "T", "c0", "u_bal", "delay"),
    "valve": ("f_s",),
    "noise": ("noise", "load_sigma"),
    "operating": ("op_lo", "op_hi", "pv_lo", "pv_hi", "setpoint", "op_nominal"),
}
#: Optional tables: the loop's own PI, if its log shows one.
_OPTIONAL = {"pi": ("pi_Kc", "pi_Ti", "pi_source")}
_UNITS = {"K": "PV/% (FOPDT) or PV/(% s) (integrating)", "T": "s", "c0": "PV units",
          "u_bal": "%", "delay": "samples", "f_s": "% of the OP span",
          "noise": "PV units, standard deviation", "load_sigma": "% per sample, random walk",
          "sample_time": "s"}


def write_loop_model(lm: LoopModel, path: str | Path, header: str = "") -> None:
    """Write ``lm`` as the TOML that :func:`read_loop_model` reads."""
    import tomli_w

    from mdfpyomo.atomic import write_text

    values = asdict(lm)
    doc = {sec: {k: values[k] for k in keys} for sec, keys in _SECTIONS.items()}
    if math.isfinite(lm.pi_Kc):
        doc["pi"] = {k: values[k] for k in _OPTIONAL["pi"]}
    lines = [f"# {h}" for h in header.splitlines()] if header else []
    lines += ["# units: " + "; ".join(f"{k} {v}" for k, v in _UNITS.items())]
    write_text(path, "\n".join(lines) + "\n" + tomli_w.dumps(doc))


def read_loop_model(path: str | Path) -> LoopModel:
    """Read a loop-model TOML; a missing key or a bad value is one :class:`LoopModelError`."""
    from mdfpyomo.parameters import read_toml

    data = read_toml(Path(path), error=LoopModelError, what="loop model file")
    kw = {}
    types = {f.name: f.type for f in fields(LoopModel)}
    unknown = set(data) - set(_SECTIONS) - set(_OPTIONAL)
    if unknown:
        raise LoopModelError(f"{path}: unknown table [{sorted(unknown)[0]}]; use "
                             f"{', '.join(f'[{s}]' for s in (*_SECTIONS, *_OPTIONAL))}")
    for sec, keys in {**_SECTIONS, **_OPTIONAL}.items():
        table = data.get(sec)
        if sec in _OPTIONAL and table is None:
            continue
        if not isinstance(table, dict):
            raise LoopModelError(f"{path}: no [{sec}] table")
        for k in keys:
            if k not in table:
                if k in ("source", "pi_source"):
                    continue
                raise LoopModelError(f"{path}: [{sec}] has no {k!r}")
            v = table[k]
            want = types[k]
            if want == "str":
                kw[k] = str(v)
            elif want == "int":
                if not isinstance(v, int) or isinstance(v, bool):
                    raise LoopModelError(f"{path}: [{sec}] {k} = {v!r} is not a whole number")
                kw[k] = v
            else:
                if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                    raise LoopModelError(f"{path}: [{sec}] {k} = {v!r} is not a finite number")
                kw[k] = float(v)
    try:
        return LoopModel(**kw)
    except LoopModelError as exc:
        raise LoopModelError(f"{path}: {exc}") from None
