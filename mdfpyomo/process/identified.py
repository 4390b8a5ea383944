"""From an identified loop (``mdfpyomo stiction``) to the numbers of a :class:`LoopModel`.

The identification (:mod:`mdfpyomo.loopid.identify`) fits the process with an
ARX noise part, which is right for scoring stiction but is not a simulation
model.  Here the process is re-fitted in output-error form on the valve
positions x(k) that the identification's model (1) gives, with its process
kind and its dead time d, so that the controller's model simulates PV from
the valve alone::

    FOPDT:       z(k) = a z(k-1) + (1 - a) x(k-1-d),  PV(k) ~ K z(k) + c0,   a = exp(-ts/T)
    integrating: z(k) = z(k-1) + ts (x(k-1-d) - x(0)),  PV(k) ~ K z(k) + c0 + c1 k,
                 u_bal = x(0) - c1 / (K ts)

(the zero-order-hold discretisation of the block of :mod:`mdfpyomo.process.loop_model`),
T on a geometric grid and d within two samples of the identification's, K,
c0, c1 by least squares together with four slow cosines cos(pi j k / n) that
take a load drifting under the loop (which would otherwise bias K).  A log whose PV never
moved (or whose fit has no gain) has no process to model: one error.  The residual r = PV - PV^ gives the noise: the
measurement noise from its sample-to-sample differences, std(diff r)/sqrt 2,
and the load's random walk from its 10-sample moving average, as % of valve
(:func:`noise_levels`).  Rough, and said so in docs/own-process.md.  The loop's own PI
is read from the log where the log shows one (:func:`mdfpyomo.control.pi.pi_from_log`,
in % of the span per PV unit).
"""

from __future__ import annotations

import math

import numpy as np

from mdfpyomo.control.pi import pi_from_log
from mdfpyomo.parameters import ParameterError
from mdfpyomo.process.loop_model import LoopModel

#: Time constants tried, samples.
LAGS = np.geomspace(0.3, 300.0, 80)
#: Slow cosines on which a drifting load is fitted with the process.
DRIFT_TERMS = 4


def _response(x: np.ndarray, kind: str, lag: float, d: int, ts: float) -> np.ndarray:
    xd = np.concatenate([np.full(d + 1, x[0]), x[:len(x) - d - 1]])  # x(k-1-d)
    if kind == "integrating":
        return np.cumsum(xd - x[0]) * ts
    a = math.exp(-1.0 / lag)
    z = np.empty_like(xd)
    prev = x[0]
    for k, v in enumerate(xd):
        prev = a * prev + (1.0 - a) * v
        z[k] = prev
    return z


def drift_basis(n: int, m: int = DRIFT_TERMS) -> np.ndarray:
    """The slow cosines cos(pi j k / n), j = 1..m, that a drifting load is fitted on."""
    k = np.arange(n)
    return np.column_stack([np.cos(np.pi * j * k / n) for j in range(1, m + 1)])


def fit_output_error(x: np.ndarray, pv: np.ndarray, ts: float, kind: str,
                     d0: int) -> dict:
    """The output-error fit (module docstring); returns K, T, c0, u_bal, delay, residual.

    A slow load drifting under the loop is fitted with the process, on
    :data:`DRIFT_TERMS` slow cosines, so that it does not bias K (the residual
    returned keeps the drift, for the noise estimate).
    """
    n = len(pv)
    basis = drift_basis(n)
    best = None
    lags = LAGS if kind == "fopdt" else [1.0]
    for d in range(max(0, d0 - 2), d0 + 3):
        for lag in lags:
            z = _response(x, kind, float(lag), d, ts)
            cols = [z, np.ones(n)] + ([np.arange(n, dtype=float)] if kind == "integrating" else [])
            A = np.column_stack(cols + [basis])
            theta, *_ = np.linalg.lstsq(A, pv, rcond=None)
            r = pv - A @ theta
            sse = float(r @ r)
            if best is None or sse < best[0]:
                best = (sse, lag, d, theta, A)
    _, lag, d, theta, A = best
    q = 2 if kind == "fopdt" else 3
    K = float(theta[0])
    residual = pv - A[:, :q] @ theta[:q]
    out = {"K": K, "delay": int(d), "c0": float(theta[1]), "residual": residual}
    if kind == "fopdt":
        out.update(T=float(lag * ts), u_bal=0.0)
    else:
        # z sums x - x(0), so c1 carries K ts x(0) too
        out.update(T=0.0, u_bal=float(x[0] - theta[2] / (K * ts)) if K else float(x[0]))
    return out


