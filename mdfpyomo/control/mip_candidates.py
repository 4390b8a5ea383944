"""Candidate incumbents of the MINLP: binary patterns of model (1), each solved with the binaries held.

Every execution, the MINLP NMPC (:mod:`mdfpyomo.control.mip_nmpc`) builds
these plans, each a set of commands u(0..H_c-1) and u_s per flap (%):

``smooth``
    the plan of problem (17) with the direct link (the NMPC of perfect
    flaps, a second kept NLP solved first, warm-started like it);
``stuck``
    every flap held at its measured position (u(k) = u_s = u_a(-1));
``shifted``
    the previous applied plan one sample on: u(1..H_c-1), u_s, u_s;
``relaxation``
    the continuous relaxation's positions u_a(0..H_c) as commands (its
    big-M rows barely tie u_a to u, so these are the positions the dryer
    "wants").

Each plan is played through model (1) from the measured positions with the
tail tied to u_s (:func:`mdfpyomo.stiction.mip.play_plan`), which fixes every
binary (stuck / up / down) and gives a start for u and u_a.  The NLP with
those binaries held (the "fixed-pattern NLP") is solved from it; its optimum
is a feasible point of the MINLP.  The lowest objective is the incumbent:
applied, and handed to SCIP or MindtPy as their start.  Plans whose patterns
coincide are solved once (the first name in :data:`CANDIDATES` order keeps
the pattern; the others record its objective).  So the applied objective
never exceeds the ``smooth`` candidate's: the objective of (17)'s own plan
played through the stiction the controller believes in.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import numpy as np

from mdfpyomo.stiction.mip import DISJUNCTS, StickSlipConfig, play_plan

#: Candidate names, in the order in which they are built and ties are broken.
CANDIDATES = ("smooth", "stuck", "shifted", "relaxation")


@dataclass(frozen=True)
class Pattern:
    """A plan played through model (1).

    Attributes
    ----------
    commands : (H_c + 1, n_flaps) u(0..H_c-1) and, last, u_s, %.
    positions : (H_c + 1, n_flaps) u_a(0..H_c), %.
    states : per move and flap the disjunct (``stuck``, ``up``, ``down``).
    """

    commands: np.ndarray
    positions: np.ndarray
    states: tuple

    def indicators(self) -> np.ndarray:
        """(H_c + 1, n_flaps, 3) the binaries, in the order of :data:`DISJUNCTS`."""
        return np.array([[[float(s == d) for d in DISJUNCTS] for s in row]
                         for row in self.states])


def play(commands, start, cfg: StickSlipConfig) -> Pattern:
    """``commands`` (H_c + 1, n_flaps), u_s last, played from positions ``start`` (n_flaps,)."""
    commands = np.asarray(commands, dtype=float)
    cmds, pos, states = (np.empty_like(commands), np.empty_like(commands),
                         [[""] * commands.shape[1] for _ in range(len(commands))])
    for j in range(commands.shape[1]):
        for k, (c, p, s) in enumerate(play_plan(float(start[j]), commands[:, j], cfg)):
            cmds[k, j], pos[k, j], states[k][j] = c, p, s
    return Pattern(cmds, pos, tuple(tuple(row) for row in states))


@dataclass(frozen=True)
class Outcome:
    """The candidates of one execution.

    Attributes
    ----------
    best : the name of the lowest objective ("" if every NLP failed).
    objective : its objective (NaN without one).
    objectives : name -> objective of its fixed-pattern NLP (NaN: failed or
        not built, e.g. ``shifted`` before a first plan).
    solution : what ``solve`` returned with the best objective.
    """

    best: str
    objective: float
    objectives: dict
    solution: object = None


def choose(plans: dict, start, cfg: StickSlipConfig,
           solve: Callable[[Pattern], tuple]) -> Outcome:
    """Play every plan, solve each distinct pattern once, keep the lowest objective.

    Parameters
    ----------
    plans : name -> commands (H_c + 1, n_flaps), %, named from :data:`CANDIDATES`
        (absent names are recorded as NaN).
    start : the measured positions u_a(-1), (n_flaps,), %.
    cfg : model (1)'s band and bounds.
    solve : ``solve(pattern) -> (objective, solution)``, objective NaN on failure.
    """
    objectives = {name: math.nan for name in CANDIDATES}
    seen, best, best_obj, best_sol = {}, "", math.inf, None
    for name in CANDIDATES:
        if name not in plans or plans[name] is None:
            continue
        pattern = play(plans[name], start, cfg)
        if pattern.states in seen:
            objectives[name] = objectives[seen[pattern.states]]
            continue
        seen[pattern.states] = name
        obj, sol = solve(pattern)
        objectives[name] = float(obj)
        if math.isfinite(obj) and obj < best_obj:
            best, best_obj, best_sol = name, float(obj), sol
    return Outcome(best=best, objective=best_obj if best else math.nan, objectives=objectives,
                   solution=best_sol)
