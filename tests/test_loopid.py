"""Stiction from loop data (mdfpyomo.loopid): the reader, model (1), the fit, the command."""

import subprocess
import sys
import tomllib
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from mdfpyomo.loopid.identify import THRESHOLD, IdentConfig, identify, stick_slip
from mdfpyomo.loopid.reader import LoopError, loop_kind, read_loop
from mdfpyomo.loopid.report import COLUMNS, auc
from mdfpyomo.loopid.synthetic import SyntheticLoop, random_loop, simulate_loop, write_loop_csv

#: The development loops: ../shared/loops beside the repository (a CI clone gets a copy).
LOOPS = Path(__file__).resolve().parents[1].parent / "shared" / "loops"


def _run(*args):
    return subprocess.run([sys.executable, "-m", "mdfpyomo.cli", *args],
                          capture_output=True, text=True, timeout=600)


def _loop_csv(tmp_path, name, **kw) -> Path:
    path = tmp_path / name
    write_loop_csv(simulate_loop(SyntheticLoop(**kw)), path)
    return path


# --- reader -----------------------------------------------------------------------

@pytest.mark.skipif(not (LOOPS / "raw" / "loop_dev_00.txt").exists(),
                    reason=f"the development loops are not at {LOOPS} (shared/ beside the repo)")
def test_reader_on_a_real_historian_export():
    log = read_loop(LOOPS / "raw" / "loop_dev_00.txt")
    assert log.tag == "2111FIC10201"
    assert log.kind == "F"
    assert len(log.op) == 751 and log.n_total == 751 and log.n_manual == 0
    assert log.ts == 10.0 and log.time_s[-1] == 7500.0
    # the first data row, as exported
    assert log.op[0] == 9.113555347826086
    assert log.pv[0] == 48.134841978260866
    assert log.sp[0] == 48.0000153
    # a level tag is integrating by its kind letter
    assert read_loop(LOOPS / "raw" / "loop_dev_06.txt").kind == "L"


def test_kind_letters():
    assert [loop_kind(t) for t in ("2111LIC31102B", "2411PDIC10321", "2111FIC40102C",
                                   "RHT.7050-342_FIC10112", "2111PIC10201", "XYZ")] == \
        ["L", "PD", "F", "F", "P", "?"]


def test_manual_mode_rows_are_excluded(tmp_path):
    df = simulate_loop(SyntheticLoop(f_s=0.0, seed=3))
    df["MODE"] = "AUT"
    df.loc[:99, "MODE"] = "0"
    df.loc[600:609, "MODE"] = "MAN"
    path = tmp_path / "man.csv"
    df[["time_s", "OP", "PV", "SP", "MODE"]].to_csv(path, index=False)
    log = read_loop(path)
    # the longest automatic run: rows 100..599
    assert log.segment == (100, 600) and log.n_manual == 110
    assert log.op[0] == pytest.approx(df.OP[100], rel=1e-5)


@pytest.mark.parametrize("content, match", [
    ("hello world\n1 2 3\n", "neither a historian export"),
    ("time_s,OP,SP\n0,1,2\n10,2,3\n", "no PV column"),
    ("PROCESSDATA\tX Data\tyyyy\n", "expected five metadata lines"),
])
def test_bad_files_are_one_line_errors(tmp_path, content, match):
    path = tmp_path / "bad.txt"
    path.write_text(content)
    with pytest.raises(LoopError, match=match) as err:
        read_loop(path)
    assert str(path) in str(err.value) and "\n" not in str(err.value)


