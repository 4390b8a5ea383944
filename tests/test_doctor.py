"""``mdfpyomo doctor`` on this set-up, and with PyNumero's ASL library made unavailable;
the Ipopt build it reports, and the MUMPS ordering every solve gets (mdfpyomo.solver)."""

import os
import re
import subprocess
import sys
from importlib import util

import pytest

import pyomo.environ as pyo

from mdfpyomo.doctor import (MIP_SOLVERS, check_evaluations, check_ipopt_build, check_mip,
                             check_scheduler, ipopt_build)
from mdfpyomo.kept_nlp import KeptNLP
from mdfpyomo.solver import MUMPS_ORDERING, ipopt, with_ordering


def _doctor(*args, **env):
    environ = {k: v for k, v in os.environ.items() if k != "DASK_SCHEDULER_ADDRESS"}
    return subprocess.run([sys.executable, "-m", "mdfpyomo.cli", "doctor", *args],
                          capture_output=True, text=True, timeout=300, env={**environ, **env})


def test_doctor_passes_every_core_check_here():
    r = _doctor()
    assert r.returncode == 0, r.stdout + r.stderr
    assert "Traceback" not in r.stderr and "FAIL" not in r.stdout + r.stderr
    for name in ("Python", "packages", "cyipopt", "PyNumero ASL library", "cyipopt solve"):
        assert f"  ok    {name}: " in r.stdout, name
    assert "tiny NLP optimum (0.447214, 0.894427)" in r.stdout
    # the build loaded: works either way, a warning for the slow cyipopt-wheels
    assert re.search(r"  (ok  |WARN)  Ipopt build: Ipopt 3\.14\.\d+, MUMPS 5\.\d+\.\d+ \(/",
                     r.stdout), r.stdout
    # each MIP solver: solved its tiny MILP, or not installed with the exact pip command
    for label, module, package, _, _ in MIP_SOLVERS:
        if util.find_spec(module) is not None:
            assert f"  ok    {label} (optional): " in r.stdout
            assert "tiny MILP optimum 20" in r.stdout
        else:
            assert f"  --    {label} (optional): {package} is not installed" in r.stdout
            assert f"-m pip install {package}\n" in r.stdout
    assert "dask scheduler (optional): none configured" in r.stdout
    assert r.stdout.rstrip().endswith("core set-up works (cyipopt, PyNumero ASL, a real solve)")


def test_doctor_fails_and_names_the_fix_without_the_asl_library(tmp_path):
    # Pyomo looks for libpynumero_ASL in $PYOMO_CONFIG_DIR/lib: an empty one hides it
    r = _doctor(PYOMO_CONFIG_DIR=str(tmp_path))
    assert r.returncode == 1
    assert "Traceback" not in r.stderr
    assert f"FAIL  PyNumero ASL library: libpynumero_ASL not found (Pyomo looks in {tmp_path}/lib)" \
        in r.stderr
    fix = r.stderr.split("FAIL  PyNumero ASL library")[1].splitlines()[1]
    assert fix.strip().startswith("fix: bash ") and "scripts/setup.sh" in fix
    assert "build_pynumero" in fix or "apt-get install -y libamplsolver-dev" in fix
    assert "FAIL  cyipopt solve: not run" in r.stderr
    assert r.stderr.strip().splitlines()[-1].startswith(
        "mdfpyomo: error: the core set-up is broken (PyNumero ASL library, cyipopt solve, "
        "kept NLP evaluations)")
    # the parts that do work are still reported as working
    assert "  ok    cyipopt: " in r.stdout


# 15-25 s: kept out of the default run (10 min budget); `make test-slow` runs it
@pytest.mark.slow
def test_doctor_quiet_prints_only_failures(tmp_path):
    r = _doctor("--quiet", "--scheduler", "tcp://127.0.0.1:9")
    # a configured scheduler that cannot be used is reported, but it is optional
    assert r.returncode == 0
    assert r.stdout == ""
    assert "FAIL  dask scheduler (optional):" in r.stderr and "fix: " in r.stderr


def test_a_solver_that_is_not_installed_is_optional_and_names_pip():
    c = check_mip("Nosolver", "mdfpyomo_no_such_module", "no-such-solver", "nosolver", {})
    assert c.ok is None and not c.core
    assert c.fix == f"{sys.executable} -m pip install no-such-solver"


def test_scheduler_is_checked_only_when_configured():
    assert check_scheduler(None).ok is None


