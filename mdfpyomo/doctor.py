"""``mdfpyomo doctor``: checks the installation part by part and names the fix of each failure.

Core parts (the exit code is 1 when one of them fails):

- Python (the package's ``Requires-Python``) and the installed version of
  every dependency against its requirement;
- cyipopt importable (PyPI ``cyipopt-wheels``);
- PyNumero's ASL library, ``AmplInterface.available()``:
  ``SolverFactory('cyipopt').available()`` says True without it
  (docs/design.md section 3);
- a tiny real solve through :func:`mdfpyomo.solver.solve`: the point of the
  unit disc nearest to (1, 2), min (x - 1)^2 + (y - 2)^2 s.t.
  x^2 + y^2 <= 1, whose optimum is (1, 2)/sqrt(5).
- the Ipopt build the process loads: the same tiny problem solved by cyipopt
  directly, with the package's options (:func:`mdfpyomo.solver.with_ordering`)
  and MUMPS's log on, in a subprocess (MUMPS writes through Fortran's
  buffered stdout); it reports Ipopt's and MUMPS's versions from Ipopt's
  banner, the shared libraries from ``/proc/self/maps`` and the ordering
  MUMPS says it used (its INFOG(7)).  Fails if MUMPS used METIS (5); warns,
  without failing, when the loaded build is cyipopt-wheels' (Ipopt 3.14.11,
  MUMPS 5.5.1: 2-3x Ipopt's own time of the casadi build, docs/speed.md).
- the kept NLPs' evaluations: which evaluator :class:`mdfpyomo.kept_nlp.KeptNLP`
  runs (CasADi, translated from the Pyomo expressions, or PyNumero's AMPL
  library), on the tiny problem above with its centre (1, 2) held as
  parameters; with CasADi, its objective, gradient, constraints, Jacobian and
  Hessian against PyNumero's (relative 1e-12) and the optimum.  Fails on a
  disagreement or a wrong optimum; warns when PyNumero runs (casadi not
  installed: about 9x the evaluation cost, docs/speed.md).

Optional parts (reported; they never change the exit code):

- the MIP solvers of the solver swap, each with a tiny real MILP of known
  optimum, max 5x + 4y s.t. 6x + 4y <= 24, x + 2y <= 6, x, y integer >= 0,
  optimum 20 at (4, 0): SCIP (pyscipopt, ``scip_direct``), HiGHS (highspy,
  ``appsi_highs``) and Gurobi (gurobipy, ``gurobi_direct``, with the size
  limit of its licence measured by a 2001-variable LP and a 201-variable QP);
- the dask scheduler, when one is configured (``--scheduler ADDRESS`` or
  the environment variable ``DASK_SCHEDULER_ADDRESS``).

Working checks are printed to stdout (warnings too, marked WARN, with their
fix); failed ones, each with its fix, to stderr (so ``--quiet`` shows only
the failures).
"""

from __future__ import annotations

import glob
import importlib
import math
import os
import re
import shlex
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from importlib import metadata, util
from pathlib import Path

#: Seconds any tiny solve may take before it counts as failed.
TIME_LIMIT = 30.0

#: (label, module, PyPI name, Pyomo solver name, options) of the optional MIP solvers.
#: SCIP's log must stay off: with it on, a captured output pipe can fill and
#: deadlock the process.
MIP_SOLVERS = (
    ("SCIP", "pyscipopt", "pyscipopt", "scip_direct",
     {"display/verblevel": 0, "limits/time": TIME_LIMIT}),
    ("HiGHS", "highspy", "highspy", "appsi_highs", {"time_limit": TIME_LIMIT}),
    ("Gurobi", "gurobipy", "gurobipy", "gurobi_direct",
     {"TimeLimit": TIME_LIMIT, "OutputFlag": 0}),
)

#: Debian packages PyNumero's ASL build needs (as in scripts/setup.sh).
ASL_DEBIAN_PACKAGES = "libamplsolver-dev cmake g++"