def test_constant_op_and_all_manual_are_errors(tmp_path):
    df = simulate_loop(SyntheticLoop(seed=1))
    const = df.assign(OP=42.0)
    const[["time_s", "OP", "PV", "SP", "MODE"]].to_csv(tmp_path / "c.csv", index=False)
    with pytest.raises(LoopError, match="column OP is constant"):
        read_loop(tmp_path / "c.csv")
    man = df.assign(MODE=0)
    man[["time_s", "OP", "PV", "SP", "MODE"]].to_csv(tmp_path / "m.csv", index=False)
    with pytest.raises(LoopError, match="all 751 samples are in manual mode"):
        read_loop(tmp_path / "m.csv")
    nopv = df.assign(PV="")
    nopv[["time_s", "OP", "PV", "SP", "MODE"]].to_csv(tmp_path / "p.csv", index=False)
    with pytest.raises(LoopError, match="PV is empty"):
        read_loop(tmp_path / "p.csv")


# --- model (1) and the fit ----------------------------------------------------------

def test_stick_slip_on_a_ramp_and_a_reversal():
    # a ramp of 0.1 per sample from 0: the valve slips each time the command leads by > f_s
    u = np.round(np.arange(0, 3.05, 0.1), 10)
    x = stick_slip(u, 1.0, 0.0)
    assert set(np.unique(x)) == {0.0, 1.1, 2.2}
    assert x[11] == pytest.approx(1.1) and x[10] == 0.0
    # a reversal inside the band does not move it
    assert np.all(stick_slip(np.array([0.5, 0.9, 0.2, -0.9]), 1.0, 0.0) == 0.0)


def test_auc_closed_form():
    assert auc([3, 2, 1, 0], [1, 1, 0, 0]) == 1.0
    assert auc([0, 1, 2, 3], [1, 1, 0, 0]) == 0.0
    # pairs (1, 1) tie, (1, 0) right, the unscored sticky loop below both: 1.5 / 4
    assert auc([1, 1, np.nan, 0], [1, 0, 1, 0]) == pytest.approx(0.375)


@pytest.fixture(scope="module")
def sticky_fopdt(tmp_path_factory):
    """A sticky FOPDT loop (f_s 1 %, seed 0) and its identification with the defaults
    (the MILP refinement, He's model tried, the widened interval), shared by the tests
    that read it: one identification instead of one per test."""
    path = tmp_path_factory.mktemp("sticky") / "fopdt_1.csv"
    write_loop_csv(simulate_loop(random_loop("fopdt", 1.0, 0.2, 0)), path)
    log = read_loop(path)
    return log, identify(log, IdentConfig(process="fopdt"))


def test_known_f_s_is_recovered_with_the_defaults(sticky_fopdt):
    # the kind given, as a tag's letter gives it; the MILP ran (a detected loop) and
    # He's model, tried on it, lost the BIC to model (1), the valve's own
    _, r = sticky_fopdt
    assert r.process == "fopdt" and r.sticky
    assert abs(r.f_s - 1.0) <= 0.3 and r.f_s_lo <= r.f_s <= r.f_s_hi
    assert any(note.startswith("gdp f_s") for note in r.notes), r.notes
    assert r.valve_model == "model1" and r.bic_he >= 0 and r.S == r.J == r.f_s
    # the disturbance model was chosen (load_check="select", the default): the grid's
    # here, the one the MILP refines
    assert np.isfinite(r.score_load) and r.bic_noise > 0 and r.noise_model == "grid"


# slow (two loops a kind, the defaults: about 60 s on the loaded machine); the default
# run recovers f_s in test_known_f_s_is_recovered_with_the_defaults and
# test_plain_csv_process_is_chosen_with_stiction
@pytest.mark.slow
@pytest.mark.parametrize("kind", ["fopdt", "integrating"])
def test_known_f_s_is_recovered(tmp_path, kind):
    # seeded loops of the synthetic check (random process, tuning and set points); the
    # kind given, as a tag's letter gives it (a plain CSV's kind by fit is checked in
    # docs/stiction-id.md's synthetic check)
    for f_s, seed in ((1.0, 0), (2.0, 1)):
        path = tmp_path / f"{kind}_{f_s}.csv"
        write_loop_csv(simulate_loop(random_loop(kind, f_s, 0.2, seed)), path)
        r = identify(read_loop(path), IdentConfig(process=kind))
        assert r.process == kind
        assert abs(r.f_s - f_s) <= 0.3 * f_s, (kind, f_s, r.f_s)
        assert r.f_s_lo <= r.f_s <= r.f_s_hi


