"""Short closed loops of the compensation methods, their CLI, and Table runs serial vs dask."""

import json

import numpy as np
import pandas as pd
import pytest
from pyomo.environ import value as pyo_value

from mdfpyomo.cli import LOOP_METHODS, main
from mdfpyomo.control.links import DeadbandPenalty
from mdfpyomo.control.nmpc import NMPC, NMPCConfig
from mdfpyomo.loop.methods import METHODS
from mdfpyomo.loop.runner import LoopConfig, LoopResult, run_loop
from mdfpyomo.loop.tables import (gap_share, gap_summary, paired_ise, run_table, table_frame,
                                  write_tables)
from mdfpyomo.parameters import load_parameters, nominal_path
from mdfpyomo.stiction.deadband import DeadbandConfig, deadband_L
from mdfpyomo.stiction.settings import load_compensation
from mdfpyomo.stiction.windup import WindupConfig, chi_value, windup_update

P = load_parameters()
F_S = 0.5


def test_cli_methods_are_the_runners():
    assert LOOP_METHODS == tuple(METHODS)


def _run(method, duration=40.0):
    r = run_loop(LoopConfig(method=method, duration=duration, progress=False), P)
    assert r.metrics["solver_failures"] == 0
    return r.timeseries


def test_mpc_windup_loop_sends_chi_and_its_model_tracks_the_flap():
    ts = _run("mpc-windup")
    cfg = WindupConfig()
    for flap in ("a_c", "a_f"):
        u, cmd, pos = (ts[c].to_numpy() for c in (f"u_{flap}", f"{flap}_cmd", f"{flap}_pos"))
        # at rest at the start: u_0 = chi_0, so the first command is the decision
        assert cmd[0] == u[0]
        # replay (20)-(21) from there: the commands are chi to round-off, and
        # chi_0, model (1) of the controller's band, is the plant's flap (its
        # band is the same 0.5 %)
        u0, chi0 = cmd[0], pos[0]
        for k in range(1, len(ts)):
            chi = chi_value(u[k], u0, chi0, F_S, cfg)
            assert cmd[k] == pytest.approx(chi, abs=1e-4)
            u0, chi0 = windup_update(cmd[k], chi0, F_S, cfg)
            assert chi0 == pytest.approx(pos[k], abs=1e-9)


def test_db_penalty_loop_runs_without_a_compensator():
    ts = _run("db-penalty")
    np.testing.assert_array_equal(ts["a_c_cmd"], ts["u_a_c"])
    assert ts["nmpc_ok"].all()


def test_db_penalty_first_move_is_measured_from_the_flap_position():
    """du(0) of (23) = u(0) - a(t0) (footnote to (1)); later moves u(k) - u(k-1)."""
    m = NMPC(P, NMPCConfig(), link=DeadbandPenalty()).m
    t0 = m.time.first()
    # the flap stuck at 20 after a command of 20.4; the NMPC now plans 20.6, 20.7
    m.dryer.a_c[t0].set_value(20.0)
    m.u_prev["a_c"].set_value(20.4)
    m.u["a_c", 0].set_value(20.6)
    m.u["a_c", 1].set_value(20.7)
    db = DeadbandConfig()
    L0, L1 = (pyo_value(m.comp.L["a_c", k]) for k in (0, 1))
    # 0.6 from the flap: it follows, nearly no penalty (0.2 from the command would pay 2 mu)
    assert L0 == pytest.approx(deadband_L(0.6, F_S, db), rel=1e-9)
    assert L0 < 0.02 * db.mu and deadband_L(0.2, F_S, db) == pytest.approx(2 * db.mu, rel=1e-6)
    assert L1 == pytest.approx(deadband_L(0.1, F_S, db), rel=1e-9)
    assert L1 == pytest.approx(2 * db.mu, rel=1e-3)
    with pytest.raises(ValueError, match="origin 'flap'"):
        DeadbandConfig(origin="flap")