@dataclass(frozen=True)
class Check:
    """The outcome of one check.

    ``ok`` is True (works), False (broken) or None (optional and not
    installed or not configured); ``fix`` is the command that repairs it;
    ``warn`` marks a working part that should be improved (with ``fix``).
    """

    name: str
    ok: bool | None
    detail: str
    fix: str = ""
    core: bool = True
    warn: bool = False  # works, but not as it should (printed WARN with the fix)


def _pip(requirement: str) -> str:
    return f"{shlex.quote(sys.executable)} -m pip install {shlex.quote(requirement)}"


def _setup_command() -> str:
    script = Path(__file__).resolve().parents[1] / "scripts" / "setup.sh"
    return f"bash {script}" if script.exists() else "bash scripts/setup.sh (in the repository)"


def check_python() -> Check:
    """Python against the package's ``Requires-Python``."""
    from packaging.specifiers import SpecifierSet

    version = ".".join(map(str, sys.version_info[:3]))
    try:
        wanted = metadata.metadata("mdfpyomo")["Requires-Python"] or ""
    except metadata.PackageNotFoundError:
        wanted = ""
    ok = version in SpecifierSet(wanted) if wanted else True
    return Check("Python", ok, f"{version} ({sys.executable}), needs {wanted or 'any'}",
                 f"install Python {wanted} and run PYTHON=python3 {_setup_command()}")


def check_packages() -> Check:
    """Installed version of mdfpyomo and of each dependency against its requirement."""
    from packaging.requirements import Requirement

    try:
        own = metadata.version("mdfpyomo")
        requires = metadata.requires("mdfpyomo") or []
    except metadata.PackageNotFoundError:
        return Check("packages", False, "mdfpyomo is not installed", _setup_command())
    found, bad = [f"mdfpyomo {own}"], []
    for text in requires:
        req = Requirement(text)
        if req.marker is not None and not req.marker.evaluate({"extra": ""}):
            continue  # an extra ([test], [mip]) is not part of the core
        try:
            have = metadata.version(req.name)
        except metadata.PackageNotFoundError:
            substitute = _substitute(req.name)
            if substitute:
                found.append(substitute)
            else:
                bad.append((f"{req.name} missing", str(req)))
            continue
        found.append(f"{req.name} {have}")
        if not req.specifier.contains(have, prereleases=True):
            bad.append((f"{req.name} {have} does not satisfy {req}", str(req)))
    if bad:
        return Check("packages", False, "; ".join(b[0] for b in bad),
                     " && ".join(_pip(b[1]) for b in bad))
    return Check("packages", True, ", ".join(found))


def _substitute(name: str) -> str:
    """The installed stand-in of a missing requirement, described ('' when none).

    scripts/setup.sh replaces ``cyipopt-wheels`` by the ``cyipopt`` sdist built
    against the casadi wheel's Ipopt (both install the ``cyipopt`` module).
    """
    if name != "cyipopt-wheels":
        return ""
    try:
        return f"cyipopt {metadata.version('cyipopt')} (in place of cyipopt-wheels)"
    except metadata.PackageNotFoundError:
        return ""


def check_cyipopt() -> Check:
    """cyipopt importable, with the Ipopt it bundles."""
    try:
        cyipopt = importlib.import_module("cyipopt")
    except Exception as exc:  # an ImportError, or a broken shared library
        return Check("cyipopt", False, f"cannot import cyipopt ({exc})",
                     _pip("cyipopt-wheels") + "  (`pip install cyipopt` needs a system Ipopt)")
    ipopt = ".".join(map(str, getattr(cyipopt, "IPOPT_VERSION", ()))) or "?"
    return Check("cyipopt", True, f"cyipopt {cyipopt.__version__}, Ipopt {ipopt}")


