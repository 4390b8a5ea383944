"""The robustness study: its family of controller models, its measures and its table."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from mdfpyomo.loop.metrics import window_robustness
from mdfpyomo.loop.robustness import (VARIANTS, robustness_frame, robustness_specs,
                                      run_robustness, slug, write_robustness)
from mdfpyomo.loop.runner import LoopResult
from mdfpyomo.parameters import DATA_DIR, load_parameters, nominal_path
from mdfpyomo.stiction.settings import load_compensation

FITTED = DATA_DIR / "parameters" / "fitted_pde.toml"


def test_the_family_scales_the_fitted_values_and_names_the_nominal_file():
    base = load_parameters(FITTED)
    specs = robustness_specs(FITTED, load_compensation(), methods=("perfect", "nocomp"))
    assert len(specs) == 2 * len(VARIANTS)
    by = {(s["loop_method"], s["variant"]): s for s in specs}
    assert by["perfect", "tau x2"]["overrides"] == {"tau": pytest.approx(2 * base.dryer.tau)}
    slow = by["nocomp", "joint-slow"]["overrides"]
    assert slow["K_f"] == pytest.approx(0.95 * base.dryer.K_f)
    assert slow["gamma1"] == pytest.approx(1.1 * base.dryer.gamma1)
    assert slow["K_T"] == pytest.approx(1.05 * base.dryer.K_T)
    assert "overrides" not in by["perfect", "fitted"] or by["perfect", "fitted"]["overrides"] == {}
    assert by["perfect", "nominal"]["params"] == str(nominal_path())
    assert len({s["method"] for s in specs}) == len(specs)  # labels unique
    assert len({slug(v) for v in VARIANTS}) == len(VARIANTS)  # folders unique


def _run(e: np.ndarray, events) -> LoopResult:
    t = 5.0 * np.arange(len(e))
    ts = pd.DataFrame({"time_s": t, "X_fR": 10.0, "X_f_true": 10.0 + e})
    return LoopResult(timeseries=ts, events=list(events),
                      metrics={"ISE": float(np.sum(e ** 2) * 5.0), "cpu_nmpc_mean_s": 0.1,
                               "deadline_misses": 0, "solver_failures": 0, "moves_a_c": 1,
                               "moves_a_f": 1})


def test_window_measures_on_a_hand_made_series():
    # 0..295 s at rest, window 300..595 s: a ring of +-0.3 decaying to a 0.05 offset
    e = np.zeros(120)
    e[60:120] = 0.05
    e[84:96] = [0.3, -0.3] * 6            # 420..475 s: inside the last 120 s? (475..595) no
    e[100:104] = [0.2, -0.1, 0.2, -0.1]   # 500..515 s: inside the last 120 s
    w = window_robustness(_run(e, [300.0]).timeseries, [300.0])
    assert list(w["window_start_s"]) == [0.0, 300.0]
    assert w["offset"].iloc[1] == pytest.approx(0.05)             # last 30 s: 570..595
    assert w["ringing"].iloc[1] == pytest.approx(0.3)             # 0.2 - (-0.1)
    assert w["ISE"].iloc[1] == pytest.approx(5.0 * np.sum(e[60:] ** 2))
    assert w["ringing"].iloc[0] == 0.0 and w["offset"].iloc[0] == 0.0


def test_the_table_flags_each_bar_on_hand_made_runs(tmp_path):
    specs = robustness_specs(FITTED, load_compensation(), methods=("perfect",),
                             variants=("fitted", "tau x2", "tau x0.5"))
    e_fit = np.r_[np.zeros(60), np.full(60, 0.02)]
    e_ring = np.r_[np.zeros(60), np.tile([0.4, -0.4], 30)]   # rings by 0.8 points
    e_off = np.r_[np.zeros(60), np.full(60, 0.15)]           # offset of 0.15 points
    results = {(s["method"], 0): _run(e, [300.0]) for s, e in zip(specs, (e_fit, e_ring, e_off))}
    df = robustness_frame(specs, results).set_index("variant")
    assert df.loc["fitted", "robust"] and df.loc["fitted", "ISE_ratio"] == pytest.approx(1.0)
    assert df.loc["tau x2", "max_ringing"] == pytest.approx(0.8) and not df.loc["tau x2", "robust"]
    assert df.loc["tau x0.5", "max_offset"] == pytest.approx(0.15)
    assert not df.loc["tau x0.5", "robust"]
    assert df.loc["tau x2", "ISE_ratio"] == pytest.approx(np.sum(e_ring ** 2) / np.sum(e_fit ** 2))
    write_robustness(df.reset_index(), {"params": str(FITTED), "duration_s": None, "runs": 3,
                                        "ran": 3, "wall_s": 1.0, "workers": 0,
                                        "where": "serial"}, tmp_path)
    md = (tmp_path / "table.md").read_text()
    assert "| tau x2 | " in md and "1 of 3 models meet all three bars." in md
    assert (tmp_path / "figure.png").stat().st_size > 0
    assert pd.read_csv(tmp_path / "table.csv").shape[0] == 3


@pytest.mark.slow
def test_the_study_gives_the_same_table_serially_and_on_dask(tmp_path):
    """Two variants of perfect, 20 s each, in this process and on 2 workers."""
    kw = dict(params=FITTED, compensation=load_compensation(), methods=("perfect",),
              duration=20.0, variants=("fitted", "tau x2"), progress=lambda line: None)
    run_robustness(tmp_path / "serial", workers=0, **kw)
    run_robustness(tmp_path / "dask", workers=2, **kw)
    a = pd.read_csv(tmp_path / "serial" / "table.csv")
    b = pd.read_csv(tmp_path / "dask" / "table.csv")
    cols = ["method", "variant", "ISE", "max_offset", "max_ringing", "moves_a_c"]
    pd.testing.assert_frame_equal(a[cols], b[cols])
