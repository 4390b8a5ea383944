"""The closed loop for any process: plant -> MHE -> NMPC (or the PI) -> actuator -> plant.

At sample k (t_k = k ts):

1. the plant's measurements at t_k and the positions of the sample that
   just ended reach the MHE (:mod:`mdfpyomo.estimation.process_mhe`), which
   estimates the states, the unmeasured disturbances and the parameters;
2. the NMPC (:mod:`mdfpyomo.control.process_nmpc`) with the method's link
   computes the move from the estimates and the set points; or, for the
   baselines ``pi`` and ``pi-knocker``, the loop's own PI
   (:mod:`mdfpyomo.control.pi`) from the measured output;
3. ``ext-windup`` puts (18) between the command and the actuator; the
   plant's actuator (model (1) with the plant's band, or perfect) moves and
   the plant runs sample k.

The methods are the rows of :data:`mdfpyomo.loop.methods.METHODS`
(:data:`MODEL_METHODS`; ``mip`` is model (1) as disjunctions in the same
problem, solved by SCIP within ``mip_time_limit``) plus ``pi`` and
``pi-knocker``.  The
compensation settings are written for the dryer's band and scaled to the
model's (:func:`mdfpyomo.stiction.settings.scaled_to_band`).  A failed
solve never stops the loop: the NMPC sends the next move of its previous
plan (or holds), the MHE keeps its previous estimates; both are counted.

Metrics (:func:`process_metrics`): ISE of each controlled output (true,
noise-free), per input the wear measures (:func:`mdfpyomo.loop.metrics.wear`:
travel, reversals, moves), per set-point window the mean |e| of its last
30 s, the controller's times, deadline misses and failures.
"""

from __future__ import annotations

import logging
import math
import sys
import time
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from mdfpyomo.control.process_nmpc import ProcessNMPC, ProcessNMPCConfig
from mdfpyomo.estimation.process_mhe import ProcessMHE, ProcessMHEConfig
from mdfpyomo.loop.methods import BASELINE_METHODS
from mdfpyomo.loop.metrics import ise, wear
from mdfpyomo.process.interface import ProcessModel
from mdfpyomo.stiction.settings import (PROCESS_COMPENSATION_TOML, CompensationConfig,
                                        load_compensation, scaled_to_band)
from mdfpyomo.stiction.windup import ExternalWindup

log = logging.getLogger("mdfpyomo.loop")

#: The NMPC methods a process model runs: every row of METHODS (``mip``: model (1) as
#: disjunctions, solved by SCIP, :mod:`mdfpyomo.control.process_mip`).
NMPC_METHODS = ("perfect", "nocomp", "ext-windup", "mpc-windup", "db-penalty", "tanh-model",
                "mip")
#: The loop's own controller as the baseline, and a model-free compensation on it.
PI_METHODS = BASELINE_METHODS
MODEL_METHODS = NMPC_METHODS + PI_METHODS


@dataclass(frozen=True)
class ModelLoopConfig:
    """A closed-loop run on a process model.

    Attributes
    ----------
    method : one of :data:`MODEL_METHODS`.
    nmpc, mhe : the controller's and estimator's options.
    compensation : the compensation settings, for the dryer's band (scaled to the model's);
        by default those of ``data/parameters/compensation_process.toml``.
    tanh_tau : the sharpness of (3) for ``tanh-model``, for the dryer's band, 1/%.
    knocker_h : samples between the knocker's pulses.
    knocker_a : the knocker's pulse in units of the band f_s.
    mip_time_limit : SCIP's limit per execution of ``mip``, s.
    deadline : the time budget of one sample, s (None: the sample time).
    progress : print a line to stderr every 50 samples.
    """

    method: str = "nocomp"
    nmpc: ProcessNMPCConfig = ProcessNMPCConfig()
    mhe: ProcessMHEConfig = ProcessMHEConfig()
    compensation: CompensationConfig = field(default_factory=lambda: load_compensation(
        PROCESS_COMPENSATION_TOML))
    tanh_tau: float = 20.0
    knocker_h: int = 3
    knocker_a: float = 1.0
    mip_time_limit: float = 4.0
    deadline: float | None = None
    progress: bool = False

    def __post_init__(self):
        if self.method not in MODEL_METHODS:
            raise ValueError(f"method {self.method!r} does not run on a process model; use "
                             f"{', '.join(MODEL_METHODS)}")


@dataclass
class ModelLoopResult:
    """A run: the time series, its metrics and the set-point events."""

    timeseries: pd.DataFrame
    metrics: dict
    events: list