def check_asl() -> Check:
    """PyNumero's ASL library, which Pyomo's cyipopt interface needs."""
    from pyomo.common.envvar import PYOMO_CONFIG_DIR
    from pyomo.contrib.pynumero.asl import AmplInterface

    if AmplInterface.available():
        return Check("PyNumero ASL library", True, str(AmplInterface.libname))
    asl = sorted(glob.glob("/usr/lib/*/libamplsolver.so"))
    if not asl:
        fix = (f"sudo apt-get install -y {ASL_DEBIAN_PACKAGES} && {_setup_command()}")
    else:
        build = ('from pyomo.contrib.pynumero.build import build_pynumero; build_pynumero(['
                 '"-DASL_INCLUDE_DIR=/usr/include/ampl-netlib-solvers", '
                 f'"-DASL_LIBRARY={asl[0]}", "-DBUILD_AMPLASL_IF_NEEDED=OFF"])')
        fix = f"{_setup_command()}  (or: {shlex.quote(sys.executable)} -c {shlex.quote(build)})"
    return Check("PyNumero ASL library", False,
                 f"libpynumero_ASL not found (Pyomo looks in {PYOMO_CONFIG_DIR}/lib); "
                 "SolverFactory('cyipopt') cannot solve without it", fix)


def _tiny_disc_model(held_centre: bool):
    """min (x - 1)^2 + (y - 2)^2 on the unit disc: optimum (1, 2) / sqrt(5).

    ``held_centre``: the centre (1, 2) as Vars ``cx, cy`` that a KeptNLP
    holds (CasADi parameters), else as numbers.
    """
    import pyomo.environ as pyo

    m = pyo.ConcreteModel()
    m.x = pyo.Var(initialize=0.1 if held_centre else 0.0)
    m.y = pyo.Var(initialize=0.2 if held_centre else 0.0)
    if held_centre:
        m.cx = pyo.Var(initialize=1.0)
        m.cy = pyo.Var(initialize=2.0)
    cx, cy = (m.cx, m.cy) if held_centre else (1.0, 2.0)
    m.disc_eqn = pyo.Constraint(expr=m.x ** 2 + m.y ** 2 <= 1.0)
    m.obj = pyo.Objective(expr=(m.x - cx) ** 2 + (m.y - cy) ** 2)
    return m


def _at_tiny_optimum(x: float, y: float) -> bool:
    """Whether (x, y) is :func:`_tiny_disc_model`'s optimum, within 1e-5."""
    # Ipopt's tol 1e-8 on a well-conditioned 2-variable problem: far inside 1e-5
    return math.hypot(x - 1 / math.sqrt(5), y - 2 / math.sqrt(5)) <= 1e-5


def check_ipopt_solve(ready: bool) -> Check:
    """A tiny real solve with cyipopt; ``ready``: cyipopt and the ASL library work."""
    name = "cyipopt solve"
    if not ready:
        return Check(name, False, "not run: needs cyipopt and the ASL library",
                     "the fixes above")
    import pyomo.environ as pyo

    from mdfpyomo.solver import solve

    m = _tiny_disc_model(held_centre=False)
    t0 = time.perf_counter()
    try:
        solve(m, options={"max_cpu_time": TIME_LIMIT})
    except Exception as exc:
        return Check(name, False, f"the tiny NLP failed: {exc}", _setup_command())
    dt = time.perf_counter() - t0
    x, y = pyo.value(m.x), pyo.value(m.y)
    if not _at_tiny_optimum(x, y):
        return Check(name, False, f"wrong optimum ({x:.6g}, {y:.6g}), expected (0.447214, "
                                  "0.894427)", _pip("cyipopt-wheels") + " --force-reinstall")
    return Check(name, True, f"tiny NLP optimum ({x:.6f}, {y:.6f}) as expected, {dt:.2f} s")


#: Shared libraries of the Ipopt build, as they appear in /proc/self/maps.
_BUILD_LIBRARIES = re.compile(r"/lib[^/]*(ipopt|mumps|metis)[^/]*\.so[^/]*$")


