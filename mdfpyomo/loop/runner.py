"""The closed loop: plant -> sensors -> MHE -> NMPC -> actuator -> plant, every 5 s.

At sample k (time t_k = 5 k):

1. the plant's measurements at t_k (X_f delayed 25 s, T_in, T_out, F_in)
   and the positions and measured disturbances of the sample that just
   ended reach the MHE, which estimates the states, X0, gamma1, K_f, K_T;
2. the NMPC computes the move u(t_k) from the estimates, the last measured
   disturbances (held over its horizon) and the set point X_fR(t_k);
3. the command goes to the plant's actuator (perfect, or sticky: model (1)
   with f_s = 0.5 %), and the plant runs sample k with the scenario's
   disturbances.

The per-sample controller (fault screen -> MHE -> NMPC -> link -> external
windup) is :class:`SampleController`; :func:`run_loop` drives it against a
simulated plant, the live client (:mod:`mdfpyomo.live.client`) against an
OPC UA server on wall-clock time.

A failed or late solve never stops the loop: a failed NMPC applies the next
move of its previous plan (or holds the last command), a failed MHE keeps
its previous estimates; both are logged and counted.  The time series holds
the log schema's columns plus every controller signal and timing.

Methods: the rows of :data:`mdfpyomo.loop.methods.METHODS` (the plant's
actuator, the NMPC's flap link, its controller and whether the external
windup (18) sits between them; docs/compensation.md, docs/mip.md).  A MIP
step's status, gap and fallback are columns ``mip_*`` and counted under
``mip`` in the metrics.
The columns ``u_a_c``, ``u_a_f`` hold the NMPC's decision u(0); ``a_c_cmd``,
``a_f_cmd`` what reached the actuator (they differ for the windups).

Sensor faults (``LoopConfig.faults``, :mod:`mdfpyomo.loop.faults`) act on
the measurements between the plant and the MHE; the time series records
what the sensors delivered (``X_f`` etc., empty for NaN or a dropout), the
fault on each signal (``fault_<signal>``: the fault's index, -1 for none)
and what the MHE's screen left out (``flag_<signal>``: the reason, or
empty), and the metrics count faults injected and detected by kind.
"""

from __future__ import annotations

import logging
import sys
import time
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from mdfpyomo import interrupt
from mdfpyomo.control.mip_nmpc import MIPConfig, mip_summary
from mdfpyomo.control.nmpc import NMPCConfig
from mdfpyomo.estimation.mhe import MHE, MHEConfig
from mdfpyomo.loop.faults import FAULT_SIGNALS, FaultInjector, FaultSizes, fault_summary
from mdfpyomo.loop.methods import method
from mdfpyomo.loop.metrics import loop_metrics
from mdfpyomo.parameters import OperatingPoint, Parameters, load_parameters
from mdfpyomo.plant.disturbances import NOISY, SCENARIOS, scenario_table, step_times
from mdfpyomo.plant.parameters import PlantParameters, load_plant_parameters
from mdfpyomo.plant.simulator import Plant
from mdfpyomo.stiction.settings import CompensationConfig
from mdfpyomo.stiction.windup import ExternalWindup

log = logging.getLogger("mdfpyomo.loop")

MEASURED = ("q_f", "T_amb", "W_amb", "T_hot")


@dataclass(frozen=True)
class LoopConfig:
    """A closed-loop run.

    Attributes
    ----------
    method : a row of :data:`mdfpyomo.loop.methods.METHODS`.
    scenario : ``steps``, ``noise`` or ``noise-paper`` (the noise test with
        only the paper's noise processes; mdfpyomo.plant.disturbances).
    duration : s; default the scenario's end (1800 s).
    seed : seed of the noise scenario and of the sensor noise; of the step
        test, >= 1 moves its step times (``step_times``; 0 is the paper's test).
    nmpc, mhe : controller and estimator configurations.
    deadline : time budget of one sample, s (the paper's 4 s).
    fail_steps : samples at which the NMPC is run with ``max_iter = 0``, a
        real Ipopt failure used to test the fallback.
    progress : print progress to stderr every minute of simulated time.
    faults : sensor faults (:class:`mdfpyomo.loop.faults.Fault`).
    fault_sizes : their spike and drift sizes.
    compensation : settings of the compensators (K, tau, mu, ...); the
        method's link reads those that apply to it.
    mip : solver and model (1) options of method ``mip``.
    tanh_tau : sharpness tau of (3) for method ``tanh-model``, 1/%.

    The band f_s every link assumes is the controller's parameter
    (``Parameters.stiction.f_s``), not part of this config.
    """

    method: str = "perfect"
    scenario: str = "steps"
    duration: float | None = None
    seed: int = 0
    nmpc: NMPCConfig = field(default_factory=NMPCConfig)
    mhe: MHEConfig = field(default_factory=MHEConfig)
    deadline: float = 4.0
    fail_steps: frozenset = frozenset()
    progress: bool = True
    faults: tuple = ()
    fault_sizes: FaultSizes = FaultSizes()
    compensation: CompensationConfig = field(default_factory=CompensationConfig)
    mip: MIPConfig = field(default_factory=MIPConfig)
    tanh_tau: float = 20.0

    def __post_init__(self):
        method(self.method)  # a ValueError naming the known methods
        if self.scenario not in SCENARIOS:
            raise ValueError(f"unknown scenario {self.scenario!r}; use {', '.join(SCENARIOS)}")


