"""The condensed MIQP as matrices, solved by HiGHS (highspy) and SCIP (pyscipopt) directly.

Why not through Pyomo: its persistent HiGHS interface re-evaluates every
mutable Param of the kept MIQP (~2 500, the sensitivities and eigenvectors)
at every solve, 0.9 s of a 1.3 s HiGHS round on a recorded problem (the
machine shared), and ``scip_persistent`` fails before its first solve on the
units of the NMPC's models (docs/mip.md).  So each step the kept Pyomo model
of the ``tangent`` form (:func:`~mdfpyomo.control.miqp_problem.build_miqp`, its
numbers loaded by ``update_miqp``) is compiled once by Pyomo's
``LinearStandardFormCompiler`` into::

    min  c'x + offset   s.t.  row_lo <= A x <= row_hi,  col_lo <= x <= col_hi,  x_b binary

(its linear rows: model (1) after ``gdp.bigm``, the tail, the linearised
outputs, the move limits, the modes mode_j = v_j'z - y*_j; its objective the
epigraph variables sq_j, sq_du, the slacks and the constant), and the
squares are added here, in the form each solver takes:

- the fixed-pattern and relaxed problems (the candidates): a convex QP for
  HiGHS, sq fixed at 0 and the Hessian of sum_j lam_j mode_j^2 +
  sum w_u du^2 passed (``passHessian``), the binaries held by their bounds;
- the search, HiGHS: an MILP with tangent rows sq_j >= lam_j (2 b mode_j - b^2)
  and sq_du >= w_u (2 d du - d^2) added by ``addRows``.  Each tangent lies
  below its square, so the MILP's dual bound is a lower bound of the MIQP
  (of the same binary structure), and the true cost of its point an upper
  one.  The first tangents lie on a grid around the start (the best
  candidate), b = c + delta_j {0, +-1, +-3, ..., +-243}, delta_j =
  sqrt(eps / lam_j), so that between the innermost ones the tangents miss
  the square by at most eps / 4; then Kelley's cutting planes refine where
  the optimum lands: each round adds the tangents at the MILP's point, until
  its true cost is within the relative gap of the MILP's bound, or the time
  runs out;
- the search, SCIP: the epigraph constraints sq_j >= lam_j mode_j^2 as
  quadratic constraints of a pyscipopt model built from the same matrices.

**Move blocking** (``binary_moves`` N): the disjunct rows and the one-of-three
row of moves k >= N are freed, their binaries fixed at 0, and rows
u_a(k) = u(k) added: model (1) on the first N moves, the direct link after.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
import pyomo.environ as pyo
import scipy.sparse as sp

from mdfpyomo.stiction.mip import DISJUNCTS

INF = 1e30


@dataclass
class Compiled:
    """One step's MIQP as matrices (module docstring); x in the order of ``cols``."""

    A: sp.csr_matrix
    row_lo: np.ndarray
    row_hi: np.ndarray
    col_lo: np.ndarray
    col_hi: np.ndarray
    binary: np.ndarray      # bool per column
    c: np.ndarray
    offset: float
    cols: list              # VarData per column
    mode: np.ndarray        # columns of mode_j
    lam: np.ndarray         # the curvature of each mode
    sq: np.ndarray          # columns of sq_j
    du: list                # per (i, k): (sq_du column, u(k) column, u(k-1) column or -1, u_prev)
    w_u: float
    bins: dict              # (i, k) -> columns of (stuck, up, down)
    move_rows: dict         # (i, k) -> rows of its disjuncts and its one-of-three row
    direct: dict            # (i, k) -> (u_a(k) column, command column)

    @property
    def n(self) -> int:
        return len(self.cols)

    def blocked(self, n_bin: int) -> "Compiled":
        """Model (1) on moves k < ``n_bin`` only, the direct link after (module docstring)."""
        row_lo, row_hi, col_lo, col_hi = (a.copy() for a in (self.row_lo, self.row_hi,
                                                                self.col_lo, self.col_hi))
        extra = []
        for (i, k), rows in self.move_rows.items():
            if k < n_bin:
                continue
            row_lo[rows], row_hi[rows] = -INF, INF
            col_lo[list(self.bins[i, k])] = 0.0
            col_hi[list(self.bins[i, k])] = 0.0
            a, b = self.direct[i, k]
            row = np.zeros(self.n)
            row[a], row[b] = 1.0, -1.0
            extra.append(row)
        if not extra:
            return self
        A = sp.vstack([self.A, sp.csr_matrix(np.array(extra))]).tocsr()
        z = np.zeros(len(extra))
        return Compiled(A, np.concatenate([row_lo, z]), np.concatenate([row_hi, z]), col_lo,
                        col_hi, self.binary, self.c, self.offset, self.cols, self.mode, self.lam,
                        self.sq, self.du, self.w_u, self.bins, {}, self.direct)

    def blocked_start(self, x: np.ndarray, n_bin: int) -> np.ndarray:
        """A point ``x`` of the full problem as a start of :meth:`blocked`: each later
        move's command set to its position (what the dryer sees stays; a stuck
        move's command becomes the held position, which model (1) holds too),
        and the moves' epigraph variables to their squares."""
        x = x.copy()
        for (i, k), (ua, cmd) in self.direct.items():
            if k >= n_bin:
                x[cmd] = x[ua]
        for d in self.du:
            x[d[0]] = self.w_u * _du(x, d) ** 2
        return x

    def fixed(self, indicators: dict) -> tuple:
        """Column bounds with the binaries at ``indicators`` ({(i, k): (y_stuck, y_up, y_down)})."""
        lo, hi = self.col_lo.copy(), self.col_hi.copy()
        for key, ys in indicators.items():
            for col, y in zip(self.bins[key], ys):
                lo[col] = hi[col] = float(y)
        return lo, hi

    def load(self, x: np.ndarray) -> None:
        """Write ``x`` into the Pyomo model's variables."""
        for v, val in zip(self.cols, x):
            v.set_value(float(val), skip_validation=True)

    def values(self) -> np.ndarray:
        """The Pyomo model's current values as x (0 where a value is missing)."""
        return np.array([0.0 if v.value is None else float(v.value) for v in self.cols])

    def cost(self, x: np.ndarray) -> float:
        """The exact objective at ``x``: the linear part without sq, plus the squares."""
        c = self.c.copy()
        c[self.sq] = 0.0
        c[[d[0] for d in self.du]] = 0.0
        m = x[self.mode]
        return float(c @ x + self.offset + self.lam @ (m * m)
                     + self.w_u * sum(_du(x, d) ** 2 for d in self.du))


