"""Least-squares fit of the grey-box dryer model to a whole plant log.

:func:`fit_log` estimates theta (by default K_f, K_T, gamma1 and the
unmeasured inlet moisture X0 as one constant; ``tau`` and ``U`` may be
added) and the initial state z0 by minimising::

    Phi = sum_{k in F} sum_y ((y_k^meas - y(t_k; theta, z0)) / sigma_y)^2

over the dryer block (4)-(16) collocated on the log's time grid, the
logged *positions* and disturbances as inputs (the problem, its inputs and
its solves: :mod:`mdfpyomo.estimation.least_squares`; what to estimate:
:class:`~mdfpyomo.estimation.fit_config.FitConfig`).

- X0 is estimated by default because a wrong X0 biases the others (held 4
  points off nominal on a model log, it moved K_f, K_T and gamma1 by 3-5 %,
  while estimated together they all came within 0.1 %);
  ``FitConfig.x0 = "nominal"`` (``--x0 nominal``) or ``--fix X0=...`` holds
  it instead, and ``FitConfig.x0_segment`` makes it piecewise constant over
  segments ("slowly varying"; the segment values are nuisance unknowns).
- sigma_y: the measurement noise levels, by default
  :data:`mdfpyomo.logs.MEASUREMENT_NOISE_STD` (T_in 0.5 degC, T_out 0.3 degC,
  F_in 0.3 kg/s, X_f 0.05 %), i.e. weights 1/sigma_y^2: Phi is the
  negative log-likelihood (times 2) of Gaussian white noise.
- Hold-out: the last ``holdout`` fraction of the rows stays in the horizon
  without residuals; its states follow from theta and z0 alone, so the
  model's trajectory there is an open-loop prediction from the fitted state
  at the end of the fitted part (X0 segments hold their last value).

The flap stiction f_s is not a dryer-block quantity (the actuators sit
outside it, and the block is driven by the *actual* positions), so it is
not part of Phi: with ``f_s`` among the parameters it is bracketed
separately from the commanded and actual positions
(:func:`~mdfpyomo.estimation.closed_form.estimate_stiction`); a log without
positions gets them, and f_s, from the commands
(:mod:`mdfpyomo.estimation.positions`).

Initialisation (what keeps long logs fast): K_f and K_T start from their
closed-form estimates out of (13)-(14) and the measured F_in, T_in
(:func:`~mdfpyomo.estimation.closed_form.initial_guess`); the horizon starts
at the steady state of the first inputs, and the model is then simulated
over the whole log at the initial guess (a square solve) so that Ipopt
starts the least squares from a consistent trajectory.

The uncertainty of theta: the reduced Hessian
(:mod:`mdfpyomo.estimation.covariance`, ``intervals="hessian"``), the HAC
sandwich with the residuals' autocorrelation (:mod:`~mdfpyomo.estimation.hac`,
``"hac"``, the default; its scores from :func:`output_jacobian`, the
sensitivities d r_i / d x_j of the weighted residuals
r_i = (y_i^meas - y_i) / sigma_y) or the moving-block bootstrap
(:mod:`~mdfpyomo.estimation.bootstrap`, ``"bootstrap"``); the residual
diagnostics and the X0-step test are in :mod:`~mdfpyomo.estimation.diagnostics`.

The configuration, the problem and the closed-form estimates live in their
own modules; their public names are importable from here too, as before.
"""

from __future__ import annotations

import dataclasses
import time as _time
from dataclasses import dataclass, field

import numpy as np
import pandas as pd
import pyomo.environ as pyo
import scipy.sparse as sp

# flow_factor, mixing_ratio, x0_segment_bounds, LOG_INPUTS, ... are not used
# here: they are re-exported (``__all__``) for the code that imports them from fit
from mdfpyomo.estimation.closed_form import (estimate_stiction, flow_factor, initial_guess,
                                             mixing_ratio)
from mdfpyomo.estimation.fit_config import (DEFAULT_PARAMS, ESTIMABLE, INTERVAL_METHODS, OUTPUTS,
                                            BootstrapConfig, FitConfig, x0_segment_bounds)
