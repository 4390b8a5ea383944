"""The stiction score under a drifting load: model (1) judged against "a healthy valve plus a load".

Why: in the grid fit of :mod:`mdfpyomo.loopid.identify` the noise model is
AR(1) (rho <= 0.9 for a self-regulating process) on top of two past PVs among
the regressors.  A random-walk load at the valve of a FOPDT makes the output
noise ``n = (1 - a) / ((1 - a B)(1 - B)) eps``, which that structure can only
take by giving the process an integrator too (the PV lags are the poles of
both the process and the noise).  The linear valve then cannot fit; model (1)
can: the controller's OP cancels the load, so the net input OP + load is flat
between set-point moves, and a stuck valve's position is flat between slips.
Measured: clean synthetic FOPDT loops with a 3..5 % load at sigma_v 0.05
scored 13 and 31 (f_s 7 %) in the grid fit (docs/stiction-id.md).

Here the process and the noise are decoupled (output error), with the noise
family of :mod:`mdfpyomo.loopid.kind` (``(1 - B)^delta (1 - rho B) / (1 - theta
B)^delta`` whitening: stationary, a random walk, an integrated random walk,
each with white measurement noise on top), the same for the fits with and
without stiction::

    PV(k) = K z_x(k) + c0 [+ c1 k / N] + g_s sin(omega k) + g_c cos(omega k) + n(k)

z_x the process response (lag, d on the grids) to the positions x.  For a
sequence x, ``SSE_a(x)`` = min over (lag, d) and the noise configurations
``C`` of the whitened residuals' sum of squares; with ``C`` the best two
configurations of the linear valve (x = OP) and the best two of the grid's
model (1) fit, so that neither side chooses the noise alone, and

    score_a = 100 ln(SSE_a(OP) / min_{f_s, s0} SSE_a(x(f_s, s0)))

over the f_s of the grid's profile (:func:`load_fit`: the whole profile, its
minimiser and the BIC's parameter count).  With ``load_check="select"`` (the
default of :func:`mdfpyomo.loopid.identify.identify`) this model gives the loop's
score and f_s where its fit without stiction has the lower BIC, and otherwise
bounds the grid's score, min(score, score_a); with ``veto`` the loop's score is
always min(score, score_a).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mdfpyomo.loopid.kind import SKIP, noise_family, whiten
from mdfpyomo.loopid.model import response

#: Noise configurations kept from each side (module docstring).
CONFIGS_PER_SIDE = 2


class LoadProfile:
    """SSE_a of the module docstring for sequences of valve positions of one loop.

    Parameters
    ----------
    y : PV.
    ts : sample period, s.
    kind : ``fopdt`` or ``integrating``.
    lags, delays : the grids of (lag, d), samples.
    omega : the oscillation term's frequency, rad per sample (0: none).
    """

    def __init__(self, y: np.ndarray, ts: float, kind: str, lags, delays, omega: float = 0.0):
        self.y, self.ts, self.kind = np.asarray(y, dtype=float), ts, kind
        self.lags = tuple(lags) if kind == "fopdt" else (math.inf,)
        self.delays = tuple(delays)
        n = len(self.y)
        kk = np.arange(n) + 0.5
        cols = [np.ones(n)] + ([kk / n] if kind == "integrating" else [])
        if omega > 0:
            cols += [np.sin(omega * kk), np.cos(omega * kk)]
        self._shared = np.column_stack(cols)
        self._proj = {}
        self.configs = []

    def _projector(self, nz):
        """(Q, y_perp): the whitened shared columns' orthonormal basis and PV off them."""
        if nz not in self._proj:
            s = whiten(self._shared, *nz)[SKIP:]
            norm = np.linalg.norm(s, axis=0)
            s = s[:, norm > 1e-6 * max(float(norm.max()), 1e-300)]
            q, _ = np.linalg.qr(s) if s.shape[1] else (np.empty((len(s), 0)), None)
            yw = whiten(self.y, *nz)[SKIP:]
            self._proj[nz] = (q, yw - q @ (q.T @ yw))
        return self._proj[nz]

    def _z(self, x: np.ndarray) -> np.ndarray:
        n = len(x)
        cols = []
        for lag in self.lags:
            z0 = response(x, self.kind, lag, 0, self.ts) - x[0]
            for d in self.delays:
                cols.append(np.concatenate([np.full(d, z0[0]), z0[:n - d]]) if d else z0)
        return np.column_stack(cols)

    def _config_fit(self, z: np.ndarray, nz, residuals: bool = False):
        """The best (lag, d) column of ``z`` under noise configuration ``nz``:
        its whitened SSE, and with ``residuals`` the whitened residuals too."""
        q, yp = self._projector(nz)
        zw = whiten(z, *nz)[SKIP:]
        zp = zw - q @ (q.T @ zw)
        zz = np.einsum("nj,nj->j", zp, zp)
        zy = zp.T @ yp
        ok = zz > 1e-12 * max(float(zz.max()), 1e-300)
        gain = np.where(ok, zy ** 2 / np.where(ok, zz, 1.0), 0.0)
        j = int(np.argmax(gain))
        sse = float(yp @ yp - gain[j])
        if not residuals:
            return sse
        return sse, (yp - zp[:, j] * (zy[j] / zz[j]) if ok[j] else yp)

    def sse_by_config(self, x: np.ndarray, configs) -> dict:
        """{config: min over (lag, d) of the whitened SSE} for the positions ``x``."""
        z = self._z(x)
        return {nz: self._config_fit(z, nz) for nz in configs}

    def residuals(self, x: np.ndarray) -> np.ndarray:
        """The whitened residuals of the best (noise configuration, lag, d) for the
        positions ``x``, as the SSE of :meth:`sse_by_config` sums them."""
        z = self._z(x)
        return min((self._config_fit(z, nz, residuals=True) for nz in self.configs),
                   key=lambda fit: fit[0])[1]

    def choose_configs(self, xs) -> list:
        """The best CONFIGS_PER_SIDE noise configurations of each sequence in ``xs``."""
        chosen = []
        family = noise_family()
        for x in xs:
            sse = self.sse_by_config(x, family)
            for nz in sorted(sse, key=sse.get)[:CONFIGS_PER_SIDE]:
                if nz not in chosen:
                    chosen.append(nz)
        self.configs = chosen
        return chosen

    def sse(self, x: np.ndarray) -> float:
        """SSE_a(x) over the chosen configurations (:meth:`choose_configs` first)."""
        return min(self.sse_by_config(x, self.configs).values())