def _du(x, d) -> float:
    _, a, b, prev = d
    return x[a] - (x[b] if b >= 0 else prev)


def compile_miqp(q) -> Compiled:
    """The ``tangent``-form MIQP ``q`` (numbers loaded) as :class:`Compiled`."""
    from pyomo.repn.plugins.standard_form import LinearStandardFormCompiler, StandardFormFormat

    if q.structure[3] != "tangent":
        raise ValueError("compile_miqp takes the tangent form of build_miqp")
    info = LinearStandardFormCompiler().write(
        q, format=StandardFormFormat.EXTENDED_MIXED_STANDARD_FORM, set_sense=None)
    cols = list(info.columns)
    col = {id(v): j for j, v in enumerate(cols)}
    A = sp.csr_matrix(info.A)
    m = A.shape[0]
    row_lo, row_hi = np.full(m, -INF), np.full(m, INF)
    rng = info.rhs_range if info.rhs_range is not None else np.zeros(m)
    for r, entry in enumerate(info.rows):
        bt = int(entry.bound_type)
        if bt == 0:      # equality
            row_lo[r] = row_hi[r] = info.rhs[r]
        elif bt == -1:   # BoundType.LOWER: A x >= rhs
            row_lo[r] = info.rhs[r]
        elif bt == 1:    # BoundType.UPPER: A x <= rhs
            row_hi[r] = info.rhs[r]
        else:            # range
            row_hi[r] = info.rhs[r]
            row_lo[r] = info.rhs[r] - rng[r]
    col_lo = np.array([-INF if v.lb is None else float(v.lb) for v in cols])
    col_hi = np.array([INF if v.ub is None else float(v.ub) for v in cols])
    binary = np.array([v.is_binary() for v in cols])
    c = np.asarray(info.c.todense()).ravel() if sp.issparse(info.c) else np.asarray(info.c)[0]
    row_of = {id(e.constraint): r for r, e in enumerate(info.rows)}
    bigm = pyo.TransformationFactory("gdp.bigm")
    bins, move_rows, direct, du = {}, {}, {}, []
    H_c = q.structure[0]
    w_u = dict(q.structure[2])["w_u"]
    for (i, k) in q.stick.stuck:
        ds = [getattr(q.stick, d)[i, k] for d in DISJUNCTS]
        bins[i, k] = tuple(col[id(d.binary_indicator_var)] for d in ds)
        rows = [row_of[id(q.stick.move_eqn[i, k].algebraic_constraint)]]
        for d in ds:
            for con in d.component_data_objects(pyo.Constraint, descend_into=True):
                rows += [row_of[id(t)] for t in bigm.get_transformed_constraints(con)
                         if id(t) in row_of]
        move_rows[i, k] = np.array(rows, dtype=int)
        cmd = q.u[i, k] if k < H_c else q.u_s[i]
        direct[i, k] = (col[id(q.stick.u_a[i, k])], col[id(cmd)])
    for i in q.flaps:
        for k in q.moves:
            prev = -1 if k == 0 else col[id(q.u[i, k - 1])]
            du.append((col[id(q.sq_du[i, k])], col[id(q.u[i, k])], prev,
                       float(pyo.value(q.u_prev[i]))))
    return Compiled(A=A, row_lo=row_lo, row_hi=row_hi, col_lo=col_lo, col_hi=col_hi,
                    binary=binary, c=c, offset=float(info.c_offset[0]), cols=cols,
                    mode=np.array([col[id(q.mode[j])] for j in q.modes]),
                    lam=np.array([float(pyo.value(q.lam[j])) for j in q.modes]),
                    sq=np.array([col[id(q.sq[j])] for j in q.modes]), du=du, w_u=float(w_u),
                    bins=bins, move_rows=move_rows, direct=direct)