@dataclass(frozen=True)
class LoopResult:
    """Time series, metrics and the scenario's event times of one run."""

    timeseries: pd.DataFrame
    metrics: dict
    events: list


def scenario_events(plant_params: PlantParameters, duration: float, scenario: str = "steps",
                    seed: int = 0) -> list[float]:
    """Times of the scenario's steps inside ``duration``, s (:func:`step_times`)."""
    return [t for t in step_times(scenario, plant_params, seed) if t < duration]


class SampleController:
    """The controller of one sample: fault screen -> MHE -> NMPC -> link (-> windup (18)).

    The per-sample logic of :func:`run_loop`, shared with the live client
    (:mod:`mdfpyomo.live.client`), which feeds it what it read from the
    plant's control system instead of a simulated plant.

    Parameters
    ----------
    cfg : the run (method, NMPC and MHE configurations, fail steps, progress).
    params : the controller's model parameters.

    Attributes
    ----------
    positions, measured : the flap positions (%) and measured disturbances
        that held over the sample that just ended (what the MHE and the
        NMPC read next); set by :meth:`start` and :meth:`observe`.
    u_prev : the NMPC's last move u(0), before any compensator, %.
    build_s : wall time to build the NMPC, the windup and the MHE, s.
    """

    def __init__(self, cfg: LoopConfig, params: Parameters):
        self.cfg = cfg
        self.params = params
        row = method(cfg.method)
        t_build = time.perf_counter()
        self.t_build = t_build
        self.nmpc = row.controller(params, cfg, row.link(cfg))
        self.windup = ({i: ExternalWindup(cfg.compensation.windup, cfg.nmpc.u_min,
                                          cfg.nmpc.u_max)
                        for i in ("a_c", "a_f")} if row.external_windup else None)
        self.mhe = MHE(params, cfg.mhe)
        self.build_s = time.perf_counter() - t_build
        self.positions = self.measured = self.u_prev = None

    def start(self, y: dict, u0: dict) -> None:
        """Start the MHE at rest at the plant's first reading ``y`` and the flaps' commands ``u0``.

        Parameters
        ----------
        y : the plant's measurements at t = 0 (the log's names).
        u0 : ``{"a_c": %, "a_f": %}``, the commands the flaps rest at.
        """
        self.positions = {"a_c": y["a_c_pos"], "a_f": y["a_f_pos"]}
        self.measured = {k: y[k] for k in MEASURED}
        self.mhe.start(measured_outputs(y), {**self.positions, **self.measured})
        self.u_prev = dict(u0)

    def step(self, k: int, y_read: dict, X_fR: float, deadline: float | None = None):
        """MHE and NMPC of sample ``k`` (t_k = 5 k s) on the screened-in readings ``y_read``.

        Parameters
        ----------
        k : sample number.
        y_read : X_f (%), T_in, T_out (degC), F_in (kg/s) as read; NaN or
            None for a value that is bad or missing (the MHE's screen,
            :mod:`mdfpyomo.estimation.screening`, leaves it out).
        X_fR : set point, %.
        deadline : a ``time.perf_counter()`` time by which both solves must
            end (wall clock, the live client): the MHE gets half of what
            is left, the NMPC the rest (Ipopt's ``max_wall_time``); an NMPC
            that hits it fails and applies the shifted plan.  None (the
            simulated loop): no wall-clock limit.

        Returns
        -------
        (MHEResult, NMPCResult, cmd): ``cmd`` maps a_c, a_f to the command
        for the flaps, % (the NMPC's move through the external windup when
        the method has one).
        """
        cfg, nmpc, mhe = self.cfg, self.nmpc, self.mhe
        positions, measured = self.positions, self.measured
        if deadline is not None:
            _time_limit(mhe, 0.5 * (deadline - time.perf_counter()))
        r_m = mhe.update(y_read, {**positions, **measured})
        if r_m.flags and cfg.progress:
            log.info("t=%g s: left out of the MHE: %s", 5.0 * k,
                     ", ".join(f"{s} ({why})" for s, why in r_m.flags.items()))
        if not r_m.success:
            log.warning("t=%g s: MHE failed (%s); keeping its previous estimates",
                        5.0 * k, r_m.stats.message)
        if k in cfg.fail_steps:
            nmpc.kept.options["max_iter"] = 0
        if deadline is not None:
            _time_limit(nmpc, deadline - time.perf_counter())
        r = nmpc.solve(r_m.state, mhe.X_history(nmpc.history_offsets()), positions,
                       self.u_prev, measured, r_m.estimates, X_fR)
        nmpc.kept.options["max_iter"] = cfg.nmpc.ipopt.get("max_iter", 200)
        if not r.success:
            log.warning("t=%g s: NMPC failed (%s); applying the next move of the previous plan",
                        5.0 * k, r.stats.message)
        windup = self.windup
        cmd = r.u if windup is None else {i: windup[i](v) for i, v in r.u.items()}
        self.u_prev = dict(r.decision)  # the NMPC's own last move, before any compensator
        return r_m, r, cmd

    def observe(self, y_next: dict) -> None:
        """Take the positions and measured disturbances that held over the sample just run."""
        if self.windup is not None:
            for i in self.windup:
                self.windup[i].observe(y_next[f"{i}_pos"])
        self.positions = {"a_c": y_next["a_c_pos"], "a_f": y_next["a_f_pos"]}
        self.measured = {k2: y_next[k2] for k2 in MEASURED}


