"""Set-up shared by several test files (session scope: built once per test run).

What is shared here is expensive and read-only: a closed loop run through the real
``mdfpyomo loop`` command, whose files several tests check from different sides, and
the plant's steady-state memo on disk (:mod:`mdfpyomo.plant.steady_memo`): a folder of
this run only, so that no test reads a user's memo, and the commands the tests start
as subprocesses find their resting points once for the whole run.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tempfile

import pytest

from mdfpyomo.plant.steady_memo import ENV as STEADY_MEMO_ENV


def pytest_configure(config):
    if os.environ.get("PYTEST_XDIST_WORKER") and os.environ.get(STEADY_MEMO_ENV):
        return  # a pytest-xdist worker: the folder its controller made (inherited)
    config._steady_memo = tempfile.mkdtemp(prefix="mdfpyomo-steady-")
    os.environ[STEADY_MEMO_ENV] = config._steady_memo


def pytest_unconfigure(config):
    if getattr(config, "_steady_memo", None):
        shutil.rmtree(config._steady_memo, ignore_errors=True)


@pytest.fixture(scope="session")
def cli_loop_run(tmp_path_factory):
    """``mdfpyomo loop --method ext-windup --set K=0.5 --duration 20``, as a user runs it.

    Returns the finished process (``returncode``, ``stderr``) and its output folder.
    ext-windup is the one method whose command differs from the NMPC's decision by
    a compensator set on the command line (``--set``), so one run checks both the
    command's files (tests/test_loop.py) and the windup law (18) row by row
    (tests/test_compensation_loop.py).
    """
    out = tmp_path_factory.mktemp("cli_loop") / "run"
    res = subprocess.run([sys.executable, "-m", "mdfpyomo.cli", "loop", "--method",
                          "ext-windup", "--set", "K=0.5", "--duration", "20", "--quiet",
                          "--out", str(out)], capture_output=True, text=True, timeout=600)
    return res, out
