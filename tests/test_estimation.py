"""The least-squares fit (mdfpyomo.estimation): identifiability on model logs,
confidence intervals, the non-identifiability warning, hold-out prediction,
gap handling, f_s from positions and the ``mdfpyomo fit`` report.

Real cyipopt solves on 20-30 min logs made by the model itself
(``simulate_model``, the code behind ``mdfpyomo simulate --plant model``)
with parameters away from nominal and seeded measurement noise.
"""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from mdfpyomo.cli import main
from mdfpyomo.estimation.fit import (FitConfig, estimate_stiction, fit_log, initial_guess,
                                     predict_log)
from mdfpyomo.excitation import make_inputs
from mdfpyomo.logs import read_log, write_log
from mdfpyomo.model.simulate import simulate_model
from mdfpyomo.parameters import load_parameters, with_overrides

TRUE_A = {"K_f": 50.0, "K_T": 1.0, "gamma1": 0.2}
TRUE_B = {"K_f": 61.0, "K_T": 0.82, "gamma1": 0.235, "X0": 46.0}


def model_log(true: dict, seed: int, duration: float = 1800.0, excitation: str = "prbs"):
    params = with_overrides(load_parameters(), true)
    inputs = make_inputs(params.operating, duration, excitation, seed)
    return simulate_model(inputs, params, noise=True, seed=seed)


@pytest.fixture(scope="module")
def log_a(tmp_path_factory):
    path = tmp_path_factory.mktemp("logs") / "model_a.csv"
    write_log(model_log(TRUE_A, seed=3), path)
    return path


@pytest.fixture(scope="module")
def fit_a(log_a):
    """log_a fitted on its first 70 % (the rest a hold-out), without its truth columns."""
    df, info = read_log(log_a)
    df = df.drop(columns=["X0_true", "X_true"])   # evaluation-only truth
    return fit_log(df, load_parameters(), FitConfig(holdout=0.3), info)


def check_recovery(result, true):
    tol = {"K_f": 0.02, "K_T": 0.02, "gamma1": 0.05, "X0": 0.02}
    for name, value in true.items():
        est = result.values[name]
        assert abs(est - value) <= tol[name] * value, (name, est, value)
        lo, hi = result.ci95[name]
        assert lo < value < hi, (name, lo, value, hi)
        # intervals that are honest but not vacuous
        assert 0 < result.std[name] < 0.01 * value, (name, result.std[name])


def test_recovers_parameters_with_intervals(fit_a):
    # from 21 of the log's 30 min (the fit the hold-out test predicts with)
    result = fit_a
    check_recovery(result, {**TRUE_A, "X0": 50.0})
    assert "terminated successfully" in result.solver_status
    # residuals at the noise levels: the weights are right
    assert 0.9 < result.sigma_scale < 1.1
    assert result.rmse["X_f"] == pytest.approx(0.05, rel=0.2)
    assert result.rmse["T_in"] == pytest.approx(0.5, rel=0.2)
    corr = pd.DataFrame(result.correlation)
    np.testing.assert_allclose(np.diag(corr), 1.0)
    np.testing.assert_allclose(corr.to_numpy(), corr.to_numpy().T, atol=1e-12)
    assert (np.abs(corr.to_numpy()) <= 1 + 1e-9).all()
    assert result.warnings == ()


# 15-25 s: kept out of the default run (10 min budget); `make test-slow` runs it
@pytest.mark.slow
def test_recovers_other_values_with_unknown_x0():
    # X0 4 points below nominal: estimated by default, so nothing is biased
    df = model_log(TRUE_B, seed=11, duration=1500.0)
    result = fit_log(df, load_parameters(), FitConfig())
    check_recovery(result, TRUE_B)


# 15-25 s: kept out of the default run (10 min budget); `make test-slow` runs it
@pytest.mark.slow
def test_x0_held_at_nominal_when_asked():
    df = model_log(TRUE_A, seed=5, duration=1200.0)
    result = fit_log(df, load_parameters(), FitConfig(x0="nominal"))
    assert "X0" not in result.values and result.fixed["X0"] == 50.0
    check_recovery(result, TRUE_A)


