"""Problem (17) with model (1), the dryer linearised and condensed: a small MIQP.

The nonlinear problem (17) of :class:`mdfpyomo.control.nmpc.NMPC` (its
model, built once) is linearised at every execution about the previous
plan shifted by one sample, and condensed to the flap positions.  With z
the positions the dryer sees (u_a(k) during sample k = 0..H_c-1, the tail
position u_a(H_c) from sample H_c on) and the steady-state input u_s::

    z = [u_a,i(k), k = 0..H_c-1;  u_a,i(H_c);  u_s,i],   i in (a_c, a_f)   (24 numbers)

1. **Simulation at z0** (the shifted plan): the collocated dryer and the
   steady-state block, with the inputs at z0 and the numbers of this
   execution (state, history, disturbances, estimates), are solved for
   their states x by Newton's method on the equalities c(x, z0) = 0
   (sparse LU, :func:`scipy.sparse.linalg.splu`; no Ipopt).
2. **Sensitivities**: S = dx/dz = -(dc/dx)^-1 dc/dz at that point.  The
   dryer's tail and the steady state share one Var (u_s) in the NLP; its
   Jacobian column is split by rows (dryer rows -> tail, steady-state rows
   -> u_s), which is exact because c is linear in that column's
   contributions row by row.
3. **The MIQP** (:mod:`mdfpyomo.control.miqp_problem`: the problem, its
   two cost forms, its solvers), with the residual rows r of (17)'s
   quadratic terms: X_f(t_j) - X_fs (w_X), T_in(t_j) - T_ins (w_T),
   T_ins - T_in_ref (w_Tref) and a_c,s + a_f,s - sum_ref (w_sum), so that
   Q = A' W A (24 x 24) is positive semidefinite by construction.  One
   change from (17): the T_in limits' slacks are one per side (an
   L-infinity penalty) instead of one per sample, to stay within 200
   variables (Gurobi's bundled licence for quadratic problems,
   docs/design.md section 3).  Its Pyomo model is built once and its numbers
   updated every step (``MIQPConfig.keep_model``).

Each step has ``MIQPConfig.time_limit`` s.  After the linearisation, the
candidates of :mod:`mdfpyomo.control.mip_candidates` (the smooth (17) plan
from this controller's own kept NLP, every flap stuck, the previous plan
shifted, and the commands of the MIQP's continuous relaxation, the binaries
relaxed to [0, 1]) are each played through model (1) and solved as the
MIQP with its binaries fixed (a convex QP);
the best is the solver's start and is applied unless the solver returns a
lower objective.  The solver gets what is left of the step, less
``reserve_s``, and stops at the relative gap ``rel_gap``.  Without any
solution the shifted previous plan is applied, else the last command is held.
The applied plan's predicted dryer point (x + S dz) is the start of the
next execution's Newton iterations.

HiGHS and SCIP (``MATRIX_SOLVERS``) get the MIQP as matrices
(:mod:`mdfpyomo.control.miqp_matrix`): the candidates are HiGHS QPs, the
search HiGHS's tangent-plane MILP or SCIP's epigraph, with model (1) on the
first ``binary_moves`` moves; the search's point is played through model (1)
and re-solved as a QP before it is compared with the candidates
(:meth:`MIQPNMPC._search`).
"""

from __future__ import annotations

import json
import logging
import math
import time
from pathlib import Path

import numpy as np
import pyomo.environ as pyo
from pyomo.environ import units as u
from scipy.sparse.linalg import splu

from mdfpyomo.control.links import Direct, FlapLink
from mdfpyomo.control.mip_candidates import Outcome, Pattern, choose, play
from mdfpyomo.control.mip_config import (DEFAULT_BINARY_MOVES, MATRIX_SOLVERS, MIPConfig,
                                         MIPResult, MIQPConfig, relative_gap)
from mdfpyomo.control.miqp_matrix import compile_miqp, search_highs, search_scip, solve_qp
from mdfpyomo.control.miqp_problem import (COST_FORMS, MIQP_SOLVERS, CondensedMIQP,  # noqa: F401
                                           build_miqp, first_move, set_start, solve_miqp,
                                           update_miqp, z_index)
from mdfpyomo.control.nmpc import FLAPS, NMPC, NMPCConfig, NMPCResult, no_target
from mdfpyomo.kept_nlp import SolveStats
from mdfpyomo.model.dryer import DryerConfig
from mdfpyomo.parameters import Parameters
from mdfpyomo.stiction.mip import DISJUNCTS, StickSlipConfig, inside_band, stuck_first