# slow (13 s of CPU: two fits of both processes); by default the sticky side is in
# test_plain_csv_process_is_chosen_with_stiction, the healthy valve's in
# test_external_oscillation_with_a_healthy_valve_is_not_sticky
@pytest.mark.slow
def test_score_sign_sticky_against_linear_valve(tmp_path):
    scores = {}
    for f_s in (0.0, 1.0):
        path = tmp_path / f"l{f_s}.csv"
        write_loop_csv(simulate_loop(random_loop("fopdt", f_s, 0.2, 0)), path)
        # the grid alone: the refinement can only raise a detected loop's score
        scores[f_s] = identify(read_loop(path), IdentConfig(refine="none")).score
    assert scores[1.0] > THRESHOLD > scores[0.0] >= 0.0


def test_constant_pv_is_a_valve_that_never_moved(tmp_path):
    df = simulate_loop(SyntheticLoop(seed=1)).assign(PV=3.5e-44)
    df[["time_s", "OP", "PV", "SP", "MODE"]].to_csv(tmp_path / "dead.csv", index=False)
    r = identify(read_loop(tmp_path / "dead.csv"), IdentConfig(process="fopdt"))
    assert r.score == np.inf and r.sticky
    assert r.f_s == pytest.approx(0.5 * np.ptp(df.OP), rel=1e-6) and r.f_s_hi == np.inf


# --- the command --------------------------------------------------------------------

def test_command_batch_with_bad_files_and_write_params(tmp_path):
    good = tmp_path / "good.csv"
    write_loop_csv(simulate_loop(random_loop("fopdt", 1.0, 0.2, 0)), good)
    bad = tmp_path / "bad.txt"
    bad.write_text("not a loop\n")
    params = tmp_path / "ctrl.toml"
    params.write_text("[dryer]\nK_f = 40.0\n\n[stiction]\nf_s = 0.5\n")
    out = tmp_path / "out"
    # the kind and no refinement given on the command line (the grid alone: the
    # refinement and the kind by fit have tests of their own); the options reach identify
    r = _run("stiction", str(good), str(bad), "--out", str(out), "--workers", "0",
             "--write-params", str(params), "--process", "fopdt", "--refine", "none")
    assert r.returncode == 0, r.stderr
    err = [line for line in r.stderr.splitlines() if line]
    assert len(err) == 1 and err[0].startswith(f"mdfpyomo: error: {bad}:")
    df = pd.read_csv(out / "stiction.csv")
    assert tuple(df.columns) == COLUMNS
    row = df.set_index("file").loc["good.csv"]
    assert row.kind == "fopdt" and bool(row.sticky)
    assert abs(row.f_s - 1.0) <= 0.3
    assert df.set_index("file").loc["bad.txt", "kind"] == "error"
    assert (out / "figures" / "good.png").stat().st_size > 10_000
    md = (out / "stiction.md").read_text()
    assert "bad.txt" in md
    # --refine none reached identify: the grid's answer, no MILP note
    good_row = next(line for line in md.splitlines() if line.startswith("| good.csv |"))
    assert "| grid |" in good_row and "gdp" not in good_row
    written = tomllib.loads(params.read_text())
    assert written["dryer"]["K_f"] == 40.0
    assert written["stiction"]["f_s"] == pytest.approx(row.f_s, rel=1e-5)


def test_command_every_file_bad_exits_2(tmp_path):
    bad = tmp_path / "bad.csv"
    bad.write_text("time_s,OP,PV\n0,1,1\n")
    r = _run("stiction", str(bad), "--out", str(tmp_path / "o"), "--workers", "0")
    assert r.returncode == 2
    assert r.stderr.strip().startswith(f"mdfpyomo: error: {bad}:")
    assert len(r.stderr.strip().splitlines()) == 1