from mdfpyomo.estimation.least_squares import (FIT_SOLVER_OPTIONS, LOG_INPUTS, FitError,
                                               build_fit_model, converged, fix_dofs,
                                               simulated_model, solve_model)
from mdfpyomo.logs import SAMPLE_TIME, LogInfo
from mdfpyomo.model.discretization import sample_index
from mdfpyomo.parameters import ParameterError, Parameters, with_overrides


@dataclass(frozen=True)
class FitResult:
    """The outcome of :func:`fit_log`.

    Attributes
    ----------
    values : estimated parameters (name -> value, paper units).
    std, ci95 : standard errors and 95 % intervals of ``values`` (name ->).
    correlation : name -> name -> correlation of the estimates.
    nuisance : estimated initial state and X0 profile (name -> value).
    nuisance_std : their standard errors (name -> value).
    rmse, holdout_rmse : root-mean-square error per output on the fitted and
        the held-out rows (log units).
    n_samples, n_fit : rows of the log, rows fitted.
    objective : Phi at the optimum (dimensionless).
    sigma_scale : sqrt(Phi / (N_obs - n_dof)); about 1 when the residuals
        are at the assumed noise levels.
    iterations : Ipopt iterations of the least squares.
    wall_time_s : wall time of the whole fit, s (with build and covariance).
    timings : build, init, simulate, solve, covariance wall times, s.
    solver_status : Ipopt's termination message.
    warnings : non-identifiability and other warnings, one line each.
    trajectory : DataFrame time_s, part ('fit' / 'holdout'), then
        ``<y>_meas`` and ``<y>_pred`` for each output.
    fixed : parameter values held fixed in the fit (estimable names).
    stiction : f_s estimate per flap (only with ``f_s``).
    log : :class:`LogInfo` summary.
    intervals : the interval method used and what it needed: ``method``,
        ``hac_bandwidth`` (samples), the Hessian and HAC ``std`` of theta
        side by side, the bootstrap's settings and replicates (if run).
    diagnostics : :func:`mdfpyomo.estimation.diagnostics.diagnose` of the
        fitted residuals.
    x0_segments : per X0 segment {start_s, end_s, value, std, ci95} (X0
        piecewise only).
    """

    values: dict
    std: dict
    ci95: dict
    correlation: dict
    nuisance: dict
    nuisance_std: dict
    rmse: dict
    holdout_rmse: dict
    n_samples: int
    n_fit: int
    objective: float
    sigma_scale: float
    iterations: int
    wall_time_s: float
    timings: dict
    solver_status: str
    warnings: tuple
    trajectory: pd.DataFrame = field(repr=False)
    fixed: dict = field(default_factory=dict)
    stiction: dict = field(default_factory=dict)
    log: dict = field(default_factory=dict)
    intervals: dict = field(default_factory=dict)
    diagnostics: dict = field(default_factory=dict)
    x0_segments: list = field(default_factory=list)


def predict_log(df: pd.DataFrame, params: Parameters, cfg: FitConfig = FitConfig()) -> pd.DataFrame:
    """Simulate the dryer block over a log's inputs, from the steady state of its first row.

    The same model and input convention as the fit (positions drive it, X0
    at ``params.operating.X0``): use it to check fitted parameters on
    another log, or to make a model log of any length.

    Parameters
    ----------
    df : log (or inputs with the log's input columns and ``time_s``); output
        columns, if present, are copied as the measurements.
    params : parameter set.
    cfg : block options (``dryer``, ``solver_options``).

    Returns
    -------
    DataFrame as :attr:`FitResult.trajectory` (all rows "fit"); ``<y>_meas``
    is NaN where ``df`` has no such column.
    """
    df = df.copy()
    for o in OUTPUTS:
        if o not in df:
            df[o] = np.nan
    options = {**FIT_SOLVER_OPTIONS, **dict(cfg.solver_options)}
    cfg = FitConfig(params=(), dryer=cfg.dryer, solver_options=cfg.solver_options)
    no_residuals = {o: range(len(df)) for o in OUTPUTS}
    m, _ = simulated_model(df, params, cfg, len(df), no_residuals, options)
    return trajectory(m, df)