def test_holdout_is_predicted_at_noise_level(fit_a):
    result = fit_a
    assert result.n_fit == 252 and result.n_samples == 360
    assert set(result.holdout_rmse) == {"X_f", "T_in", "T_out", "F_in"}
    # the model is the plant here: the open-loop prediction is as good as the fit
    for o, sigma in (("X_f", 0.05), ("T_in", 0.5), ("T_out", 0.3), ("F_in", 0.3)):
        assert result.holdout_rmse[o] < 1.3 * sigma, (o, result.holdout_rmse[o])
    parts = result.trajectory["part"].value_counts()
    assert parts["fit"] == 252 and parts["holdout"] == 108


def test_constant_inputs_warn_that_tau_is_not_identifiable():
    df = model_log({}, seed=1, duration=600.0, excitation="none")
    result = fit_log(df, load_parameters(), FitConfig(params=("K_f", "K_T", "gamma1", "tau")))
    tau_warnings = [w for w in result.warnings if w.startswith("tau")]
    assert tau_warnings and "not identifiable" in " ".join(tau_warnings)
    # the well-determined ones are still determined and not named
    assert not any(w.startswith(("K_f", "K_T")) for w in result.warnings)


# 15-25 s: kept out of the default run (10 min budget); `make test-slow` runs it
@pytest.mark.slow
def test_filled_outputs_are_not_fitted(tmp_path, log_a):
    df = pd.read_csv(log_a)
    df.loc[100:103, "X_f"] = 99.0    # garbage that must not be fitted...
    df.loc[100:103, "X_f"] = np.nan  # ...because it is a gap
    df = df.drop(index=[200, 201])   # two missing rows
    path = tmp_path / "gappy.csv"
    df.to_csv(path, index=False)
    log, info = read_log(path, fill_gaps=30)
    assert info.n_filled == 6
    result = fit_log(log, load_parameters(), FitConfig(), info)
    assert result.log["n_filled"] == 6
    check_recovery(result, {**TRUE_A, "X0": 50.0})


def test_initial_guess_is_close_for_k_f_and_k_t(log_a):
    df, _ = read_log(log_a)
    guess = initial_guess(df, load_parameters())
    assert guess["K_f"] == pytest.approx(50.0, rel=0.01)
    assert guess["K_T"] == pytest.approx(1.0, rel=0.01)


def test_predict_log_is_the_simulation(log_a):
    params = with_overrides(load_parameters(), TRUE_A)
    inputs = make_inputs(params.operating, 600.0, "prbs", 3)
    sim = simulate_model(inputs, params, noise=False)
    pred = predict_log(sim, params)
    for o in ("X_f", "T_in", "T_out", "F_in"):
        # both are Ipopt solves of the same equations (tol 1e-8): agreement
        # to 100 times that
        np.testing.assert_allclose(pred[f"{o}_pred"], sim[o], rtol=1e-6, atol=1e-6)


def test_stiction_bracket_from_positions():
    rng = np.random.default_rng(2)
    cmd = {f: 50 + np.cumsum(rng.normal(0, 0.6, 400)) for f in ("a_c", "a_f")}
    df = pd.DataFrame({f"{f}_cmd": c for f, c in cmd.items()})
    f_s = 0.5
    for f, c in cmd.items():
        pos = np.empty_like(c)
        pos[0] = c[0]
        for k in range(1, len(c)):   # model (1): move only past the band
            pos[k] = c[k] if abs(c[k] - pos[k - 1]) > f_s else pos[k - 1]
        df[f"{f}_pos"] = pos
    est = estimate_stiction(df)
    for f in ("a_c", "a_f"):
        assert est[f]["lower"] <= f_s < est[f]["upper"]
        assert est[f]["value"] == pytest.approx(f_s, abs=0.05)
        assert est[f]["n_stuck"] > 10 and est[f]["n_moved"] > 10


