"""parmest on the fit's model (mdfpyomo.estimation.experiment)."""

from __future__ import annotations

import numpy as np
import pytest

from mdfpyomo.estimation.experiment import DryerExperiment, estimator_solver, parmest_fit
from mdfpyomo.estimation.fit import FitConfig, fit_log
from mdfpyomo.excitation import make_inputs
from mdfpyomo.logs import read_log, write_log
from mdfpyomo.model.simulate import simulate_model
from mdfpyomo.parameters import load_parameters

P = load_parameters()


@pytest.fixture(scope="module")
def short_log(tmp_path_factory):
    """A 5 min model log with PRBS flaps and sensor noise, read back like a user's."""
    path = tmp_path_factory.mktemp("parmest") / "log.csv"
    inputs = make_inputs(P.operating, 300.0, "prbs", 1)
    write_log(simulate_model(inputs, P, noise=True, seed=1), path)
    return read_log(path)


def test_labeled_model_carries_parmest_suffixes(short_log):
    df, info = short_log
    exp = DryerExperiment(df, P, FitConfig(), info)
    m = exp.get_labeled_model()
    n = len(df)
    assert len(m.experiment_outputs) == 4 * n == len(m.measurement_error)
    assert [v.name for v in m.unknown_parameters] == [
        "dryer.K_f", "dryer.K_T", "dryer.gamma1", "X0_seg[0]", "dryer.T_t[0.0]",
        "dryer.X_f[0.0]", "X_hist0"]
    assert all(not v.fixed for v in m.unknown_parameters)
    # the measurement of a labelled output is the log's value
    first = next(iter(m.experiment_outputs.items()))
    assert first[1] == df[first[0].parent_component().local_name].iloc[0]
    assert not m.obj.active
    assert set(exp.names().values()) == {"K_f", "K_T", "gamma1", "X0", "T_t0", "X_f0",
                                         "X_hist0"}


def test_solver_swap_is_scoped():
    from pyomo.contrib.parmest import parmest as pm

    before = pm.SolverFactory
    with estimator_solver():
        s = pm.SolverFactory("ipopt")
        assert hasattr(s, "options") and hasattr(s, "solve")
        assert pm.SolverFactory("cyipopt").available(exception_flag=False)
    assert pm.SolverFactory is before


@pytest.mark.slow
def test_parmest_agrees_with_the_fit(short_log):
    """Same estimates and covariance as ``fit_log`` on the same log.

    Both minimise the same Phi to Ipopt's tol 1e-8, so the estimates agree
    far inside their standard errors (1e-3 of one SE is asked; measured
    3e-7 on a 10 min log).  parmest's covariance is (J^T W J)^-1 from
    central differences (step 1e-4: error ~1e-8 relative); the fit's is the
    reduced Hessian of the Lagrangian times s^2, so parmest's standard
    errors times sigma_scale must match the fit's to the Gauss-Newton
    approximation, which the residuals' size bounds: 1 % is asked
    (measured 2e-5).
    """
    df, info = short_log
    fit = fit_log(df, P, FitConfig(), info)
    theta, cov = parmest_fit(DryerExperiment(df, P, FitConfig(), info))
    for name, value in fit.values.items():
        assert abs(theta[name] - value) < 1e-3 * fit.std[name], name
        assert np.sqrt(cov.loc[name, name]) * fit.sigma_scale == pytest.approx(
            fit.std[name], rel=0.01), name
    for a in fit.values:
        for b in fit.values:
            corr = cov.loc[a, b] / np.sqrt(cov.loc[a, a] * cov.loc[b, b])
            assert corr == pytest.approx(fit.correlation[a][b], abs=0.01)
