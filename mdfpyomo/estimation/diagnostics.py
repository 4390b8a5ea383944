"""Residual diagnostics of a fit: autocorrelation, residual/noise ratio, level shifts.

Per output y, with e_k = y_k^meas - y_k(theta_hat) over the fitted rows:

- ``ratio`` = RMS(e) / sigma_y: about 1 when the model explains the data up
  to the sensor noise; well above 1 the residual is model error.
- ``lag1`` = rho_1 of e, and ``tau_int`` (samples), the integrated
  autocorrelation time (:func:`mdfpyomo.estimation.hac.integrated_time`),
  with ``n_eff`` = n / tau_int, the number of independent samples the
  residuals are worth.

Level shift of the X_f residuals (an unmodelled step such as an X0 step):
the split k* maximising the CUSUM |sum_{i<k} (e_i - mean e)| (equivalently
|mean_after - mean_before| sqrt(n1 n2 / n)), over splits leaving at least
:data:`SHIFT_TRIM` of the rows on each side, and its statistic::

    t = (mean(e[k*:]) - mean(e[:k*])) / (s_lr sqrt(1 / n1 + 1 / n2))

with s_lr^2 = var(e') tau_int(e'), e' the residuals demeaned per side (so
the step itself does not inflate the long-run variance).  A shift is
reported when |t| > :data:`SHIFT_T` (beyond the 1 % critical value 3.6 of
Andrews' (1993) sup-Wald test with 5 % trimming, i.e. significant even
with the residuals' autocorrelation) and the shift exceeds
:data:`SHIFT_SIGMAS` sensor-noise levels (it matters in units the user sees).
"""

from __future__ import annotations

import numpy as np

from mdfpyomo.estimation.hac import autocorrelation, integrated_time

#: Residual/noise ratio above which the warning says model error dominates.
RATIO_LIMIT = 3.0
#: Least fraction of the fitted rows on each side of a level shift.
SHIFT_TRIM = 0.05
#: |t| of a level shift above which it is reported.
SHIFT_T = 4.0
#: Least size of a reported level shift, in sensor-noise levels sigma_y.
SHIFT_SIGMAS = 3.0
#: Output whose residuals are tested for a level shift (X0 steps show there first).
SHIFT_OUTPUT = "X_f"


def series_stats(e: np.ndarray, sigma: float) -> dict:
    """RMS, ratio to the noise, lag-1 autocorrelation, tau_int and n_eff of one residual series.

    Parameters
    ----------
    e : residuals y_meas - y_model of the fitted rows, log units.
    sigma : the output's sensor-noise standard deviation, log units.
    """
    e = np.asarray(e, dtype=float)
    n = len(e)
    rms = float(np.sqrt(np.mean(e ** 2))) if n else float("nan")
    rho1 = float(autocorrelation(e, 1)[1]) if n > 2 else 0.0
    tau = integrated_time(e)
    return {"rms": rms, "ratio": rms / sigma, "lag1": rho1, "tau_int": tau,
            "n": n, "n_eff": n / tau}


def level_shift(e: np.ndarray, times: np.ndarray, sigma: float) -> dict | None:
    """The most likely level shift of a residual series (module docstring).

    Parameters
    ----------
    e : residuals of the fitted rows, log units.
    times : their times, s.
    sigma : the sensor-noise level of the output, log units.

    Returns
    -------
    dict with ``time_s`` (first row after the shift), ``shift`` (after minus
    before, log units), ``t`` and ``significant`` (bool); None for fewer than
    40 rows.
    """
    e = np.asarray(e, dtype=float)
    n = len(e)
    if n < 40:
        return None
    lo = max(int(np.ceil(SHIFT_TRIM * n)), 2)
    k = np.arange(lo, n - lo + 1)
    cusum = np.cumsum(e - e.mean())
    k_star = int(k[np.argmax(np.abs(cusum[k - 1]))])
    before, after = e[:k_star], e[k_star:]
    shift = float(after.mean() - before.mean())
    dem = np.concatenate([before - before.mean(), after - after.mean()])
    s_lr = float(np.sqrt(dem.var() * integrated_time(dem)))
    se = s_lr * np.sqrt(1.0 / len(before) + 1.0 / len(after))
    t = shift / se if se > 0 else float("inf")
    return {"time_s": float(times[k_star]), "shift": shift, "t": float(t),
            "significant": bool(abs(t) > SHIFT_T and abs(shift) > SHIFT_SIGMAS * sigma)}


def diagnose(residuals: dict, times: dict, sigma: dict) -> dict:
    """Per-output statistics and the level-shift test of :data:`SHIFT_OUTPUT`.

    Parameters
    ----------
    residuals : output -> residuals of its fitted rows (log units).
    times : output -> their times, s.
    sigma : output -> sensor-noise level.

    Returns
    -------
    {"outputs": {output: :func:`series_stats`}, "level_shift": dict or None}
    """
    out = {o: series_stats(residuals[o], sigma[o]) for o in residuals}
    shift = None
    if SHIFT_OUTPUT in residuals:
        shift = level_shift(residuals[SHIFT_OUTPUT], times[SHIFT_OUTPUT], sigma[SHIFT_OUTPUT])
        if shift is not None:
            shift["output"] = SHIFT_OUTPUT
    return {"outputs": out, "level_shift": shift}


def warnings(diag: dict, method: str, x0_piecewise: bool) -> list[str]:
    """One-line warnings from :func:`diagnose`: model error dominates, a level shift.

    Parameters
    ----------
    diag : the diagnostics.
    method : the interval method used (``hessian``, ``hac``, ``bootstrap``).
    x0_piecewise : whether X0 was already fitted piecewise.
    """
    lines = []
    stats = diag["outputs"]
    worst = max(stats, key=lambda o: stats[o]["ratio"]) if stats else None
    if worst is not None and stats[worst]["ratio"] > RATIO_LIMIT:
        s = stats[worst]
        remedy = ("the Hessian intervals assume white noise and are too narrow: use "
                  "--intervals hac or bootstrap" if method == "hessian" else
                  f"the {method} intervals account for the autocorrelation, but read the "
                  "estimates as the best this model structure allows")
        lines.append(f"model error dominates: the {worst} residuals are {s['ratio']:.1f}x the "
                     f"sensor noise (lag-1 autocorrelation {s['lag1']:.2f}, {s['n_eff']:.0f} "
                     f"effective of {s['n']} samples); {remedy}")
    sh = diag.get("level_shift")
    if sh is not None and sh["significant"]:
        t_break = sh["time_s"]
        more = (" (X0 is already piecewise: add a break there)" if x0_piecewise else "")
        lines.append(f"the {sh['output']} residuals shift by {sh['shift']:+.2f} part-way through, "
                     f"at t = {t_break:.0f} s (t-statistic {sh['t']:.1f} with their "
                     f"autocorrelation): an unmodelled step (X0?) biases the estimates{more}; "
                     f"fit X0 piecewise with --x0-breaks {t_break:.0f} or --x0-segments N")
    return lines