def _probe_main() -> None:
    """Child side of :func:`ipopt_build`: solve the tiny NLP, print what was loaded."""
    import numpy as np
    import cyipopt

    from mdfpyomo.solver import with_ordering

    class Disc:
        """min (x - 1)^2 + (y - 2)^2 s.t. x^2 + y^2 <= 1."""

        def objective(self, x):
            return (x[0] - 1.0) ** 2 + (x[1] - 2.0) ** 2

        def gradient(self, x):
            return np.array([2.0 * (x[0] - 1.0), 2.0 * (x[1] - 2.0)])

        def constraints(self, x):
            return np.array([x[0] ** 2 + x[1] ** 2])

        def jacobian(self, x):
            return np.array([2.0 * x[0], 2.0 * x[1]])

        def hessianstructure(self):
            return np.array([0, 1]), np.array([0, 1])

        def hessian(self, x, y, obj_factor):
            return np.full(2, 2.0 * obj_factor + 2.0 * y[0])

    problem = cyipopt.Problem(n=2, m=1, problem_obj=Disc(), lb=[-5.0, -5.0], ub=[5.0, 5.0],
                              cl=[-1e20], cu=[1.0])
    fd, banner_file = tempfile.mkstemp(suffix=".txt")
    os.close(fd)
    options = with_ordering({"print_level": 0, "sb": "yes", "output_file": banner_file,
                             "file_print_level": 5, "mumps_print_level": 2,
                             "max_cpu_time": TIME_LIMIT})
    for k, v in options.items():
        problem.add_option(k, v)
    try:
        x, info = problem.solve(np.zeros(2))
        with open(banner_file) as f:
            banner = [line.strip() for line in f if line.startswith("This is Ipopt")]
    finally:
        os.unlink(banner_file)
    print(f"probe: status {info['status']} x {x[0]:.6f} {x[1]:.6f}")
    # 7: no ordering passed, MUMPS's automatic choice (a build without METIS)
    print(f"probe: requested {options.get('mumps_pivot_order', 7)}")
    for line in banner:
        print(f"probe: banner {line}")
    with open("/proc/self/maps") as f:
        for path in sorted({line.split()[-1] for line in f if _BUILD_LIBRARIES.search(line)}):
            print(f"probe: library {path}")
    sys.stdout.flush()


@dataclass(frozen=True)
class IpoptBuild:
    """The Ipopt the cyipopt module loads, and how MUMPS ordered the tiny KKT matrix."""

    ipopt: str  # version from Ipopt's banner
    mumps: str  # version from Ipopt's banner ("" when not MUMPS)
    library: str  # path of the loaded libipopt
    libraries: tuple[str, ...]  # every Ipopt, MUMPS and METIS library loaded
    requested: int  # mumps_pivot_order passed
    used: int  # MUMPS's INFOG(7), the ordering it used (-1 when not reported)

    @property
    def distribution(self) -> str:
        """'cyipopt-wheels', 'casadi' (cyipopt built against the casadi wheel) or 'other'."""
        if "cyipopt_wheels.libs" in self.library:
            return "cyipopt-wheels"
        if "/casadi/" in self.library:
            return "casadi"
        return "other"


def ipopt_build() -> IpoptBuild:
    """Run :func:`_probe_main` in a subprocess and parse what it printed.

    Raises
    ------
    RuntimeError
        If the probe fails or prints no banner.
    """
    r = subprocess.run([sys.executable, "-c", "from mdfpyomo.doctor import _probe_main; "
                        "_probe_main()"], capture_output=True, text=True, timeout=TIME_LIMIT * 2)
    out = r.stdout
    if r.returncode != 0 or "probe: banner" not in out:
        tail = (r.stderr.strip().splitlines() or ["no output"])[-1]
        raise RuntimeError(f"the probe solve failed (exit {r.returncode}: {tail})")
    banner = re.search(r"Ipopt version (\d+(?:\.\d+)*), running with linear solver (\w+)"
                       r"(?: (\d+(?:\.\d+)*))?", out)
    libraries = tuple(re.findall(r"^probe: library (.+)$", out, re.M))
    ipopt_lib = next((p for p in libraries if "ipopt" in os.path.basename(p)), "")
    used = re.search(r"Ordering option effectively used\s*=\s*(-?\d+)", out)
    requested = re.search(r"^probe: requested (\d+)", out, re.M)
    return IpoptBuild(ipopt=banner.group(1),
                      mumps=banner.group(3) or "" if banner.group(2) == "MUMPS" else "",
                      library=ipopt_lib, libraries=libraries,
                      requested=int(requested.group(1)), used=int(used.group(1)) if used else -1)