def run_loop(cfg: LoopConfig, params: Parameters,
             plant_params: PlantParameters | None = None,
             plant_operating: OperatingPoint | None = None) -> LoopResult:
    """Run one closed loop.

    Parameters
    ----------
    cfg : the run.
    params : the controller's model parameters (e.g. a fit's TOML); its
        operating point's X0 is only the MHE's first estimate.
    plant_params : the plant's parameters (default data/parameters/plant.toml).
    plant_operating : the plant's true operating point (default: the
        nominal one of data/parameters/nominal.toml, whatever ``params`` says).

    Returns
    -------
    LoopResult.
    """
    pp = plant_params or load_plant_parameters()
    op = plant_operating or load_parameters().operating
    duration = cfg.duration or pp.scenario.t_end
    sc = scenario_table(cfg.scenario, op, pp, seed=cfg.seed, duration=duration)
    n = len(sc)
    row = method(cfg.method)
    plant = Plant(pp, actuator=row.actuator, noise=cfg.scenario in NOISY,
                  seed=cfg.seed, op=op)
    a_c0, a_f0, d0 = rest_start(plant, sc, cfg.nmpc)
    y = plant.initialise(a_c0, a_f0, d0)
    ctrl = SampleController(cfg, params)
    t_build = ctrl.t_build
    ctrl.start(y, {"a_c": a_c0, "a_f": a_f0})
    X_f_true = plant.true_values()["X_f"]  # noise-free X_f at the row's time
    inject = FaultInjector(cfg.faults, cfg.fault_sizes)
    rows = []
    wall0 = time.perf_counter()
    for k in range(n):
        interrupt.check()  # in case a solver swallowed the handler's exception
        row_sc = sc.iloc[k]
        y_read, injected = inject(5.0 * k, measured_outputs(y))
        r_m, r, cmd = ctrl.step(k, y_read, float(row_sc["X_fR"]))
        y_next = plant.step(cmd["a_c"], cmd["a_f"], plant_disturbances(row_sc))
        ctrl.observe(y_next)
        truth = plant.true_values()
        rows.append({
            "time_s": 5.0 * k, "a_c_cmd": cmd["a_c"], "a_f_cmd": cmd["a_f"],
            **reading_columns(y_next, y_read, r),
            "X_fR": float(row_sc["X_fR"]), "X_f_true": X_f_true,
            "X0_true": float(row_sc["X0"]), "d_f": float(row_sc["d_f"]),
            **estimate_columns(r_m, r, params),
            **{f"fault_{s}": injected.get(s, -1) for s in FAULT_SIGNALS},
            **{f"flag_{s}": r_m.flags.get(s, "") for s in FAULT_SIGNALS},
            **getattr(r, "columns", {}),
        })
        X_f_true = truth["X_f"]
        y = y_next
        if cfg.progress and (k + 1) % 60 == 0:
            recent = rows[-60:]
            print(f"  [{cfg.method}/{cfg.scenario}] t = {5.0 * (k + 1):6.0f} / {5.0 * n:.0f} s, "
                  f"NMPC {np.mean([q['nmpc_wall_s'] for q in recent]):.3f} s, "
                  f"MHE {np.mean([q['mhe_wall_s'] for q in recent]):.3f} s per step, "
                  f"X_f {y['X_f']:.2f} % (set point {float(row_sc['X_fR']):.2f}), "
                  f"wall {time.perf_counter() - wall0:.0f} s", file=sys.stderr, flush=True)
    ts = pd.DataFrame(rows)
    events = scenario_events(pp, duration, cfg.scenario, cfg.seed)
    metrics = loop_metrics(ts, events, cfg.deadline)
    metrics["build_s"] = ctrl.build_s
    # the whole run, build included: a study that reads it back still knows its cost
    metrics["run_wall_s"] = time.perf_counter() - t_build
    metrics["faults"] = fault_summary(cfg.faults, ts)
    if "mip_status" in ts:
        metrics["mip"] = mip_summary(ts, cfg.mip)
    return LoopResult(timeseries=ts, metrics=metrics, events=events)


