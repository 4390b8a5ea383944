"""Autocorrelation-robust (HAC) covariance of a least-squares estimate (docs/estimation.md).

Weighted nonlinear least squares over the samples k = 1..n of a log, with
r_k the vector of the weighted residuals (y_k^meas - y_k(d)) / sigma_y of
sample k and J_k = d r_k / d d its rows of the Jacobian (d: every degree of
freedom)::

    Phi(d) = sum_k r_k' r_k,      g_k = J_k' r_k  (the score of sample k)

At the optimum sum_k g_k = 0, and to first order the estimate moves with the
data by d_hat - d_0 = -A^-1 sum_k g_k with A = H_Phi / 2 (= J'J in
Gauss-Newton form; here the reduced Hessian of Phi / 2).  So::

    Cov(d_hat) = A^-1 B A^-1,     B = Var(sum_k g_k) = n * (long-run covariance of g)

When the errors are white with the assumed sigma, B = J'J = A and this is
the usual (J'WJ)^-1.  When they are autocorrelated (model error), B holds
the lagged outer products too, which the Newey-West (1987) estimator sums
with the Bartlett kernel::

    B_hat = G_0 + sum_{l=1}^{L} (1 - l / (L + 1)) (G_l + G_l'),   G_l = sum_{k>l} g_k g_{k-l}'

which is positive semi-definite for any bandwidth L.  L is chosen by
Andrews' (1991) AR(1) plug-in rule for the Bartlett kernel: fit
g_k,a = rho_a g_k-1,a + e to each standardized score component a, then::

    alpha = sum_a 4 rho_a^2 / ((1 - rho_a)^6 (1 + rho_a)^2)
            / sum_a 1 / (1 - rho_a)^4
    L = 1.1447 (alpha n)^(1/3)

(rounded up, at most n - 1).  The 95 % intervals use the fixed-b critical
value of Kiefer and Vogelsang (2005) for the Bartlett kernel with
b = L / n instead of 1.96::

    c(b) = 1.96 + 2.9694 b + 0.4160 b^2 - 0.5324 b^3

which corrects the Bartlett estimator's downward bias and randomness when
the bandwidth is a sizeable share of the log (strong autocorrelation);
c -> 1.96 as b -> 0 (white residuals).  The components are standardized (Andrews
weights them by sigma_a^4, which would let the parameter with the largest
units choose the bandwidth).  A small-sample factor n / (n - n_d) is applied.

The effective sample size of one residual series: with rho_l its
autocorrelation, the integrated autocorrelation time is
tau_int = 1 + 2 sum_{l=1}^{M} rho_l (Sokal's window: the smallest M with
M >= 5 tau_int(M)), and n_eff = n / tau_int.  For an AR(1) series with
coefficient phi, tau_int = (1 + phi) / (1 - phi): the variance of its mean is
sigma^2 / n * tau_int = sigma^2 / n_eff.
"""

from __future__ import annotations

import numpy as np

#: Andrews' (1991) constant of the Bartlett kernel's optimal bandwidth.
ANDREWS_BARTLETT = 1.1447
#: AR(1) coefficients are clipped here so that the plug-in stays finite.
RHO_MAX = 0.99
#: Sokal's window constant for the integrated autocorrelation time.
SOKAL_C = 5.0


def fixed_b_critical(b: float) -> float:
    """Two-sided 95 % critical value of a Bartlett-HAC t-statistic at bandwidth ratio b = L / n.

    Kiefer & Vogelsang (2005), their fitted polynomial for the Bartlett
    kernel (97.5 % quantile); b is clipped to [0, 1].
    """
    b = float(min(max(b, 0.0), 1.0))
    return 1.959963984540054 + 2.9694 * b + 0.4160 * b ** 2 - 0.5324 * b ** 3


def autocorrelation(x: np.ndarray, max_lag: int | None = None) -> np.ndarray:
    """Sample autocorrelation rho_0..rho_max_lag of a series (mean removed, FFT).

    Parameters
    ----------
    x : 1-D series (any units).
    max_lag : last lag (default n - 1).

    Returns
    -------
    array of length max_lag + 1, rho_0 = 1 (all zeros but rho_0 for a constant series).
    """
    x = np.asarray(x, dtype=float)
    n = len(x)
    max_lag = n - 1 if max_lag is None else min(max_lag, n - 1)
    x = x - x.mean()
    size = 1 << int(np.ceil(np.log2(2 * n)))
    f = np.fft.rfft(x, size)
    acov = np.fft.irfft(f * np.conj(f), size)[: max_lag + 1]
    if acov[0] <= 0:
        out = np.zeros(max_lag + 1)
        out[0] = 1.0
        return out
    return acov / acov[0]


