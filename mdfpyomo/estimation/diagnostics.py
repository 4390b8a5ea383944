"""Residual diagnostics of a fit: autocorrelation, residual/noise ratio, level shifts.

Per output y, with e_k = y_k^meas - y_k(theta_hat) over the fitted rows:

- ``ratio`` = RMS(e) / sigma_y: about 1 when the model explains the data up
  to the sensor noise; well above 1 the residual is model error.
- ``lag1`` = rho_1 of e, and ``tau_int`` (samples), the integrated
  autocorrelation time (:func:`mdfpyomo.estimation.hac.integrated_time`),
  with ``n_eff`` = n / tau_int, the number of independent samples the
  residuals are worth.

An unmodelled X0 step (the level shift an X0 step leaves in the residuals):
an autocorrelation-robust score test, at the fit's optimum, for one extra
unknown, a step of X0 at time T, over candidate times T that leave at least
:data:`SHIFT_TRIM` of the fitted rows on either side (:func:`break_test`).
A step is reported when sup_T LM_T > :data:`BREAK_LM` and the step is at
least :data:`BREAK_MIN_STEP` points of X0.  (A plain two-segment test on the
X_f residuals was tried first: on a model log with a 3-point X0 step its
HAC t-statistic stayed below 3, because the residuals' own autocorrelation,
the step included, swamps it.)
"""

from __future__ import annotations

import numpy as np

from mdfpyomo.estimation.hac import (andrews_bandwidth, autocorrelation, integrated_time,
                                     long_run_sum)

#: Residual/noise ratio above which the warning says model error dominates.
RATIO_LIMIT = 3.0
#: Least fraction of the fitted rows on each side of a candidate X0 step.
SHIFT_TRIM = 0.05
#: Candidate X0 step times of the score test, at most this many.
BREAK_CANDIDATES = 48
#: sup-LM above which an X0 step is reported (above the 1 % critical value,
#: about 12, of Andrews' (1993) sup test for one restriction, 5 % trimming).
BREAK_LM = 13.0
#: Least size of a reported X0 step, points of X0 (% wet basis).
BREAK_MIN_STEP = 1.0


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


def break_grid(n: int) -> np.ndarray:
    """Candidate X0 step samples: at most :data:`BREAK_CANDIDATES`, :data:`SHIFT_TRIM` from either end."""
    lo = max(int(np.ceil(SHIFT_TRIM * n)), 1)
    hi = n - lo
    step = max(1, (hi - lo) // BREAK_CANDIDATES)
    return np.arange(lo, hi + 1, step)


def break_test(J: np.ndarray, Jb: np.ndarray, r: np.ndarray, sample: np.ndarray, n: int,
               A: np.ndarray, bandwidth: int, times: np.ndarray) -> dict:
    """Autocorrelation-robust score (LM) test for an unmodelled X0 step (docs/estimation.md).

    At the fit's optimum, add one unknown: an X0 step delta at time T.  With
    J the residuals' sensitivities to the fit's dofs, j_T to delta, the
    per-sample scores g_k = J_k' r_k, h_k = j_T,k' r_k, the part of h not
    explained by the dofs h~_k = h_k - g_k' A^-1 a (a = J' j_T), and V the
    Bartlett long-run sum of j~_k' r~_k with j~ = j_T - J A^-1 a and r~ the
    residuals with the step fitted (the Wald form: the step does not inflate
    V), its bandwidth by Andrews' rule::

        LM_T = (sum_k h_k)^2 / V,     delta_T = -sum_k h_k / (j_T' j_T - a' A^-1 a)

    (delta_T is one Gauss-Newton step for the step size).  The test is
    sup_T LM_T over the candidate times.

    Parameters
    ----------
    J : (N_obs, p) residual sensitivities to the dofs; Jb : (N_obs, m) to
        an X0 step at each candidate time.
    r : (N_obs,) weighted residuals; sample : (N_obs,) their sample index.
    n : samples; A : (p, p) Hessian of Phi / 2; bandwidth : unused (each
        candidate's own Andrews bandwidth is used).
    times : (m,) the candidate times, s.

    Returns
    -------
    dict: ``time_s``, ``step`` (X0 points), ``lm``, ``significant`` and the
    ``lm_by_time`` list.
    """
    p = J.shape[1]
    Ainv = np.linalg.pinv(0.5 * (A + A.T))
    a = J.T @ Jb                                   # (p, m)
    jt = Jb - J @ (Ainv @ a)                       # j~: the step's direction, dofs out
    S = np.zeros(Jb.shape[1])
    info = np.einsum("ij,ij->j", Jb, Jb) - np.einsum("ij,ij->j", a, Ainv @ a)
    lm = np.zeros(len(times))
    for j in range(len(times)):
        S[j] = float(Jb[:, j] @ r)
        if not info[j] > 0:
            continue
        # residuals with the step fitted (one Gauss-Newton step), so that the
        # step itself does not inflate the long-run variance (Andrews 1993)
        r_u = r + jt[:, j] * (-S[j] / info[j])
        h = np.zeros((n, 1))
        np.add.at(h[:, 0], sample, jt[:, j] * r_u)
        L = andrews_bandwidth(h)
        V = float(long_run_sum(h, L)[0, 0]) * n / max(n - p - 1, 1)
        lm[j] = S[j] ** 2 / V if V > 0 else 0.0
    best = int(np.argmax(lm))
    step = float(-S[best] / info[best]) if info[best] > 0 else float("nan")
    return {"time_s": float(times[best]), "step": step, "lm": float(lm[best]),
            "significant": bool(lm[best] > BREAK_LM and abs(step) >= BREAK_MIN_STEP),
            "lm_by_time": [[float(t), float(v)] for t, v in zip(times, lm)]}


def diagnose(residuals: dict, sigma: dict) -> dict:
    """Per-output residual statistics.

    Parameters
    ----------
    residuals : output -> residuals of its fitted rows (log units).
    sigma : output -> sensor-noise level.

    Returns
    -------
    {"outputs": {output: :func:`series_stats`}}; the fit adds ``x0_step``
    (:func:`break_test`, None without it).
    """
    return {"outputs": {o: series_stats(residuals[o], sigma[o]) for o in residuals}}


def warnings(diag: dict, method: str, x0_piecewise: bool) -> list[str]:
    """One-line warnings from the diagnostics: model error dominates, an X0 step.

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
    st = diag.get("x0_step")
    if st is not None and st["significant"]:
        more = " (X0 is already piecewise: add a break there)" if x0_piecewise else ""
        lines.append(f"the residuals show an unmodelled X0 step of {st['step']:+.1f} points at "
                     f"t = {st['time_s']:.0f} s (score test {st['lm']:.0f} > {BREAK_LM:g}, "
                     f"robust to the autocorrelation): it biases the estimates{more}; fit X0 "
                     f"piecewise with --x0-breaks {st['time_s']:.0f} or --x0-segments N")
    return lines
