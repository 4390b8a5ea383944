"""Intervals that hold under autocorrelated residuals (mdfpyomo.estimation.hac,
diagnostics, bootstrap) and piecewise X0.

The HAC covariance against closed forms (the mean of an AR(1) series, OLS
under white noise); real cyipopt
fits of short model logs (``simulate_model``) for the warnings, piecewise X0
and the bootstrap's reproducibility by seed.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from mdfpyomo.cli import main
from mdfpyomo.estimation import hac
from mdfpyomo.estimation.bootstrap import block_weights
from mdfpyomo.estimation.fit import BootstrapConfig, FitConfig, fit_log
from mdfpyomo.excitation import make_inputs
from mdfpyomo.logs import write_log
from mdfpyomo.model.simulate import simulate_model
from mdfpyomo.parameters import load_parameters, with_overrides

TRUE = {"K_f": 52.0, "K_T": 0.95, "gamma1": 0.21}


def ar1(n: int, phi: float, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    u = rng.normal(size=n)
    e = np.empty(n)
    e[0] = u[0] / np.sqrt(1 - phi ** 2)   # stationary start
    for k in range(1, n):
        e[k] = phi * e[k - 1] + u[k]
    return e


@pytest.mark.parametrize("phi", [0.5, 0.8])
def test_hac_variance_of_ar1_mean_is_the_closed_form(phi):
    # the mean as least squares: r_k = e_k - mu, J_k = -1, A = n; the
    # asymptotic variance of the mean is sigma_e^2 / n (1 + phi) / (1 - phi)
    n = 40_000
    ratios = []
    for seed in range(4):
        e = ar1(n, phi, seed)
        r = e - e.mean()
        C, L = hac.sandwich(np.array([[float(n)]]), -r[:, None])
        closed = (1.0 / (1 - phi ** 2)) / n * (1 + phi) / (1 - phi)
        ratios.append(C[0, 0] / closed)
        assert L > 5   # the bandwidth follows the correlation
    assert np.mean(ratios) == pytest.approx(1.0, abs=0.10), ratios
    # white-noise sum alone (bandwidth 0) is off by the factor (1 + phi) / (1 - phi)
    C0, _ = hac.sandwich(np.array([[float(n)]]), -r[:, None], bandwidth=0)
    assert C0[0, 0] / closed == pytest.approx((1 - phi) / (1 + phi), rel=0.1)


@pytest.mark.parametrize("phi", [0.0, 0.5, 0.9])
def test_integrated_time_of_ar1(phi):
    taus = [hac.integrated_time(ar1(30_000, phi, s)) for s in range(3)]
    assert np.mean(taus) == pytest.approx((1 + phi) / (1 - phi), rel=0.1)


def test_hac_is_ols_covariance_under_white_noise():
    rng = np.random.default_rng(7)
    n, sigma = 20_000, 0.7
    X = np.column_stack([np.ones(n), rng.normal(size=n), rng.uniform(-1, 1, n)])
    r = sigma * rng.normal(size=n)
    # scores of the least squares Phi = sum r_k^2 with r = y - X b: g_k = -x_k r_k
    C, L = hac.sandwich(X.T @ X, -X * r[:, None])
    ols = sigma ** 2 * np.linalg.inv(X.T @ X)
    assert np.diag(C) / np.diag(ols) == pytest.approx(np.ones(3), rel=0.08)
    assert L <= 10


def test_fixed_b_critical_value():
    assert hac.fixed_b_critical(0.0) == pytest.approx(1.96, abs=1e-3)
    # Kiefer-Vogelsang-Bunzel (2000), b = 1: 4.77 (97.5 % quantile)
    assert hac.fixed_b_critical(1.0) == pytest.approx(4.77, abs=0.05)


def test_block_weights_are_reproducible_and_keep_blocks():
    w1 = block_weights(1000, 50, np.random.default_rng([4, 0]))
    w2 = block_weights(1000, 50, np.random.default_rng([4, 0]))
    w3 = block_weights(1000, 50, np.random.default_rng([4, 1]))
    assert w1.sum() == 1000 and (w1 == w2).all() and not (w1 == w3).all()
    # drawn rows come in runs: far fewer changes than independent draws would make
    assert np.count_nonzero(np.diff(w1)) < 120


def model_log(true, seed, duration, x0_step=None):
    params = with_overrides(load_parameters(), true)
    inputs = make_inputs(params.operating, duration, "prbs", seed)
    if x0_step is not None:
        t, dx = x0_step
        inputs.loc[inputs["time_s"] >= t, "X0"] = inputs["X0"] + dx
    log = simulate_model(inputs, params, noise=True, seed=seed)
    return log.drop(columns=[c for c in ("X0_true", "X_true") if c in log])


@pytest.fixture(scope="module")
def step_log():
    """20 min model log whose X0 steps by +3 points at 600 s."""
    return model_log(TRUE, 11, 1200.0, x0_step=(600.0, 3.0))


@pytest.fixture(scope="module")
def broken_fit(step_log):
    """The step log fitted with its X0 step at 600 s (HAC intervals)."""
    return fit_log(step_log, load_parameters(), FitConfig(intervals="hac", x0_breaks=(600.0,)))


def test_x0_step_warns_and_breaks_cure_it(step_log, broken_fit):
    one = fit_log(step_log, load_parameters(), FitConfig(intervals="hac"))
    step = [w for w in one.warnings if "X0 step" in w]
    assert len(step) == 1 and "--x0-breaks" in step[0], one.warnings
    found = one.diagnostics["x0_step"]
    assert abs(found["time_s"] - 600) <= 30 and found["step"] == pytest.approx(3.0, abs=0.5)
    assert any("model error dominates" in w for w in one.warnings)

    two = broken_fit
    assert two.warnings == (), two.warnings
    assert two.diagnostics["x0_step"]["lm"] < 13
    segs = two.x0_segments
    assert [s["start_s"] for s in segs] == [0.0, 600.0]
    for seg, truth in zip(segs, (50.0, 53.0)):
        assert seg["ci95"][0] < truth < seg["ci95"][1], (seg, truth)
    for name, value in TRUE.items():
        lo, hi = two.ci95[name]
        assert lo < value < hi, (name, lo, value, hi)


def test_no_warning_and_hac_near_hessian_on_a_model_log(broken_fit):
    # the model is the log's (its X0 step included): white residuals, HAC near Hessian
    r = broken_fit
    assert r.warnings == ()
    assert r.intervals["method"] == "hac" and r.diagnostics["x0_step"]["lm"] < 13
    assert {"K_f", "K_T", "gamma1"} <= set(r.intervals["std_hac"])
    for name in r.intervals["std_hac"]:
        ratio = r.intervals["std_hac"][name] / r.intervals["std_hessian"][name]
        assert 0.7 < ratio < 1.3, (name, ratio)
    d = r.diagnostics["outputs"]["X_f"]
    assert 0.8 < d["ratio"] < 1.2 and abs(d["lag1"]) < 0.2


# 17-24 s of CPU (a fit and three bootstraps of two refits each): slow; by default the
# draws' reproducibility by seed is test_block_weights_are_reproducible_and_keep_blocks
@pytest.mark.slow
def test_bootstrap_is_reproducible_by_seed():
    from mdfpyomo.estimation.bootstrap import run_bootstrap
    from mdfpyomo.estimation.fit import initial_guess

    df = model_log(TRUE, 13, 600.0)
    cfg = FitConfig(intervals="bootstrap",
                    bootstrap=BootstrapConfig(n_boot=2, block_s=60.0, seed=5, workers=0))
    r = fit_log(df, load_parameters(), cfg)
    boot = r.intervals["bootstrap"]
    assert boot["n_converged"] == 2 and boot["block_s"] == 60.0
    assert r.intervals["method"] == "bootstrap" and r.std == r.intervals["std_bootstrap"]
    # the same draws again, straight from the estimate: the same replicates
    est = {**r.values, **{k: v for k, v in r.nuisance.items() if k != "X0_segments_s"}}
    cfg_full = FitConfig(params=("K_f", "K_T", "gamma1", "X0"), intervals="bootstrap",
                         bootstrap=cfg.bootstrap)
    p0 = with_overrides(load_parameters(), initial_guess(df, load_parameters()))
    again = run_bootstrap(df, p0, cfg_full, len(df), None, est, block_s=60.0)
    for name in ("K_f", "gamma1", "X0"):
        assert again.summary()["replicates"][name] == pytest.approx(
            boot["replicates"][name], rel=1e-7, abs=1e-9)
    other = run_bootstrap(df, p0, FitConfig(params=cfg_full.params, bootstrap=BootstrapConfig(
        n_boot=2, block_s=60.0, seed=6, workers=0)), len(df), None, est, block_s=60.0)
    assert other.summary()["replicates"]["K_f"] != pytest.approx(boot["replicates"]["K_f"],
                                                                rel=1e-7)


@pytest.mark.slow
def test_bootstrap_on_a_local_cluster_matches_in_process():
    df = model_log(TRUE, 13, 600.0)
    runs = []
    for workers in (0, 2):
        cfg = FitConfig(intervals="bootstrap",
                        bootstrap=BootstrapConfig(n_boot=4, block_s=60.0, seed=5, workers=workers))
        runs.append(fit_log(df, load_parameters(), cfg).intervals["bootstrap"])
    assert runs[1]["where"] == "dask LocalCluster" and runs[1]["workers"] == 2
    assert runs[1]["replicates"]["K_f"] == pytest.approx(runs[0]["replicates"]["K_f"], rel=1e-7)


def test_fit_cli_breaks_and_method_in_report(tmp_path, step_log, capsys):
    # the command's options and report on 10 min of the step log, its step 300 s in
    # (the fit itself: broken_fit)
    log = tmp_path / "step.csv"
    short = step_log.iloc[60:180].reset_index(drop=True)
    short["time_s"] -= short["time_s"].iloc[0]
    write_log(short, log)
    out = tmp_path / "fit.json"
    rc = main(["fit", str(log), "--x0-breaks", "300", "--intervals", "hac",
               "--out", str(out)])
    printed = capsys.readouterr().out
    assert rc == 0 and "intervals: hac" in printed and "300..595 s" in printed, printed
    rep = json.loads(out.read_text())
    assert rep["intervals"]["method"] == "hac" and rep["intervals"]["hac_bandwidth"] >= 0
    assert len(rep["x0_segments"]) == 2 and "X0" not in rep["parameters"]
    assert set(rep["diagnostics"]["outputs"]["X_f"]) >= {"ratio", "lag1", "tau_int", "n_eff"}
    # a break outside the fitted part is a one-line error naming the option
    rc = main(["fit", str(log), "--x0-breaks", "5000", "--out", str(out)])
    err = capsys.readouterr().err
    assert rc == 2 and "--x0-breaks 5000" in err and len(err.strip().splitlines()) == 1


def test_cli_interval_choices_match_the_fit():
    from mdfpyomo.estimation import cli, fit

    assert cli.INTERVALS == fit.INTERVAL_METHODS
    assert cli.DEFAULT_INTERVALS == FitConfig().intervals


def test_x0_segment_options_are_checked():
    from mdfpyomo.estimation.fit import x0_segment_bounds
    from mdfpyomo.parameters import ParameterError

    assert x0_segment_bounds(FitConfig(x0_segments=3), 900.0) == [(0.0, 300.0), (300.0, 600.0),
                                                                   (600.0, 900.0)]
    assert x0_segment_bounds(FitConfig(x0_breaks=(100.0,)), 900.0) == [(0.0, 100.0),
                                                                        (100.0, 900.0)]
    with pytest.raises(ParameterError, match="both set the X0 segments"):
        FitConfig(x0_segments=2, x0_breaks=(100.0,))
    with pytest.raises(ParameterError, match="increasing"):
        FitConfig(x0_breaks=(300.0, 200.0))
    with pytest.raises(ParameterError, match="not inside the fitted part"):
        x0_segment_bounds(FitConfig(x0_breaks=(1000.0,)), 900.0)
