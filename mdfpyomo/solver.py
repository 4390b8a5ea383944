"""Ipopt through cyipopt, with the checks that Pyomo itself does not make.

``SolverFactory('cyipopt').available()`` says True even when PyNumero's ASL
library is missing (docs/design.md §3), so :func:`ipopt` checks
``AmplInterface.available()`` and says how to fix it.
"""

from __future__ import annotations

import pyomo.environ as pyo
from pyomo.opt import TerminationCondition

#: Options used for every solve unless the caller overrides them.
#: ``mumps_scaling = 0``: with MUMPS's default automatic scaling the first
#: factorisation of a collocated horizon of more than ~400 elements did not
#: finish in minutes (measured: 500 elements hung > 40 s, 2880 elements
#: solve in 11 s with the scaling off); the equations are scaled by hand.
DEFAULT_OPTIONS = {"tol": 1e-8, "max_iter": 500, "print_level": 0, "sb": "yes",
                   "mumps_scaling": 0}


class SolverUnavailable(RuntimeError):
    """cyipopt or PyNumero's ASL library is not installed."""


class SolveError(RuntimeError):
    """Ipopt did not reach an optimal (or, for square systems, feasible) point."""


def ipopt(options: dict | None = None):
    """Return a cyipopt solver with :data:`DEFAULT_OPTIONS` plus ``options``.

    Raises
    ------
    SolverUnavailable
        If cyipopt or the PyNumero ASL library is missing.
    """
    from pyomo.contrib.pynumero.asl import AmplInterface

    if not AmplInterface.available():
        raise SolverUnavailable(
            "PyNumero's ASL library is missing: run `make setup` (it builds it)")
    solver = pyo.SolverFactory("cyipopt")
    if not solver.available(exception_flag=False):
        raise SolverUnavailable("cyipopt is not installed: run `make setup`")
    solver.config.options.update({**DEFAULT_OPTIONS, **(options or {})})
    return solver


def solve(model, options: dict | None = None, tee: bool = False):
    """Solve ``model`` with Ipopt and load the solution.

    Returns
    -------
    The Pyomo results object.

    Raises
    ------
    SolveError
        If the termination condition is not optimal.
    """
    results = ipopt(options).solve(model, tee=tee, load_solutions=False)
    tc = results.solver.termination_condition
    if tc not in (TerminationCondition.optimal, TerminationCondition.locallyOptimal):
        raise SolveError(f"Ipopt stopped with {tc} ({results.solver.message})")
    model.solutions.load_from(results)
    return results