def make_link(method: str, f_s: float, cfg: ModelLoopConfig):
    """The flap link of an NMPC method, its settings scaled to the band ``f_s``."""
    from mdfpyomo.control.links import DeadbandPenalty, Direct, MPCWindup, Tanh

    comp = scaled_to_band(cfg.compensation, f_s)
    if method == "mpc-windup":
        return MPCWindup(comp.windup)
    if method == "db-penalty":
        return DeadbandPenalty(comp.deadband)
    if method == "tanh-model":
        s = f_s / 0.5 if f_s > 0 else 1.0
        return Tanh(tau=cfg.tanh_tau / s, du_bound=max(6.5 * s, 6.5))
    return Direct()


def run_model_loop(model: ProcessModel, plant, setpoints, duration: float,
                   cfg: ModelLoopConfig, pi=None) -> ModelLoopResult:
    """Run ``cfg.method`` on ``plant`` for ``duration`` s.

    Parameters
    ----------
    model : the controller's model of the process.
    plant : the plant, with ``measure()``, ``true_outputs()``, ``step(commands)``
        (returns the positions) and ``position`` or ``positions`` now;
        its actuator already perfect or sticky as the method wants.
    setpoints : list of (time s, {controlled output: set point}), the first at 0.
    duration : s.
    cfg : the method and options.
    pi : for the PI methods, the :class:`~mdfpyomo.control.pi.PITuning`.
    """
    ts = model.sample_time
    n = int(round(duration / ts))
    deadline = cfg.deadline or ts
    method = cfg.method
    names = model.input_names
    positions = plant_positions(plant, names)
    sp_of = _schedule(setpoints)
    if method in PI_METHODS:
        from mdfpyomo.control.pi import PI, Knocker

        if len(names) != 1 or len(model.controlled) != 1:
            raise ValueError("the PI baselines are for one input and one controlled output")
        r0 = model.input(names[0])
        pi_ctl = PI(pi, ts, r0.lb, r0.ub, positions[names[0]])
        knock = Knocker(cfg.knocker_a * model.f_s, cfg.knocker_h, r0.lb, r0.ub) \
            if method == "pi-knocker" else None
        nmpc = mhe = None
    else:
        if method == "mip":
            from mdfpyomo.control.process_mip import ProcessMIPConfig, ProcessMIPNMPC

            nmpc = ProcessMIPNMPC(model, cfg.nmpc, ProcessMIPConfig(time_limit=cfg.mip_time_limit))
        else:
            nmpc = ProcessNMPC(model, cfg.nmpc, link=make_link(method, model.f_s, cfg))
        mhe = ProcessMHE(model, cfg.mhe)
        mhe.start(plant.measure(), positions)
        ext = {i: ExternalWindup(scaled_to_band(cfg.compensation, model.f_s).windup,
                                 model.input(i).lb, model.input(i).ub)
               for i in model.sticky_inputs} if method == "ext-windup" else {}
    history = {i: [positions[i]] * (model.input(i).delay + 2) for i in names}
    u_prev = dict(positions)
    est_d = model.nominal_disturbances()
    est_p = model.parameter_values()
    rows = []
    last = dict(positions)
    t_wall = time.perf_counter()
    for k in range(n):
        t = k * ts
        sp = sp_of(t)
        meas = plant.measure()
        true = plant.true_outputs()
        row = {"time_s": t}
        mhe_s = nmpc_s = 0.0
        mhe_ok = nmpc_ok = True
        iters = 0
        if nmpc is None:
            c0 = model.controlled[0].name
            u = pi_ctl(sp[c0], meas.get(c0, math.nan))
            decision = {names[0]: u}
            command = {names[0]: knock(u) if knock else u}
        else:
            tm = time.perf_counter()
            if k > 0:
                er = mhe.update(meas, last, getattr(plant, "measured_disturbances", dict)())
                mhe_ok = er.success
                if er.success:
                    state, est_d, est_p = er.state, er.disturbances, er.parameters
                else:
                    log.warning("t = %.0f s: MHE failed (%s); previous estimates kept",
                                t, er.stats.message)
            else:
                state = _initial_state(model, meas, positions, nmpc.states)
            mhe_s = time.perf_counter() - tm
            res = nmpc.solve(state, history, u_prev, est_d, est_p, sp)
            nmpc_s, nmpc_ok, iters = res.stats.wall_s, res.success, res.stats.iterations
            if not res.success:
                log.warning("t = %.0f s: NMPC failed (%s); the previous plan's next move sent",
                            t, res.stats.message)
            decision, command = res.decision, dict(res.u)
            u_prev = dict(res.decision)
            for i, comp in ext.items():
                command[i] = comp(command[i])
        positions = plant.step(command)
        for i, comp in (ext.items() if nmpc is not None else ()):
            comp.observe(positions[i])
        for i in names:
            history[i] = [positions[i]] + history[i][:-1]
        last = dict(positions)
        for c in model.controlled:
            row[f"{c.name}_SP"] = sp[c.name]
        for o, v in meas.items():
            row[o] = v
        for o, v in true.items():
            row[f"{o}_true"] = v
        for i in names:
            row[f"{i}_decision"] = decision[i]
            row[f"{i}_cmd"] = command[i]
            row[f"{i}_pos"] = positions[i]
        for d in model.estimated_disturbances:
            row[f"{d}_hat"] = est_d.get(d, math.nan)
        for name, v in getattr(plant, "true_disturbances", dict)().items():
            row[f"{name}_true"] = v
        row.update(mhe_wall_s=mhe_s, nmpc_wall_s=nmpc_s, nmpc_ok=nmpc_ok, mhe_ok=mhe_ok,
                   nmpc_iter=iters)
        rows.append(row)
        if cfg.progress and (k + 1) % 50 == 0:
            print(f"  {model.name} {method}: {k + 1}/{n} samples "
                  f"({time.perf_counter() - t_wall:.0f} s)", file=sys.stderr, flush=True)
    ts_df = pd.DataFrame(rows)
    events = [float(t) for t, _ in setpoints]
    noise = {o.name: o.noise for o in model.measured}
    return ModelLoopResult(ts_df, process_metrics(ts_df, model, events, deadline, noise), events)


