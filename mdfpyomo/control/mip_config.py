"""What the two MIP NMPCs share: the loop's MIP settings, the result of a step, the summaries.

The loop's method ``mip`` chooses a formulation and a solver
(:class:`MIPConfig`, the command line's ``--solver``, ``--mip-*``); each
controller has its own configuration, which :meth:`MIPConfig.minlp` and
:meth:`MIPConfig.miqp` make from it: :class:`MINLPConfig` (the collocated
MINLP, :mod:`mdfpyomo.control.mip_nmpc`) and :class:`MIQPConfig` (the
linearised MIQP, :mod:`mdfpyomo.control.miqp_nmpc`).  :class:`MIPResult` is one execution of
either, with its time series columns; :func:`mip_summary` counts a run's;
:func:`solve_mip` runs one of Pyomo's contrib solvers on either problem.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields

import numpy as np

from mdfpyomo.control.links import FLAPS
from mdfpyomo.control.mip_candidates import CANDIDATES
from mdfpyomo.control.nmpc import NMPCResult
from mdfpyomo.stiction.mip import TRANSFORMATIONS

#: Solvers by name (gurobi, highs: the linearised MIQP only).
MIP_SOLVERS = ("scip", "mindtpy", "pattern", "gurobi", "highs")
#: Formulations: the MINLP (the collocated dryer) or the linearised, condensed MIQP.
FORMULATIONS = ("minlp", "miqp")
#: The solvers of each formulation.
FORMULATION_SOLVERS = {"minlp": ("scip", "mindtpy", "pattern"),
                       "miqp": ("gurobi", "scip", "highs")}
#: The MIQP's solvers that solve it as matrices (mdfpyomo.control.miqp_matrix):
#: HiGHS's tangent MILP, SCIP's epigraph; both move-blocked by default.
MATRIX_SOLVERS = ("highs", "scip")
#: Moves with model (1)'s binaries when ``binary_moves`` is None (None: all):
#: one move, measured on recorded problems (docs/mip.md).
DEFAULT_BINARY_MOVES = {"highs": 1, "scip": 1, "gurobi": None}
#: Fallbacks recorded per step.
FALLBACKS = ("none", "shifted-plan", "hold")


@dataclass(frozen=True)
class MIPConfig:
    """The loop's settings of method ``mip``: formulation, solver and their options.

    Attributes
    ----------
    solver : ``scip``, ``mindtpy`` or ``pattern`` (the candidates alone)
        for the MINLP; ``gurobi``, ``scip`` or ``highs`` for the MIQP.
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
    binary_moves : (miqp, highs and scip) model (1) as disjunctions on the
        first N moves of the solver's search, the later moves the direct link
        (None: the solver's default, :data:`DEFAULT_BINARY_MOVES`; 11 = H_c + 1:
        every move).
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
    reserve_s: float = 1.2
    record: str | None = None
    miqp_form: str = "auto"
    rel_gap: float = 1e-3
    binary_moves: int | None = None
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
        check_miqp(self.miqp_form, self.rel_gap)
        if self.formulation == "miqp":
            check_binary_moves(self.solver, self.binary_moves)
        if self.solver not in FORMULATION_SOLVERS[self.formulation]:
            raise ValueError(f"solver {self.solver} does not take the {self.formulation} "
                             f"formulation; use {', '.join(FORMULATION_SOLVERS[self.formulation])}")
        check_common(self.time_limit, self.transformation)

    def minlp(self):
        """The :class:`MINLPConfig` of these settings."""
        return self._part(MINLPConfig)

    def miqp(self):
        """The :class:`MIQPConfig` of these settings."""
        return self._part(MIQPConfig)

    def _part(self, cls):
        """``cls`` with the fields it shares with these settings."""
        return cls(**{f.name: getattr(self, f.name) for f in fields(cls)})


def check_miqp(miqp_form: str, rel_gap: float) -> None:
    """A ValueError for an unknown MIQP cost form or a gap outside [0, 1)."""
    if miqp_form not in ("auto", "objective", "epigraph"):
        raise ValueError(f"unknown MIQP cost form {miqp_form!r}; use auto, objective or epigraph")
    if not 0 <= rel_gap < 1:
        raise ValueError(f"the relative gap must be in [0, 1), got {rel_gap:g}")


def check_common(time_limit: float, transformation: str) -> None:
    """A ValueError for a time limit <= 0 s or an unknown transformation."""
    if not time_limit > 0:
        raise ValueError(f"the MIP time limit must be > 0 s, got {time_limit:g}")
    if transformation not in TRANSFORMATIONS:
        raise ValueError(f"unknown transformation {transformation!r}; use "
                         f"{', '.join(TRANSFORMATIONS)}")


