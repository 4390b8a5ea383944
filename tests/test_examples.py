"""The examples of docs/api.md run as written, each in a fresh interpreter."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _run(args, cwd) -> str:
    proc = subprocess.run([sys.executable, *args], cwd=cwd, capture_output=True, text=True,
                          timeout=600)
    assert proc.returncode == 0, proc.stderr[-2000:]
    return proc.stdout


def test_the_dryer_block_in_a_users_model_solves_its_steady_state():
    out = _run([str(ROOT / "examples" / "dryer_steady_state.py")], ROOT)
    lines = out.splitlines()
    # the nominal point of nominal.toml (docs/model.md): X_f near its 10 % set point
    x_f = float(lines[0].split("X_f = ")[1].split()[0])
    assert 9.5 < x_f < 10.5
    # more hot gas: hotter inlet, drier fibre
    assert float(lines[1].split("X_f = ")[1].split()[0]) < x_f
    assert float(lines[1].split("T_in = ")[1].split()[0]) > float(lines[0].split("T_in = ")[1]
                                                                  .split()[0])


# 80 s under load: the example's fixed 300 s loop (60 NMPC + MHE steps); the same calls
# (LoopConfig, run_loop, a METHODS row) run in short loops in test_compensation_loop.py
@pytest.mark.slow
def test_a_300_s_closed_loop_with_a_chosen_method():
    out = _run([str(ROOT / "examples" / "closed_loop.py"), "mpc-windup"], ROOT)
    assert out.startswith("mpc-windup: sticky flaps, the MPC-aware windup")
    ise = float(out.split("ISE ")[1].split()[0])
    assert 0.0 < ise < 50.0
    assert "solver failures 0" in out


# 120 s under load: a LocalCluster and two 60 s runs; run_table serial against dask is
# also a slow test (test_compensation_loop.py)
@pytest.mark.slow
def test_a_study_on_dask(tmp_path):
    out = _run([str(ROOT / "examples" / "study_on_dask.py"), str(tmp_path / "study")], ROOT)
    assert (tmp_path / "study" / "table.csv").is_file()
    assert (tmp_path / "study" / "perfect" / "timeseries.csv").is_file()
    assert "2 runs in" in out and "LocalCluster" in out or "dask" in out


@pytest.mark.parametrize("name", ["dryer_steady_state.py", "closed_loop.py", "study_on_dask.py"])
def test_every_example_is_named_in_the_api_docs(name):
    assert f"examples/{name}" in (ROOT / "docs" / "api.md").read_text()
