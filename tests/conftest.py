"""Set-up shared by several test files (session scope: built once per test run).

What is shared here is expensive and read-only: a closed loop run through the real
``mdfpyomo loop`` command, whose files several tests check from different sides.
"""

from __future__ import annotations

import subprocess
import sys

import pytest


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
