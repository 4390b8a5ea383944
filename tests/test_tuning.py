"""Wear measures in the runs and tables, and `study tuning`: its points, its front, its files."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from mdfpyomo.cli import main
from mdfpyomo.loop.metrics import WEAR_KEYS, loop_metrics
from mdfpyomo.loop.outputs import read_run
from mdfpyomo.loop.pareto import front, non_dominated
from mdfpyomo.loop.robustness import VARIANTS
from mdfpyomo.loop.runner import LoopResult
from mdfpyomo.loop.tables import table_frame, write_tables
from mdfpyomo.loop.tuning import (
    Dim,
    lhs_points,
    parse_space,
    points_frame,
    run_tuning,
    tuning_specs,
)
from mdfpyomo.parameters import DATA_DIR, load_parameters, nominal_path
from mdfpyomo.stiction.settings import load_compensation

FITTED = DATA_DIR / "parameters" / "fitted_pde.toml"


def _series(a_c, a_f, e=None):
    n = len(a_c)
    e = np.zeros(n) if e is None else np.asarray(e)
    return pd.DataFrame({"time_s": 5.0 * np.arange(n), "X_fR": 60.0, "X_f_true": 60.0 + e,
                         "T_in": 180.0, "a_c_pos": a_c, "a_f_pos": a_f, "nmpc_wall_s": 0.1,
                         "mhe_wall_s": 0.1, "nmpc_ok": True, "mhe_ok": True})


def test_wear_beside_the_moves_on_a_hand_made_run(tmp_path):
    # a_c: +2, +1, -2, 0, +3: travel 8, moves 4, reversals 2 (+ to -, - to +)
    # a_f: one move of -0.5: travel 0.5, no reversal
    ts = _series([10.0, 12.0, 13.0, 11.0, 11.0, 14.0], [20.0, 20.0, 19.5, 19.5, 19.5, 19.5])
    m = loop_metrics(ts, [], 4.0)
    assert (m["moves_a_c"], m["travel_a_c"], m["reversals_a_c"]) == (4, 8.0, 2)
    assert (m["moves_a_f"], m["travel_a_f"], m["reversals_a_f"]) == (1, 0.5, 0)
    df = table_frame("table1", {("mpc-windup", 0): LoopResult(ts, m, [])})
    assert df.loc["travel_a_c", "mpc-windup"] == 8.0 and df.loc["reversals_a_c", "mpc-windup"] == 2
    # a result without the wear keys (made before they existed) gets them from its series
    old = {k: v for k, v in m.items() if k not in WEAR_KEYS}
    df = table_frame("table2", {("db-penalty", 0): LoopResult(ts, old, []),
                                ("db-penalty", 1): LoopResult(ts, m, [])})
    assert df.loc["travel_a_c", "db-penalty"] == 8.0 and df.loc["moves_a_c", "db-penalty"] == 4
    write_tables("table2", {("db-penalty", 0): LoopResult(ts, m, [])},
                 {"seeds": 1, "runs": 1, "ran": 1, "duration_s": 30.0, "wall_s": 1.0,
                  "workers": 0, "where": "serial"}, tmp_path)
    md = (tmp_path / "table.md").read_text()
    assert "| a_c travel [%] | 8 |" in md and "| a_f reversals | 0 |" in md


def test_the_loops_metrics_json_has_the_wear_of_its_flaps(cli_loop_run, tmp_path):
    """The session's `mdfpyomo loop` run: travel and reversals as the positions give them
    (its flaps stay stuck in 20 s: the hand-made run above has the moves); a metrics.json
    without them (an older run) is read back with them."""
    res, out = cli_loop_run
    assert res.returncode == 0, res.stderr
    doc = json.loads((out / "metrics.json").read_text())
    ts = pd.read_csv(out / "timeseries.csv")
    for flap in ("a_c", "a_f"):
        d = np.diff(ts[f"{flap}_pos"].to_numpy())
        assert doc[f"travel_{flap}"] == pytest.approx(np.abs(d).sum(), abs=1e-12)
        s = np.sign(d[np.abs(d) > 1e-9])
        assert doc[f"reversals_{flap}"] == int(np.sum(s[1:] != s[:-1]))
    for k in WEAR_KEYS:
        del doc[k]
    (tmp_path / "metrics.json").write_text(json.dumps(doc))
    ts.to_csv(tmp_path / "timeseries.csv", index=False)
    back = read_run(tmp_path).metrics
    assert back["travel_a_c"] == pytest.approx(np.abs(np.diff(ts["a_c_pos"])).sum())


def test_the_front_of_a_hand_made_table():
    # (ISE, travel, reversals): b dominates d (better in all); c and e tie on ISE; f has a NaN
    t = pd.DataFrame({"name": list("abcdef"),
                      "ISE": [1.0, 2.0, 3.0, 2.5, 3.0, 0.5],
                      "travel": [5.0, 3.0, 1.0, 3.5, 1.0, np.nan],
                      "reversals": [4.0, 4.0, 2.0, 5.0, 2.0, 0.0]})
    mask = non_dominated(t[["ISE", "travel", "reversals"]])
    assert list(t["name"][mask]) == ["a", "b", "c", "e"]  # equal points both stay
    assert list(front(t, ("ISE", "travel", "reversals"))["name"]) == ["a", "b", "c", "e"]
    # on two objectives a point with worse reversals but less travel survives
    five = t.iloc[:5]
    assert list(five["name"][non_dominated(five[["ISE", "travel"]])]) == ["a", "b", "c", "e"]
    with pytest.raises(ValueError, match="points x objectives"):
        non_dominated([1.0, 2.0])


def test_the_latin_hypercube_is_reproducible_stratified_and_in_range():
    a = lhs_points("db-penalty", 6, lhs_seed=3)
    assert a == lhs_points("db-penalty", 6, lhs_seed=3)
    assert a != lhs_points("db-penalty", 6, lhs_seed=4)
    mu = np.log([p["mu"] for p in a])
    lo, hi = np.log(0.005), np.log(0.2)
    assert np.all((mu >= lo) & (mu <= hi))
    # one point in each sixth of the (log) range: the hypercube's strata
    assert sorted(np.floor(6 * (mu - lo) / (hi - lo)).astype(int)) == list(range(6))
    fixed = lhs_points("mpc-windup", 4, space=parse_space(["w_u=0.5", "K=0.8:1"]))
    assert {p["w_u"] for p in fixed} == {0.5} and all(0.8 <= p["K"] <= 1.0 for p in fixed)
    assert parse_space(["mu=0.01:0.1:log"])["mu"] == Dim(0.01, 0.1, log=True)
    for bad in ("mu", "mu=a:b", "mu=0.1:0.01", "mu=0:1:log", "mu=1:2:lin"):
        with pytest.raises(ValueError, match="--space"):
            parse_space([bad])


def test_the_specs_anchor_at_the_defaults_and_vary_the_model_and_seed():
    comp = load_compensation()
    specs = tuning_specs(("mpc-windup", "db-penalty"), 2, FITTED, comp, seeds=2,
                         variants=("fitted", "tau x1.5", "nominal"), duration=60.0)
    assert len(specs) == 2 * 3 * 3 * 2
    assert len({(s["method"], s["seed"]) for s in specs}) == len(specs)  # run keys unique
    d = [s for s in specs if s["point"] == "default" and s["loop_method"] == "mpc-windup"]
    assert d[0]["settings"] == {"K": comp.windup.K, "w_u": 0.5} and d[0]["nmpc"] == {"w_u": 0.5}
    p = next(s for s in specs if s["point"] == "p01" and s["loop_method"] == "db-penalty")
    assert p["compensation"]["deadband"]["mu"] == p["settings"]["mu"]
    assert p["compensation"]["windup"] == d[0]["compensation"]["windup"]
    slow = next(s for s in specs if s["variant"] == "tau x1.5")
    tau = load_parameters(FITTED).get("tau")
    assert slow["overrides"] == {"tau": pytest.approx(VARIANTS["tau x1.5"]["tau"] * tau)}
    assert next(s for s in specs if s["variant"] == "nominal")["params"] == str(nominal_path())


def test_points_are_paired_means_and_the_suggestion_keeps_the_ise():
    """Two contexts per point; p01 less wear at +0.5 % ISE (suggested), p02 less wear at
    +5 % ISE (on the front, not suggested), p03 another w_u (not settable)."""
    rows = []
    for point, w_u, ise, travel, rev in (
            ("default", 0.5, 100.0, 10.0, 10), ("p01", 0.5, 100.5, 6.0, 6),
            ("p02", 0.5, 105.0, 2.0, 2), ("p03", 0.3, 99.0, 1.0, 1), ("p04", 0.5, 101.0, 8.0, 9)):
        for ctx, f in ((0, 0.9), (1, 1.1)):
            rows.append({"method": "mpc-windup", "point": point, "K": 1.0, "mu": np.nan,
                         "tau1": np.nan, "tau2": np.nan, "w_u": w_u, "seed": ctx,
                         "variant": "fitted", "ISE": ise * f, "travel": travel * f,
                         "reversals": rev * f, "moves": 2 * rev, "cpu_nmpc_mean_s": 0.1,
                         "solver_failures": 0})
    p = points_frame(pd.DataFrame(rows), ise_tol_pct=1.0).set_index("point")
    assert p.loc["p01", "ISE"] == pytest.approx(100.5) and p.loc["p01", "runs"] == 2
    assert p.loc["p01", "travel_vs_default_pct"] == pytest.approx(-40.0)
    # p03 (99, 1, 1) beats every other point on all three objectives
    assert list(p.index[p["on_front"]]) == ["p03"]
    p = points_frame(pd.DataFrame([r for r in rows if r["point"] != "p03"])).set_index("point")
    assert list(p.index[p["on_front"]]) == ["default", "p01", "p02"]
    assert list(p.index[p["suggested"]]) == ["p01"]
    # another model on which p01 costs 6 % ISE (> 5 %): the default stays the suggestion
    other = [{**r, "variant": "tau x1.5", "ISE": r["ISE"] * (1.06 if r["point"] == "p01" else 1)}
             for r in rows if r["point"] != "p03"]
    p = points_frame(pd.DataFrame([r for r in rows if r["point"] != "p03"] + other))
    p = p.set_index("point")
    assert p.loc["p01", "ISE@tau x1.5"] == pytest.approx(1.06 * 100.5)
    assert p.loc["p01", "ISE@fitted"] == pytest.approx(100.5)
    assert list(p.index[p["suggested"]]) == ["default"]


def _finished(folder, spec, ise, a_c):
    """A finished run's folder as write_run leaves it (metrics.json last), made by hand."""
    from mdfpyomo.loop.outputs import METRIC_KEYS

    folder.mkdir(parents=True)
    ts = _series(a_c, [20.0] * len(a_c))
    ts.to_csv(folder / "timeseries.csv", index=False)
    # no wear keys: read back from the series, as a run written before they existed
    doc = {**{k: 0 for k in METRIC_KEYS}, "ISE": ise, "cpu_nmpc_mean_s": 0.1,
           "moves_a_c": int(np.sum(np.diff(a_c) != 0)), "extra": {}, "events_s": [],
           "faults": {}, "run": json.loads(json.dumps(spec))}
    (folder / "metrics.json").write_text(json.dumps(doc))


