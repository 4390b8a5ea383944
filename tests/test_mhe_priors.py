"""The MHE's parameter priors from the fit report, its window Hessian and the estimate checks."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from mdfpyomo.estimation.estimate_checks import check_timeseries, main, window_ends
from mdfpyomo.estimation.identifiability import theta_information, window_hessian
from mdfpyomo.estimation.mhe import MHE, MHEConfig
from mdfpyomo.estimation.priors import (DEFAULT_FIT_REPORT, Bounds, parameter_priors,
                                        prior_bounds, read_fit_priors)
from mdfpyomo.model.steady_state import solve_steady_state, steady_values
from mdfpyomo.parameters import (DEFAULT_CONTROLLER_PARAMS, ParameterError, load_parameters,
                                 with_overrides)

INPUTS = {"a_c": 13.2, "a_f": 12.0, "q_f": 23.0, "T_amb": 20.0, "W_amb": 0.008, "T_hot": 330.0}


def test_the_shipped_fit_report_is_the_fit_of_the_shipped_parameters():
    fit = read_fit_priors(DEFAULT_FIT_REPORT)
    p = load_parameters(DEFAULT_CONTROLLER_PARAMS)
    for n in ("K_f", "K_T", "gamma1", "tau"):
        assert fit[n].value == pytest.approx(getattr(p.dryer, n), rel=1e-9)
        assert 0 < fit[n].std < 0.2 * abs(fit[n].value)
    # the HAC interval (the report's method), wider than the reduced Hessian's
    doc = json.loads(DEFAULT_FIT_REPORT.read_text())
    assert doc["intervals"]["method"] == "hac"
    assert fit["tau"].std > doc["intervals"]["std_hessian"]["tau"]


def test_bounds_are_the_prior_interval_inside_the_ratio():
    assert prior_bounds(20.0, 2.0, 5.0, 2.0) == Bounds(10.0, 30.0)
    assert prior_bounds(20.0, 5.0, 5.0, 2.0) == Bounds(10.0, 40.0)   # the ratio cuts
    p = load_parameters(DEFAULT_CONTROLLER_PARAMS)
    priors, bounds = parameter_priors(p, ("gamma1", "tau", "U"), DEFAULT_FIT_REPORT,
                                      2.0, 5.0, 2.0)
    assert set(priors) == {"gamma1", "tau"}                           # U: not in the fit
    assert priors["tau"][1] == pytest.approx(2.0 * read_fit_priors(DEFAULT_FIT_REPORT)["tau"].std)
    assert bounds["tau"].lower < p.dryer.tau < bounds["tau"].upper
    assert parameter_priors(p, ("tau",), None, 1.0, 5.0, 2.0) == ({}, {})
    # an override keeps the report (it still shares X0, K_f, ...) and moves the centre
    p2 = with_overrides(p, {"tau": 2 * p.dryer.tau})
    assert parameter_priors(p2, ("tau",), DEFAULT_FIT_REPORT, 2.0, 10.0, 2.0)[0]["tau"][0] \
        == pytest.approx(2 * p.dryer.tau)
    # another model (the hand-picked nominal file) shares no value: no priors
    assert parameter_priors(load_parameters(), ("tau",), DEFAULT_FIT_REPORT, 2.0, 10.0,
                            2.0) == ({}, {})


def test_a_bad_fit_report_is_one_line_naming_the_file(tmp_path):
    bad = tmp_path / "fit.json"
    bad.write_text("{not json")
    with pytest.raises(ParameterError, match="fit.json: not a fit report"):
        read_fit_priors(bad)
    bad.write_text(json.dumps({"parameters": {"tau": {"std": 1.0}}}))
    with pytest.raises(ParameterError, match="parameters.tau has no 'value'"):
        read_fit_priors(bad)
    with pytest.raises(ParameterError, match="no such fit report"):
        read_fit_priors(tmp_path / "missing.json")


#: a fast random walk of tau, so that 20 executions show where it goes
WALK = (("gamma1", 0.001), ("K_f", 0.2), ("K_T", 0.003), ("tau", 2.0))


def _run_mhe(cfg: MHEConfig, n: int = 20, seed: int = 3):
    """The MHE on seeded model data at rest, X_f with a fast +-0.3 point error the model lacks."""
    p = load_parameters(DEFAULT_CONTROLLER_PARAMS)
    ss = steady_values(solve_steady_state(p, inputs={**INPUTS, "X0": p.operating.X0}).ss)
    rng = np.random.default_rng(seed)
    mhe = MHE(p, cfg)
    y0 = {o: float(ss[o]) for o in ("X_f", "T_in", "F_in", "T_out")}
    mhe.start(y0, INPUTS)
    for k in range(n):
        y = dict(y0)
        y["X_f"] += 0.3 * (-1) ** k + 0.05 * rng.standard_normal()
        r = mhe.update(y, INPUTS)
        assert r.success
    return mhe, r


def test_the_fit_prior_holds_tau_where_the_walk_alone_drifts_to_its_bound():
    # a fast X_f error is cheapest explained by a short lag: tau's walk alone
    # takes it to the model's bound of 1 s; the fit's prior keeps it near the fit
    tau_fit = read_fit_priors(DEFAULT_FIT_REPORT)["tau"]
    _, r_free = _run_mhe(MHEConfig(N=8, sigma_theta=WALK, fit_report=None))
    assert r_free.estimates["tau"] < 1.01
    held, r_held = _run_mhe(MHEConfig(N=8, sigma_theta=WALK, prior_scale=1.0))
    assert abs(r_held.estimates["tau"] - tau_fit.value) < 2.0 * tau_fit.std
    # the default's weaker prior (2 std) gives way further, but its bounds hold
    dflt, r_dflt = _run_mhe(MHEConfig(N=8, sigma_theta=WALK))
    b = dflt.bounds["tau"]
    assert b.lower == pytest.approx(tau_fit.value / 2.0)      # the ratio bound cuts
    assert dflt.m.dryer.tau.lb == pytest.approx(b.lower)
    assert b.lower - 1e-6 <= r_dflt.estimates["tau"] < r_held.estimates["tau"]
    # the window's Hessian: gamma1 is told apart from X_bias far less well than alone
    wh = window_hessian(held)
    g = list(wh.theta).index("gamma1")
    info_free = theta_information(wh, with_prior=False)[g, g]
    info_held = theta_information(wh, with_prior=False, hold=("X_bias",))[g, g]
    assert info_held > 2.0 * info_free > 0


def test_the_checks_on_hand_made_series(tmp_path):
    t = 5.0 * np.arange(120)
    ts = pd.DataFrame({"time_s": t, "tau_hat": 20.0, "gamma1_hat": 0.16, "K_f_hat": 70.0,
                       "K_T_hat": 1.0, "X0_hat": 49.5, "X0_true": 50.0})
    bounds = {"tau": Bounds(10.0, 30.0), "gamma1": Bounds(0.15, 0.18)}
    assert window_ends(t, [300.0, 900.0]) == [295.0, 595.0]
    ok = check_timeseries(ts, [300.0], bounds, tau_fit=19.3)
    assert ok.ok and ok.x0_errors == (-0.5, -0.5)
    bad = ts.copy()
    bad.loc[10:21, "tau_hat"] = 10.0          # 12 samples at the lower bound
    bad.loc[59, "X0_hat"] = 48.9              # the first window ends 1.1 low
    c = check_timeseries(bad, [300.0], bounds, tau_fit=19.3)
    assert c.at_bound["tau"] == 12 and not c.bounds_ok
    assert c.x0_errors[0] == pytest.approx(-1.1) and not c.x0_ok
    assert c.tau_ok                           # 10 s is inside [0.5, 2] x 19.3
    run = tmp_path / "run"
    run.mkdir()
    bad.to_csv(run / "timeseries.csv", index=False)
    (run / "metrics.json").write_text(json.dumps({"events_s": [300.0], "run": {}}))
    assert main([str(tmp_path)]) == 1


def test_loop_refuses_a_bad_fit_report_in_one_line(tmp_path, capsys):
    from mdfpyomo.cli import main

    bad = tmp_path / "fit.json"
    bad.write_text(json.dumps({"rmse": {}}))
    rc = main(["loop", "--fit-report", str(bad), "--duration", "10", "--out",
               str(tmp_path / "run")])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "fit.json: not a fit report" in err[0]
    assert not (tmp_path / "run" / "metrics.json").exists()


def test_without_the_fit_prior_tau_walks_as_before():
    p = load_parameters(DEFAULT_CONTROLLER_PARAMS)
    assert MHE(p, MHEConfig(N=4)).walk["tau"] == 0.45
    assert MHE(p, MHEConfig(N=4, fit_report=None)).walk["tau"] == 1.0
    nominal = MHE(load_parameters(), MHEConfig(N=4))     # another model: no priors
    assert nominal.priors == {} and nominal.walk["tau"] == 1.0
