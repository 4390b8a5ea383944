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

import numpy as np
import pyomo.environ as pyo

from mdfpyomo.control.links import FlapLink, StickSlip
from mdfpyomo.control.mip_candidates import Outcome, choose
from mdfpyomo.control.mip_config import (FALLBACKS, FORMULATION_SOLVERS, FORMULATIONS,  # noqa: F401
                                         MIP_SOLVERS, MINLPConfig, MIPConfig, MIPResult,
                                         mip_summary, relative_gap, smooth_check, solve_mip)
from mdfpyomo.control.nmpc import FLAPS, NMPC, NMPCConfig, NMPCResult, no_target
from mdfpyomo.control.scip import Scip, atan_as_variables
from mdfpyomo.kept_nlp import KeptNLP, SolveStats
from mdfpyomo.model.dryer import DryerConfig
from mdfpyomo.parameters import Parameters
from mdfpyomo.solver import with_ordering
from mdfpyomo.stiction.mip import binaries, inside_band, stuck_first, transform

log = logging.getLogger("mdfpyomo.control.mip")

class MIPNMPC(NMPC):
    """Problem (17) with model (1) as disjunctions (see the module docstring).

    Parameters
    ----------
    params, cfg, dryer_cfg : as :class:`NMPC`.
    mip : solver and model (1) options (a :class:`MIPConfig` of the loop is
        taken as its :meth:`~MIPConfig.minlp`).

    ``kept`` is the fixed-pattern NLP (binaries held), ``relaxed`` the
    relaxation, ``smooth`` the NMPC of problem (17) with the direct link (the
    ``smooth`` candidate, :mod:`mdfpyomo.control.mip_candidates`).
    """

    def __init__(self, params: Parameters, cfg: NMPCConfig = NMPCConfig(),
                 dryer_cfg: DryerConfig = DryerConfig(), mip: MINLPConfig = MINLPConfig(),
                 link: FlapLink | None = None):
        self.mip = mip.minlp() if isinstance(mip, MIPConfig) else mip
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
        return solve_mip(Scip(), self.m, time_limit, {"display/verblevel": 0, **self.mip.scip},
                         start)

    def _solve_mindtpy(self, time_limit: float, start: bool):
        opts = {"strategy": "OA", "mip_solver": "appsi_highs", "nlp_solver": "cyipopt",
                "time_limit": time_limit, "heuristic_nonconvex": True,
                # the best candidate's binaries are MindtPy's first fixed NLP
                **({"init_strategy": "initial_binary"} if start else {}),
                # MindtPy's own cyipopt solves: MUMPS without METIS as everywhere
                "nlp_solver_args": {"options": with_ordering({"print_level": 0, "sb": "yes",
                                                              "max_cpu_time": time_limit})},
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