def fit_log(df: pd.DataFrame, params: Parameters, cfg: FitConfig = FitConfig(),
            info: LogInfo | None = None, fixed: dict | None = None) -> FitResult:
    """Fit the model parameters to a plant log.

    Parameters
    ----------
    df : validated log (:func:`mdfpyomo.logs.read_log`); ``X0_true`` and
        other truth columns are never read.
    params : parameter set: the constants of the model, the nominal X0 and
        the initial guesses of the estimated parameters.
    cfg : what to estimate and how.
    info : what :func:`read_log` filled (filled outputs are not fitted).
    fixed : values to hold instead of ``params`` (``--fix``), name -> value.

    Returns
    -------
    FitResult

    Raises
    ------
    ParameterError
        For a bad configuration (a parameter both fixed and estimated).
    FitError
        If Ipopt fails on the simulation at the initial guess or on the fit.
    """
    from mdfpyomo.estimation import diagnostics
    from mdfpyomo.estimation.covariance import Z95, reduced_hessian_covariance, with_matrix
    from mdfpyomo.estimation.hac import fixed_b_critical, sandwich

    t_start = _time.perf_counter()
    fixed = dict(fixed or {})
    both = [p for p in cfg.params if p in fixed]
    if both:
        raise ParameterError(f"{both[0]!r} is both estimated (--params) and fixed (--fix)")
    params = with_overrides(params, fixed)
    # X0 is unmeasured: estimated (as the MHE does online) unless held
    if cfg.x0 == "constant" and "X0" not in fixed and "X0" not in cfg.params:
        cfg = dataclasses.replace(cfg, params=tuple(cfg.params) + ("X0",))
    if "T_fin" in cfg.params and "X0" in cfg.params:
        # both move T_out through (8) alike (docs/estimation.md, "X0 and the energy balance")
        raise ParameterError("T_fin cannot be estimated with X0: hold X0 at a measured mean of "
                             "the log's inlet moisture (--fix X0=VALUE, e.g. a lab average)")
    if cfg.x0_piecewise and "X0" not in cfg.params:
        raise ParameterError("X0 segments need X0 estimated (not held by --fix X0 or --x0 nominal)")
    n = len(df)
    n_hold = int(round(cfg.holdout * n))
    n_fit = n - n_hold
    if n_fit < 12:
        raise ParameterError(f"--holdout {cfg.holdout:g} leaves only {n_fit} samples to fit")

    positions = None
    if info is not None and info.positions_missing:
        from mdfpyomo.estimation.positions import fill_positions, identify_positions

        try:
            positions = identify_positions(df, n_fit, info.filled_outputs)
        except ValueError as exc:
            raise FitError(f"the log has no {' or '.join(info.positions_missing)} and they "
                           f"cannot be identified: {exc}") from None
        df = fill_positions(df, positions, info.positions_missing)
    guess = initial_guess(df.iloc[:n_fit], params)
    start = {p: guess[p] for p in ("K_f", "K_T") if p in cfg.params and p not in fixed}
    params0 = with_overrides(params, start)
    skip = info.filled_outputs if info is not None else None
    options = {**FIT_SOLVER_OPTIONS, **dict(cfg.solver_options)}
    m, timings = simulated_model(df, params0, cfg, n_fit, skip, options)
    t_sim = _time.perf_counter()
    # 2) the least squares
    fix_dofs(m, False)
    results, nlp, iterations = solve_model(m, options, want_nlp=True)
    status = results.solver.message
    status = status.decode() if isinstance(status, bytes) else str(status)
    if not converged(results):
        raise FitError(f"the fit did not converge: Ipopt stopped with "
                       f"{results.solver.termination_condition} ({status})")
    t_solved = _time.perf_counter()

    phi = pyo.value(m.obj) * m.n_obs
    dof_vars = m.theta_vars + m.nuisance_vars
    dof_names = m.theta_names + m.nuisance_names
    cov = reduced_hessian_covariance(nlp, dof_vars, dof_names, obj_scale=m.n_obs,
                                     phi=phi, n_obs=m.n_obs, n_theta=len(m.theta_vars))
    dof_values = np.array([float(pyo.value(v)) for v in dof_vars])
    intervals = {"method": cfg.intervals, "std_hessian": dict(cov.std)}
    step_test = None
    if cfg.intervals != "hessian":
        # the Hessian intervals stay as fast as they were: no scores for them
        D, r, sample = output_jacobian(m, nlp, dict(cfg.sigma))
        J = D @ cov.basis
        scores = per_sample(J * r[:, None], sample, m.n_fit)
        C_hac, bandwidth = sandwich(0.5 * cov.hessian_r, scores, n_dof=len(dof_vars))
        if m.x0_estimated:
            k_grid = diagnostics.break_grid(m.n_fit)
            Jb = D @ x0_step_directions(m, nlp, cov.perturb, k_grid * SAMPLE_TIME)
            step_test = diagnostics.break_test(J, Jb, r, sample, m.n_fit, 0.5 * cov.hessian_r,
                                               bandwidth, k_grid * SAMPLE_TIME)
        z_hac = fixed_b_critical(bandwidth / m.n_fit)
        cov_hac = with_matrix(cov, C_hac, dof_values, dof_names, "hac", z=z_hac)
        intervals.update({"hac_bandwidth": bandwidth, "hac_bandwidth_s": bandwidth * SAMPLE_TIME,
                          "hac_critical_value": z_hac, "std_hac": dict(cov_hac.std)})
        if cfg.intervals == "hac":
            cov = cov_hac
    t_cov = _time.perf_counter()
    if cfg.intervals == "bootstrap":
        from mdfpyomo.estimation.bootstrap import run_bootstrap

        bcfg = cfg.bootstrap
        block = bcfg.block_s if bcfg.block_s is not None else (bandwidth + 1) * SAMPLE_TIME
        boot = run_bootstrap(df, params0, cfg, n_fit, skip, dict(zip(dof_names, dof_values)),
                             block_s=block)
        intervals["bootstrap"] = boot.summary()
        intervals["std_bootstrap"] = {}
        if boot.n_ok >= 2:
            cov = with_matrix(cov, boot.covariance(dof_names), dof_values, dof_names, "bootstrap")
            intervals["std_bootstrap"] = dict(cov.std)
        else:
            raise FitError(f"the bootstrap needs at least 2 converged refits, "
                           f"{boot.n_ok} of {bcfg.n_boot} converged")
    t_boot = _time.perf_counter()

    values = {name: float(pyo.value(v)) for name, v in zip(m.theta_names, m.theta_vars)}
    nuisance = {name: float(pyo.value(v)) for name, v in zip(m.nuisance_names, m.nuisance_vars)}
    z = intervals.get("hac_critical_value", Z95) if cov.method == "hac" else Z95
    x0_segments = []
    if m.x0_estimated and cfg.x0_piecewise:
        nuisance["X0_segments_s"] = [list(s) for s in m.x0_segments]
        for k, (a, b_) in enumerate(m.x0_segments):
            v, sd = nuisance[f"X0[{k}]"], cov.nuisance_std[f"X0[{k}]"]
            x0_segments.append({"start_s": a, "end_s": b_, "value": v, "std": sd,
                                "ci95": [v - z * sd, v + z * sd]})

    traj = trajectory(m, df)
    rmse, hold = {}, {}
    for o in OUTPUTS:
        err = traj[f"{o}_meas"] - traj[f"{o}_pred"]
        keep = np.ones(n, dtype=bool)
        if skip and o in skip:
            keep[list(skip[o])] = False
        fit_rows = keep & (traj["part"] == "fit").to_numpy()
        hold_rows = keep & (traj["part"] == "holdout").to_numpy()
        rmse[o] = float(np.sqrt(np.mean(err[fit_rows] ** 2)))
        if hold_rows.any():
            hold[o] = float(np.sqrt(np.mean(err[hold_rows] ** 2)))

    res = {}
    for o in OUTPUTS:
        keep = (traj["part"] == "fit").to_numpy().copy()
        if skip and o in skip:
            keep[list(skip[o])] = False
        res[o] = (traj[f"{o}_meas"] - traj[f"{o}_pred"]).to_numpy()[keep]
    diag = diagnostics.diagnose(res, dict(cfg.sigma))
    diag["x0_step"] = step_test

    stiction = {}
    warnings = list(cov.warnings)
    warnings += diagnostics.warnings(diag, cfg.intervals, bool(m.x0_estimated and cfg.x0_piecewise))
    for name, var in zip(m.theta_names, m.theta_vars):
        lb, ub = var.bounds
        for bound, side in ((lb, "lower"), (ub, "upper")):
            if bound is not None and abs(var.value - bound) <= 1e-6 * max(1.0, abs(bound)):
                warnings.append(f"{name} ended at its {side} bound {bound:g}: the log does not "
                                "determine it (fix it with --fix)")
    if positions is not None:
        stiction = {"identified": positions.as_dict()}
        missing = " and ".join(info.positions_missing)
        if positions.sticky:
            lo, hi = positions.interval
            values["f_s"] = positions.f_s
            cov.std["f_s"] = None
            cov.ci95["f_s"] = [lo, hi]
            warnings.append(f"the log has no {missing}: they were identified from the commands "
                            f"by model (1) with f_s = {positions.f_s:.3g} % (score "
                            f"{positions.score:.3g}; 95 % profile interval widened to the "
                            f"slip pattern's bracket: {lo:.3g} .. {hi:.3g} %)")
            b_lo, b_hi = positions.bracket
            if b_hi > 2 * max(b_lo, 1e-9):
                warnings.append(f"the flaps' moves bracket f_s only to {b_lo:.3g} .. "
                                f"{b_hi:.3g} %: no command change fell between "
                                "(small command moves would pin it down)")
        else:
            # a log that shows no stiction leaves the parameter file's f_s alone
            warnings.append(f"the log has no {missing}: no stiction found (score "
                            f"{positions.score:.3g}, not above {positions.threshold:g}), the "
                            "positions were taken as the commands")
    elif "f_s" in cfg.params:
        stiction = estimate_stiction(df.iloc[:n_fit])
        seen = [s for s in stiction.values() if s["value"] is not None]
        if seen:
            # one f_s for both flaps (the paper's 0.5 %): the intersection of
            # the per-flap brackets; if they do not overlap the flaps differ
            lo = max(s["lower"] for s in seen)
            hi = min(s["upper"] for s in seen)
            if lo <= hi:
                values["f_s"] = 0.5 * (lo + hi)
            else:
                values["f_s"] = float(np.mean([s["value"] for s in seen]))
                lo, hi = min(s["lower"] for s in seen), max(s["upper"] for s in seen)
                warnings.append("the two flaps have different stiction bands: see 'stiction'")
            cov.std["f_s"] = None
            cov.ci95["f_s"] = [lo, hi]
        else:
            warnings.append("f_s is not identifiable from this log: no flap ever stuck "
                            "(every command change exceeded the stiction band)")
    wall = _time.perf_counter() - t_start
    return FitResult(
        values=values, std=cov.std, ci95=cov.ci95, correlation=cov.correlation,
        nuisance=nuisance, nuisance_std=cov.nuisance_std, rmse=rmse, holdout_rmse=hold, n_samples=n, n_fit=n_fit,
        objective=float(phi), sigma_scale=cov.sigma_scale, iterations=int(iterations),
        wall_time_s=wall,
        timings={**timings, "solve_s": t_solved - t_sim, "covariance_s": t_cov - t_solved,
                 **({"bootstrap_s": t_boot - t_cov} if cfg.intervals == "bootstrap" else {})},
        solver_status=status, warnings=tuple(warnings), trajectory=traj,
        fixed={k: params.get(k) for k in ESTIMABLE
               if k != "f_s" and k not in cfg.params},
        stiction=stiction, log=info.as_dict() if info is not None else {},
        intervals=intervals, diagnostics=diag, x0_segments=x0_segments)