def reading_columns(y_next: dict, y_read: dict, r) -> dict:
    """The NMPC's move and the plant's readings of one sample, time-series columns.

    ``y_next`` holds the positions and measured disturbances that held over
    the sample starting at t_k, ``y_read`` the outputs read at t_k (NaN or
    None for a bad or missing value: an empty cell), ``r`` the NMPC's result.
    """
    return {
        "u_a_c": r.decision["a_c"], "u_a_f": r.decision["a_f"],
        "a_c_pos": y_next["a_c_pos"], "a_f_pos": y_next["a_f_pos"],
        # the log convention: disturbances that held over the sample
        # starting at t_k, outputs measured at t_k
        **{c: y_next[c] for c in MEASURED},
        **{c: (np.nan if y_read[c] is None else y_read[c])
           for c in ("T_in", "T_out", "F_in", "X_f")},
    }


def estimate_columns(r_m, r, params: Parameters) -> dict:
    """The MHE's estimates, the NMPC's target and both solvers' statistics, columns."""
    return {
        "X0_hat": r_m.estimates["X0"], "gamma1_hat": r_m.estimates["gamma1"],
        "K_f_hat": r_m.estimates["K_f"], "K_T_hat": r_m.estimates["K_T"],
        "X_bias_hat": r_m.estimates.get("X_bias", 0.0),
        "tau_hat": r_m.estimates.get("tau", params.dryer.tau),
        "T_t_hat": r_m.state["T_t"], "X_f_hat": r_m.state["X_f"],
        "X_fs": r.X_fs, "T_ins": r.T_ins, "u_s_a_c": r.u_s["a_c"], "u_s_a_f": r.u_s["a_f"],
        "nmpc_ok": r.success, "nmpc_wall_s": r.stats.wall_s, "nmpc_ipopt_s": r.stats.ipopt_s,
        "nmpc_iter": r.stats.iterations, "mhe_ok": r_m.success, "mhe_wall_s": r_m.stats.wall_s,
        "mhe_ipopt_s": r_m.stats.ipopt_s, "mhe_iter": r_m.stats.iterations,
    }


def _time_limit(solver, seconds: float) -> None:
    """Ipopt's wall-clock limit of ``solver``'s next solves (at least 10 ms)."""
    kept = getattr(solver, "kept", None)
    if kept is not None:
        kept.options["max_wall_time"] = max(0.01, seconds)


def rest_start(plant: Plant, sc: pd.DataFrame, nc: NMPCConfig) -> tuple[float, float, dict]:
    """The flaps (%) and disturbances a closed-loop test starts at rest with.

    The paper's tests start at rest at the first set point; the operating
    point's flaps put this plant near it, not on it.  At the NMPC's
    resting point (its regulariser's), so that the controller starts at rest too.

    Returns
    -------
    (a_c0, a_f0, d0): the flap commands, % and the disturbances of the
    scenario's first row (:func:`plant_disturbances`).
    """
    d0 = plant_disturbances(sc.iloc[0])
    a_c0, a_f0 = plant.rest_flaps(nc.rest_target(float(sc["X_fR"].iloc[0])), d0)
    return a_c0, a_f0, d0


def measured_outputs(y: dict) -> dict:
    """The measured outputs X_f, T_in, T_out, F_in of a plant's reading."""
    return {k: y[k] for k in ("X_f", "T_in", "T_out", "F_in")}


def plant_disturbances(row) -> dict:
    """The plant's disturbances of one row of a scenario table (mdfpyomo.plant.simulator)."""
    return {k: float(row[k]) for k in ("q_f", "T_amb", "W_amb", "T_hot", "X0", "d_f", "dX")}