# ------------------------------------------------------------------ HiGHS
def _highs(threads: int = 1):
    import highspy

    # HiGHS keeps one thread pool per process, sized by the first run: after a
    # Highs with more threads (Pyomo's appsi_highs, MindtPy) a run asking for one
    # fails with kError unless the pool is reset first
    highspy.Highs.resetGlobalScheduler(True)
    h = highspy.Highs()
    h.setOptionValue("output_flag", False)
    h.setOptionValue("threads", threads)
    return h


def _pass_lp(h, p: Compiled, col_lo, col_hi, c, integer: bool) -> None:
    import highspy

    lp = highspy.HighsLp()
    A = p.A.tocsc()
    lp.num_col_, lp.num_row_ = p.n, A.shape[0]
    lp.col_cost_, lp.col_lower_, lp.col_upper_ = c, col_lo, col_hi
    lp.row_lower_, lp.row_upper_ = p.row_lo, p.row_hi
    lp.offset_ = p.offset
    lp.a_matrix_.format_ = highspy.MatrixFormat.kColwise
    lp.a_matrix_.start_, lp.a_matrix_.index_, lp.a_matrix_.value_ = A.indptr, A.indices, A.data
    lp.a_matrix_.num_col_, lp.a_matrix_.num_row_ = p.n, A.shape[0]
    if integer:
        lp.integrality_ = [highspy.HighsVarType.kInteger if b else highspy.HighsVarType.kContinuous
                           for b in p.binary]
    h.passModel(lp)


def _hessian(p: Compiled):
    """Lower triangle (CSC) of the Hessian of the squares, and the linear and constant
    terms of the first moves (u(0) - u_prev)^2."""
    H = sp.lil_matrix((p.n, p.n))
    c = np.zeros(p.n)
    off = 0.0
    for j, lam in zip(p.mode, p.lam):
        H[j, j] += 2.0 * lam
    w = p.w_u
    for _, a, b, prev in p.du:
        H[a, a] += 2.0 * w
        if b >= 0:
            H[b, b] += 2.0 * w
            H[max(a, b), min(a, b)] += -2.0 * w
        else:
            c[a] += -2.0 * w * prev
            off += w * prev * prev
    return sp.tril(H.tocsc()).tocsc(), c, off


#: Iteration limit of HiGHS's QP solver (a cycling QP is a failed candidate).
QP_ITERATIONS = 5000