def check_ipopt_build(ready: bool, build: IpoptBuild | None = None) -> Check:
    """Which Ipopt and MUMPS the process loads, the ordering MUMPS uses; warn if slow.

    ``ready``: cyipopt imports; ``build``: the probe's result (run here by default).
    """
    from mdfpyomo.solver import FORBIDDEN_ORDERINGS, MUMPS_ORDERINGS

    name = "Ipopt build"
    if not ready:
        return Check(name, False, "not run: needs cyipopt", "the fixes above")
    try:
        b = build if build is not None else ipopt_build()
    except Exception as exc:
        return Check(name, False, str(exc), _setup_command())
    used = MUMPS_ORDERINGS.get(b.used, f"ordering {b.used}")
    metis = [p for p in b.libraries if "metis" in os.path.basename(p).lower()]
    asked = ("MUMPS's automatic choice, no METIS in this build" if b.requested == 7 else
             f"mumps_pivot_order {b.requested}, mdfpyomo.solver.MUMPS_ORDERING")
    ordering = (f"MUMPS ordering {used} ({asked}; "
                + ("METIS is loaded but never used: its 4.0 licence allows evaluation and "
                   "non-profit research only" if metis else "no METIS loaded") + ")")
    where = f"Ipopt {b.ipopt}, MUMPS {b.mumps or '?'} ({b.library})"
    if b.used in (5, -1) or (b.requested not in FORBIDDEN_ORDERINGS and b.used != b.requested):
        return Check(name, False, f"{where}: MUMPS reports ordering {used}, asked "
                                  f"{MUMPS_ORDERINGS.get(b.requested, b.requested)}",
                     _setup_command())
    if b.distribution == "casadi":
        return Check(name, True, f"{where}, cyipopt built against the casadi wheel's Ipopt; "
                                 f"{ordering}")
    return Check(name, True, f"{where}, the {b.distribution} build: the slow one (2-3x the "
                             f"Ipopt time per iteration of the casadi build, docs/speed.md); "
                             f"{ordering}",
                 f"IPOPT_BUILD=casadi {_setup_command()}  (builds cyipopt against the casadi "
                 "wheel's Ipopt 3.14.19 / MUMPS 5.8.2; after a failed build it names the "
                 "log, and retries once .venv/.mdfpyomo-ipopt-casadi is deleted)",
                 warn=True)


def _tiny_milp():
    import pyomo.environ as pyo

    m = pyo.ConcreteModel()
    m.x = pyo.Var(domain=pyo.NonNegativeIntegers, bounds=(0, 10))
    m.y = pyo.Var(domain=pyo.NonNegativeIntegers, bounds=(0, 10))
    m.wood_eqn = pyo.Constraint(expr=6 * m.x + 4 * m.y <= 24)
    m.time_eqn = pyo.Constraint(expr=m.x + 2 * m.y <= 6)
    m.obj = pyo.Objective(expr=5 * m.x + 4 * m.y, sense=pyo.maximize)
    return m


def _gurobi_licence() -> str:
    """The size limit of the Gurobi licence, measured with two models just over it."""
    import gurobipy as gp

    refused = []
    env = gp.Env(empty=True)
    env.setParam("OutputFlag", 0)
    env.start()
    try:
        for kind, n in (("LP", 2001), ("QP", 201)):
            with gp.Model(env=env) as g:
                x = g.addVars(n, ub=1.0)
                obj = gp.quicksum(x.values())
                g.setObjective(obj * obj if kind == "QP" else obj)
                try:
                    g.optimize()
                except gp.GurobiError as exc:
                    if exc.errno != gp.GRB.Error.SIZE_LIMIT_EXCEEDED:
                        raise
                    refused.append(f"{kind} of {n} variables")
    finally:
        env.dispose()
    if refused:
        return ("size-limited licence (refuses an " + " and a ".join(refused) + "): "
                "LP/MILP up to 2000 variables and constraints, 200 variables once "
                "quadratic or nonlinear")
    return "licence without the size limit (a 2001-variable LP and a 201-variable QP solve)"