# LocalCluster start-up and two loops: ~30 s on 2 cores
@pytest.mark.slow
def test_command_on_a_dask_cluster(tmp_path):
    files = []
    for i, kind in enumerate(("fopdt", "integrating")):
        files.append(tmp_path / f"{kind}.csv")
        write_loop_csv(simulate_loop(random_loop(kind, 1.0, 0.2, 0)), files[-1])
    r = _run("stiction", str(tmp_path), "--out", str(tmp_path / "o"), "--workers", "2")
    assert r.returncode == 0, r.stderr
    assert "dask LocalCluster" in r.stdout
    df = pd.read_csv(tmp_path / "o" / "stiction.csv")
    # both identified (the kind of a tagless CSV is chosen by fit: docs/stiction-id.md)
    assert len(df) == 2 and "error" not in set(df.kind)
    assert ((df.f_s - 1.0).abs() <= 0.3).all(), df


def test_disjunctive_fit_is_model_1_with_f_s_free(sticky_fopdt):
    # the MILP of gdp_fit over a short window (Gurobi's bundled licence): whatever f_s it
    # picks, its positions are model (1) played from its own start at that f_s, and
    # the grid's slip sequence it started from is no better in its own objective
    import pyomo.environ as pyo
    from pyomo.contrib.solver.common.factory import SolverFactory

    from mdfpyomo.control.mip_config import solve_mip
    from mdfpyomo.loopid import gdp_fit
    from mdfpyomo.loopid.identify import _Fitter, disturbance_of

    # a model (1) fit of the loop (He's would replace the positions the MILP starts from)
    log, res = sticky_fopdt
    assert res.valve_model == "model1"
    D, _ = disturbance_of(log.pv.astype(float), IdentConfig())
    fitter = _Fitter(log.op.astype(float), log.pv.astype(float), log.ts, "fopdt", IdentConfig(),
                     D)
    k0 = gdp_fit._window(res.x_sim, 40, fitter.skip + 1)
    m = gdp_fit.build_model(fitter, res.params, k0, 40, 3 * res.params["f_s"])
    start_objective = pyo.value(m.sae)
    status, incumbent, bound, found = solve_mip(SolverFactory("gurobi_direct"), m, 30.0,
                                                {"OutputFlag": 0, "Threads": 1}, True)
    assert found and status == "convergenceCriteriaSatisfied"
    assert incumbent <= start_objective + 1e-9
    f_s = m.f_s.value
    assert 0 < f_s <= 3 * res.params["f_s"]
    u = log.op.astype(float)[k0:k0 + 40]
    x = [m.valve.u_a["v", j].value for j in range(40)]
    pos = m.x_start.value
    for j in range(40):
        du = u[j] - pos
        if abs(du) > f_s + 1e-3:          # a slip (outside the eps margin): x = u
            assert x[j] == pytest.approx(u[j], abs=1e-6)
        elif abs(du) <= f_s - 1e-6:       # inside the band: stuck
            assert x[j] == pytest.approx(pos, abs=1e-6)
        pos = x[j]


def test_plain_csv_process_is_chosen_with_stiction(tmp_path):
    # a sticky integrating loop whose fits without stiction prefer a FOPDT (BIC 3987 <
    # 4000): judged at each kind's fitted positions with stiction (the default,
    # select="load", mdfpyomo.loopid.kind) it is an integrator with the right f_s
    path = tmp_path / "i.csv"
    write_loop_csv(simulate_loop(random_loop("integrating", 2.0, 0.5, 0)), path)
    log = read_loop(path)
    assert log.kind == "?"
    assert identify(log, IdentConfig(select="linear", refine="none")).process == "fopdt"
    r = identify(log, IdentConfig(refine="none"))
    assert r.process == "integrating"
    assert abs(r.f_s - 2.0) <= 0.3 * 2.0 and r.sticky