log = logging.getLogger("mdfpyomo.control.miqp")

#: Share of the step's time limit by which the smooth candidate's NLP must end.
SMOOTH_SHARE = 0.55


class LinearisationError(RuntimeError):
    """Newton's method found no dryer trajectory at the linearisation point."""


class MIQPNMPC(NMPC):
    """Problem (17) with model (1), linearised and condensed (module docstring).

    Parameters
    ----------
    params, cfg, dryer_cfg : as :class:`NMPC`; the linearised NLP is
        problem (17) with the direct link, model (1) (band
        ``params.stiction.f_s``) enters the MIQP.
    mip : solver (``gurobi``, ``scip`` or ``highs``), time limit and model (1) options
        (a :class:`~mdfpyomo.control.mip_config.MIPConfig` of the loop is
        taken as its :meth:`~mdfpyomo.control.mip_config.MIPConfig.miqp`;
        its ``formulation`` must be ``miqp``).
    link : must be :class:`~mdfpyomo.control.links.Direct` (or None).
    newton_tol : residual of the dryer's equalities that ends Newton's method.
    newton_max_iter : its largest number of iterations.
    """

    def __init__(self, params: Parameters, cfg: NMPCConfig = NMPCConfig(),
                 dryer_cfg: DryerConfig = DryerConfig(),
                 mip: MIQPConfig = MIQPConfig(),
                 newton_tol: float = 1e-8, newton_max_iter: int = 10,
                 link: FlapLink | None = None):
        if isinstance(mip, MIPConfig):
            if mip.formulation != "miqp":
                raise ValueError(f"MIQPNMPC solves the miqp formulation, not {mip.formulation}")
            mip = mip.miqp()
        if link is not None and type(link) is not Direct:
            raise ValueError("MIQPNMPC has model (1) in place of a compensation; "
                             f"got the link {link.name}")
        self.mip = mip
        self.newton_tol, self.newton_max_iter = newton_tol, newton_max_iter
        super().__init__(params, cfg, dryer_cfg, link)
        self.stick = StickSlipConfig(f_s=self.f_s, transformation=mip.transformation)
        self._setup_linearisation()
        self._plan = None        # {"u_a": (H_c+1, 2), "u_s": (2,), "u": (H_c, 2)} applied
        self._q = None           # the MIQP's Pyomo model, built once (build_miqp)
        self._comp = None        # its matrices this step (HiGHS, SCIP: miqp_matrix)
        self._relaxed = math.nan
        self.candidate_s = 0.5   # time limit of one candidate's fixed-pattern QP, s
        self.last_problem = None  # the CondensedMIQP of the last execution
        self._step = 0
        if mip.record:
            Path(mip.record).mkdir(parents=True, exist_ok=True)
        if mip.keep_model:
            # built and transformed here, not in the first step, whose wall time
            # counts against the deadline (1 s of a 3.7 s first step, measured)
            self._q = build_miqp(self._blank_problem(), self.stick, form=self.form)

    def _build(self):
        m = super()._build()
        pts = self._sample_pts
        # outputs as Vars, so that one sparse solve gives their sensitivities too
        m.T_in_out = pyo.Var(pts, units=u.delta_degC, initialize=180.0, doc="T_in(t_j), degC")
        m.T_in_out_eqn = pyo.Constraint(pts, rule=lambda m, t: m.T_in_out[t] == m.dryer.T_in[t])
        m.T_ins_out = pyo.Var(units=u.delta_degC, initialize=180.0, doc="T_in,s, degC")
        m.T_ins_out_eqn = pyo.Constraint(expr=m.T_ins_out == m.ss.T_in[0])
        return m

    def _setup_linearisation(self) -> None:
        """Rows, state columns and input columns of the dryer's equalities."""
        m, d, nlp = self.m, self.m.dryer, self.kept.nlp
        H_c = self.cfg.H_c
        eqs = [c for c in nlp.get_pyomo_equality_constraints() if c is not m.offset_eqn]
        self._rows = np.asarray(nlp.get_equality_constraint_indices(eqs), dtype=int)
        in_ss = np.array([_within(c, m.ss) or c is m.T_ins_out_eqn for c in eqs])
        inputs = [m.u[i, k] for k in range(H_c) for i in FLAPS] + [getattr(m.ss, i)[0]
                                                                   for i in FLAPS]
        self._in_cols = self.kept.primal_indices(inputs)
        held = set(self.kept.primal_indices(self._parameter_vars()).tolist())
        jac = nlp.evaluate_jacobian_eq().tocsr()[self._rows]
        used = np.unique(jac.tocoo().col)
        inp = set(self._in_cols.tolist())
        self._states = np.array([j for j in used if j not in held and j not in inp], dtype=int)
        if len(self._states) != len(self._rows):
            raise RuntimeError(f"the dryer's equalities are not square in its states: "
                               f"{len(self._rows)} rows, {len(self._states)} states")
        self._ss_rows = in_ss
        pts = [t for t in self._sample_pts if t > m.time.first()]
        spos = {j: a for a, j in enumerate(self._states)}

        def state_pos(vars_):
            return np.array([spos[j] for j in self.kept.primal_indices(vars_)], dtype=int)
        self._out = {
            "X_f": state_pos([d.X_f[t] for t in pts]),
            "T_in": state_pos([m.T_in_out[t] for t in self._sample_pts]),
            "X_fs": state_pos([m.ss.X_f[0]])[0],
            "T_ins": state_pos([m.T_ins_out])[0],
        }
        self._X_f0_col = self.kept.primal_indices([d.X_f[m.time.first()]])[0]

    # ------------------------------------------------------------------ solve
    def initialise(self, positions: dict, disturbances: dict, estimates: dict) -> None:
        super().initialise(positions, disturbances, estimates)
        m = self.m
        for t in m.T_in_out:
            m.T_in_out[t].set_value(pyo.value(m.dryer.T_in[t]))
        m.T_ins_out.set_value(pyo.value(m.ss.T_in[0]))

    def solve(self, state: dict, X_history: np.ndarray, positions: dict, u_prev: dict,
              disturbances: dict, estimates: dict, X_fR: float) -> MIPResult:
        """One execution; the arguments are those of :meth:`NMPC.solve`."""
        t_start = self._t_step = time.perf_counter()
        if not self._initialised:
            self.initialise(positions, disturbances, estimates)
            x = self.kept.read_primals()
        else:
            x = self._x[self._shift]
        self._load_numbers(x, state, X_history, positions, u_prev, disturbances, estimates, X_fR)
        z0 = self._shifted_point(positions)
        x[self._in_cols] = np.concatenate([z0[:2 * self.cfg.H_c], z0[-2:]])
        try:
            x, S, newton = self._linearise(x)
        except LinearisationError as exc:
            log.warning("linearisation failed: %s", exc)
            return self._failed(u_prev, time.perf_counter() - t_start, str(exc), positions)
        p = self._condense(x, S, z0, positions, u_prev, X_fR)
        self.last_problem = p
        step = self._step
        if self.mip.record:
            p.to_json(Path(self.mip.record) / f"step{step:04d}.json")
        self._step += 1
        linearise_s = time.perf_counter() - t_start
        q = self._miqp(p)
        self._comp = compile_miqp(q) if self.matrix else None
        self._relaxed = math.nan  # the continuous relaxation's optimum (matrix solvers)
        outcome = None
        if self.mip.pattern_nlp:
            smooth = self._smooth_plan(state, X_history, positions, u_prev, disturbances,
                                       estimates, X_fR)
            outcome = self._candidates(q, positions, smooth, u_prev)
        pattern_s = time.perf_counter() - t_start - linearise_s
        have = outcome is not None and bool(outcome.best)
        if have:
            _restore(outcome.solution)
        else:
            set_start(q, *self._start_plan(u_prev, positions), self.stick)
        t_solver = time.perf_counter()
        if self.matrix:
            status, incumbent, bound, found, source, solver_obj = self._search(
                q, outcome if have else None, positions, t_start)
        else:
            # the solver gets what is left of the step, less a reserve for loading
            # its answer and for the MHE of the next sample
            left = max(self.mip.min_solver_s,
                       self.mip.time_limit - (time.perf_counter() - t_start) - self.mip.reserve_s)
            try:
                status, incumbent, bound, found = solve_miqp(
                    q, self.mip.solver, left, self.mip.scip if self.mip.solver == "scip" else None,
                    start=True, rel_gap=self.mip.rel_gap)
            except Exception as exc:  # a solver that fails is a failed step, not a crash
                log.warning("%s failed on the MIQP: %s", self.mip.solver, exc)
                status, incumbent, bound, found = (f"error: {type(exc).__name__}", math.nan,
                                                   -math.inf, False)
            solver_obj = incumbent if found else math.nan
            source = "solver"
            if have and (not found or outcome.objective < incumbent - 1e-9):
                _restore(outcome.solution)
                incumbent, found, source = outcome.objective, True, "candidate"
        solver_s = time.perf_counter() - t_solver
        wall = time.perf_counter() - t_start
        gap = relative_gap(incumbent, bound) if found else math.nan
        proven = bool(found and math.isfinite(bound)
                      and incumbent - bound <= self.mip.rel_gap * abs(incumbent) + 1e-9)
        stats = SolveStats(success=found, status=0 if found else -1, message=status,
                           iterations=newton, wall_s=wall, ipopt_s=solver_s,
                           objective=incumbent if found else math.nan)
        extra = {"status": status, "gap": gap, "solver_s": solver_s, "linearise_s": linearise_s,
                 "pattern_s": pattern_s, "candidate": outcome.best if outcome else "",
                 "objective": incumbent if found else math.nan,
                 "candidate_objectives": outcome.objectives if outcome else {},
                 "bound": bound if math.isfinite(bound) else math.nan,
                 "solver_objective": solver_obj, "proven": proven}
        if self.mip.record:
            ua0 = ({i: float(q.stick.u_a[i, 0].value) for i in FLAPS} if found else {})
            _record_outcome(Path(self.mip.record) / f"step{step:04d}.outcome.json", extra,
                            source if found else "fallback", self.mip.solver, self.binary_moves,
                            ua0)
        if not found:
            self._x = x
            return self._fallback_result(u_prev, stats, extra)
        H_c = self.cfg.H_c
        ua = np.array([[q.stick.u_a[i, k].value for i in FLAPS] for k in range(H_c + 1)])
        plan = np.array([[q.u[i, k].value for i in FLAPS] for k in range(H_c)])
        first = inside_band({i: plan[0, j] for j, i in enumerate(FLAPS)}, positions,
                            stuck_first(q.stick), self.stick)
        plan[0] = [first[i] for i in FLAPS]
        u_s = np.array([q.u_s[i].value for i in FLAPS])
        self._plan = {"u_a": ua, "u_s": u_s, "u": plan}
        self._last_plan = plan
        z = np.concatenate([ua.ravel(), u_s])
        x = x.copy()
        x[self._states] += S @ (z - z0)  # the predicted trajectory: next execution's start
        x[self._in_cols] = np.concatenate([ua[:H_c].ravel(), u_s])
        self._x = x
        X_fs = float(p.X_fs0 + p.S_Xfs @ (z - z0))
        T_ins = float(p.T_ins0 + p.S_Ts @ (z - z0))
        decision = {i: float(plan[0, j]) for j, i in enumerate(FLAPS)}
        return MIPResult(u=decision, u_s={i: float(u_s[j]) for j, i in enumerate(FLAPS)},
                         X_fs=X_fs, T_ins=T_ins, plan=plan, stats=stats, success=True,
                         fallback="none", source=source, **extra,
                         predicted={i: float(ua[0, j]) for j, i in enumerate(FLAPS)})

    def _smooth_plan(self, state, X_history, positions, u_prev, disturbances, estimates,
                     X_fR) -> NMPCResult:
        """Problem (17) with the direct link on this controller's own kept NLP, within
        ``SMOOTH_SHARE`` of the step's time limit (Ipopt's ``max_wall_time``: on a
        loaded machine its wall time ran to 7 s at a set-point step)."""
        keep = self._last_plan
        opts = self.kept.options
        before = opts.get("max_wall_time")
        wall = SMOOTH_SHARE * self.mip.time_limit - (time.perf_counter() - self._t_step)
        opts["max_wall_time"] = max(0.05, min(wall, before) if before is not None else wall)
        try:
            return NMPC.solve(self, state, X_history, positions, u_prev, disturbances,
                              estimates, X_fR)
        finally:
            self._last_plan = keep  # the MIQP's fallback plan, not (17)'s
            if before is None:
                opts.pop("max_wall_time", None)
            else:
                opts["max_wall_time"] = before

    def _candidates(self, q, positions: dict, smooth: NMPCResult, u_prev: dict) -> Outcome:
        """The candidates of :mod:`~mdfpyomo.control.mip_candidates`, each solved as the
        MIQP with its binaries fixed (a convex QP)."""
        H_c, cfg = self.cfg.H_c, self.cfg
        pos = np.array([positions[i] for i in FLAPS])
        plans = {"stuck": np.tile(pos, (H_c + 1, 1))}
        if smooth.success:
            plans["smooth"] = np.vstack([smooth.plan, [[smooth.u_s[i] for i in FLAPS]]])
        if self._plan is not None:
            cmds, u_s = self._start_plan(u_prev, positions)
            plans["shifted"] = np.vstack([cmds, u_s[None, :]])
        ys = [getattr(q.stick, d)[i, k].binary_indicator_var for d in DISJUNCTS
              for i in FLAPS for k in range(H_c + 1)]
        opts = self.mip.scip if self.mip.solver == "scip" else None
        relaxed = self._relaxation(q, ys, opts)
        if relaxed is not None:
            plans["relaxation"] = relaxed

        def solve(pattern):
            if self.matrix:
                obj, x = solve_qp(self._comp, _indicators(pattern), self.candidate_s)
                return (obj, list(zip(self._comp.cols, x))) if x is not None else (math.nan, None)
            for j, i in enumerate(FLAPS):
                for k in range(H_c + 1):
                    cmd = min(max(float(pattern.commands[k, j]), cfg.u_min), cfg.u_max)
                    (q.u[i, k] if k < H_c else q.u_s[i]).set_value(cmd)
                    q.stick.u_a[i, k].set_value(float(pattern.positions[k, j]))
                    for d in DISJUNCTS:
                        getattr(q.stick, d)[i, k].binary_indicator_var.fix(
                            int(pattern.states[k][j] == d))
            try:
                status, obj, _, found = solve_miqp(q, self.mip.solver, self.candidate_s, opts,
                                                   rel_gap=1e-6)
            except Exception as exc:  # as a failed candidate, not a crash
                log.info("fixed-pattern MIQP failed: %s", exc)
                found = False
            for y in ys:
                y.unfix()
            return (obj, _snapshot(q)) if found else (math.nan, None)

        return choose(plans, pos, self.stick, solve)

    def _relaxation(self, q, ys, opts) -> np.ndarray | None:
        """The commands (H_c + 1, 2), u_s last, of the MIQP with its binaries ``ys``
        relaxed to [0, 1] (a convex QP), %; None if the solve fails."""
        H_c = self.cfg.H_c
        if self.matrix:
            # the relaxation's optimum: a lower bound of the MIQP
            self._relaxed, x = solve_qp(self._comp, None, self.candidate_s)
            if x is None:
                return None
            self._comp.load(x)
            return np.array([[(q.u[i, k] if k < H_c else q.u_s[i]).value for i in FLAPS]
                             for k in range(H_c + 1)], dtype=float)
        for y in ys:
            y.domain = pyo.UnitInterval
        try:
            _, _, _, found = solve_miqp(q, self.mip.solver, self.candidate_s, opts)
        except Exception as exc:  # as a failed candidate, not a crash
            log.info("relaxed MIQP failed: %s", exc)
            found = False
        finally:
            for y in ys:
                y.domain = pyo.Binary
        if not found:
            return None
        return np.array([[(q.u[i, k] if k < H_c else q.u_s[i]).value for i in FLAPS]
                         for k in range(H_c + 1)], dtype=float)

    def _miqp(self, p: CondensedMIQP):
        """The MIQP with the numbers of ``p``: built the first time, then updated."""
        if self.mip.keep_model and self._q is not None:
            update_miqp(self._q, p)
        else:
            self._q = build_miqp(p, self.stick, form=self.form)
        return self._q

    @property
    def form(self) -> str:
        """The cost form of the MIQP's Pyomo model (``MIQPConfig.miqp_form``, ``auto``
        resolved; HiGHS and SCIP: the ``tangent`` model they take as matrices)."""
        if self.matrix:
            return "tangent"
        if self.mip.miqp_form != "auto":
            return self.mip.miqp_form
        return "objective" if self.mip.solver == "gurobi" else "epigraph"

    @property
    def matrix(self) -> bool:
        """Whether the solver takes the MIQP as matrices (:mod:`~mdfpyomo.control.miqp_matrix`)."""
        return self.mip.solver in MATRIX_SOLVERS

    @property
    def binary_moves(self) -> int:
        """Moves with model (1)'s binaries in the solver's search (H_c + 1: all)."""
        n = self.mip.binary_moves
        if n is None:
            n = DEFAULT_BINARY_MOVES.get(self.mip.solver)
        return self.cfg.H_c + 1 if n is None else min(int(n), self.cfg.H_c + 1)

    def _search(self, q, outcome: Outcome | None, positions: dict, t_start: float):
        """HiGHS's tangent MILP or SCIP's epigraph on the (move-blocked) matrices.

        The best candidate (or the shifted plan, already in ``q``) is the start.
        A move-blocked search's point is another problem's: its commands are
        played through model (1) and re-solved as the MIQP with that pattern
        (a QP), which the full search's point gets too (it can only improve).
        A blocked search decides the first N moves only: its point is also
        tried with the later moves' commands of its start (the best
        candidate's), and the better of the two re-solved plans is the
        solver's.  The solver's point is applied if its objective is at most
        the best candidate's.

        Returns
        -------
        (status, objective, bound, found, source, solver_objective); ``bound``
        a lower bound of the MIQP (-inf for a move-blocked search).
        """
        comp, H_c, n_bin = self._comp, self.cfg.H_c, self.binary_moves
        start = comp.blocked_start(comp.values(), n_bin)
        left = self.mip.time_limit - (time.perf_counter() - t_start) - self.mip.reserve_s
        best = outcome.objective if outcome is not None else math.nan
        status, out = "skipped", None
        if left >= 0.1:
            search = comp.blocked(n_bin) if n_bin < H_c + 1 else comp
            try:
                if self.mip.solver == "highs":
                    eps = 0.1 * self.mip.rel_gap * max(abs(best) if math.isfinite(best) else 1.0,
                                                       1e-6)
                    out = search_highs(search, start, left, self.mip.rel_gap, eps)
                else:
                    out = search_scip(search, start, left, self.mip.rel_gap, self.mip.scip)
                status = _STATUS.get(out["status"], out["status"])
            except Exception as exc:  # a solver that fails is a failed step, not a crash
                log.warning("%s failed on the MIQP: %s", self.mip.solver, exc)
                status, out = f"error: {type(exc).__name__}", None
        solver_obj, x = math.nan, None
        if out is not None and out["x"] is not None:
            pos = [positions[i] for i in FLAPS]
            found = _plan(q, comp, out["x"])
            # the search decides the first n_bin moves; the later ones come from
            # its direct-link plan, or from the start's (the best candidate's)
            # commands, whichever plays better through model (1)
            plans = [found]
            if n_bin < H_c + 1:
                hybrid = _plan(q, comp, start)
                hybrid[:n_bin] = found[:n_bin]
                plans.append(hybrid)
            for plan in plans:
                budget = (self.mip.time_limit - (time.perf_counter() - t_start)
                          - 0.5 * self.mip.reserve_s)
                if budget < 0.02:
                    break
                obj, xp = solve_qp(comp, _indicators(play(plan, pos, self.stick)),
                                   min(self.candidate_s, budget))
                if xp is not None and not obj >= solver_obj:
                    solver_obj, x = obj, xp
            if x is None and n_bin >= H_c + 1:
                solver_obj, x = out["objective"], out["x"]
        bound = out["bound"] if out is not None and n_bin >= H_c + 1 else -math.inf
        if math.isfinite(self._relaxed):  # the continuous relaxation bounds the MIQP too
            bound = max(bound, self._relaxed)
        if x is not None and (outcome is None
                              or solver_obj <= best + 1e-9 + 1e-9 * abs(best)):
            comp.load(x)
            return status, solver_obj, bound, True, "solver", solver_obj
        if outcome is not None:
            _restore(outcome.solution)
            return status, best, bound, True, "candidate", solver_obj
        return status, math.nan, bound, False, "fallback", solver_obj

    def _start_plan(self, u_prev: dict, positions: dict):
        """The solvers' start: the previous commands one sample on (at rest: hold)."""
        cfg = self.cfg
        if self._plan is None:
            cmds = np.tile([u_prev[i] for i in FLAPS], (cfg.H_c, 1))
            return cmds, np.array([positions[i] for i in FLAPS])
        u_s = self._plan["u_s"]
        cmds = np.vstack([self._plan["u"][1:], u_s[None, :]])
        return np.clip(cmds, cfg.u_min, cfg.u_max), u_s

    def _shifted_point(self, positions: dict) -> np.ndarray:
        """z0: the previous plan's positions one sample on (at rest the first time)."""
        H_c = self.cfg.H_c
        if self._plan is None:
            pos = np.array([positions[i] for i in FLAPS])
            return np.tile(pos, H_c + 2)
        ua, u_s = self._plan["u_a"], self._plan["u_s"]
        # u_a(1..H_c) for the moves; the tail and the steady state are one
        # Var in the NLP: both at u_s
        return np.concatenate([ua[1:H_c + 1].ravel(), u_s, u_s])

    def _linearise(self, x: np.ndarray):
        """Newton on the dryer's equalities at the inputs in ``x``; (x, S, iterations)."""
        nlp, rows, st = self.kept.nlp, self._rows, self._states
        for it in range(self.newton_max_iter + 1):
            nlp.set_primals(x)
            try:
                c = nlp.evaluate_eq_constraints()[rows]
                jac = nlp.evaluate_jacobian_eq().tocsc()[rows]
            except Exception as exc:  # an AMPL evaluation error (log of a negative, say)
                raise LinearisationError(f"evaluation failed at Newton iteration {it}: "
                                         f"{exc}") from None
            jx = jac[:, st]
            try:
                lu = splu(jx.tocsc())
            except RuntimeError as exc:
                raise LinearisationError(f"singular dryer Jacobian: {exc}") from None
            res = float(np.max(np.abs(c))) if c.size else 0.0
            if not math.isfinite(res):
                raise LinearisationError(f"residual not finite at Newton iteration {it}")
            if res <= self.newton_tol:
                break
            if it == self.newton_max_iter:
                raise LinearisationError(f"Newton's residual {res:.3g} after {it} iterations")
            x = x.copy()
            x[st] -= lu.solve(c)
        ju = jac[:, self._in_cols].toarray()
        H_c = self.cfg.H_c
        n_moves = 2 * H_c
        # split u_s's columns: dryer rows -> the tail position, steady-state rows -> u_s
        tail = ju[:, n_moves:].copy()
        tail[self._ss_rows] = 0.0
        ss = ju[:, n_moves:].copy()
        ss[~self._ss_rows] = 0.0
        jz = np.hstack([ju[:, :n_moves], tail, ss])
        S = -lu.solve(jz)
        return x, S, it

    def _condense(self, x, S, z0, positions, u_prev, X_fR) -> CondensedMIQP:
        """The MIQP's numbers at the linearisation ``x``, ``S``."""
        cfg, o, st = self.cfg, self._out, self._states
        xs = x[st]
        n = S.shape[1]
        X_f0 = np.concatenate([[x[self._X_f0_col]], xs[o["X_f"]]])
        S_X = np.vstack([np.zeros(n), S[o["X_f"]]])
        T0, S_Tall = xs[o["T_in"]], S[o["T_in"]]  # from t0 on (at t0 it has no sensitivity)
        X_fs0, S_Xfs = float(xs[o["X_fs"]]), S[o["X_fs"]]
        T_ins0, S_Ts = float(xs[o["T_ins"]]), S[o["T_ins"]]
        ones = np.zeros(n)
        ones[-2:] = 1.0
        r0 = np.concatenate([X_f0 - X_fs0, T0 - T_ins0, [T_ins0 - cfg.T_in_ref],
                             [float(z0[-2:].sum()) - cfg.sum_ref]])
        A = np.vstack([S_X - S_Xfs, S_Tall - S_Ts, S_Ts[None, :], ones[None, :]])
        w = np.concatenate([np.full(len(X_f0), cfg.w_X), np.full(len(T0), cfg.w_T),
                            [cfg.w_Tref], [cfg.w_sum]])
        Q = A.T @ (w[:, None] * A)
        b = A.T @ (w * r0)
        g = 2.0 * b - 2.0 * Q @ z0
        const = float(z0 @ Q @ z0 - 2.0 * b @ z0 + r0 @ (w * r0))
        return CondensedMIQP(
            H_c=cfg.H_c, z0=z0, Q=0.5 * (Q + Q.T), g=g, const=const, T_in0=T0[1:],
            S_T=S_Tall[1:], X_fs0=X_fs0, S_Xfs=S_Xfs, T_ins0=T_ins0, S_Ts=S_Ts,
            pos0={i: float(positions[i]) for i in FLAPS},
            u_prev={i: float(u_prev[i]) for i in FLAPS}, X_fR=float(X_fR),
            cfg=self._weights(), f_s=float(self.f_s))

    def _weights(self) -> dict:
        """The NMPC's weights and limits that the MIQP takes (``CondensedMIQP.cfg``)."""
        keys = ("w_u", "w_sp", "w_soft", "T_in_min", "T_in_max", "u_min", "u_max", "du_max")
        return {k: float(getattr(self.cfg, k)) for k in keys}

    def _blank_problem(self) -> CondensedMIQP:
        """A CondensedMIQP of this controller's structure with zero numbers (for the build)."""
        H_c, n = self.cfg.H_c, 2 * self.cfg.H_c + 4
        npts = len(self._sample_pts) - 1
        zero = {i: 50.0 for i in FLAPS}
        return CondensedMIQP(H_c=H_c, z0=np.full(n, 50.0), Q=np.zeros((n, n)), g=np.zeros(n),
                             const=0.0, T_in0=np.zeros(npts), S_T=np.zeros((npts, n)), X_fs0=0.0,
                             S_Xfs=np.zeros(n), T_ins0=0.0, S_Ts=np.zeros(n), pos0=zero,
                             u_prev=dict(zero), X_fR=0.0, cfg=self._weights(), f_s=float(self.f_s))

    def _fallback_result(self, u_prev: dict, stats: SolveStats, extra: dict) -> MIPResult:
        move, fallback = self._fallback_move(u_prev)
        if self._plan is not None and fallback == "shifted-plan":
            # one sample on, so that the next execution's shift is the second
            ua = self._plan["u_a"]
            self._plan = {**self._plan, "u_a": np.vstack([ua[1:], ua[-1:]]),
                          "u": self._last_plan}
        return MIPResult(u={i: float(move[j]) for j, i in enumerate(FLAPS)},
                         plan=self._last_plan, stats=stats, success=False, fallback=fallback,
                         source="fallback", **extra, **no_target())

    def _failed(self, u_prev, wall, message, positions) -> MIPResult:
        """A step whose linearisation failed: the fallback, and rest the next start."""
        self._x = self.kept.read_primals()
        self._initialised = False  # the next execution starts from the steady state again
        stats = SolveStats(success=False, status=-1, message=message, iterations=0,
                           wall_s=wall, ipopt_s=0.0, objective=math.nan)
        return self._fallback_result(u_prev, stats, {"status": "linearisation failed",
                                                     "gap": math.nan, "solver_s": 0.0,
                                                     "linearise_s": wall})


