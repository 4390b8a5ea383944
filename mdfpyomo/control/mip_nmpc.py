"""Problem (17) with the exact stick-slip model (1): a MINLP, solved by SCIP or MindtPy.

The same problem (17) as :class:`mdfpyomo.control.nmpc.NMPC` (built by its
``_build``, not copied) with the flap link
:class:`~mdfpyomo.control.links.StickSlip`; only the solve differs.  The dryer's flap
position during sample k is u_a(min(k, H_c)) of the disjunctions of
:mod:`mdfpyomo.stiction.mip`, with the commands u(0..H_c-1) and, as move
H_c, the steady-state input u_s (the plan's commands are u_s from then on),
and u_a(-1) the measured position at t0::

    a_i(t) = u_a,i(min(k, H_c))  for t in sample k,   model (1) on u(0..H_c)

so the controller knows that a move within +-f_s of the position does not
reach the plant.  After ``gdp.bigm`` (or ``gdp.hull``) the problem has
3 (H_c + 1) binaries per flap.

Solvers (``MIPConfig.solver``):

``scip``
    SCIP through Pyomo's ``scip_direct`` (pyomo.contrib.solver) on the
    full MINLP: spatial branch and bound over the nonconvex collocated
    dryer and the binaries.  Log off (``display/verblevel 0``: a full
    output pipe can deadlock the process, docs/mip.md).  The best
    candidate (below) is given as a start.  SCIP has no arctangent (the
    wet-bulb temperature uses four per time point): in this mode each
    atan(x) is replaced by a variable w in (-pi/2, pi/2) with
    sin(w) = x cos(w), the same set since cos(w) > 0 there
    (:func:`mdfpyomo.control.scip.atan_as_variables`); the candidates' NLPs see
    the same model.
``mindtpy``
    Outer approximation (MindtPy, ``strategy OA``): a MILP master problem
    of linearisations solved by HiGHS (``appsi_highs``), NLP subproblems
    with the binaries fixed solved by cyipopt.  OA's cuts are valid only
    for convex constraints: on the nonconvex dryer equalities they can cut
    off feasible points, so its "optimum" is a local one and its bound is
    no bound (``heuristic_nonconvex`` on); docs/mip.md.
``pattern``
    No MIP solver: the candidates below alone (a heuristic, no bound).

An incumbent every step, before the MIP solver runs: the candidates of
:mod:`mdfpyomo.control.mip_candidates` (the smooth (17) plan, every flap
stuck, the previous plan shifted, the relaxation's positions), each played
through model (1) and solved as the NLP with its binaries held, on
:class:`~mdfpyomo.kept_nlp.KeptNLP` s solved by cyipopt (the binaries
relaxed to [0, 1] and held by equal bounds: PyNumero takes no discrete
variables).  The lowest objective is handed to SCIP as a start (every
variable) or to MindtPy as its first binaries, and kept unless the solver
returns a lower objective.  So the applied objective never exceeds that of
(17)'s own plan played through model (1).

Real time: each step gets ``time_limit`` s: each candidate NLP's Ipopt has it
as ``max_cpu_time`` and the MIP solver has what is left (at least
``min_solver_s``).  At the limit the best incumbent (the solver's or the
best candidate's, the lower objective) is used; without one the step falls
back to the shifted previous plan, or holds the last command.  Every step
records its status, gap, time, source and fallback (:class:`MIPResult`).
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass, field

import numpy as np
import pyomo.environ as pyo

from mdfpyomo.control.links import FlapLink, StickSlip
from mdfpyomo.control.mip_candidates import CANDIDATES, Outcome, choose
from mdfpyomo.control.nmpc import FLAPS, NMPC, NMPCConfig, NMPCResult, no_target
from mdfpyomo.control.scip import Scip, atan_as_variables
from mdfpyomo.kept_nlp import KeptNLP, SolveStats
from mdfpyomo.model.dryer import DryerConfig
from mdfpyomo.parameters import Parameters
from mdfpyomo.stiction.mip import TRANSFORMATIONS, binaries, inside_band, stuck_first, transform

log = logging.getLogger("mdfpyomo.control.mip")

#: Solvers by name (gurobi: the linearised MIQP only).
MIP_SOLVERS = ("scip", "mindtpy", "pattern", "gurobi")
#: Formulations: the MINLP (the collocated dryer) or the linearised, condensed MIQP.
FORMULATIONS = ("minlp", "miqp")
#: The solvers of each formulation.
FORMULATION_SOLVERS = {"minlp": ("scip", "mindtpy", "pattern"), "miqp": ("gurobi", "scip")}
#: Fallbacks recorded per step.
FALLBACKS = ("none", "shifted-plan", "hold")


@dataclass(frozen=True)
class MIPConfig:
    """The MIP NMPC's solver and model (1) options.

    Attributes
    ----------
    solver : ``scip``, ``mindtpy`` or ``pattern`` (the candidates alone)
        for the MINLP; ``gurobi`` or ``scip`` for the MIQP.
    formulation : ``minlp`` (problem (17) with the collocated dryer) or
        ``miqp`` (the dryer linearised about the previous plan and condensed
        to the flap positions, :mod:`mdfpyomo.control.miqp_nmpc`).
    time_limit : limit of one step, s (the paper's 4 s budget).
    min_solver_s : the least time the MIP solver gets after the candidates, s.
    reserve_s : (miqp) time kept back from the solver for loading its answer
        and the next MHE, s.
    record : (miqp) a folder to write every step's problem to, as
        ``stepNNNN.json`` (:class:`~mdfpyomo.control.miqp_nmpc.CondensedMIQP`).
    miqp_form : (miqp) how the convex cost is written: ``objective``,
        ``epigraph`` or ``auto`` (objective for Gurobi, epigraph for SCIP:
        the same problem, each solver's faster form, docs/mip.md).
    rel_gap : (miqp) relative optimality gap at which the solver stops.
    pattern_nlp : (minlp) solve the candidates (the incumbent) before the solver.
    keep_model : (miqp) build the MIQP's Pyomo model once and update its
        numbers every step (False: build and transform it every step).
    transformation : how model (1)'s disjunctions become a MI(N)LP,
        ``bigm`` or ``hull`` (its band f_s is the controller's parameter).
    scip : extra SCIP parameters.
    mindtpy : extra MindtPy options.
    """

    solver: str = "scip"
    formulation: str = "minlp"
    time_limit: float = 4.0
    min_solver_s: float = 0.5
    reserve_s: float = 0.4
    record: str | None = None
    miqp_form: str = "auto"
    rel_gap: float = 1e-3
    pattern_nlp: bool = True
    keep_model: bool = True
    transformation: str = "bigm"
    scip: dict = field(default_factory=dict)
    mindtpy: dict = field(default_factory=dict)

    def __post_init__(self):
        if self.solver not in MIP_SOLVERS:
            raise ValueError(f"unknown MIP solver {self.solver!r}; use {', '.join(MIP_SOLVERS)}")
        if self.formulation not in FORMULATIONS:
            raise ValueError(f"unknown MIP formulation {self.formulation!r}; use "
                             f"{', '.join(FORMULATIONS)}")
        if self.miqp_form not in ("auto", "objective", "epigraph"):
            raise ValueError(f"unknown MIQP cost form {self.miqp_form!r}; use auto, objective "
                             "or epigraph")
        if not 0 <= self.rel_gap < 1:
            raise ValueError(f"the relative gap must be in [0, 1), got {self.rel_gap:g}")
        if self.solver not in FORMULATION_SOLVERS[self.formulation]:
            raise ValueError(f"solver {self.solver} does not take the {self.formulation} "
                             f"formulation; use {', '.join(FORMULATION_SOLVERS[self.formulation])}")
        if not self.time_limit > 0:
            raise ValueError(f"the MIP time limit must be > 0 s, got {self.time_limit:g}")
        if self.transformation not in TRANSFORMATIONS:
            raise ValueError(f"unknown transformation {self.transformation!r}; use "
                             f"{', '.join(TRANSFORMATIONS)}")


@dataclass(frozen=True)
class MIPResult(NMPCResult):
    """One MIP NMPC execution: an NMPCResult plus what the MIP solver reported."""

    status: str = ""        # the solver's termination condition
    gap: float = math.nan   # relative gap |incumbent - bound| / |incumbent|
    fallback: str = "none"  # none, shifted-plan or hold
    source: str = ""        # whose solution was applied: solver, candidate or fallback
    solver_s: float = math.nan   # wall time of the MIP solver call, s
    pattern_s: float = math.nan  # wall time of the candidates (with the smooth NMPC), s
    candidate: str = ""     # the best candidate (mip_candidates.CANDIDATES), "" for none
    objective: float = math.nan  # objective of the applied plan
    candidate_objectives: dict = field(default_factory=dict)  # name -> objective
    linearise_s: float = math.nan  # wall time of the MIQP's linearisation, s
    predicted: dict = field(default_factory=dict)  # u_a(0) of the applied plan, %

    @property
    def columns(self) -> dict:
        """The time series columns of this step."""
        return {"mip_status": self.status, "mip_gap": self.gap, "mip_fallback": self.fallback,
                "mip_source": self.source, "mip_solver_s": self.solver_s,
                "mip_pattern_s": self.pattern_s, "mip_linearise_s": self.linearise_s,
                "mip_candidate": self.candidate, "mip_objective": self.objective,
                **{f"mip_{n}_objective": self.candidate_objectives.get(n, math.nan)
                   for n in CANDIDATES},
                **{f"mip_pred_{i}": self.predicted.get(i, math.nan) for i in FLAPS},
                "mip_time_limit_hit": self.status == "maxTimeLimit"}


class MIPNMPC(NMPC):
    """Problem (17) with model (1) as disjunctions (see the module docstring).

    Parameters
    ----------
    params, cfg, dryer_cfg : as :class:`NMPC`.
    mip : solver and model (1) options.

    ``kept`` is the fixed-pattern NLP (binaries held), ``relaxed`` the
    relaxation, ``smooth`` the NMPC of problem (17) with the direct link (the
    ``smooth`` candidate, :mod:`mdfpyomo.control.mip_candidates`).
    """

    def __init__(self, params: Parameters, cfg: NMPCConfig = NMPCConfig(),
                 dryer_cfg: DryerConfig = DryerConfig(), mip: MIPConfig = MIPConfig(),
                 link: FlapLink | None = None):
        self.mip = mip
        super().__init__(params, cfg, dryer_cfg,
                         link or StickSlip(transformation=mip.transformation))
        self.stick = self.link.config()
        self.smooth = NMPC(params, cfg, dryer_cfg)
        self._have_solution = False
        self._applied = None  # (H_c + 1, 2): the last applied commands and u_s, %

    def _compile(self) -> None:
        """Transform model (1), then keep two NLPs: the fixed-pattern NLP and the relaxation."""
        transform(self.m, self.m.stick, self.link.config())
        if self.mip.solver == "scip":
            atan_as_variables(self.m)
        self._binaries = binaries(self.m.stick)
        self._parameters = self._parameter_vars()
        ys = [y for trio in self._binaries.values() for y in trio]
        for y in ys:
            y.domain = pyo.UnitInterval  # PyNumero takes no discrete variables
        options = {**self.cfg.ipopt, "max_cpu_time": self.mip.time_limit}
        self.relaxed = KeptNLP(self.m, self._parameters, options=options)
        self.kept = KeptNLP(self.m, self._parameters + ys, options=options)
        for y in ys:
            y.domain = pyo.Binary
        for v in self._parameters:
            v.fix()  # for the MIP solvers; the kept NLPs hold them by their bounds
        self._index_maps()
        self._param_idx = self.kept.primal_indices(self._parameters)
        self._held = self.kept.primal_indices(self._parameters + ys)
        m, K = self.m, self.cfg.H_c + 1
        self._ix_ua = np.array([self.kept.primal_indices([m.stick.u_a[i, k] for i in FLAPS])
                                for k in range(K)])
        self._ix_y = np.array([[self.kept.primal_indices(list(self._binaries[i, k]))
                                for i in FLAPS] for k in range(K)])

    # ------------------------------------------------------------------ solve
    def solve(self, state: dict, X_history: np.ndarray, positions: dict, u_prev: dict,
              disturbances: dict, estimates: dict, X_fR: float) -> MIPResult:
        """One execution; the arguments are those of :meth:`NMPC.solve`."""
        t_start = time.perf_counter()
        m = self.m
        if not self._initialised:
            self.initialise(positions, disturbances, estimates)
            self._start_positions(positions)
        # the NMPC's loader writes this execution's numbers; the MIP solvers
        # see them as fixed Vars, the kept NLPs by their bounds
        x = self.kept.read_primals()
        self._load_numbers(x, state, X_history, positions, u_prev, disturbances, estimates, X_fR)
        for v, val in zip(self._parameters, x[self._param_idx]):
            v.fix(float(val))
        outcome = None
        if self.mip.pattern_nlp:
            smooth = self.smooth.solve(state, X_history, positions, u_prev, disturbances,
                                       estimates, X_fR)
            outcome = self._candidates(positions, smooth)
            if not outcome.best:
                outcome = Outcome("", math.nan, outcome.objectives)  # nothing to start from
        pattern_s = time.perf_counter() - t_start
        have = outcome is not None and bool(outcome.best)
        if have:
            self._load_primals(outcome.solution)
        left = max(self.mip.min_solver_s, self.mip.time_limit - pattern_s)
        t_solver = time.perf_counter()
        status, incumbent, bound, found = self._solve_mip(left, start=have)
        solver_s = time.perf_counter() - t_solver
        source = "solver" if found else ""
        if have and (not found or outcome.objective < incumbent - 1e-9):
            self._load_primals(outcome.solution)
            incumbent, found, source = outcome.objective, True, "candidate"
        wall = time.perf_counter() - t_start
        gap = relative_gap(incumbent, bound) if found else math.nan
        stats = SolveStats(success=found, status=0 if found else -1, message=status,
                           iterations=0, wall_s=wall, ipopt_s=solver_s,
                           objective=incumbent if found else math.nan)
        extra = {"status": status, "gap": gap, "solver_s": solver_s, "pattern_s": pattern_s,
                 "candidate": outcome.best if outcome is not None else "",
                 "objective": incumbent if found else math.nan,
                 "candidate_objectives": outcome.objectives if outcome is not None else {}}
        if found:
            target = self._solution_target()
            self._have_solution = True
            first = inside_band({i: target["plan"][0, j] for j, i in enumerate(FLAPS)},
                                positions, stuck_first(m.stick), self.stick)
            target["plan"][0] = [first[i] for i in FLAPS]  # also the plan kept for a fallback
            self._applied = np.vstack([target["plan"], [[target["u_s"][i] for i in FLAPS]]])
            return MIPResult(u={i: float(target["plan"][0, j]) for j, i in enumerate(FLAPS)},
                             stats=stats, success=True, fallback="none", source=source, **extra,
                             predicted={i: float(m.stick.u_a[i, 0].value) for i in FLAPS},
                             **target)
        move, fallback = self._fallback_move(u_prev)
        return MIPResult(u={i: float(move[j]) for j, i in enumerate(FLAPS)},
                         plan=self._last_plan, stats=stats, success=False,
                         fallback=fallback, source="fallback", **extra, **no_target())

    def _load_primals(self, x: np.ndarray) -> None:
        for v, val in zip(self.kept.variables, x):
            v.set_value(float(val), skip_validation=True)

    def _start_positions(self, positions: dict) -> None:
        """A consistent start for the binaries: every flap at rest (stuck) at its position."""
        st = self.m.stick
        for (i, k), (y_stuck, y_up, y_down) in self._binaries.items():
            st.u_a[i, k].set_value(positions[i])
            y_stuck.set_value(1)
            y_up.set_value(0)
            y_down.set_value(0)

    def _candidates(self, positions: dict, smooth: NMPCResult) -> Outcome:
        """The candidate plans of this execution, each solved as the fixed-pattern NLP."""
        m, cfg, H_c = self.m, self.cfg, self.cfg.H_c
        x_now = self.kept.read_primals()
        # the previous optimum one sample on, with this execution's numbers
        base = x_now[self._shift] if self._have_solution else x_now.copy()
        base[self._held] = x_now[self._held]
        pos = np.array([positions[i] for i in FLAPS])
        plans = {"stuck": np.tile(pos, (H_c + 1, 1))}
        if smooth.success:
            plans["smooth"] = np.vstack([smooth.plan, [[smooth.u_s[i] for i in FLAPS]]])
        if self._applied is not None:
            plans["shifted"] = np.vstack([self._applied[1:], self._applied[-1:]])
        self._load_primals(base)
        relaxed = self.relaxed.solve()
        if relaxed.success:
            ua = np.array([[m.stick.u_a[i, k].value for i in FLAPS] for k in range(H_c + 1)])
            ua[:H_c] = np.clip(ua[:H_c], cfg.u_min, cfg.u_max)  # commands within the limits
            plans["relaxation"] = ua
        else:
            log.info("relaxation failed (%s)", relaxed.message)

        def solve(pattern):
            x = base.copy()
            x[self._idx["u"]] = np.clip(pattern.commands[:H_c], cfg.u_min, cfg.u_max)
            x[self._idx["u_s"]] = np.clip(pattern.commands[H_c], cfg.u_min, cfg.u_max)
            x[self._ix_ua] = pattern.positions
            x[self._ix_y] = pattern.indicators()
            stats = self.kept.solve(x)
            if not stats.success:
                log.info("fixed-pattern NLP failed (%s)", stats.message)
                return math.nan, None
            return stats.objective, self.kept.read_primals()

        return choose(plans, pos, self.stick, solve)

    def _solve_mip(self, time_limit: float, start: bool):
        """Run the chosen solver; returns (status, incumbent, bound, found)."""
        if self.mip.solver == "scip":
            return self._solve_scip(time_limit, start)
        if self.mip.solver == "mindtpy":
            return self._solve_mindtpy(time_limit, start)
        return "candidates", math.nan, -math.inf, False

    def _solve_scip(self, time_limit: float, start: bool):
        from pyomo.contrib.solver.common.results import SolutionStatus

        opt = Scip()
        res = opt.solve(self.m, time_limit=time_limit, load_solutions=False,
                        raise_exception_on_nonoptimal_result=False,
                        warmstart_discrete_vars=start,
                        solver_options={"display/verblevel": 0, **self.mip.scip})
        found = res.solution_status in (SolutionStatus.optimal, SolutionStatus.feasible)
        if found:
            res.solution_loader.load_vars()
        incumbent = res.incumbent_objective if res.incumbent_objective is not None else math.nan
        bound = res.objective_bound if res.objective_bound is not None else -math.inf
        return res.termination_condition.name, incumbent, bound, found

    def _solve_mindtpy(self, time_limit: float, start: bool):
        opts = {"strategy": "OA", "mip_solver": "appsi_highs", "nlp_solver": "cyipopt",
                "time_limit": time_limit, "heuristic_nonconvex": True,
                # the best candidate's binaries are MindtPy's first fixed NLP
                **({"init_strategy": "initial_binary"} if start else {}),
                "nlp_solver_args": {"options": {"print_level": 0, "sb": "yes",
                                                "max_cpu_time": time_limit}},
                **self.mip.mindtpy}
        core = logging.getLogger("pyomo.core")
        level = core.level
        # MindtPy loads Ipopt's points, a hair outside some bounds, with a
        # warning per variable
        core.setLevel(logging.ERROR)
        try:
            res = pyo.SolverFactory("mindtpy").solve(self.m, **opts)
        except Exception as exc:  # a failed subsolver inside MindtPy is a failed step
            log.warning("MindtPy failed: %s", exc)
            return f"error: {type(exc).__name__}", math.nan, -math.inf, False
        finally:
            core.setLevel(level)
        tc = res.solver.termination_condition
        ub = res.problem.upper_bound
        found = (ub is not None and math.isfinite(ub)
                 and all(v.value is not None for v in self.m.u.values()))
        return str(tc), ub if found else math.nan, res.problem.lower_bound, found


def relative_gap(incumbent: float, bound: float) -> float:
    """|incumbent - bound| / |incumbent| (NaN without a finite bound)."""
    if not math.isfinite(bound):
        return math.nan
    return abs(incumbent - bound) / max(abs(incumbent), 1e-10)


def mip_summary(ts, mip: MIPConfig) -> dict:
    """Counts of a run's MIP steps from the time series' ``mip_*`` columns."""
    gaps = ts["mip_gap"].to_numpy(dtype=float)
    finite = gaps[np.isfinite(gaps)]
    return {
        "solver": mip.solver, "formulation": mip.formulation, "time_limit_s": mip.time_limit,
        "transformation": mip.transformation,
        "steps": int(len(ts)),
        "time_limit_hits": int(ts["mip_time_limit_hit"].astype(bool).sum()),
        "statuses": {str(k): int(v) for k, v in ts["mip_status"].value_counts().items()},
        "fallbacks": {f: int((ts["mip_fallback"] == f).sum()) for f in FALLBACKS},
        "candidates": {n: int((ts["mip_candidate"] == n).sum()) for n in CANDIDATES}
        if "mip_candidate" in ts else {},
        **smooth_check(ts),
        "gap_mean": float(finite.mean()) if finite.size else None,
        "gap_max": float(finite.max()) if finite.size else None,
        "steps_with_gap": int(finite.size),
    }


def smooth_check(ts, rtol: float = 1e-6, atol: float = 1e-6) -> dict:
    """Steps whose applied objective exceeds the smooth candidate's (beyond the tolerance).

    Counts over the steps with both ``mip_objective`` and
    ``mip_smooth_objective``; a solver tolerance of ``rtol`` relative plus
    ``atol`` absolute.
    """
    if "mip_smooth_objective" not in ts:
        return {}
    obj = ts["mip_objective"].to_numpy(dtype=float)
    smooth = ts["mip_smooth_objective"].to_numpy(dtype=float)
    both = np.isfinite(obj) & np.isfinite(smooth)
    worse = obj[both] > smooth[both] + atol + rtol * np.abs(smooth[both])
    return {"steps_with_smooth_objective": int(both.sum()),
            "steps_worse_than_smooth": int(worse.sum())}