def test_disjunctive_window_has_the_most_slips():
    from mdfpyomo.loopid import gdp_fit

    # nine slips before the allowed start, three in samples 60..80
    x = np.zeros(200)
    for k in range(1, 10):
        x[k:] += 1.0
    for k in (60, 70, 80):
        x[k:] += 1.0
    k0 = gdp_fit._window(x, 30, 20)
    assert 51 <= k0 <= 60
    assert np.count_nonzero(np.diff(x[k0 - 1:k0 + 30])) == 3


# --- disturbances and the two-parameter valve ---------------------------------------

def test_he_model_jump_and_band():
    from mdfpyomo.loopid.model import stick_slip as play
    from mdfpyomo.stiction.two_parameter import s_and_j, stick_slip_he

    # f_s 1, f_d 0.4: a slow ramp up slips when it leads by > 1 and lands 0.4 short
    u = np.round(np.arange(0, 3.05, 0.1), 10)
    x = play(u, 1.0, 0.0, f_d=0.4)
    assert x[10] == 0.0 and x[11] == pytest.approx(0.7)        # a jump J = f_s - f_d = 0.6
    # a reversal must cross S = f_s + f_d below the last command to move the valve
    top = x[-1]
    assert stick_slip_he(u[-1] - 1.0, top, 1.0, 0.4) == top
    assert stick_slip_he(top - 1.01, top, 1.0, 0.4) == pytest.approx(top - 1.01 + 0.4)
    assert s_and_j(1.0, 0.4) == pytest.approx((1.4, 0.6))
    # f_d = 0 is model (1)
    assert np.array_equal(play(u, 1.0, 0.0, f_d=0.0), stick_slip(u, 1.0, 0.0))


def test_oscillation_frequency_and_basis():
    from mdfpyomo.loopid.model import disturbance_basis, oscillation_frequency

    k = np.arange(751)
    rng = np.random.default_rng(0)
    y = 0.01 * k + np.sin(2 * np.pi * k / 37.0 + 1.0) + 0.3 * rng.standard_normal(751)
    assert 2 * np.pi / oscillation_frequency(y) == pytest.approx(37.0, rel=0.02)
    D = disturbance_basis(751, 4, 2 * np.pi / 37.0)
    assert D.shape == (751, 6)
    # the cosines are orthogonal over the log, and slow: period 2N / j
    G = D[:, :4].T @ D[:, :4]
    assert np.allclose(G - np.diag(np.diag(G)), 0.0, atol=1e-8)


def test_external_oscillation_with_a_healthy_valve_is_not_sticky(tmp_path):
    # a clean FOPDT loop with an oscillation of 1.8 % at the valve (period 560 s): without
    # the oscillation term the fit with stiction explains it (score 15.3 > 5, flagged)
    loop = random_loop("fopdt", 0.0, 0.05, 0, scenario="oscillation")
    path = tmp_path / "osc.csv"
    write_loop_csv(simulate_loop(loop), path)
    cfg = IdentConfig(process="fopdt", refine="none")
    r = identify(read_loop(path), cfg)
    assert not r.sticky and r.score < cfg.threshold_of("fopdt")
    assert r.osc_period == pytest.approx(loop.osc_period, rel=0.1)


def test_he_valve_is_told_from_model_1(tmp_path):
    # a He valve f_s 2 %, f_d 1 % (S = 3, J = 1): He's model wins the BIC (by 2), its
    # (S, J) are found and f_s is its static band; the widened interval holds the
    # profile's (model (1) alone gives f_s 1.65 %)
    path = tmp_path / "he.csv"
    write_loop_csv(simulate_loop(random_loop("fopdt", 2.0, 0.05, 1, f_d=1.0)), path)
    r = identify(read_loop(path), IdentConfig(process="fopdt", refine="none"))
    assert r.sticky and r.valve_model == "he" and r.bic_he < 0
    assert abs(r.S - 3.0) <= 0.3 * 3.0 and abs(r.J - 1.0) <= 0.3
    assert abs(r.f_s - 2.0) <= 0.3 * 2.0 and r.f_s != r.f_s_model1
    assert r.f_s_lo <= r.f_s_lo_profile <= r.f_s <= r.f_s_hi_profile <= r.f_s_hi