def output_jacobian(m, nlp, sigma: dict):
    """Sensitivities of the weighted residuals to the primals, and the residuals.

    Parameters
    ----------
    m : the solved fit model; nlp : its PyomoNLP; sigma : noise level per output.

    Returns
    -------
    (D, r, rows): D sparse (N_obs, n_primals) with d r_i / d x_j, r the
    weighted residuals, rows the sample index k of each residual.
    """
    # the outputs are Vars (X_f, T_out) or Expressions of Vars (F_in, T_in):
    # d y / d x by reverse AD of each output
    from pyomo.common.collections import ComponentMap
    from pyomo.core.expr.calculus.diff_with_pyomo import reverse_ad

    col = ComponentMap((v, j) for j, v in enumerate(nlp.get_pyomo_variables()))
    rows, cols, vals = [], [], []
    for i, ((o, _), y) in enumerate(zip(m.residual_index, m.output_vars)):
        partials = ((y, 1.0),) if y.is_variable_type() else reverse_ad(y.expr).items()
        for v, dv in partials:
            j = col.get(v) if getattr(v, "is_variable_type", lambda: False)() else None
            if j is not None and dv != 0:
                rows.append(i)
                cols.append(j)
                # r = (y_meas - y) / sigma
                vals.append(-float(dv) / sigma[o])
    D = sp.csr_matrix((vals, (rows, cols)), shape=(len(m.output_vars), nlp.n_primals()))
    r = np.array([pyo.value(m.residual[i]) for i in m.residual_index])
    sample = np.array([k for _, k in m.residual_index])
    return D, r, sample