def noise_levels(r: np.ndarray, K: float, kind: str, ts: float) -> tuple[float, float]:
    """(measurement noise in PV units, load random walk in % per sample) from a residual.

    The load seen at the valve is r's w-sample moving average over K (FOPDT),
    or its rate over K ts (an integrator integrates the load); its random
    walk's deviation per sample is that of its w-sample increments over sqrt(w).
    """
    noise = float(np.std(np.diff(r)) / math.sqrt(2.0))
    w = min(10, max(len(r) // 5, 1))
    slow = np.convolve(r, np.ones(w) / w, mode="valid")[::w]
    load = slow / K if kind == "fopdt" else np.diff(slow) / (w * ts * K)
    if len(load) < 3:
        return noise, 0.0
    return noise, float(np.std(np.diff(load)) / math.sqrt(w))


def _model1_band(res: dict) -> float:
    """The band of model (1), the valve the controller and the loop's plant use: the
    identification's model (1) fit where He's two-parameter model won the BIC."""
    v = res.get("f_s_model1")
    return float(v) if v is not None and math.isfinite(v) else float(res["f_s"])


def loop_model_from_result(res: dict, name: str | None = None) -> LoopModel:
    """The :class:`LoopModel` of one identified loop.

    Parameters
    ----------
    res : a result of :func:`mdfpyomo.loopid.batch.run_file` (with its ``series``,
        ``params``, ``process``, ``f_s``, ``sticky``).
    name : the model's name (default the loop's tag or file name).

    The valve positions and OP are taken in % of the OP span (the span of
    the identification); f_s is the identified band of model (1) if the loop
    was found sticky (its model (1) fit's where He's model won), else 0 (a
    healthy valve).
    """
    from mdfpyomo.loopid.identify import op_span

    s = res["series"]
    op = np.asarray(s["op"], dtype=float)
    pv = np.asarray(s["pv"], dtype=float)
    sp = np.asarray(s["sp"], dtype=float)
    t = np.asarray(s["time_s"], dtype=float)
    ts = float(np.median(np.diff(t)))
    lo, span = op_span(op)
    x = 100.0 * (np.asarray(s["x_sim"], dtype=float) - lo) / span
    kind = res["process"]
    if np.ptp(pv) <= 1e-9 * max(1.0, abs(float(np.mean(pv)))) or res.get("method") == "constant PV":
        raise ParameterError(f"{res['path']}: PV never moved in the log: no process to model")
    fit = fit_output_error(x, pv, ts, kind, int(res["params"].get("d", 0)))
    # a gain whose whole valve range moves PV by a thousandth of its range is no gain
    reach = abs(fit["K"]) * np.ptp(x) * (ts * len(pv) if kind == "integrating" else 1.0)
    if not reach > 1e-3 * np.ptp(pv):
        raise ParameterError(f"{res['path']}: the fit finds no gain from OP to PV "
                             f"(K = {fit['K']:.3g}): no process to model")
    noise, load = noise_levels(fit["residual"], fit["K"], kind, ts)
    opp = 100.0 * (op - lo) / span
    pi = pi_from_log(opp, pv, sp, ts)
    if pi is not None and pi.Kc * fit["K"] <= 0:
        pi = None  # a PI acting the wrong way on the fitted process is not the loop's
    return LoopModel(
        name=name or res.get("tag") or str(res["path"]), kind=kind, K=fit["K"], T=fit["T"],
        c0=fit["c0"], u_bal=fit["u_bal"], delay=fit["delay"], sample_time=ts,
        f_s=_model1_band(res) if res["sticky"] else 0.0, noise=noise, load_sigma=load,
        op_lo=float(opp.min()), op_hi=float(opp.max()), pv_lo=float(pv.min()),
        pv_hi=float(pv.max()), setpoint=float(np.nanmean(sp)), op_nominal=float(opp.mean()),
        source=f"mdfpyomo stiction {res['path']} (score {res['score']:.3g}, "
               f"{'sticky' if res['sticky'] else 'not sticky'}, f_s {res['f_s']:.3g} %)",
        **({"pi_Kc": pi.Kc, "pi_Ti": pi.Ti, "pi_source": pi.source} if pi else {}))
