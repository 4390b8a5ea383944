"""Any process: the model interface, its derived steady state, the NMPC and MHE on it, the loop
model, its plant, the PI baselines and the wear measures."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from mdfpyomo.control.pi import PI, Knocker, PITuning, pi_from_log, simc_pi
from mdfpyomo.loop.metrics import wear
from mdfpyomo.plant.loop_plant import LoopPlant, LoopPlantConfig
from mdfpyomo.process.loop_model import (LoopModel, LoopModelError, loop_process,
                                         read_loop_model, write_loop_model)
from mdfpyomo.process.steady_state import solve_steady

FOPDT = LoopModel(name="fic", kind="fopdt", K=1.5, T=60.0, c0=2.0, u_bal=0.0, delay=2,
                  sample_time=10.0, f_s=2.0, noise=0.1, load_sigma=0.02, op_lo=30, op_hi=60,
                  pv_lo=50, pv_hi=90, setpoint=70.0, op_nominal=46.0)
LEVEL = LoopModel(name="lic", kind="integrating", K=0.01, T=0.0, c0=0.0, u_bal=45.0, delay=1,
                  sample_time=10.0, f_s=2.0, noise=0.1, load_sigma=0.02, op_lo=30, op_hi=60,
                  pv_lo=40, pv_hi=60, setpoint=50.0, op_nominal=46.0)


def test_steady_state_is_the_block_with_its_derivatives_at_zero():
    ss = solve_steady(loop_process(FOPDT), inputs={"valve": 40.0}, disturbances={"load": 1.0})
    assert ss["PV"] == pytest.approx(1.5 * (40.0 + 1.0) + 2.0, rel=1e-9)
    # an integrator's level is not fixed by a steady state: it keeps its start
    ss = solve_steady(loop_process(LEVEL), inputs={"valve": 45.0})
    assert ss["PV"] == pytest.approx(LEVEL.setpoint)


def test_a_role_without_its_component_is_one_error():
    import dataclasses

    from mdfpyomo.process.interface import MeasuredOutput

    bad = dataclasses.replace(loop_process(FOPDT), measured=(MeasuredOutput("flow", 0.1),))
    with pytest.raises(ValueError, match="no 'flow'"):
        solve_steady(bad)


def test_loop_plant_is_the_exact_zero_order_hold_response():
    plant = LoopPlant(FOPDT, LoopPlantConfig(sticky=False, noise=False, load_sigma=0.0), 40.0)
    pv0 = plant.true_outputs()["PV"]
    out = []
    for _ in range(12):
        plant.step({"valve": 42.0})
        out.append(plant.true_outputs()["PV"] - pv0)
    # the dead time of 2 samples, then 1.5 * 2 * (1 - exp(-t/60))
    assert out[:2] == [0.0, 0.0]
    k = np.arange(1, 11)
    assert np.allclose(out[2:], 3.0 * (1 - np.exp(-10.0 * k / 60.0)), rtol=1e-12)


def test_loop_plant_valve_sticks_by_model_1():
    plant = LoopPlant(FOPDT, LoopPlantConfig(noise=False, load_sigma=0.0), 40.0)
    assert plant.step({"valve": 41.5})["valve"] == 40.0     # inside the band f_s = 2
    assert plant.step({"valve": 42.5})["valve"] == 42.5     # slips to the command


def test_nmpc_on_a_loop_model_finds_the_resting_valve_and_moves_the_right_way():
    from mdfpyomo.control.process_nmpc import ProcessNMPC, ProcessNMPCConfig

    c = ProcessNMPC(loop_process(FOPDT), ProcessNMPCConfig(H=25, H_c=5))
    hist = {"valve": [45.0] * 4}
    par = {"K": 1.5, "T": 60.0, "c0": 2.0}
    r = c.solve({"PV": 69.5}, hist, {"valve": 45.0}, {"load": 0.5}, par, {"PV": 75.0})
    assert r.success
    assert r.y_s["PV"] == pytest.approx(75.0, abs=1e-5)
    assert r.u_s["valve"] == pytest.approx(FOPDT.valve_for(75.0 - 2.0 + 2.0, load=0.5), abs=1e-4)
    assert r.u["valve"] > 45.0     # K > 0 and the set point is above PV: open
    r2 = c.solve({"PV": 69.5}, hist, r.decision, {"load": 0.5}, par, {"PV": 60.0})
    assert r2.success and r2.u["valve"] < r.u["valve"]


def test_mhe_recovers_a_load_step_on_a_simulated_loop():
    from mdfpyomo.estimation.process_mhe import ProcessMHE, ProcessMHEConfig

    lm = FOPDT
    plant = LoopPlant(lm, LoopPlantConfig(sticky=False, seed=3, load_sigma=0.0,
                                          load_steps=((100.0, 1.5),)), 45.0)
    mhe = ProcessMHE(loop_process(lm), ProcessMHEConfig(N=20))
    mhe.start(plant.measure(), {"valve": 45.0})
    est = []
    for k in range(60):
        pos = plant.step({"valve": 45.0})
        r = mhe.update(plant.measure(), pos)
        assert r.success
        est.append(r.disturbances["load"])
    assert abs(np.mean(est[:8])) < 0.3
    assert np.mean(est[-10:]) == pytest.approx(1.5, abs=0.3)
    assert r.state["PV"] == pytest.approx(plant.true_outputs()["PV"], abs=0.3)


def test_loop_model_file_round_trip_and_errors(tmp_path):
    p = tmp_path / "loop.toml"
    write_loop_model(LEVEL, p)
    assert read_loop_model(p) == LEVEL
    text = p.read_text().replace("delay = 1", "delay = 1.5")
    p.write_text(text)
    with pytest.raises(LoopModelError, match=r"loop.toml: \[process\] delay = 1.5 is not a whole"):
        read_loop_model(p)
    p.write_text("[loop]\nname = 'x'\n")
    with pytest.raises(LoopModelError, match="\\[loop\\] has no 'kind'"):
        read_loop_model(p)


def test_pi_from_log_recovers_the_loop_pi_and_simc_otherwise():
    rng = np.random.default_rng(0)
    tuning = PITuning(Kc=0.8, Ti=120.0, source="log")
    pi = PI(tuning, 10.0, 0.0, 100.0, 50.0)
    pv = 60.0 + np.cumsum(rng.normal(0, 0.3, 400))
    sp = np.where(np.arange(400) < 200, 60.0, 62.0)
    op = np.array([pi(s, y) for s, y in zip(sp, pv)])
    got = pi_from_log(op, pv, sp, 10.0)
    assert got.Kc == pytest.approx(0.8, rel=1e-6) and got.Ti == pytest.approx(120.0, rel=1e-6)
    assert pi_from_log(rng.normal(50, 1, 400), pv, sp, 10.0) is None  # OP is not a PI of e
    s = simc_pi("fopdt", 2.0, 100.0, 20.0, 10.0)
    assert s.Kc == pytest.approx(100.0 / (2.0 * 40.0)) and s.Ti == pytest.approx(100.0)
    s = simc_pi("integrating", 0.01, 0.0, 5.0, 10.0)
    assert s.Kc == pytest.approx(1.0 / (0.01 * 15.0)) and s.Ti == pytest.approx(60.0)


def test_knocker_pulses_in_the_direction_the_pi_moves():
    k = Knocker(a=2.0, h=3)
    out = [k(u) for u in (50.0, 50.1, 50.2, 50.3, 49.9, 49.8)]
    assert out[1] == pytest.approx(52.1)           # first move up: a pulse up
    assert out[2:4] == [50.2, 50.3]                # no pulse within h samples
    assert out[4] == pytest.approx(49.9 - 2.0)     # below the last pulse's 50.1: down
    assert out[5] == 49.8


def test_wear_on_a_hand_computed_series():
    w = wear(np.array([10.0, 10.0, 12.0, 13.0, 11.0, 11.0, 14.0]))
    assert w == {"travel": pytest.approx(8.0), "reversals": 2, "moves": 4}


#: A faster loop for the closed-loop tests: 60-sample set-point windows.
FAST = dataclasses.replace(FOPDT, T=20.0, delay=1)


@pytest.fixture(scope="module")
def fopdt_runs():
    from mdfpyomo.loop.identified_loop import run_identified_loop, window_samples

    assert window_samples(FAST) == 60
    # the first window at the log's set point, the second after a step up
    return {m: run_identified_loop(FAST, m, seed=1, duration=1200.0)
            for m in ("perfect", "nocomp", "pi", "mpc-windup")}


def test_every_method_completes_on_a_loop_and_perfect_is_offset_free(fopdt_runs):
    for m, r in fopdt_runs.items():
        assert r.metrics["solver_failures"] == 0 and r.metrics["mhe_failures"] == 0, m
    offs = fopdt_runs["perfect"].metrics["window_offset_PV"]
    assert len(offs) == 2 and max(offs) < 2 * FAST.noise
    assert fopdt_runs["perfect"].metrics["cpu_nmpc_median_s"] < 0.2


def test_stiction_costs_the_nmpc_and_the_windup_wins_part_back(fopdt_runs):
    ise = {m: r.metrics["ISE"] for m, r in fopdt_runs.items()}
    assert ise["nocomp"] > ise["perfect"]
    assert ise["mpc-windup"] < ise["nocomp"]
    # the PI drives the stick-slip cycle: the valve reverses while PV never settles
    assert fopdt_runs["pi"].metrics["reversals_valve"] >= 2


def test_own_model_example_tracks_offset_free_and_unsticks_the_valve(tmp_path):
    """examples/own_model.py as a user runs it: a CSTR of ~50 lines, MPCWindup against nocomp."""
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    proc = subprocess.run([sys.executable, str(root / "examples" / "own_model.py"),
                           "--duration", "500", "--methods", "nocomp", "mpc-windup",
                           "--out", str(tmp_path)], cwd=root, capture_output=True, text=True,
                          timeout=600)
    assert proc.returncode == 0, proc.stderr[-2000:]
    rows = {line.split()[0]: line.split() for line in proc.stdout.splitlines()[1:3]}
    offset = {m: float(r[2]) for m, r in rows.items()}
    moves = {m: int(r[3]) for m, r in rows.items()}
    # the set point's +0.3 K needs a valve move inside the band: nocomp's valve stays stuck
    assert offset["nocomp"] > 0.05
    # the MPC-aware windup moves it and tracks without offset
    assert abs(offset["mpc-windup"]) < 0.05
    assert moves["mpc-windup"] > moves["nocomp"]
    assert (tmp_path / "mpc-windup.png").is_file()


def test_write_model_from_a_loop_log_then_loop_model(tmp_path):
    """`stiction LOG --write-model`, then `loop --model` on it, as a user runs them."""
    from mdfpyomo.cli import main
    from mdfpyomo.loopid.synthetic import SyntheticLoop, simulate_loop, write_loop_csv

    spec = SyntheticLoop(kind="fopdt", f_s=3.0, seed=5)
    log = tmp_path / "loop.csv"
    write_loop_csv(simulate_loop(spec), log)
    toml = tmp_path / "loop.toml"
    assert main(["stiction", str(log), "--out", str(tmp_path / "id"), "--refine", "none",
                 "--workers", "0", "--write-model", str(toml), "--quiet"]) == 0
    lm = read_loop_model(toml)
    assert lm.kind == "fopdt" and lm.K > 0
    assert lm.f_s == pytest.approx(3.0, rel=0.3)
    assert main(["loop", "--model", str(toml), "--method", "perfect", "--duration", "300",
                 "--out", str(tmp_path / "run"), "--quiet"]) == 0
    import json

    doc = json.loads((tmp_path / "run" / "metrics.json").read_text())
    assert doc["solver_failures"] == 0 and doc["run"]["method"] == "perfect"
    assert main(["loop", "--method", "pi", "--out", str(tmp_path / "x"), "--quiet"]) == 2


def test_study_loops_is_the_same_serially_and_on_dask(tmp_path):
    import pandas as pd

    from mdfpyomo.loop.loop_study import run_loops_study

    # one loop, two methods: the workers' start and imports are most of the time
    files = [tmp_path / f"{FOPDT.name}.toml"]
    write_loop_model(FOPDT, files[0])
    kw = dict(methods=("perfect", "nocomp"), duration=100.0)
    run_loops_study(files, tmp_path / "serial", workers=0, **kw)
    run_loops_study(files, tmp_path / "dask", workers=2, **kw)
    a, b = (pd.read_csv(tmp_path / d / "table.csv") for d in ("serial", "dask"))
    timing = ["cpu_nmpc_median_s"]
    pd.testing.assert_frame_equal(a.drop(columns=timing), b.drop(columns=timing))
    assert set(a["method"]) == {"perfect", "nocomp"} and len(a) == 2
    assert (a["ISE"] > 0).all() and a["ISE"].nunique() == 2
    # a rerun reads the finished runs back
    s = run_loops_study(files, tmp_path / "serial", workers=0, **kw)
    assert s["reused"] == 2


def test_study_loops_names_two_logs_of_one_valve_apart(tmp_path):
    from mdfpyomo.loop.loop_study import unique_names

    a, b, c = tmp_path / "a.toml", tmp_path / "b.toml", tmp_path / "c.toml"
    write_loop_model(FOPDT, a)
    write_loop_model(FOPDT, b)
    write_loop_model(LEVEL, c)
    assert unique_names([a, b, c]) == {str(a): "fic-a", str(b): "fic-b", str(c): "lic"}
