"""The condensed MIQP of model (1): its numbers, its Pyomo model, its solvers and its start.

The problem (docs/mip.md, :mod:`mdfpyomo.control.miqp_nmpc` for how the
numbers are made), in z = [u_a,i(0..H_c-1); u_a,i(H_c); u_s,i], the
commands u(k) and the binaries of model (1)::

    min   z'Qz + g'z + const                                 tracking and regulariser
        + sum_k w_u (u(k) - u(k-1))^2 + w_sp (s_pos + s_neg) + w_soft (s_lo + s_hi)
    s.t.  model (1) on u(0..H_c-1), u_s  ->  u_a(0..H_c),  u_a(H_c) = u_s
          X_fs0 + S_Xfs (z - z0) - X_fR = s_pos - s_neg
          T_in0(t_j) + S_T(t_j) (z - z0) + s_lo >= 160,  ... - s_hi <= 210,  j >= 1
          160 <= T_ins0 + S_Ts (z - z0) <= 210
          |u(k) - u(k-1)| <= 5,  |u_s - u(H_c-1)| <= 5,  5 <= u, u_s <= 100

:class:`CondensedMIQP` holds one execution's numbers (JSON in and out),
:func:`build_miqp` builds and transforms the model once with them as mutable
Params, :func:`update_miqp` loads the next execution's, :func:`solve_miqp`
runs Gurobi or SCIP, :func:`set_start` writes a plan played through model
(1) as the start.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyomo.environ as pyo
from pyomo.environ import units as u

from mdfpyomo.control.links import FLAPS
from mdfpyomo.control.mip_config import solve_mip
from mdfpyomo.control.scip import Scip
from mdfpyomo.stiction.mip import DISJUNCTS, StickSlipConfig, build_stick_slip, play_plan, transform

#: Pyomo (pyomo.contrib.solver) solver of each MIQP solver name (scip: with the
#: ranged-constraint fix of :mod:`mdfpyomo.control.scip`).
MIQP_SOLVERS = {"gurobi": "gurobi_direct_minlp", "scip": "scip_direct", "highs": "highs"}


@dataclass(frozen=True)
class CondensedMIQP:
    """The numbers of one MIQP (module docstring), in %, degC and the weights of (17).

    Attributes
    ----------
    H_c : control horizon, samples.
    z0 : the linearisation point (2 H_c + 4,), flap-major per move: u_a(k)
        for k = 0..H_c-1 (a_c, a_f), u_a(H_c), u_s.
    Q, g, const : the tracking and regulariser cost z'Qz + g'z + const.
    T_in0, S_T : T_in at the sample points after t0 (n,) and dT_in/dz (n, 24).
    X_fs0, S_Xfs, T_ins0, S_Ts : the steady state's X_f and T_in and their
        gradients (24,).
    pos0 : the measured flap positions, %.
    u_prev : the last commands u(-1), %.
    X_fR : set point, %.
    cfg : the NMPC's weights and limits (w_u, w_sp, w_soft, T_in_min,
        T_in_max, u_min, u_max, du_max) as a dict.
    f_s : the band of model (1) the controller assumed, %.
    """

    H_c: int
    z0: np.ndarray
    Q: np.ndarray
    g: np.ndarray
    const: float
    T_in0: np.ndarray
    S_T: np.ndarray
    X_fs0: float
    S_Xfs: np.ndarray
    T_ins0: float
    S_Ts: np.ndarray
    pos0: dict
    u_prev: dict
    X_fR: float
    cfg: dict
    f_s: float

    def to_json(self, path: str | Path) -> None:
        """Write the problem to a JSON file."""
        doc = {k: (v.tolist() if isinstance(v, np.ndarray) else v)
               for k, v in self.__dict__.items()}
        Path(path).write_text(json.dumps(doc) + "\n")

    @classmethod
    def from_json(cls, path: str | Path) -> "CondensedMIQP":
        """Read a problem written by :meth:`to_json`.

        A file recorded before problems carried their band (the four in
        ``studies/mip_vs_smooth/recorded``) was made with the then fixed
        f_s = 0.5 %, and is read with it.
        """
        doc = json.loads(Path(path).read_text())
        doc.setdefault("f_s", RECORDED_F_S)
        arrays = ("z0", "Q", "g", "T_in0", "S_T", "S_Xfs", "S_Ts")
        return cls(**{k: (np.asarray(v, dtype=float) if k in arrays else v)
                      for k, v in doc.items()})


#: The band of the recordings made before problems carried theirs, %.
RECORDED_F_S = 0.5


def z_index(j: int, k: int) -> int:
    """Position in z of flap ``j`` at move ``k`` (k = H_c: the tail, H_c + 1: u_s)."""
    return 2 * k + j


#: Ways of writing the MIQP's convex cost (:func:`build_miqp`; tangent: compiled
#: to matrices by :mod:`mdfpyomo.control.miqp_matrix`).
COST_FORMS = ("epigraph", "objective", "tangent")


def build_miqp(p: CondensedMIQP, stick: StickSlipConfig | None = None,
               form: str = "epigraph"):
    """The MIQP of ``p`` as a Pyomo model (model (1) transformed by ``stick``'s option).

    ``stick`` defaults to model (1) with the recorded problem's band ``p.f_s``
    and the big-M transformation.

    ``form``: ``epigraph`` bounds each square of the cost by its own variable
    (sq_j >= lam_j mode_j^2, a MIQCP with a linear objective), ``objective``
    puts the squares into the objective (a MIQP).  The same problem; which
    one a solver finishes sooner differs (docs/mip.md).  ``tangent`` replaces
    each square's epigraph constraint by rows added to its compiled matrices
    (:mod:`mdfpyomo.control.miqp_matrix`: tangent planes for HiGHS, quadratic
    rows for SCIP); alone it is no complete problem.

    Every number of ``p`` that changes between executions is a mutable Param,
    so the model is built and transformed once and :func:`update_miqp` loads
    the next execution's numbers (``p.H_c``, the number of T_in samples and
    ``p.cfg`` fix the structure).

    Returns
    -------
    ConcreteModel with the commands ``u[i, k]``, ``u_s[i]``, the positions
    ``stick.u_a[i, k]`` and the objective ``obj``.
    """
    if form not in COST_FORMS:
        raise ValueError(f"unknown cost form {form!r}; use {', '.join(COST_FORMS)}")
    c, H_c = p.cfg, p.H_c
    stick = stick or StickSlipConfig(f_s=p.f_s)
    nz, npts = len(p.z0), len(p.T_in0)
    q = pyo.ConcreteModel(name="miqp")
    q.structure = (H_c, npts, tuple(sorted(c.items())), form)
    q.flaps = pyo.Set(initialize=FLAPS, ordered=True)
    q.moves = pyo.RangeSet(0, H_c - 1)
    q.zs = pyo.RangeSet(0, nz - 1)
    q.pts = pyo.RangeSet(0, npts - 1)
    q.modes = pyo.RangeSet(0, nz - 1)
    mut = {"mutable": True, "initialize": 0.0}
    q.z0 = pyo.Param(q.zs, **mut, doc="the linearisation point, %")
    q.T_in0 = pyo.Param(q.pts, **mut)
    q.S_T = pyo.Param(q.pts, q.zs, **mut)
    q.X_fs0, q.T_ins0, q.X_fR = (pyo.Param(**mut) for _ in range(3))
    q.S_Xfs = pyo.Param(q.zs, **mut)
    q.S_Ts = pyo.Param(q.zs, **mut)
    q.u_prev = pyo.Param(q.flaps, **mut, doc="the last commands u(-1), %")
    q.lam = pyo.Param(q.modes, **mut, doc="eigenvalues of Q (0: a mode left linear)")
    q.V = pyo.Param(q.zs, q.modes, **mut, doc="eigenvectors of Q")
    q.y_star = pyo.Param(q.modes, **mut)
    q.h_flat = pyo.Param(q.modes, **mut, doc="linear cost of a mode without curvature")
    q.const = pyo.Param(**mut)
    q.u = pyo.Var(q.flaps, q.moves, bounds=(c["u_min"], c["u_max"]), units=u.percent,
                  initialize=0.5 * (c["u_min"] + c["u_max"]), doc="commands u(k), %")
    q.u_s = pyo.Var(q.flaps, bounds=(c["u_min"], c["u_max"]), units=u.percent,
                    initialize=0.5 * (c["u_min"] + c["u_max"]), doc="steady-state input, %")
    q.pos0 = pyo.Var(q.flaps, units=u.percent, initialize=0.0,
                     doc="measured positions u_a(-1), %")
    q.pos0.fix()
    q.stick = pyo.Block()
    def command(i, k):
        return q.u[i, k] if k < H_c else q.u_s[i]
    build_stick_slip(q.stick, FLAPS, H_c + 1, command=command, start=lambda i: q.pos0[i],
                     cfg=stick)
    transform(q, q.stick, stick)
    # the tail is the steady state (docs/mip.md, "The tail"): a stuck last
    # move puts u_s at the held position
    q.tail_eqn = pyo.Constraint(q.flaps, rule=lambda q, i: q.stick.u_a[i, H_c] == q.u_s[i],
                                doc="the tail position is the steady-state input, %")
    z = [q.stick.u_a[i, k] for k in range(H_c + 1) for i in FLAPS] + [q.u_s[i] for i in FLAPS]

    def lin(v0, grad):
        return v0 + sum(grad[a] * (z[a] - q.z0[a]) for a in q.zs)

    q.s_pos = pyo.Var(bounds=(0, None), initialize=0.0, units=u.percent)
    q.s_neg = pyo.Var(bounds=(0, None), initialize=0.0, units=u.percent)
    q.s_lo = pyo.Var(bounds=(0, None), initialize=0.0, units=u.K, doc="largest T_in < 160, K")
    q.s_hi = pyo.Var(bounds=(0, None), initialize=0.0, units=u.K, doc="largest T_in > 210, K")
    q.offset_eqn = pyo.Constraint(expr=lin(q.X_fs0, q.S_Xfs) - q.X_fR == q.s_pos - q.s_neg)
    q.T_ins_eqn = pyo.Constraint(expr=pyo.inequality(c["T_in_min"], lin(q.T_ins0, q.S_Ts),
                                                     c["T_in_max"]))
    q.T_in_lo_eqn = pyo.Constraint(q.pts, rule=lambda q, j: lin(
        q.T_in0[j], {a: q.S_T[j, a] for a in q.zs}) + q.s_lo >= c["T_in_min"])
    q.T_in_hi_eqn = pyo.Constraint(q.pts, rule=lambda q, j: lin(
        q.T_in0[j], {a: q.S_T[j, a] for a in q.zs}) - q.s_hi <= c["T_in_max"])

    def du(i, k):
        return q.u[i, k] - (q.u_prev[i] if k == 0 else q.u[i, k - 1])
    q.du_eqn = pyo.Constraint(q.flaps, q.moves,
                              rule=lambda q, i, k: (-c["du_max"], du(i, k), c["du_max"]))
    q.du_final_eqn = pyo.Constraint(
        q.flaps, rule=lambda q, i: (-c["du_max"], q.u_s[i] - q.u[i, H_c - 1], c["du_max"]))
    # z'Qz + g'z + c as a sum of squares, Q = V diag(lam) V' (update_miqp)
    q.mode = pyo.Var(q.modes, initialize=0.0, doc="v_j'z - y*_j, the cost's eigen-coordinates")
    q.mode_of_z = pyo.Expression(q.modes, rule=lambda q, j: sum(
        q.V[a, j] * z[a] for a in q.zs) - q.y_star[j])
    q.mode_eqn = pyo.Constraint(q.modes, rule=lambda q, j: q.mode[j] == q.mode_of_z[j])
    flat = sum(q.h_flat[j] * q.mode[j] for j in q.modes)
    # each square bounded by its own epigraph variable: a separable convex
    # problem, whose outer approximation SCIP closes in a few cuts per term
    # (with one quadratic objective it stalled in the root node's cut loop)
    if form == "epigraph":
        q.sq = pyo.Var(q.modes, bounds=(0, None), initialize=0.0, doc="lam_j (v_j'z - y*_j)^2")
        q.sq_eqn = pyo.Constraint(q.modes,
                                  rule=lambda q, j: q.sq[j] >= q.lam[j] * q.mode[j] ** 2)
        q.sq_du = pyo.Var(q.flaps, q.moves, bounds=(0, None), initialize=0.0, doc="w_u du(k)^2")
        q.sq_du_eqn = pyo.Constraint(q.flaps, q.moves, rule=lambda q, i, k:
                                     q.sq_du[i, k] >= c["w_u"] * du(i, k) ** 2)
        track = sum(q.sq[j] for j in q.modes)
        moves = sum(q.sq_du[i, k] for i in FLAPS for k in q.moves)
    elif form == "tangent":
        # the squares' epigraph variables without their constraints: the rows
        # (tangent planes for HiGHS, quadratic for SCIP) are added to the
        # compiled matrices (mdfpyomo.control.miqp_matrix)
        q.sq = pyo.Var(q.modes, bounds=(0, None), initialize=0.0, doc="bound of lam_j mode_j^2")
        q.sq_du = pyo.Var(q.flaps, q.moves, bounds=(0, None), initialize=0.0,
                          doc="bound of w_u du(k)^2")
        track = sum(q.sq[j] for j in q.modes)
        moves = sum(q.sq_du[i, k] for i in FLAPS for k in q.moves)
    else:
        track = sum(q.lam[j] * q.mode[j] ** 2 for j in q.modes)
        moves = sum(c["w_u"] * du(i, k) ** 2 for i in FLAPS for k in q.moves)
    q.cost_track = pyo.Expression(expr=track + flat + q.const)
    q.cost_du = pyo.Expression(expr=moves)
    q.obj = pyo.Objective(expr=q.cost_track + q.cost_du + c["w_sp"] * (q.s_pos + q.s_neg)
                          + c["w_soft"] * (q.s_lo + q.s_hi))
    update_miqp(q, p)
    return q


def update_miqp(q, p: CondensedMIQP) -> None:
    """Load the numbers of ``p`` into the MIQP ``q`` that :func:`build_miqp` built.

    The cost z'Qz + g'z + c enters as sum_j lam_j (v_j'z - y*_j)^2 over the
    eigenvectors of Q: with y = V'z, lam y^2 + h y = lam (y - y*)^2 - h^2 /
    (4 lam), y* = -h / (2 lam).  Written in z the terms are ~1e6 and cancel
    to the optimum's ~1e-3, which SCIP's tolerances cannot resolve (it
    stalled at 106 against Gurobi's 0.0019).  A mode without curvature
    (lam <= 1e-9 lam_max) keeps its linear term h_j (v_j'z).
    """
    structure = (p.H_c, len(p.T_in0), tuple(sorted(p.cfg.items()))) + q.structure[3:]
    if structure != q.structure:
        raise ValueError("the problem's horizon, samples or settings differ from the model's")
    H_c = p.H_c
    for a, v in enumerate(p.z0):
        q.z0[a] = float(v)
        q.S_Xfs[a] = float(p.S_Xfs[a])
        q.S_Ts[a] = float(p.S_Ts[a])
    for j, v in enumerate(p.T_in0):
        q.T_in0[j] = float(v)
        for a in range(len(p.z0)):
            q.S_T[j, a] = float(p.S_T[j, a])
    q.X_fs0, q.T_ins0, q.X_fR = float(p.X_fs0), float(p.T_ins0), float(p.X_fR)
    for i in FLAPS:
        q.u_prev[i] = float(p.u_prev[i])
        q.pos0[i].fix(float(p.pos0[i]))
        j = FLAPS.index(i)
        for k in range(H_c):
            q.u[i, k].set_value(float(p.z0[z_index(j, k)]))
        q.u_s[i].set_value(float(p.z0[z_index(j, H_c + 1)]))
        for k in range(H_c + 1):
            q.stick.u_a[i, k].set_value(float(p.z0[z_index(j, k)]))
    lam, V = np.linalg.eigh(p.Q)
    h = V.T @ p.g
    keep = lam > 1e-9 * max(float(lam.max()), 1e-300)
    safe = np.where(keep, lam, 1.0)
    y_star = np.where(keep, -h / (2.0 * safe), 0.0)
    const = float(p.const) - float(np.sum(np.where(keep, h * h / (4.0 * safe), 0.0)))
    for j in range(len(lam)):
        q.lam[j] = float(lam[j]) if keep[j] else 0.0
        q.y_star[j] = float(y_star[j])
        q.h_flat[j] = 0.0 if keep[j] else float(h[j])
        for a in range(len(lam)):
            q.V[a, j] = float(V[a, j])
    q.const = const


def solve_miqp(q, solver: str, time_limit: float, options: dict | None = None,
               start: bool = False, rel_gap: float | None = None, opt=None):
    """Solve the MIQP ``q`` with ``gurobi``, ``scip`` or ``highs``; loads the incumbent if any.

    ``start``: the model's current values are a start (:func:`set_start`):
    SCIP gets every variable with a value, Gurobi and HiGHS the binaries.
    ``rel_gap``: stop at this relative gap (the solver's default if None).
    ``opt``: a solver object to use (HiGHS's is persistent: one per model keeps
    HiGHS's model between solves); None makes a new one.

    HiGHS takes no MIQP: with ``highs``, ``q`` must be a QP, its binaries all
    fixed or relaxed (fixed ones are handed to it as continuous variables held
    by equal bounds); the MIQP NMPC solves HiGHS's MILP through
    :mod:`mdfpyomo.control.miqp_matrix`.

    Returns
    -------
    (status, incumbent, bound, found): the termination condition's name,
    the incumbent's objective (NaN without one), the best bound (-inf
    without one), whether an incumbent was loaded.
    """
    from pyomo.contrib.solver.common.factory import SolverFactory

    if solver not in MIQP_SOLVERS:
        raise ValueError(f"unknown MIQP solver {solver!r}; use {', '.join(MIQP_SOLVERS)}")
    opts = dict(options or {})
    if solver == "scip":
        opts.setdefault("display/verblevel", 0)  # docs/design.md section 3: the pipe can deadlock
    elif solver == "highs":
        opts.setdefault("output_flag", False)
        opts.setdefault("threads", 1)
    else:
        opts.setdefault("OutputFlag", 0)
        opts.setdefault("Threads", 1)
        # outer approximation of the epigraph constraints: 1.35 s against
        # 1.73 s (automatic) and > 30 s (QCP relaxations) on a recorded problem
        opts.setdefault("MIQCPMethod", 1)
    if opt is None:
        opt = Scip() if solver == "scip" else SolverFactory(MIQP_SOLVERS[solver])
    held = []
    if solver == "highs":
        # a QP: HiGHS rejects integer columns beside a Hessian, even fixed ones
        held = [y for y in q.component_data_objects(pyo.Var, descend_into=True)
                if y.is_binary() and y.fixed]
        for y in held:
            y.domain = pyo.UnitInterval
    try:
        return solve_mip(opt, q, max(time_limit, 1e-3), opts, start,
                         **({} if rel_gap is None else {"rel_gap": rel_gap}))
    finally:
        for y in held:
            y.domain = pyo.Binary


def set_start(q, commands: np.ndarray, u_s: np.ndarray, stick: StickSlipConfig) -> None:
    """Put a feasible start into MIQP ``q``: ``commands`` (H_c, 2) and ``u_s`` played
    through model (1) from the measured positions give u_a and the binaries
    (:func:`~mdfpyomo.stiction.mip.play_plan`: a stuck tail puts u_s at the held position).

    The other continuous variables are left without a value (SCIP completes them).
    """
    H_c = len(commands)
    for j, i in enumerate(FLAPS):
        cmds = [float(c) for c in commands[:, j]] + [float(u_s[j])]
        for k, (cmd, pos, state) in enumerate(play_plan(q.pos0[i].value, cmds, stick)):
            (q.u[i, k] if k < H_c else q.u_s[i]).set_value(cmd, skip_validation=True)
            q.stick.u_a[i, k].set_value(pos)
            for name in DISJUNCTS:
                getattr(q.stick, name)[i, k].binary_indicator_var.set_value(int(name == state))
    for comp in (q.mode, getattr(q, "sq", None), getattr(q, "sq_du", None), q.s_pos, q.s_neg,
                 q.s_lo, q.s_hi):
        for v in (comp.values() if comp is not None else ()):
            v.set_value(None)


def first_move(q) -> dict:
    """u(0) of a solved MIQP, %."""
    return {i: float(q.u[i, 0].value) for i in FLAPS}