def test_cli_ext_windup_loop_sends_18_with_the_set_gain(cli_loop_run):
    """(18) row by row: u_c(k) = u(k) + K (u_c(k-1) - u_a(k-1)), the memory 0 after a move.

    The run is tests/conftest.py's ``mdfpyomo loop --method ext-windup --set K=0.5
    --duration 20``."""
    res, out = cli_loop_run
    assert res.returncode == 0, res.stderr
    ts = pd.read_csv(out / "timeseries.csv")
    assert ts["nmpc_ok"].all()
    for flap in ("a_c", "a_f"):
        u, cmd, pos = (ts[c].to_numpy() for c in (f"u_{flap}", f"{flap}_cmd", f"{flap}_pos"))
        memory = np.where(np.abs(cmd[:-1] - pos[:-1]) <= 1e-9, 0.0, cmd[:-1] - pos[:-1])
        np.testing.assert_allclose(cmd[1:], np.clip(u[1:] + 0.5 * memory, 5, 100), atol=1e-9)
    # the plant starts slightly off the NMPC's resting point: the compensator acts
    assert np.max(np.abs(ts["a_c_cmd"] - ts["u_a_c"])) > 1e-3


@pytest.mark.parametrize("args, words", [
    (["--set", "K=2"], "K = 2 is outside (0, 1]"),
    (["--set", "tau1=x"], "tau1 = 'x' is not a number"),
    (["--set", "Kp=1"], "unknown compensation setting 'Kp'"),
    (["--set", "K"], "expected NAME=VALUE"),
    (["--set", "origin=flap"], "origin = 'flap'; use position or command"),
])
def test_cli_bad_compensation_setting_is_one_line(tmp_path, capsys, args, words):
    for command in (["loop", "--method", "mpc-windup"], ["study", "table1"]):
        assert main([*command, *args, "--out", str(tmp_path / "x")]) == 2
        err = capsys.readouterr().err
        assert words in err and "Traceback" not in err
        assert len(err.strip().splitlines()) == 1
    assert not (tmp_path / "x" / "timeseries.csv").exists()


def _fake_run(ise: float) -> LoopResult:
    # 12 samples whose ISE (sum e^2 * 5 s) is ``ise``: one error sample
    e = np.zeros(12)
    e[3] = np.sqrt(ise / 5.0)
    ts = pd.DataFrame({"time_s": 5.0 * np.arange(12), "X_fR": 60.0, "X_f_true": 60.0 + e,
                       "T_in": 180.0, "a_c_pos": 20.0, "a_f_pos": 30.0})
    return LoopResult(timeseries=ts, metrics={"ISE": ise, "run_wall_s": 10.0}, events=[])


def test_gap_won_back_is_paired_by_seed_and_summarised_on_the_means(tmp_path):
    """perfect/nocomp/db-penalty ISE 10/20/14 (seed 0) and 10/30/25 (seed 1):
    60 % and 25 % of each seed's gap; on the means 10/25/19.5, 36.7 %."""
    assert gap_share(14.0, 10.0, 20.0) == pytest.approx(60.0)
    assert np.isnan(gap_share(14.0, 20.0, 20.0))  # no gap to win
    ise = {("perfect", 0): 10.0, ("nocomp", 0): 20.0, ("db-penalty", 0): 14.0,
           ("perfect", 1): 10.0, ("nocomp", 1): 30.0, ("db-penalty", 1): 25.0}
    results = {k: _fake_run(v) for k, v in ise.items()}
    df = table_frame("table1", results)
    row = df.loc["ISE_gap_won_pct"]
    assert row["db-penalty"] == pytest.approx(42.5)
    assert row["db-penalty_std"] == pytest.approx(np.std([60.0, 25.0], ddof=1))
    assert row["perfect"] == pytest.approx(100.0) and row["nocomp"] == pytest.approx(0.0)
    # the paper's Table I: (553.96 - 372.52) / (553.96 - 399.67)
    assert row["db-penalty_paper"] == pytest.approx(117.6, abs=0.05)
    line = gap_summary(paired_ise(results), ["perfect", "nocomp", "db-penalty"])
    assert "db-penalty 37 % (1 of 2 seeds at >= 50 %)" in line
    summary = {"seeds": 2, "runs": 6, "ran": 6, "duration_s": 60.0, "wall_s": 1.0,
               "workers": 0, "where": "serial"}
    del results[("perfect", 1)].metrics["run_wall_s"]  # a folder from before runs recorded it
    write_tables("table1", results, summary, tmp_path)
    md = (tmp_path / "table.md").read_text()
    assert "| ISE gap won back [%] | 100 ± 0 (100) | 0 ± 0 (0) | 42.5 ± 25 (117.6) |" in md
    assert line in md and (tmp_path / "gap.png").stat().st_size > 5_000
    assert "wall times sum to 50 s (1 run(s) written before runs recorded theirs)." in md
    # without nocomp there is no gap, and no row
    del results[("nocomp", 1)]
    assert "ISE_gap_won_pct" not in table_frame("table1", results).index