def plant_positions(plant, names) -> dict:
    """The plant's actuator positions now."""
    if hasattr(plant, "positions"):
        return dict(plant.positions)
    return {names[0]: float(plant.position)}


def _schedule(setpoints):
    pts = sorted(setpoints, key=lambda e: e[0])

    def at(t):
        cur = pts[0][1]
        for t_e, values in pts:
            if t_e <= t + 1e-9:
                cur = values
        return cur
    return at


def _initial_state(model: ProcessModel, meas: dict, positions: dict, states) -> dict:
    """The states at rest at the current positions; a measured state as measured."""
    from mdfpyomo.process.steady_state import solve_steady

    ss = solve_steady(model, inputs=positions)
    return {s: (meas[s] if s in meas and math.isfinite(meas[s]) else ss[s]) for s in states}


def process_metrics(ts: pd.DataFrame, model: ProcessModel, events: list, deadline: float,
                    noise: dict, tail: float = 30.0) -> dict:
    """The metrics of a run (module docstring)."""
    dt = model.sample_time
    t = ts["time_s"].to_numpy()
    out = {}
    for c in model.controlled:
        e = (ts[f"{c.name}_true"] - ts[f"{c.name}_SP"]).to_numpy()
        out[f"ISE_{c.name}"] = ise(e, dt)
        out[f"IAE_{c.name}"] = float(np.sum(np.abs(e)) * dt)
        cuts = sorted(set([t[0]] + [ev for ev in events if t[0] < ev <= t[-1]] + [t[-1] + dt]))
        offs = []
        for start, end in zip(cuts[:-1], cuts[1:]):
            sel = (t >= max(end - max(tail, 3 * dt), start)) & (t < end)
            if sel.any():
                offs.append(float(np.mean(np.abs(e[sel]))))
        out[f"window_offset_{c.name}"] = offs
        out[f"max_window_offset_{c.name}"] = max(offs) if offs else math.nan
        if c.name in noise:
            out[f"noise_{c.name}"] = noise[c.name]
    out["ISE"] = float(sum(out[f"ISE_{c.name}"] for c in model.controlled))
    for i in model.input_names:
        w = wear(ts[f"{i}_pos"].to_numpy())
        out.update({f"{k}_{i}": v for k, v in w.items()})
    total = ts["nmpc_wall_s"] + ts["mhe_wall_s"]
    out.update(cpu_nmpc_mean_s=float(ts["nmpc_wall_s"].mean()),
               cpu_nmpc_median_s=float(ts["nmpc_wall_s"].median()),
               cpu_nmpc_max_s=float(ts["nmpc_wall_s"].max()),
               cpu_mhe_mean_s=float(ts["mhe_wall_s"].mean()),
               deadline_misses=int(np.sum(total > deadline)),
               solver_failures=int(np.sum(~ts["nmpc_ok"].astype(bool))),
               mhe_failures=int(np.sum(~ts["mhe_ok"].astype(bool))))
    return out