def test_study_tuning_reads_back_finished_runs_and_writes_the_front(tmp_path):
    """Every run finished already (hand-made folders): the study runs nothing, and its
    files are the runs' numbers, their means per point and the front of those."""
    from mdfpyomo.loop.tuning import run_folder

    comp = load_compensation()
    kw = dict(params=FITTED, compensation=comp, methods=("mpc-windup",), n_points=2, seeds=2,
              variants=("fitted",), duration=60.0)
    specs = tuning_specs(kw["methods"], kw["n_points"], FITTED, comp, kw["seeds"],
                         kw["variants"], kw["duration"])
    # default: ISE 100, a_c travel 3 with 2 reversals; p01: ISE 101, travel 2, no reversal;
    # p02: ISE 102, travel 3, 2 reversals (dominated by the default); seed 1 adds 1 to ISE
    hunt, step = [10.0, 11.0, 10.0, 11.0, 11.0], [10.0, 12.0, 12.0, 12.0, 12.0]
    made = {"default": (100.0, hunt), "p01": (101.0, step), "p02": (102.0, hunt)}
    for sp in specs:
        ise, a_c = made[sp["point"]]
        _finished(run_folder(tmp_path, sp), sp, ise + sp["seed"], a_c)
    lines = []
    s = run_tuning(tmp_path, workers=0, progress=lines.append, **kw)
    assert s["ran"] == 0 and sum("holds this run" in line for line in lines) == 6
    runs = pd.read_csv(tmp_path / "pareto.csv")
    assert len(runs) == 6 and list(runs["seed"][:2]) == [0, 1]
    assert list(runs["travel"][:2]) == [3.0, 3.0] and list(runs["reversals"][:2]) == [2, 2]
    pts = pd.read_csv(tmp_path / "points.csv").set_index("point")
    assert pts.loc["default", "ISE"] == pytest.approx(100.5)  # the mean over both seeds
    assert pts.loc["p01", "ISE_vs_default_pct"] == pytest.approx(100 * (101.5 / 100.5 - 1))
    assert list(pts.index[pts["on_front"]]) == ["default", "p01"]
    assert list(pd.read_csv(tmp_path / "front.csv")["point"]) == ["default", "p01"]
    assert (tmp_path / "front_mpc-windup.png").stat().st_size > 5_000
    md = (tmp_path / "tuning.md").read_text()
    assert "## mpc-windup" in md and "| p02 |" in md