# slow: the client waits out its 10 s connect timeout on the closed port
@pytest.mark.slow
def test_an_unreachable_scheduler_fails_and_names_the_fix():
    c = check_scheduler("tcp://127.0.0.1:9")
    assert c.ok is False and not c.core and "tcp://127.0.0.1:9" in c.detail
    if util.find_spec("distributed") is None:
        assert c.fix.endswith("-m pip install 'dask[distributed]'")
    else:
        assert c.fix.startswith("dask scheduler")


def test_a_running_scheduler_runs_the_test_task():
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False,
                                  dashboard_address=None) as cluster:
        c = check_scheduler(cluster.scheduler_address)
    assert c.ok is True, c.detail
    assert c.detail == f"{cluster.scheduler_address}: 1 worker, a test task ran"


def _loaded_libipopt() -> str:
    """The libipopt this process maps after importing cyipopt (independent of the doctor)."""
    import cyipopt  # noqa: F401

    with open("/proc/self/maps") as f:
        paths = {line.split()[-1] for line in f if "/libipopt" in line}
    assert len(paths) == 1, paths
    return paths.pop()


def test_ipopt_build_names_the_library_this_process_loads_and_the_ordering():
    import cyipopt

    b = ipopt_build()
    assert b.library == _loaded_libipopt()
    assert b.ipopt == ".".join(map(str, cyipopt.IPOPT_VERSION))
    # MUMPS's own report (INFOG(7)) of the ordering it used: the one asked for
    # (none on a build without METIS: MUMPS's automatic choice, 7), never METIS
    assert b.requested == with_ordering().get("mumps_pivot_order", 7)
    assert b.used != 5 and (b.requested == 7 or b.used == b.requested)
    c = check_ipopt_build(True, b)
    assert c.ok is True and c.core
    assert c.warn == (b.distribution == "cyipopt-wheels")
    if b.distribution == "casadi":
        assert b.ipopt == "3.14.19" and b.mumps == "5.8.2"
        assert "METIS is loaded but never used" in c.detail


def test_every_solve_gets_the_ordering_and_metis_is_refused():
    from mdfpyomo.solver import metis_linked

    if not metis_linked():
        # cyipopt-wheels: no METIS to avoid, so MUMPS's own choice stays (the numbers
        # of the dryer's tables); METIS itself is still refused
        assert "mumps_pivot_order" not in ipopt().config.options
        assert with_ordering({"mumps_pivot_order": 7}) == {"mumps_pivot_order": 7}
        with pytest.raises(ValueError, match="refused"):
            with_ordering({"mumps_pivot_order": 5})
        return
    assert MUMPS_ORDERING["mumps_pivot_order"] not in (3, 4, 5, 7)
    assert ipopt().config.options["mumps_pivot_order"] == MUMPS_ORDERING["mumps_pivot_order"]
    assert with_ordering({"mumps_pivot_order": 0})["mumps_pivot_order"] == 0
    for order in (3, 4, 5, 7):  # METIS, or a fallback to MUMPS's automatic choice
        with pytest.raises(ValueError, match="refused"):
            with_ordering({"mumps_pivot_order": order})
    m = pyo.ConcreteModel()
    m.x = pyo.Var(initialize=0.0)
    m.p = pyo.Var(initialize=3.0)
    m.obj = pyo.Objective(expr=(m.x - m.p) ** 2)
    kept = KeptNLP(m, [m.p])
    assert kept.options["mumps_pivot_order"] == MUMPS_ORDERING["mumps_pivot_order"]
    assert kept.solve().success and abs(m.x.value - 3.0) < 1e-6
    kept.options["mumps_pivot_order"] = 5  # edited between solves: refused at the solve
    with pytest.raises(ValueError, match="refused"):
        kept.solve()
    with pytest.raises(ValueError, match="refused"):
        KeptNLP(m, [m.p], options={"mumps_pivot_order": 7})


def test_the_evaluations_check_names_the_evaluator(monkeypatch):
    from mdfpyomo.casadi_nlp import casadi_available

    c = check_evaluations(True)
    if casadi_available():
        assert c.ok and not c.warn and c.detail.startswith("CasADi "), c.detail
    monkeypatch.setenv("MDFPYOMO_NLP_EVALUATOR", "pynumero")
    c = check_evaluations(True)
    assert c.ok and c.warn and "PyNumero" in c.detail and "setup.sh" in c.fix