# --- the process kind of a plain CSV and the drifting load --------------------------

def test_integrator_with_a_slow_load_is_an_integrator():
    # clean loops with a random-walk load at the valve, positions = OP: the grid fits'
    # own BIC (select="stiction"'s rule, with f_s = 0) takes this integrator for a FOPDT
    # (2656 < 2681: its ARX part carries the integration and the load); judged with one
    # noise family and the load through each process it is an integrator, and a FOPDT
    # with a load stays a FOPDT
    import math

    from mdfpyomo.loopid.identify import _Fitter, disturbance_of
    from mdfpyomo.loopid.kind import select_kind

    cfg = IdentConfig()
    for kind, sigma_v, seed in (("integrating", 0.2, 0), ("fopdt", 0.05, 2)):
        df = simulate_loop(random_loop(kind, 0.0, sigma_v, seed, scenario="load"))
        u, y = df.OP.to_numpy(), df.PV.to_numpy()
        _, omega = disturbance_of(y, cfg)
        chosen, bic = select_kind(y, {"fopdt": u, "integrating": u}, 10.0, cfg.lags,
                                  cfg.delays, omega)
        assert chosen == kind, bic
        if kind == "integrating":
            old = {k: _Fitter(u, y, 10.0, k, cfg).best(0.0)[0] for k in bic}
            n = len(y) - max(cfg.delays) - 2
            assert n * math.log(old["fopdt"]) < n * math.log(old["integrating"]) + math.log(n)


def test_sticky_valve_with_a_load_gets_f_s_from_the_load_model(tmp_path):
    # f_s 1 %, sigma_v 0.05, a 4.7 % random-walk load and a 1 % oscillation at the valve:
    # the grid's own profile is lowest at f_s 9.6 % (the stuck valve explains the load);
    # the drifting-load model fits the loop better without stiction (BIC), so score and
    # f_s are its own: 1.00 %
    path = tmp_path / "both.csv"
    write_loop_csv(simulate_loop(random_loop("fopdt", 1.0, 0.05, 3003, scenario="both")), path)
    log = read_loop(path)
    grid = identify(log, IdentConfig(process="fopdt", refine="none", load_check="off"))
    assert grid.f_s > 5.0
    r = identify(log, IdentConfig(process="fopdt", refine="none"))
    assert r.noise_model == "load" and r.bic_noise < 0
    assert abs(r.f_s - 1.0) <= 0.15 and r.f_s_lo <= r.f_s <= r.f_s_hi
    assert r.sticky and r.score == r.score_load


def test_load_model_prefers_a_healthy_valve_where_the_grid_sees_a_stuck_one():
    # a clean FOPDT loop with a 3..5 % random-walk load, sigma_v 0.05: the grid's fit
    # prefers a valve stuck at f_s 7 % (its score there > 6: a false alarm); the
    # load-at-the-valve model of load_score prefers the healthy valve (OP) by far
    import math

    from mdfpyomo.loopid.identify import _Fitter, disturbance_of
    from mdfpyomo.loopid.load_score import LoadProfile

    cfg = IdentConfig()
    df = simulate_loop(random_loop("fopdt", 0.0, 0.05, 102, scenario="load"))
    u, y = df.OP.to_numpy(), df.PV.to_numpy()
    D, omega = disturbance_of(y, cfg)
    fitter = _Fitter(u, y, 10.0, "fopdt", cfg, D)
    sse0, _ = fitter.best(0.0)
    sse7, p7 = fitter.best(6.97)
    assert 100 * math.log(sse0 / sse7) > THRESHOLD
    x7 = fitter.positions(6.97, p7["s0"])
    lp = LoadProfile(y, 10.0, "fopdt", cfg.lags, cfg.delays, omega)
    lp.choose_configs([u, x7])
    assert 100 * math.log(lp.sse(u) / lp.sse(x7)) < -10
