"""The process kind of a loop of unknown kind: FOPDT or integrator, with one disturbance model for both.

Why a model of its own: in the fits of :mod:`mdfpyomo.loopid.identify` the two
past PVs are regressors (an ARX part), so the FOPDT fit's poles are those of
``K z / (1 - phi_1 B - phi_2 B^2)``; with phi_1 near 1 and a short lag it *is* an
integrator (``PV(k) - PV(k-1) = K ts x(k-1-d)``), and it carries an integrated
load in the same ARX part.  The integrator's fit cannot return the favour (its
AR(1) whitening, rho <= 0.995, cannot whiten the doubly integrated random walk
that a load at the valve becomes), so the FOPDT nests the integrator and wins
the BIC on integrators with a slow load (docs/stiction-id.md measured 23 of 36
synthetic integrators taken for a FOPDT, 17 of 18 with a load).

Here both kinds are output-error models with the *same* noise family, so
neither nests the other.  With the positions x (the kind's own fit with
stiction), for each (lag, d) of the grids::

    PV(k) = K z(k) + c0 [+ c1 k / N] + g_s sin(omega k) + g_c cos(omega k)
            + sum_j b_j z_j(k) + n(k)

- z: the process response to x (:func:`mdfpyomo.loopid.model.response`: a
  first-order lag, or an integrator);
- z_j: the same response to the slow load basis at the valve, the DCT
  cosines cos(pi j (k + 1/2) / N), j = 1..m (so an integrator's load is
  integrated as its valve's position is: the "integrated load" term);
- omega: PV's periodogram peak (an external oscillation);
- n: ARIMA-type noise, the same family for both kinds, whitened by

      e(k) = (1 - B)^delta (1 - rho B) / (1 - theta B)^delta  n(k),

  delta in {0, 1, 2} (stationary, a random walk, an integrated random walk),
  rho an AR pole, theta the MA root that measurement noise on top of a
  random walk gives (white plus a random walk is IMA(1, 1)).

The linear coefficients by least squares on the whitened columns (those the
differencing annihilates dropped); the filters are monic, so the innovations'
Gaussian log-likelihood is N ln SSE up to a constant, and

    BIC = N ln SSE + p ln N,   p = the kept columns, + 1 for the FOPDT's lag

over (lag, d, delta, rho, theta); the lower BIC names the kind.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.signal import lfilter

from mdfpyomo.loopid.model import response

#: delta of the noise family (the differencing order).
DELTAS = (0, 1, 2)
#: rho (AR pole) of the noise family.
RHOS = (0.0, 0.5, 0.9)
#: theta (MA root) of the noise family, for delta > 0.
THETAS = (0.0, 0.5, 0.8, 0.95)
#: Slow load cosines at the valve.
LOAD_TERMS = 4
#: Samples left out at the start (the filters' transient, the largest dead time).
SKIP = 20


def noise_family() -> list[tuple[int, float, float]]:
    """The (delta, rho, theta) of the shared noise family (module docstring)."""
    return [(dl, r, t) for dl in DELTAS for r in RHOS for t in THETAS
            if not (dl == 0 and t > 0)]


def whiten(a: np.ndarray, delta: int, rho: float, theta: float) -> np.ndarray:
    """(1 - B)^delta (1 - rho B) / (1 - theta B)^delta applied to ``a`` along axis 0."""
    num, den = np.array([1.0]), np.array([1.0])
    for _ in range(delta):
        num = np.convolve(num, [1.0, -1.0])
        den = np.convolve(den, [1.0, -theta])
    num = np.convolve(num, [1.0, -rho])
    return lfilter(num, den, a, axis=0)


def kind_bic(y: np.ndarray, x: np.ndarray, ts: float, kind: str, lags, delays,
             omega: float = 0.0, load_terms: int = LOAD_TERMS) -> tuple[float, dict]:
    """The BIC of the module docstring for one kind, and its best (lag, d, noise).

    Parameters
    ----------
    y : PV, PV units.
    x : valve positions, OP units (the kind's fit with stiction, or OP).
    ts : sample period, s.
    kind : ``fopdt`` or ``integrating``.
    lags : FOPDT time constants, samples (ignored for an integrator).
    delays : dead times, samples.
    omega : the oscillation's frequency, rad per sample (0: no such columns).
    load_terms : slow load cosines at the valve.
    """
    n = len(y)
    kk = np.arange(n) + 0.5
    fixed = [np.ones(n)] + ([kk / n] if kind == "integrating" else [])
    if omega > 0:
        fixed += [np.sin(omega * kk), np.cos(omega * kk)]
    cosines = [np.cos(math.pi * j * kk / n) for j in range(1, load_terms + 1)]
    family = noise_family()
    wy = {nz: whiten(y, *nz)[SKIP:] for nz in family}
    m = n - SKIP
    best = (math.inf, {})
    for lag in (lags if kind == "fopdt" else (math.inf,)):
        for d in delays:
            cols = [response(x, kind, lag, d, ts) - x[0]] + fixed
            cols += [response(c, kind, lag, d, ts) - c[0] for c in cosines]
            R = np.column_stack(cols)
            for nz in family:
                rw = whiten(R, *nz)[SKIP:]
                norm = np.linalg.norm(rw, axis=0)
                keep = norm > 1e-6 * max(float(norm.max()), 1e-300)
                rw = rw[:, keep]
                theta, *_ = np.linalg.lstsq(rw, wy[nz], rcond=None)
                e = wy[nz] - rw @ theta
                p = int(keep.sum()) + (1 if kind == "fopdt" else 0)
                bic = m * math.log(max(float(e @ e), 1e-300)) + p * math.log(m)
                if bic < best[0]:
                    best = (bic, {"lag": lag, "d": d, "delta": nz[0], "rho": nz[1],
                                  "theta": nz[2], "K": float(theta[0])})
    return best


def select_kind(y: np.ndarray, positions: dict, ts: float, lags, delays,
                omega: float = 0.0) -> tuple[str, dict]:
    """The kind with the lower :func:`kind_bic`; ``positions`` maps kind -> its x.

    Returns
    -------
    (kind, {kind: (bic, best)}).
    """
    out = {k: kind_bic(y, x, ts, k, lags, delays, omega) for k, x in positions.items()}
    return min(out, key=lambda k: out[k][0]), out