@pytest.mark.parametrize("args, words", [
    (["--methods", "nocomp"], "no tuning space for 'nocomp'"),
    (["--space", "K=2:1"], "--space K=2:1"),
    (["--space", "Kp=1"], "unknown setting 'Kp'"),
    (["--variants", "tau x3"], "unknown variant 'tau x3'"),
])
def test_study_tuning_bad_options_are_one_line(tmp_path, capsys, args, words):
    assert main(["study", "tuning", *args, "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err
    assert words in err and len(err.strip().splitlines()) == 1


@pytest.mark.slow
def test_study_tuning_is_the_same_serially_and_on_dask(tmp_path, capsys):
    """The default and one point of mpc-windup, 2 seeds, 20 s: `study tuning` in this
    process (and again: every run read back), then run_tuning on 2 dask workers."""
    out = tmp_path / "serial"
    argv = ["study", "tuning", "--methods", "mpc-windup", "--points", "1", "--seeds", "2",
            "--variants", "fitted", "--duration", "20", "--workers", "0", "--out", str(out)]
    assert main(argv) == 0
    lines = capsys.readouterr().out.splitlines()
    assert sum(line.startswith("[") and "/4] mpc-windup/" in line for line in lines) == 4
    a = pd.read_csv(out / "pareto.csv")
    for r in a.itertuples():
        doc = json.loads((out / "runs" / "mpc-windup" / r.point / "fitted" / f"seed{r.seed}" /
                          "metrics.json").read_text())
        assert r.ISE == pytest.approx(doc["ISE"], rel=1e-5)
        assert r.travel == pytest.approx(doc["travel_a_c"] + doc["travel_a_f"], abs=1e-6)
        assert doc["run"]["nmpc"] == {"w_u": r.w_u}
    assert main(argv) == 0
    assert capsys.readouterr().out.count("holds this run") == 4
    kw = dict(params=FITTED, compensation=load_compensation(), methods=("mpc-windup",),
              n_points=1, seeds=2, variants=("fitted",), duration=20.0,
              progress=lambda line: None)
    s = run_tuning(tmp_path / "dask", workers=2, **kw)
    assert s["workers"] == 2 and s["ran"] == 4
    b = pd.read_csv(tmp_path / "dask" / "pareto.csv")
    cols = [c for c in a.columns if c != "cpu_nmpc_mean_s"]  # timings differ
    pd.testing.assert_frame_equal(a[cols], b[cols])