@dataclass(frozen=True)
class MINLPConfig:
    """The MINLP NMPC's solver and model (1) options.

    Attributes
    ----------
    solver : ``scip``, ``mindtpy`` or ``pattern`` (the candidates alone).
    time_limit : limit of one step, s (the paper's 4 s budget).
    min_solver_s : the least time the MIP solver gets after the candidates, s.
    pattern_nlp : solve the candidates (the incumbent) before the solver.
    transformation : how model (1)'s disjunctions become a MINLP, ``bigm``
        or ``hull`` (its band f_s is the controller's parameter).
    scip : extra SCIP parameters.
    mindtpy : extra MindtPy options.
    """

    solver: str = "scip"
    time_limit: float = 4.0
    min_solver_s: float = 0.5
    pattern_nlp: bool = True
    transformation: str = "bigm"
    scip: dict = field(default_factory=dict)
    mindtpy: dict = field(default_factory=dict)

    def __post_init__(self):
        if self.solver not in FORMULATION_SOLVERS["minlp"]:
            raise ValueError(f"solver {self.solver} does not take the minlp formulation; use "
                             f"{', '.join(FORMULATION_SOLVERS['minlp'])}")
        check_common(self.time_limit, self.transformation)


@dataclass(frozen=True)
class MIQPConfig:
    """The MIQP NMPC's solver and model (1) options.

    Attributes
    ----------
    solver : ``gurobi``, ``scip`` or ``highs``.
    time_limit : limit of one step, s (the paper's 4 s budget).
    min_solver_s : the least time the solver gets, s.
    reserve_s : time kept back from the solver for loading its answer and
        the next MHE, s.
    record : a folder to write every step's problem to, as ``stepNNNN.json``
        (:class:`~mdfpyomo.control.miqp_problem.CondensedMIQP`).
    miqp_form : how the convex cost is written: ``objective``, ``epigraph``
        or ``auto`` (objective for Gurobi, epigraph for SCIP: the same
        problem, each solver's faster form, docs/mip.md).
    rel_gap : relative optimality gap at which the solver stops.
    binary_moves : (highs, scip) model (1) on the first N moves of the
        solver's search, the later moves the direct link (None: the solver's
        default, :data:`DEFAULT_BINARY_MOVES`).
    pattern_nlp : solve the candidates (fixed-binary QPs) before the solver.
    keep_model : build the Pyomo model once and update its numbers every
        step (False: build and transform it every step).
    transformation : how model (1)'s disjunctions become a MIQP, ``bigm``
        or ``hull``.
    scip : extra SCIP parameters.
    """

    solver: str = "gurobi"
    time_limit: float = 4.0
    min_solver_s: float = 0.5
    reserve_s: float = 1.2
    record: str | None = None
    miqp_form: str = "auto"
    rel_gap: float = 1e-3
    binary_moves: int | None = None
    pattern_nlp: bool = True
    keep_model: bool = True
    transformation: str = "bigm"
    scip: dict = field(default_factory=dict)

    def __post_init__(self):
        if self.solver not in FORMULATION_SOLVERS["miqp"]:
            raise ValueError(f"solver {self.solver} does not take the miqp formulation; use "
                             f"{', '.join(FORMULATION_SOLVERS['miqp'])}")
        check_miqp(self.miqp_form, self.rel_gap)
        check_common(self.time_limit, self.transformation)
        check_binary_moves(self.solver, self.binary_moves)


def check_binary_moves(solver: str, binary_moves: int | None) -> None:
    """A ValueError for ``binary_moves`` < 0 or given to a solver without move blocking."""
    if binary_moves is None:
        return
    if binary_moves < 0:
        raise ValueError(f"binary_moves must be >= 0, got {binary_moves}")
    if solver not in MATRIX_SOLVERS:
        raise ValueError(f"binary_moves applies to {', '.join(MATRIX_SOLVERS)}, not {solver}")


def solve_mip(opt, model, time_limit: float, options: dict, start: bool, **extra):
    """Solve ``model`` with ``opt``, one of Pyomo's contrib solvers; loads the incumbent if any.

    ``options`` are the solver's own, ``start`` passes the model's values of
    the discrete variables as a start, ``extra`` goes to ``opt.solve`` (e.g.
    ``rel_gap``).

    Returns
    -------
    (status, incumbent, bound, found): the termination condition's name,
    the incumbent's objective (NaN without one), the best bound (-inf
    without one), whether an incumbent was loaded.
    """
    from pyomo.contrib.solver.common.results import SolutionStatus

    res = opt.solve(model, time_limit=time_limit, load_solutions=False,
                    raise_exception_on_nonoptimal_result=False, solver_options=options,
                    warmstart_discrete_vars=start, **extra)
    found = res.solution_status in (SolutionStatus.optimal, SolutionStatus.feasible)
    if found:
        res.solution_loader.load_vars()
    incumbent = (float(res.incumbent_objective)
                 if found and res.incumbent_objective is not None else math.nan)
    bound = float(res.objective_bound) if res.objective_bound is not None else -math.inf
    return res.termination_condition.name, incumbent, bound, found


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
    bound: float = math.nan  # a lower bound of the MIQP (NaN: none, e.g. a move-blocked search)
    solver_objective: float = math.nan  # the solver's own point's objective (in the MIQP)
    proven: bool = False     # the bound proves the applied plan within the gap of the optimum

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
                "mip_time_limit_hit": self.status == "maxTimeLimit",
                "mip_bound": self.bound, "mip_solver_objective": self.solver_objective,
                "mip_proven": bool(self.proven)}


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
        "sources": {str(k): int(v) for k, v in ts["mip_source"].value_counts().items()}
        if "mip_source" in ts else {},
        "proven": int(ts["mip_proven"].astype(bool).sum()) if "mip_proven" in ts else 0,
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