def per_sample(values: np.ndarray, sample: np.ndarray, n: int) -> np.ndarray:
    """Sum the rows of ``values`` (N_obs, p) by sample: (n, p)."""
    g = np.zeros((n, values.shape[1]))
    np.add.at(g, sample, values)
    return g


def x0_step_directions(m, nlp, perturb, times: np.ndarray) -> np.ndarray:
    """The primals' response to a unit X0 step at each of ``times`` (s), the dofs held.

    The step raises X0[t] for t >= T over the X0 profile of the fit
    (constant or piecewise), by perturbing the constraints X0[t] = X0_seg.

    Returns
    -------
    (n_primals, len(times)) array.
    """
    tpts = list(m.time)
    cons = [m.X0_seg_eqn[t] for t in tpts]
    ci = np.asarray(nlp.get_constraint_indices(cons))
    xi = np.asarray(nlp.get_primal_indices([m.dryer.X0[t] for t in tpts]))
    J = nlp.evaluate_jacobian().tocsr()
    coef = np.asarray(J[ci, xi]).ravel()
    tk = np.array([sample_index(m.time, t) * SAMPLE_TIME for t in tpts])
    dc = np.zeros((nlp.n_constraints(), len(times)))
    for j, T in enumerate(times):
        sel = tk >= T - 1e-9
        # c + p delta = 0 moves X0[t] by delta when p = -dc/dX0[t]
        dc[ci[sel], j] = -coef[sel]
    return perturb(dc)