def test_stiction_not_visible_gives_no_value():
    df = pd.DataFrame({"a_c_cmd": [50.0, 55, 55, 60], "a_c_pos": [50.0, 55, 55, 60],
                       "a_f_cmd": [30.0, 30, 35, 35], "a_f_pos": [30.0, 30, 35, 35]})
    est = estimate_stiction(df)
    assert est["a_c"]["value"] is None and est["a_c"]["upper"] == 5.0


def test_fit_cli_writes_report_figure_and_params(tmp_path, log_a, capsys):
    # the command's files and options: the last 10 min of log_a are enough, both flaps
    # move in them (what the fit recovers from the whole log is
    # test_recovers_parameters_with_intervals')
    df = pd.read_csv(log_a).iloc[240:].reset_index(drop=True)
    df["time_s"] -= df["time_s"].iloc[0]
    short = tmp_path / "short.csv"
    write_log(df, short)
    out = tmp_path / "fit.json"
    png = tmp_path / "fit.png"
    toml = tmp_path / "fitted.toml"
    rc = main(["fit", str(short), "--params", "K_f", "K_T", "gamma1", "--holdout", "0.25",
               "--fix", "tau=35", "--out", str(out), "--plot", str(png),
               "--out-params", str(toml)])
    printed = capsys.readouterr().out
    assert rc == 0
    assert "K_f" in printed and "RMSE holdout" in printed
    rep = json.loads(out.read_text())
    for key in ("parameters", "correlation", "rmse", "holdout_rmse", "n_samples",
                "wall_time_s", "solver_status"):
        assert key in rep
    assert set(rep["parameters"]) == {"K_f", "K_T", "gamma1", "X0"}
    for name, p in rep["parameters"].items():
        assert p["ci95"][0] < p["value"] < p["ci95"][1] and p["std"] > 0
    assert rep["n_samples"] == 120 and rep["fixed"]["tau"] == 35.0
    assert set(rep["holdout_rmse"]) == {"X_f", "T_in", "T_out", "F_in"}
    assert rep["weights"]["X_f"] == pytest.approx(1 / 0.05 ** 2)
    assert png.stat().st_size > 10_000
    loaded = load_parameters(toml)
    assert loaded.dryer.K_f == pytest.approx(rep["parameters"]["K_f"]["value"])
    assert loaded.operating.X0 == pytest.approx(rep["parameters"]["X0"]["value"])
    # a value held by --fix is part of the model the fit made: written too
    assert loaded.dryer.tau == 35.0 != load_parameters().dryer.tau
    assert loaded.dryer.U == load_parameters().dryer.U


def test_fit_model_units_are_consistent(log_a):
    from pyomo.util.check_units import assert_units_consistent

    from mdfpyomo.estimation.fit import build_fit_model

    df, _ = read_log(log_a)
    m = build_fit_model(df.iloc[:40], load_parameters(), FitConfig(params=("K_f", "X0"),
                                                                    x0_segment=60.0), 30)
    # the components the fit adds (pyomo.dae's own discretisation equations
    # carry no time units, so the whole model is not checked here)
    for comp in (m.obj, m.residual, m.X_hist_eqn, m.X0_seg_eqn):
        assert_units_consistent(comp)
    assert len(m.x0_segments) == 3


@pytest.mark.slow
@pytest.mark.parametrize("name", ["pde_steps_seed3", "pde_prbs_stepscenario_seed4"])
def test_pde_plant_log_fits_and_predicts(name):
    from mdfpyomo.parameters import DATA_DIR

    path = DATA_DIR / "logs" / f"{name}.csv"
    if not path.exists():
        pytest.skip(f"{path} not generated")
    df, info = read_log(path)
    truth = [c for c in df.columns if c.endswith("_true") or c in ("d_f", "T_t_mean", "X_fR")]
    result = fit_log(df.drop(columns=truth), load_parameters(), FitConfig(holdout=0.25), info)
    assert "terminated successfully" in result.solver_status
    # plant-model mismatch: well above the noise, but usable (docs/estimation.md)
    assert result.holdout_rmse["X_f"] < 1.0
    assert result.holdout_rmse["T_out"] < 3.0
    assert result.wall_time_s < 120