def _within(component, block) -> bool:
    """True if ``component`` lies inside ``block`` (at any depth)."""
    b = component.parent_block()
    while b is not None:
        if b is block:
            return True
        b = b.parent_block()
    return False


#: Statuses of HiGHS and SCIP as the time series records them (Pyomo's names).
_STATUS = {"Optimal": "convergenceCriteriaSatisfied", "optimal": "convergenceCriteriaSatisfied",
           "gaplimit": "convergenceCriteriaSatisfied", "Time limit reached": "maxTimeLimit",
           "timelimit": "maxTimeLimit"}


def _plan(q, comp, x) -> np.ndarray:
    """The commands (H_c + 1, 2), u_s last, of the point ``x`` of ``comp``, %."""
    comp.load(x)
    H_c = q.structure[0]
    return np.array([[(q.u[i, k] if k < H_c else q.u_s[i]).value for i in FLAPS]
                     for k in range(H_c + 1)], dtype=float)


def _indicators(pattern: Pattern) -> dict:
    """{(flap, k): (y_stuck, y_up, y_down)} of a played plan."""
    ind = pattern.indicators()
    return {(i, k): tuple(ind[k, j]) for j, i in enumerate(FLAPS) for k in range(len(ind))}


def _record_outcome(path: Path, extra: dict, source: str, solver: str, binary_moves: int,
                    u_a0: dict) -> None:
    """What one step did with its recorded problem, as JSON beside it (``stepNNNN.json``);
    ``u_a0`` the applied plan's first positions, %."""
    def num(v):
        return None if v is None or not math.isfinite(float(v)) else float(v)
    doc = {"solver": solver, "binary_moves": int(binary_moves), "source": source,
           "status": extra["status"], "objective": num(extra["objective"]),
           "solver_objective": num(extra.get("solver_objective")), "bound": num(extra["bound"]),
           "proven": bool(extra.get("proven")), "candidate": extra["candidate"],
           "candidates": {k: num(v) for k, v in extra["candidate_objectives"].items()},
           "solver_s": num(extra["solver_s"]), "u_a0": u_a0}
    path.write_text(json.dumps(doc) + "\n")


def _snapshot(q) -> list:
    """(Var, value) of every variable of ``q``."""
    return [(v, v.value) for v in q.component_data_objects(pyo.Var, descend_into=True)]


def _restore(snapshot) -> None:
    for v, val in snapshot:
        v.set_value(val, skip_validation=True)