@dataclass(frozen=True)
class LoadFit:
    """The drifting-load model's profile over the grid's f_s values (OP units).

    Attributes
    ----------
    score : score_a of the module docstring.
    f_s : its minimiser, OP units (0: the linear valve is best).
    s0 : the start position there, in units of f_s.
    sse0, sse_min : SSE_a of the linear valve and at the minimiser.
    n : whitened samples behind each SSE_a.
    n_params : the model's parameters besides f_s and s0 (for a BIC).
    profile : f_s -> SSE_a (0 included).
    model : the :class:`LoadProfile` (its noise configurations chosen), for other
        position sequences (He's model).
    """

    score: float
    f_s: float
    s0: float
    sse0: float
    sse_min: float
    n: int
    n_params: int
    profile: dict
    model: object = None


def load_fit(fitter, prof: dict, kind: str, cfg, omega: float) -> LoadFit:
    """The profile of the module docstring's model over the f_s of ``prof``.

    ``fitter`` is the grid's inner fit (its ``u``, ``y``, ``ts`` and ``positions``),
    ``prof`` its profile (f_s -> (SSE, params)): every f_s of it is tried with the
    start position the grid fit chose there.
    """
    lp = LoadProfile(fitter.y, fitter.ts, kind, cfg.lags, cfg.delays, omega)
    best_f = min(prof, key=lambda f: prof[f][0])
    x_best = fitter.positions(best_f, prof[best_f][1]["s0"], prof[best_f][1].get("f_d", 0.0))
    lp.choose_configs([fitter.u, x_best])
    sse0 = lp.sse(fitter.u)
    seen = {}
    out = {0.0: sse0}
    best = (sse0, 0.0)
    for f in sorted(prof):
        if f <= 0:
            continue
        x = fitter.positions(f, prof[f][1]["s0"])
        key = x.tobytes()
        if key not in seen:
            seen[key] = lp.sse(x)
        out[f] = seen[key]
        if seen[key] < best[0]:
            best = (seen[key], f)
    score = 100.0 * math.log(max(sse0, 1e-300) / max(best[0], 1e-300))
    # K, c0 and c1 (integrator) or the lag (FOPDT); the oscillation's two; d; the
    # noise's delta, rho, theta
    n_params = 3 + (2 if omega > 0 else 0) + 1 + 3
    return LoadFit(score=score, f_s=best[1], s0=prof[best[1]][1]["s0"] if best[1] else 0.0,
                   sse0=float(sse0), sse_min=float(best[0]), n=len(fitter.y) - SKIP,
                   n_params=n_params, profile=out, model=lp)


def load_score(fitter, prof: dict, kind: str, cfg, omega: float) -> tuple[float, float]:
    """(score_a, f_s of its minimiser in OP units) of the module docstring (:func:`load_fit`)."""
    lf = load_fit(fitter, prof, kind, cfg, omega)
    return lf.score, lf.f_s