def check_mip(label: str, module: str, package: str, solver: str, options: dict) -> Check:
    """One optional MIP solver: installed, and a tiny real MILP solved to its optimum 20."""
    name = f"{label} (optional)"
    if util.find_spec(module) is None:
        return Check(name, None, f"{package} is not installed (a MIP solver for the solver "
                                 "swap)", _pip(package), core=False)
    import pyomo.environ as pyo

    version = metadata.version(package)
    m = _tiny_milp()
    t0 = time.perf_counter()
    try:
        pyo.SolverFactory(solver).solve(m, options=dict(options))
        obj = pyo.value(m.obj)
        licence = f"; {_gurobi_licence()}" if label == "Gurobi" else ""
    except Exception as exc:
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        return Check(name, False, f"{package} {version}: the tiny MILP failed ({first})",
                     _pip(package) + " --force-reinstall", core=False)
    dt = time.perf_counter() - t0
    if abs(obj - 20.0) > 1e-6:
        return Check(name, False, f"{package} {version} via {solver}: wrong optimum {obj:g}, "
                                  "expected 20", _pip(package) + " --force-reinstall",
                     core=False)
    return Check(name, True, f"{package} {version} via {solver}: tiny MILP optimum 20 as "
                             f"expected, {dt:.2f} s{licence}", core=False)


def check_scheduler(address: str | None) -> Check:
    """The dask scheduler at ``address`` runs a task (when one is configured)."""
    name = "dask scheduler (optional)"
    if not address:
        return Check(name, None, "none configured (--scheduler ADDRESS or "
                                 "DASK_SCHEDULER_ADDRESS)", core=False)
    if util.find_spec("distributed") is None:
        return Check(name, False, f"{address} is configured but dask.distributed is not "
                                  "installed", _pip("dask[distributed]"), core=False)
    from distributed import Client

    start = (f"dask scheduler --port {address.rsplit(':', 1)[-1]} & dask worker {address}"
             if ":" in address else f"dask scheduler & dask worker {address}")
    try:
        with Client(address, timeout=10) as client:
            workers = len(client.scheduler_info().get("workers", {}))
            if workers == 0:
                return Check(name, False, f"{address}: the scheduler has no workers",
                             f"dask worker {address}", core=False)
            answer = client.submit(sum, [1, 2]).result(timeout=TIME_LIMIT)
    except Exception as exc:
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        return Check(name, False, f"cannot use the scheduler at {address} ({first})", start,
                     core=False)
    if answer != 3:
        return Check(name, False, f"{address}: a test task returned {answer!r}, not 3", start,
                     core=False)
    return Check(name, True, f"{address}: {workers} worker{'s' * (workers != 1)}, a test task "
                             "ran", core=False)


def check_evaluations(ready: bool) -> Check:
    """Which evaluator the kept NLPs use; with CasADi, its numbers against PyNumero's."""
    name = "kept NLP evaluations"
    if not ready:
        return Check(name, False, "not run: needs cyipopt and the ASL library",
                     "the fixes above")
    import numpy as np
    import pyomo.environ as pyo

    from mdfpyomo.casadi_nlp import agreement
    from mdfpyomo.kept_nlp import KeptNLP

    m = _tiny_disc_model(held_centre=True)
    kept = KeptNLP(m, [m.cx, m.cy], options={"print_level": 0, "sb": "yes",
                                             "max_cpu_time": TIME_LIMIT})
    if kept.evaluator != "casadi":
        return Check(name, True, f"PyNumero's AMPL library ({kept.evaluator_note}): about 9x "
                                 "CasADi's evaluation cost on the NMPC (docs/speed.md)",
                     f"{_setup_command()}  (installs casadi, the ipopt-casadi extra)", warn=True)
    worst = agreement(kept.nlp, kept._casadi, np.array([0.3, -0.4, 1.0, 2.0]),
                      np.array([0.7]), obj_factor=0.5)
    bad = {k: v for k, v in worst.items() if not v <= 1e-12}
    if bad:
        return Check(name, False, "CasADi's evaluations differ from PyNumero's: " + ", ".join(
            f"{k} {v:.1e}" for k, v in bad.items()), "MDFPYOMO_NLP_EVALUATOR=pynumero "
            "(and report it: mdfpyomo/casadi_nlp.py)")
    st = kept.solve()
    x, y = pyo.value(m.x), pyo.value(m.y)
    if not st.success or not _at_tiny_optimum(x, y):
        return Check(name, False, f"the kept tiny NLP on CasADi ended at ({x:.6g}, {y:.6g}), "
                                  f"{st.message}", "MDFPYOMO_NLP_EVALUATOR=pynumero")
    import casadi

    return Check(name, True, f"CasADi {casadi.__version__} (translated from the Pyomo "
                             "expressions, held numbers as parameters), agrees with PyNumero "
                             f"(largest relative difference {max(worst.values()):.1e}); tiny "
                             "optimum as expected")


