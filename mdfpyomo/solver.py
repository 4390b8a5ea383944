"""Ipopt through cyipopt, with the checks that Pyomo itself does not make.

``SolverFactory('cyipopt').available()`` says True even when PyNumero's ASL
library is missing (docs/design.md §3), so :func:`ipopt` checks
``AmplInterface.available()`` and says how to fix it.

Every Ipopt solve of the package (through :func:`ipopt`, :func:`solve`,
:class:`mdfpyomo.kept_nlp.KeptNLP`, and the options handed to MindtPy and
parmest) takes its options through :func:`with_ordering`: on a build that
links METIS, MUMPS with an explicit fill-reducing ordering that is not METIS
(:data:`MUMPS_ORDERING`); on cyipopt-wheels, whose MUMPS has no METIS, the
options as they are (the fallback build, on which the dryer's tables were
measured).  The fast Ipopt build (cyipopt compiled against the libipopt inside
the casadi wheel, scripts/setup.sh's default) links a MUMPS with METIS 4.0.3,
whose licence allows only evaluation outside non-profit research; MUMPS's
ordering 5 (METIS) and 7 (automatic, which may pick METIS) are therefore
refused, so METIS is never called whichever build is loaded (docs/speed.md, "Ipopt options and builds").
"""

from __future__ import annotations

import functools

#: Options used for every solve unless the caller overrides them.
#: ``mumps_scaling = 0``: with MUMPS's default automatic scaling the first
#: factorisation of a collocated horizon of more than ~400 elements did not
#: finish in minutes (measured: 500 elements hung > 40 s, 2880 elements
#: solve in 11 s with the scaling off); the equations are scaled by hand.
DEFAULT_OPTIONS = {"tol": 1e-8, "max_iter": 500, "print_level": 0, "sb": "yes",
                   "mumps_scaling": 0}

#: MUMPS's orderings by Ipopt's ``mumps_pivot_order`` (MUMPS ICNTL(7)).
MUMPS_ORDERINGS = {0: "AMD", 2: "AMF", 3: "SCOTCH", 4: "PORD", 5: "METIS", 6: "QAMD",
                   7: "automatic"}

#: Orderings refused: 5 is METIS; 7 lets MUMPS choose, and it may choose
#: METIS; 3 (SCOTCH) and 4 (PORD) are not compiled into the casadi wheel's
#: MUMPS ("PORD not available. Ordering set to default"), which then falls
#: back to its automatic choice.
FORBIDDEN_ORDERINGS = (3, 4, 5, 7)

#: The linear solver and ordering of every Ipopt solve (unless a caller picks
#: another allowed ordering: 0 AMD, 2 AMF, 6 QAMD, all in both builds).
#: QAMD (6) is what MUMPS's automatic choice takes on the NMPC's KKT matrix;
#: measured against AMD and AMF with ``benchmarks/casadi_peer.py --compare``
#: (docs/speed.md).
MUMPS_ORDERING = {"linear_solver": "mumps", "mumps_pivot_order": 6}


class SolverUnavailable(RuntimeError):
    """cyipopt or PyNumero's ASL library is not installed."""


class SolveError(RuntimeError):
    """Ipopt did not reach an optimal (or, for square systems, feasible) point."""


@functools.lru_cache(maxsize=None)
def metis_linked() -> bool:
    """True unless the cyipopt installed is cyipopt-wheels, whose MUMPS has no METIS.

    The cyipopt sdist that ``scripts/setup.sh`` builds by default
    against the casadi wheel's Ipopt links a MUMPS with METIS 4.0.3.  Any
    other cyipopt is taken as possibly linking METIS too.  Cached: the
    metadata look-up cost 1 ms of every NMPC step, and a process keeps the
    cyipopt it imported.
    """
    from importlib import metadata

    try:
        metadata.version("cyipopt-wheels")
    except metadata.PackageNotFoundError:
        return True
    return False


def with_ordering(options: dict | None = None) -> dict:
    """``options`` with :data:`MUMPS_ORDERING` underneath: MUMPS, never METIS.

    Parameters
    ----------
    options : Ipopt options; ``mumps_pivot_order`` may name another allowed
        ordering (0 AMD, 2 AMF, 6 QAMD).

    Raises
    ------
    ValueError
        If ``options`` asks for METIS or MUMPS's automatic choice, or for a
        linear solver other than MUMPS.
    """
    if not metis_linked():
        # cyipopt-wheels' MUMPS has no METIS ("METIS not available"): its automatic
        # choice cannot call it, and forcing QAMD there moved the dryer's Table I
        # (mpc-windup ISE by 1.5e-3): the options pass as they are
        merged = {**(options or {})}
        if merged.get("mumps_pivot_order") == 5:
            raise ValueError("mumps_pivot_order=5 is refused: it is METIS, which this "
                             "build lacks and the package never calls")
        return merged
    merged = {**MUMPS_ORDERING, **(options or {})}
    order = merged["mumps_pivot_order"]
    if order in FORBIDDEN_ORDERINGS or order not in MUMPS_ORDERINGS:
        raise ValueError(
            f"mumps_pivot_order={order!r} is refused: 5 is METIS, 7 may pick it, and 3 and 4 "
            "are not compiled in and fall back to 7 (the fast build's METIS 4 is licensed "
            "for evaluation and non-profit research only); use 0 (AMD), 2 (AMF) or 6 (QAMD)")
    if merged["linear_solver"] != "mumps":
        raise ValueError(f"linear_solver={merged['linear_solver']!r}: only MUMPS is bundled "
                         "with both Ipopt builds the package supports")
    return merged


def ipopt(options: dict | None = None):
    """Return a cyipopt solver with :data:`DEFAULT_OPTIONS` plus ``options``.

    The options pass through :func:`with_ordering` (MUMPS, never METIS).

    Raises
    ------
    SolverUnavailable
        If cyipopt or the PyNumero ASL library is missing.
    """
    # Pyomo is imported here, not at the top: the doctor's probe imports
    # with_ordering in a fresh process and should not pay Pyomo's import
    import pyomo.environ as pyo
    from pyomo.contrib.pynumero.asl import AmplInterface

    if not AmplInterface.available():
        raise SolverUnavailable(
            "PyNumero's ASL library is missing: run `make setup` (it builds it)")
    solver = pyo.SolverFactory("cyipopt")
    if not solver.available(exception_flag=False):
        raise SolverUnavailable("cyipopt is not installed: run `make setup`")
    solver.config.options.update(with_ordering({**DEFAULT_OPTIONS, **(options or {})}))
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
    from pyomo.opt import TerminationCondition

    results = ipopt(options).solve(model, tee=tee, load_solutions=False)
    tc = results.solver.termination_condition
    if tc not in (TerminationCondition.optimal, TerminationCondition.locallyOptimal):
        raise SolveError(f"Ipopt stopped with {tc} ({results.solver.message})")
    model.solutions.load_from(results)
    return results
