"""The fit report: FIT.json, the printed table, the figure and the parameter TOML.

FIT.json::

    {"parameters": {NAME: {"value", "std", "ci95": [lo, hi], "units"}},
     "correlation": {NAME: {NAME: r}},
     "rmse": {output: value}, "holdout_rmse": {output: value},
     "n_samples", "n_fit", "wall_time_s", "solver_status",
     "iterations", "objective", "sigma_scale", "weights": {output: 1/sigma^2},
     "initial_state": {...}, "initial_state_std": {...}, "fixed": {...}, "warnings": [...],
     "stiction": {...}, "log": {...}, "timings": {...},
     "intervals": {"method", "std_hessian", ["hac_bandwidth", "hac_bandwidth_s", "std_hac"],
                   ["bootstrap": {n_boot, n_converged, seed, block_s, where, workers,
                                  wall_s, replicates}, "std_bootstrap"]},
     "diagnostics": {"outputs": {output: {rms, ratio, lag1, tau_int, n, n_eff}},
                     "x0_step": {time_s, step, lm, significant, lm_by_time} or null},
     "x0_segments": [{start_s, end_s, value, std, ci95}]}

``parameters[...].std`` and ``ci95`` are those of ``intervals.method``.

RMSE values are in the output's log units (X_f in percentage points, T_in
and T_out in degC, F_in in kg/s).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

from mdfpyomo.atomic import save_figure, write_text
from mdfpyomo.estimation.diagnostics import BREAK_LM, BREAK_MIN_STEP
from mdfpyomo.estimation.fit import OUTPUTS, FitConfig, FitResult
from mdfpyomo.logs import LOG_COLUMNS
from mdfpyomo.parameters import parameter_units, write_parameters_toml


def _finite(x):
    """JSON has no inf/NaN: write them as null."""
    if x is None:
        return None
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x


def to_dict(result: FitResult, cfg: FitConfig) -> dict:
    """The JSON-ready report of a fit."""
    params = {}
    for name, value in result.values.items():
        std = result.std.get(name)
        ci = result.ci95.get(name)
        params[name] = {"value": value, "std": _finite(std),
                        "ci95": [_finite(c) for c in ci] if ci is not None else None,
                        "units": parameter_units(name)}
    sig = dict(cfg.sigma)
    return {
        "parameters": params,
        "correlation": {a: {b: _finite(r) for b, r in row.items()}
                        for a, row in result.correlation.items()},
        "rmse": result.rmse,
        "holdout_rmse": result.holdout_rmse,
        "n_samples": result.n_samples,
        "n_fit": result.n_fit,
        "wall_time_s": result.wall_time_s,
        "solver_status": result.solver_status,
        "iterations": result.iterations,
        "objective": result.objective,
        "sigma_scale": result.sigma_scale,
        "weights": {o: 1.0 / sig[o] ** 2 for o in OUTPUTS},
        "initial_state": result.nuisance,
        "initial_state_std": result.nuisance_std,
        "fixed": result.fixed,
        "warnings": list(result.warnings),
        "stiction": {k: {kk: _finite(vv) for kk, vv in v.items()}
                     for k, v in result.stiction.items()},
        "log": result.log,
        "timings": result.timings,
        "holdout_fraction": cfg.holdout,
        "intervals": _clean(result.intervals),
        "diagnostics": _clean(result.diagnostics),
        "x0_segments": _clean(result.x0_segments),
    }


def _clean(x):
    """Nested dicts/lists with inf/NaN as null (and numpy scalars as floats)."""
    if isinstance(x, dict):
        return {k: _clean(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_clean(v) for v in x]
    if isinstance(x, bool) or x is None or isinstance(x, (str, int)):
        return x
    try:
        return _finite(float(x))
    except (TypeError, ValueError):
        return x


def write_json(result: FitResult, cfg: FitConfig, path: str | Path) -> None:
    """Write FIT.json."""
    write_text(path, json.dumps(to_dict(result, cfg), indent=2) + "\n")


def table(result: FitResult) -> str:
    """The short table printed by ``mdfpyomo fit``."""
    lines = [f"{'parameter':<10} {'value':>12} {'std':>10} {'95 % interval':>27}"]
    for name, value in result.values.items():
        std = result.std.get(name)
        ci = result.ci95.get(name)
        std_s = f"{std:10.3g}" if std is not None else f"{'-':>10}"
        ci_s = f"[{ci[0]:.5g}, {ci[1]:.5g}]" if ci is not None else "-"
        lines.append(f"{name:<10} {value:12.6g} {std_s} {ci_s:>27}")
    for seg in result.x0_segments:
        ci = seg["ci95"]
        lines.append(f"{'X0':<10} {seg['value']:12.6g} {seg['std']:10.3g} "
                     f"{f'[{ci[0]:.5g}, {ci[1]:.5g}]':>27}  "
                     f"{seg['start_s']:.0f}..{seg['end_s']:.0f} s")
    lines.append(_method_line(result))
    lines.append("")
    lines.append(f"{'output':<10} {'units':>6} {'RMSE fit':>10} {'RMSE holdout':>13} "
                 f"{'resid/noise':>11} {'lag-1 acf':>9} {'n_eff':>7}")
    diag = result.diagnostics.get("outputs", {})
    for o in OUTPUTS:
        h = result.holdout_rmse.get(o)
        h_s = f"{h:13.4g}" if h is not None else f"{'-':>13}"
        d = diag.get(o)
        d_s = (f" {d['ratio']:11.2f} {d['lag1']:9.3f} {d['n_eff']:7.0f}" if d else "")
        lines.append(f"{o:<10} {LOG_COLUMNS[o]:>6} {result.rmse[o]:10.4g} {h_s}{d_s}")
    st = result.diagnostics.get("x0_step")
    if st:
        verdict = "significant" if st["significant"] else "not significant"
        lines.append(f"X0 step test: largest at t = {st['time_s']:.0f} s, {st['step']:+.2f} "
                     f"points, score {st['lm']:.1f} ({verdict}; limit {BREAK_LM:g} and "
                     f"{BREAK_MIN_STEP:g} point)")
    lines.append("")
    lines.append(f"{result.n_fit} of {result.n_samples} samples fitted; Ipopt "
                 f"{result.iterations} iterations, {result.wall_time_s:.1f} s; "
                 f"residual scale {result.sigma_scale:.2f} x the noise levels")
    for w in result.warnings:
        lines.append(f"warning: {w}")
    return "\n".join(lines)


def _method_line(result: FitResult) -> str:
    """Which intervals the table shows, and what they needed."""
    iv = result.intervals
    method = iv.get("method", "hessian")
    if method == "hac":
        return (f"intervals: hac (sandwich with the residuals' autocorrelation, Bartlett "
                f"bandwidth {iv['hac_bandwidth']} samples = {iv['hac_bandwidth_s']:.0f} s, "
                f"value +- {iv['hac_critical_value']:.2f} std)")
    if method == "bootstrap":
        b = iv["bootstrap"]
        return (f"intervals: bootstrap ({b['n_converged']} of {b['n_boot']} moving-block refits "
                f"converged, blocks {b['block_s']:.0f} s, seed {b['seed']}, {b['where']}, "
                f"{b['wall_s']:.0f} s)")
    return "intervals: hessian (reduced Hessian, assumes white noise)"


def write_params_toml(result: FitResult, path: str | Path, source: str = "",
                      held: dict | None = None) -> None:
    """Write the estimated values as a parameter TOML that ``load_parameters`` reads.

    Every estimated value is written, f_s (when estimated) into the
    ``[stiction]`` table that the controller's flap links read, and the
    values the fit held at the user's word (``held``, from ``--fix``: a
    model calibrated with X0 held needs that X0 too); missing values are
    taken from the nominal file when loaded.
    """
    held = dict(held or {})
    values = {**held, **dict(result.values)}
    header = (f"Fitted by `mdfpyomo fit` to {source or 'a plant log'}: "
              f"{result.n_fit} samples, {', '.join(result.values)} estimated"
              + (f", {', '.join(f'{k} = {v:g}' for k, v in held.items())} held (--fix)"
                 if held else "") + ".\n"
              "Values not listed here are taken from the nominal file.")
    write_parameters_toml(values, path, header)


def plot(result: FitResult, path: str | Path, title: str = "") -> None:
    """Measured and predicted outputs on the fitted and held-out parts."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    tr = result.trajectory
    t = tr["time_s"].to_numpy() / 60.0
    fig, axes = plt.subplots(len(OUTPUTS), 1, figsize=(9, 9), sharex=True)
    hold = (tr["part"] == "holdout").to_numpy()
    for ax, o in zip(axes, OUTPUTS):
        ax.plot(t, tr[f"{o}_meas"], ".", ms=1.5, color="0.55", label="measured")
        ax.plot(t[~hold], tr[f"{o}_pred"][~hold], "-", lw=1.0, color="C0", label="model (fit)")
        if hold.any():
            ax.plot(t[hold], tr[f"{o}_pred"][hold], "-", lw=1.0, color="C3",
                    label="model (held out, predicted)")
            ax.axvspan(t[hold][0], t[-1], color="C3", alpha=0.06)
        rm = f"RMSE fit {result.rmse[o]:.3g}"
        if o in result.holdout_rmse:
            rm += f", held out {result.holdout_rmse[o]:.3g}"
        d = result.diagnostics.get("outputs", {}).get(o)
        if d:
            rm += (f"; residual/noise {d['ratio']:.1f}, lag-1 autocorr. {d['lag1']:.2f}, "
                   f"n_eff {d['n_eff']:.0f} of {d['n']}")
        for seg in result.x0_segments[1:]:
            ax.axvline(seg["start_s"] / 60.0, color="C2", lw=0.8, ls=":")
        st = result.diagnostics.get("x0_step")
        if st and st.get("significant") and o == "X_f":
            ax.axvline(st["time_s"] / 60.0, color="C3", lw=1.0, ls="--",
                       label=f"unmodelled X0 step {st['step']:+.1f} (score test)")
            ax.legend(fontsize=7, loc="lower right")
        ax.set_ylabel(f"{o} ({LOG_COLUMNS[o]})")
        ax.set_title(rm, fontsize=8, loc="right")
    axes[0].legend(fontsize=7, loc="upper left", ncol=3)
    axes[-1].set_xlabel("time (min)")
    est = ", ".join(f"{k} = {v:.4g}" for k, v in result.values.items())
    est += f"  ({result.intervals.get('method', 'hessian')} intervals)"
    fig.suptitle(f"{title}\n{est}" if title else est, fontsize=9)
    fig.tight_layout()
    save_figure(fig, path, dpi=120)
    plt.close(fig)