def _guarded(name: str, check, *args, core: bool = True) -> Check:
    """Run ``check``; a check that raises (Pyomo itself missing, say) is a failure."""
    try:
        return check(*args)
    except Exception as exc:
        return Check(name, False, f"the check raised {type(exc).__name__}: {exc}",
                     _setup_command(), core=core)


def run_checks(scheduler: str | None = None) -> list[Check]:
    """Run every check, core parts first; see the module docstring."""
    checks = [_guarded("Python", check_python), _guarded("packages", check_packages),
              _guarded("cyipopt", check_cyipopt),
              _guarded("PyNumero ASL library", check_asl)]
    checks.append(_guarded("cyipopt solve", check_ipopt_solve,
                           bool(checks[2].ok and checks[3].ok)))
    checks.append(_guarded("Ipopt build", check_ipopt_build, bool(checks[2].ok)))
    checks.append(_guarded("kept NLP evaluations", check_evaluations,
                           bool(checks[2].ok and checks[3].ok)))
    checks += [_guarded(f"{spec[0]} (optional)", check_mip, *spec, core=False)
               for spec in MIP_SOLVERS]
    checks.append(_guarded("dask scheduler (optional)", check_scheduler, scheduler,
                           core=False))
    return checks


def report(checks: list[Check]) -> int:
    """Print the checks; return 0 when every core check works, else 1."""
    for c in checks:
        mark = "WARN" if c.warn else {True: "ok  ", False: "FAIL", None: "--  "}[c.ok]
        stream = sys.stderr if c.ok is False else sys.stdout
        print(f"  {mark}  {c.name}: {c.detail}", file=stream)
        if c.fix and (c.ok is not True or c.warn):
            print(f"          fix: {c.fix}", file=stream)
    broken = [c.name for c in checks if c.core and not c.ok]
    if broken:
        print(f"mdfpyomo: error: the core set-up is broken ({', '.join(broken)}); run the "
              "fix commands above", file=sys.stderr)
        return 1
    print("core set-up works (cyipopt, PyNumero ASL, a real solve)")
    return 0


def add_parser(subparsers) -> None:
    """Add the ``doctor`` sub-command to the ``mdfpyomo`` parser."""
    from mdfpyomo.options import add_quiet

    p = subparsers.add_parser(
        "doctor", help="check the installation (solvers, libraries) and name the fix of "
                       "each failure",
        description="Check Python and the packages, cyipopt, PyNumero's ASL library, a tiny "
                    "real solve and the Ipopt build loaded (Ipopt, MUMPS, the ordering; a "
                    "warning for the slow cyipopt-wheels build) (the core: exit code 1 when "
                    "one fails), then the optional MIP "
                    "solvers (SCIP, HiGHS, Gurobi) and a configured dask scheduler.")
    p.add_argument("--scheduler", metavar="ADDRESS",
                   default=os.environ.get("DASK_SCHEDULER_ADDRESS"),
                   help="dask scheduler to check, e.g. tcp://host:8786 "
                        "(default: $DASK_SCHEDULER_ADDRESS; none: not checked)")
    add_quiet(p)
    p.set_defaults(func=run)


def run(args) -> int:
    """Run ``mdfpyomo doctor``; returns the exit code."""
    print(f"mdfpyomo doctor: checking the installation of {sys.executable}")
    return report(run_checks(args.scheduler))
