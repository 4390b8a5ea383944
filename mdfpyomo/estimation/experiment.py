"""The fit of ``mdfpyomo fit`` as a parmest ``Experiment``.

:class:`DryerExperiment` hands Pyomo's parameter-estimation tool
(:mod:`pyomo.contrib.parmest`) the very model :func:`mdfpyomo.estimation.fit.fit_log`
solves: the dryer block collocated over a log
(:func:`mdfpyomo.estimation.least_squares.build_fit_model`),
driven by the logged positions and disturbances and simulated at the same
initial guess.  ``get_labeled_model`` labels it with parmest's Suffixes:

- ``experiment_outputs``: the model output at each fitted sample point
  (X_f, T_in, T_out, F_in), valued with its measurement;
- ``measurement_error``: the output's noise standard deviation sigma_y;
- ``unknown_parameters``: the estimated parameters (K_f, K_T, gamma1, X0)
  and the unknown initial state (T_t, X_f at t_0 and the delay history
  X_hist0), as the fit estimates them.

parmest's ``SSE_weighted`` objective, 1/2 sum ((y_meas - y) / sigma_y)^2,
is then the fit's Phi / 2: the same minimiser.  Its finite-difference
covariance is the Gauss-Newton (J^T W J)^-1, which is the fit's reduced-
Hessian covariance before the fit's rescaling by s^2 = Phi / (N_obs - n_d)
(``FitResult.sigma_scale``; docs/estimation.md).

parmest's ``theta_est`` asks ``SolverFactory('ipopt')`` for its solver
(pyomo 6.11) and there is no ``ipopt`` executable here, only cyipopt:
:func:`estimator_solver` swaps parmest's solver lookup for cyipopt with the
fit's options while a block runs.  ``cov_est(solver="cyipopt")`` needs no
swap.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterator
from contextlib import contextmanager

import pandas as pd
import pyomo.environ as pyo
from pyomo.contrib.parmest.experiment import Experiment

from mdfpyomo import solver
from mdfpyomo.estimation.closed_form import initial_guess
from mdfpyomo.estimation.fit_config import FitConfig
from mdfpyomo.estimation.least_squares import FIT_SOLVER_OPTIONS, fix_dofs, simulated_model
from mdfpyomo.logs import LogInfo
from mdfpyomo.parameters import Parameters, with_overrides


class DryerExperiment(Experiment):
    """One plant log as a parmest experiment on the fit's model.

    Parameters
    ----------
    df : validated log (:func:`mdfpyomo.logs.read_log`).
    params : parameter set with the constants and the initial guesses.
    cfg : what to estimate (as for :func:`mdfpyomo.estimation.fit.fit_log`;
        no hold-out, no X0 segments).
    info : what ``read_log`` filled (filled outputs are not labelled).
    fixed : values held instead of ``params`` (``--fix``).
    """

    def __init__(self, df: pd.DataFrame, params: Parameters, cfg: FitConfig = FitConfig(),
                 info: LogInfo | None = None, fixed: dict | None = None):
        if cfg.holdout or cfg.x0_piecewise:
            raise ValueError("DryerExperiment takes the whole log and one constant X0")
        fixed = dict(fixed or {})
        # the same choices as fit_log: X0 estimated unless held, K_f and K_T
        # started from their closed-form estimates
        if cfg.x0 == "constant" and "X0" not in fixed and "X0" not in cfg.params:
            cfg = dataclasses.replace(cfg, params=tuple(cfg.params) + ("X0",))
        params = with_overrides(params, fixed)
        guess = initial_guess(df, params)
        self.params = with_overrides(params, {p: guess[p] for p in ("K_f", "K_T")
                                              if p in cfg.params and p not in fixed})
        self.df, self.cfg = df, cfg
        self.skip = info.filled_outputs if info is not None else None
        self.model = None

    def create_model(self):
        """The fit's model, simulated at the initial guess, its unknowns free."""
        options = {**FIT_SOLVER_OPTIONS, **dict(self.cfg.solver_options)}
        m, _ = simulated_model(self.df, self.params, self.cfg, len(self.df), self.skip,
                               options)
        fix_dofs(m, False)
        m.obj.deactivate()  # parmest writes its own objective
        self.model = m
        return m

    def label_model(self):
        """Attach experiment_outputs, measurement_error and unknown_parameters."""
        m = self.model
        sig = dict(self.cfg.sigma)
        m.experiment_outputs = pyo.Suffix(direction=pyo.Suffix.LOCAL)
        m.measurement_error = pyo.Suffix(direction=pyo.Suffix.LOCAL)
        for o, k in m.residual_index:
            var = getattr(m.dryer, o)[m.points[k]]
            m.experiment_outputs[var] = float(self.df[o].iloc[k])
            m.measurement_error[var] = sig[o]
        m.unknown_parameters = pyo.Suffix(direction=pyo.Suffix.LOCAL)
        for v in m.theta_vars + m.nuisance_vars:
            m.unknown_parameters[v] = pyo.ComponentUID(v)
        return m

    def get_labeled_model(self):
        """A new labelled model (parmest asks for one per use)."""
        self.create_model()
        return self.label_model()

    def names(self) -> dict:
        """parmest's name of each unknown -> the fit's name (K_f, ..., T_t0, X_hist0)."""
        m = self.model if self.model is not None else self.get_labeled_model()
        return {v.name: n for v, n in zip(m.theta_vars + m.nuisance_vars,
                                          m.theta_names + m.nuisance_names)}


class _CyIpoptAsIpopt:
    """What parmest's ``_Q_opt`` needs of ``SolverFactory('ipopt')``, on cyipopt."""

    def __init__(self):
        self.options = {}

    def solve(self, model, **kw):
        return solver.ipopt({**FIT_SOLVER_OPTIONS, **self.options}).solve(model, **kw)


@contextmanager
def estimator_solver() -> Iterator[None]:
    """Inside this block parmest's ``SolverFactory('ipopt')`` is cyipopt.

    Only the name ``SolverFactory`` inside ``pyomo.contrib.parmest.parmest``
    is swapped (other solver names pass through), and restored on exit.
    """
    from pyomo.contrib.parmest import parmest as pm

    original = pm.SolverFactory

    def factory(name, *args, **kw):
        return _CyIpoptAsIpopt() if name == "ipopt" else original(name, *args, **kw)

    pm.SolverFactory = factory
    try:
        yield
    finally:
        pm.SolverFactory = original


def parmest_fit(experiment: DryerExperiment, step: float = 1e-4):
    """parmest's estimate and finite-difference covariance of one log, with cyipopt.

    Parameters
    ----------
    experiment : the log.
    step : relative perturbation of parmest's finite differences.

    Returns
    -------
    (theta, cov): pandas Series and DataFrame indexed by the fit's names
    (K_f, K_T, gamma1, X0, T_t0, X_f0, X_hist0), paper units; ``cov`` is
    (J^T W J)^-1 (see the module docstring).
    """
    from pyomo.contrib.parmest.parmest import Estimator

    # solver_options reach cov_est's own SolverFactory('cyipopt') too: the
    # package's MUMPS ordering (never METIS) there as in theta_est
    est = Estimator([experiment], obj_function="SSE_weighted",
                    solver_options=solver.with_ordering())
    with estimator_solver():
        _, theta = est.theta_est()
    cov = est.cov_est(method="finite_difference", solver="cyipopt", step=step)
    names = experiment.names()
    theta = pd.Series(dict(theta)).rename(index=names)
    return theta, cov.rename(index=names, columns=names)


__all__ = ["DryerExperiment", "estimator_solver", "parmest_fit"]