@pytest.mark.slow
def test_table_runs_give_the_same_numbers_serial_and_on_a_local_cluster(tmp_path):
    """Two noise seeds of one method, 30 s each: in this process, then on 2 dask workers.

    140-270 s on the shared 2-core machine under load (the cluster's start,
    each worker's imports and NMPC build, and four runs), hence slow.
    """
    comp = load_compensation()
    kw = dict(params=nominal_path(), compensation=comp, seeds=2, duration=30.0,
              methods=("db-penalty",), progress=lambda line: None)
    serial = run_table("table2", tmp_path / "serial", workers=0, **kw)
    parallel = run_table("table2", tmp_path / "dask", workers=2, **kw)
    assert serial["workers"] == 0 and parallel["workers"] == 2
    got = {}
    for where in ("serial", "dask"):
        for seed in (0, 1):
            doc = json.loads((tmp_path / where / "db-penalty" / f"seed{seed}" /
                              "metrics.json").read_text())
            ts = pd.read_csv(tmp_path / where / "db-penalty" / f"seed{seed}" / "timeseries.csv")
            got[where, seed] = (doc["ISE"], doc["moves_a_c"], ts["a_c_cmd"].to_numpy())
    for seed in (0, 1):
        s, d = got["serial", seed], got["dask", seed]
        assert s[0] == d[0] and s[1] == d[1]
        np.testing.assert_array_equal(s[2], d[2])
    # the seed matters (the sensor noise reaches the commands through the MHE)
    assert not np.array_equal(got["serial", 0][2], got["serial", 1][2])
    table = pd.read_csv(tmp_path / "dask" / "table.csv", index_col="metric")
    ises = [got["serial", s][0] for s in (0, 1)]
    assert table.loc["ISE", "db-penalty"] == pytest.approx(np.mean(ises), rel=1e-6)
    assert table.loc["ISE", "db-penalty_std"] == pytest.approx(np.std(ises, ddof=1), rel=1e-5)
    assert table.loc["ISE", "db-penalty_paper"] == 94.4
    md = (tmp_path / "dask" / "table.md").read_text()
    assert "(94.4)" in md and "2 worker(s): dask LocalCluster" in md
    assert (tmp_path / "dask" / "figure.png").stat().st_size > 10_000


@pytest.mark.parametrize("args, words", [
    (["table2", "--seeds", "0"], "--seeds must be at least 1"),
    (["table1", "--workers", "-1"], "--workers must be 0 or more"),
    (["table1", "--duration", "5"], "--duration must be at least 10 s"),
    (["table3"], "invalid choice: 'table3'"),
])
def test_cli_study_bad_options_are_one_line(tmp_path, capsys, args, words):
    assert main(["study", *args, "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err
    assert words in err and len(err.strip().splitlines()) == 1