def integrated_time(x: np.ndarray) -> float:
    """Integrated autocorrelation time tau_int of a series, in samples (>= 1 / n).

    tau_int = 1 + 2 sum_{l=1}^{M} rho_l with Sokal's automatic window M (the
    smallest M with M >= 5 tau_int(M)); 1 for white noise, (1 + phi) / (1 - phi)
    for AR(1).  A negatively correlated series gives tau_int < 1; the result
    is kept within [1 / n, n].
    """
    x = np.asarray(x, dtype=float)
    n = len(x)
    if n < 3:
        return 1.0
    rho = autocorrelation(x)
    tau = 2.0 * np.cumsum(rho) - 1.0   # tau(M) = 1 + 2 sum_{l=1}^M rho_l
    ok = np.arange(len(tau)) >= SOKAL_C * tau
    m = int(np.argmax(ok)) if ok.any() else len(tau) - 1
    return float(min(max(tau[m], 1.0 / n), float(n)))


def andrews_bandwidth(scores: np.ndarray) -> int:
    """Bartlett-kernel bandwidth L by Andrews' AR(1) plug-in rule (module docstring).

    Parameters
    ----------
    scores : (n, p) per-sample scores g_k.

    Returns
    -------
    int L, 0 <= L <= n - 1.
    """
    g = np.asarray(scores, dtype=float)
    n = g.shape[0]
    if n < 3:
        return 0
    num = den = 0.0
    for a in range(g.shape[1]):
        x = g[:, a] - g[:, a].mean()
        ss = float(x[:-1] @ x[:-1])
        if ss <= 0:
            continue
        rho = float(np.clip((x[1:] @ x[:-1]) / ss, -RHO_MAX, RHO_MAX))
        num += 4 * rho ** 2 / ((1 - rho) ** 6 * (1 + rho) ** 2)
        den += 1 / (1 - rho) ** 4
    if den <= 0 or num <= 0:
        return 0
    L = ANDREWS_BARTLETT * (num / den * n) ** (1.0 / 3.0)
    return int(min(np.ceil(L), n - 1))


def long_run_sum(scores: np.ndarray, bandwidth: int) -> np.ndarray:
    """Bartlett-weighted sum of lagged outer products, B_hat of the module docstring.

    Parameters
    ----------
    scores : (n, p) per-sample scores g_k (not demeaned: at the optimum of
        the least squares they sum to zero).
    bandwidth : L >= 0 (0 gives the white-noise sum G_0).

    Returns
    -------
    (p, p) symmetric positive semi-definite array.
    """
    g = np.asarray(scores, dtype=float)
    B = g.T @ g
    for lag in range(1, int(bandwidth) + 1):
        G = g[lag:].T @ g[:-lag]
        B += (1.0 - lag / (bandwidth + 1.0)) * (G + G.T)
    return 0.5 * (B + B.T)


def sandwich(A: np.ndarray, scores: np.ndarray, bandwidth: int | None = None,
             n_dof: int | None = None) -> tuple[np.ndarray, int]:
    """HAC covariance A^-1 B_hat A^-1 of a least-squares estimate.

    Parameters
    ----------
    A : (p, p) Hessian of Phi / 2 at the optimum (J'J in Gauss-Newton form).
    scores : (n, p) per-sample scores g_k = J_k' r_k, r_k weighted residuals.
    bandwidth : Bartlett bandwidth L (default :func:`andrews_bandwidth`).
    n_dof : degrees of freedom for the factor n / (n - n_dof) (default p).

    Returns
    -------
    (covariance (p, p), bandwidth used).
    """
    g = np.asarray(scores, dtype=float)
    n, p = g.shape
    L = andrews_bandwidth(g) if bandwidth is None else int(bandwidth)
    B = long_run_sum(g, L)
    k = p if n_dof is None else n_dof
    B *= n / max(n - k, 1)
    A = 0.5 * (A + A.T)
    w, V = np.linalg.eigh(A)
    good = w > max(abs(w).max(), 1e-300) * 1e-14
    Ainv = (V[:, good] / w[good]) @ V[:, good].T
    C = Ainv @ B @ Ainv
    return 0.5 * (C + C.T), L