def solve_qp(p: Compiled, indicators: dict | None, time_limit: float):
    """The convex QP of ``p`` with the binaries at ``indicators`` (None: relaxed to [0, 1]).

    Returns
    -------
    (objective, x) or (NaN, None) if HiGHS found no optimum.
    """
    import highspy

    h = _highs()
    h.setOptionValue("time_limit", max(float(time_limit), 1e-3))
    # HiGHS's active-set QP can cycle on a degenerate QP (a hand-made one with
    # the Hessian on 2 of 54 columns: 13 869 iterations in 3 s, no optimum);
    # the real ones take < 100
    h.setOptionValue("qp_iteration_limit", QP_ITERATIONS)
    lo, hi = p.fixed(indicators) if indicators is not None else (p.col_lo, p.col_hi)
    lo, hi = lo.copy(), hi.copy()
    eps = [d[0] for d in p.du]
    lo[p.sq], hi[p.sq], lo[eps], hi[eps] = 0.0, 0.0, 0.0, 0.0
    H, c_du, off = _hessian(p)
    c = p.c.copy()
    c[p.sq], c[eps] = 0.0, 0.0
    _pass_lp(h, p, lo, hi, c + c_du, integer=False)
    h.changeObjectiveOffset(p.offset + off)
    h.passHessian(p.n, H.nnz, highspy.HessianFormat.kTriangular, H.indptr, H.indices, H.data)
    h.run()
    if h.getModelStatus() != highspy.HighsModelStatus.kOptimal:
        return math.nan, None
    x = np.array(h.getSolution().col_value)
    return p.cost(x), x


def _tangent_rows(p: Compiled, x: np.ndarray, eps: float, scales=(0.0,)):
    """Tangent rows of every square at the point ``x`` (and at offsets ``scales``
    times each term's resolution): (lower bounds, CSR rows)."""
    data, idx, ptr, lo = [], [], [0], []
    m = x[p.mode]
    for off in scales:
        for cm, cs, lam, b in zip(p.mode, p.sq, p.lam, m):
            if lam <= 0:
                continue
            bb = b + off * _delta(lam, eps)
            idx += [cs, cm]
            data += [1.0, -2.0 * lam * bb]
            ptr.append(len(idx))
            lo.append(-lam * bb * bb)
        for d in p.du:
            col_s, a, b, prev = d
            dd = _du(x, d) + off * _delta(p.w_u, eps)
            w = p.w_u
            # sq_du >= w (2 dd (u_a - u_b) - dd^2)
            idx += [col_s, a]
            data += [1.0, -2.0 * w * dd]
            if b >= 0:
                idx.append(b)
                data.append(2.0 * w * dd)
                lo.append(-w * dd * dd)
            else:
                lo.append(-w * dd * dd - 2.0 * w * dd * prev)
            ptr.append(len(idx))
    return np.array(lo), np.array(ptr), np.array(idx), np.array(data)


def _delta(lam: float, eps: float) -> float:
    """Spacing of the innermost tangents of lam y^2 for the cost resolution ``eps``."""
    return math.sqrt(eps / lam) if lam > 0 else 1.0


#: Offsets of the first tangents around the start, in units of each term's resolution.
GRID = (0.0, -1.0, 1.0, -3.0, 3.0, -9.0, 9.0, -27.0, 27.0, -81.0, 81.0, -243.0, 243.0)


def search_highs(p: Compiled, start: np.ndarray, time_limit: float, rel_gap: float,
                 eps: float, max_rounds: int = 30):
    """HiGHS on the tangent MILP of ``p`` with Kelley's refinement (module docstring).

    The first tangents lie on a grid around ``start`` (the best candidate, also the
    MILP's start), resolution ``eps`` (absolute cost); each round adds the tangents
    at the MILP's point, until the point's true cost is within ``rel_gap`` of
    the MILP's bound or the time runs out.

    Returns
    -------
    dict: ``status``, ``objective`` (the lowest true cost of a MILP point, NaN
    without one), ``x``, ``bound`` (the largest dual bound: every tangent lies
    below its square, so a lower bound of ``p``), ``rounds``.
    """
    import highspy

    t0 = time.perf_counter()
    eps = max(float(eps), 1e-12)
    h = _highs()
    _pass_lp(h, p, p.col_lo, p.col_hi, p.c, integer=True)
    h.setOptionValue("mip_rel_gap", float(rel_gap))
    h.setOptionValue("mip_abs_gap", 1e-9)

    def add(x, scales):
        lo, ptr, idx, data = _tangent_rows(p, x, eps, scales)
        h.addRows(len(lo), lo, np.full(len(lo), highspy.kHighsInf), len(idx), ptr[:-1], idx, data)

    add(start, GRID)
    # the start is a point too: the search never returns a worse one
    best, best_x, bound, status, rounds = p.cost(start), start, -math.inf, "none", 0
    x_start = start
    while rounds < max_rounds:
        left = time_limit - (time.perf_counter() - t0)
        if left < 0.02:
            break
        h.setOptionValue("time_limit", left)
        sol = highspy.HighsSolution()
        sol.col_value = list(x_start)
        sol.value_valid = True
        h.setSolution(sol)
        h.run()
        rounds += 1
        ms = h.getModelStatus()
        status = h.modelStatusToString(ms)
        info = h.getInfo()
        if math.isfinite(info.mip_dual_bound) and abs(info.mip_dual_bound) < INF:
            bound = max(bound, float(info.mip_dual_bound))
        if info.primal_solution_status != 2:  # no feasible point
            break
        x = np.array(h.getSolution().col_value)
        true = p.cost(x)
        if true < best:
            best, best_x = true, x
        if best - bound <= max(rel_gap * abs(best), 1e-9):
            break
        if ms != highspy.HighsModelStatus.kOptimal:
            break  # at the time limit: no round after it
        add(x, (0.0,))
        x_start = x
    return {"status": status, "objective": best if best_x is not None else math.nan,
            "x": best_x, "bound": bound, "rounds": rounds}