def trajectory(m, df: pd.DataFrame) -> pd.DataFrame:
    """Measured and model outputs at the sample points of a solved fit model."""
    b = m.dryer
    out = pd.DataFrame({"time_s": df["time_s"].to_numpy(),
                        "part": np.where(np.arange(len(df)) < m.n_fit, "fit", "holdout")})
    for o in OUTPUTS:
        out[f"{o}_meas"] = df[o].to_numpy()
        out[f"{o}_pred"] = [pyo.value(getattr(b, o)[t]) for t in m.points]
    return out


#: The public names of the fit, with those of the modules it was split into
#: (``from mdfpyomo.estimation.fit import FitConfig, initial_guess`` keeps working).
__all__ = ["BootstrapConfig", "DEFAULT_PARAMS", "ESTIMABLE", "FIT_SOLVER_OPTIONS",
           "INTERVAL_METHODS", "LOG_INPUTS", "OUTPUTS", "FitConfig", "FitError", "FitResult",
           "build_fit_model", "converged", "estimate_stiction", "fit_log", "fix_dofs",
           "flow_factor", "initial_guess", "mixing_ratio", "output_jacobian", "per_sample",
           "predict_log", "simulated_model", "solve_model", "trajectory", "x0_segment_bounds",
           "x0_step_directions"]