# ------------------------------------------------------------------ SCIP
def search_scip(p: Compiled, start: np.ndarray, time_limit: float, rel_gap: float,
                options: dict | None = None):
    """SCIP on the epigraph form of ``p`` (quadratic constraints sq_j >= lam_j mode_j^2,
    sq_du >= w_u du^2), built with pyscipopt; ``start`` as a (partial) start.

    Returns
    -------
    dict: ``status``, ``objective`` (the incumbent's true cost, NaN without
    one), ``x``, ``bound`` (SCIP's dual bound, -inf without one), ``build_s``.
    """
    from pyscipopt import Model, quicksum

    t0 = time.perf_counter()
    s = Model()
    s.hideOutput()
    s.setParam("display/verblevel", 0)
    s.setParam("limits/gap", float(rel_gap))
    s.setParam("parallel/maxnthreads", 1)
    s.setParam("timing/clocktype", 2)  # wall clock: the deadline is wall time on a shared machine
    for k, v in (options or {}).items():
        s.setParam(k, v)
    xs = []
    for j in range(p.n):
        lo = None if p.col_lo[j] <= -INF else float(p.col_lo[j])
        hi = None if p.col_hi[j] >= INF else float(p.col_hi[j])
        xs.append(s.addVar(vtype="B" if p.binary[j] else "C", lb=lo, ub=hi,
                           obj=float(p.c[j])))
    A = p.A.tocsr()
    for r in range(A.shape[0]):
        lo, hi = p.row_lo[r], p.row_hi[r]
        if lo <= -INF and hi >= INF:
            continue
        a, b = A.indptr[r], A.indptr[r + 1]
        expr = quicksum(float(v) * xs[j] for j, v in zip(A.indices[a:b], A.data[a:b]))
        if lo == hi:
            s.addCons(expr == float(lo))
            continue
        # one-sided rows: PySCIPOpt shifts a ranged row's constant on one side
        # only (mdfpyomo.control.scip)
        if lo > -INF:
            s.addCons(expr >= float(lo))
        if hi < INF:
            s.addCons(expr <= float(hi))
    for cm, cs, lam in zip(p.mode, p.sq, p.lam):
        if lam > 0:
            s.addCons(xs[cs] >= lam * xs[cm] * xs[cm])
    for d in p.du:
        cs, a, b, prev = d
        e = xs[a] - (xs[b] if b >= 0 else prev)
        s.addCons(xs[cs] >= p.w_u * e * e)
    s.addObjoffset(p.offset)
    sol = s.createPartialSol()
    epi = set(p.sq.tolist()) | {d[0] for d in p.du}  # SCIP completes the epigraph variables
    for j in range(p.n):
        if j not in epi:
            s.setSolVal(sol, xs[j], float(start[j]))
    s.addSol(sol)
    build_s = time.perf_counter() - t0
    s.setParam("limits/time", max(float(time_limit) - build_s, 0.05))
    s.optimize()
    status = s.getStatus()
    try:
        bound = float(s.getDualbound())
    except Exception:  # no bound before presolve finished
        bound = -math.inf
    if s.getNSols() == 0:
        return {"status": status, "objective": math.nan, "x": None, "bound": bound,
                "build_s": build_s}
    best = s.getBestSol()
    x = np.array([s.getSolVal(best, v) for v in xs])
    return {"status": status, "objective": p.cost(x), "x": x, "bound": bound, "build_s": build_s}
