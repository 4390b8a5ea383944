"""Performance measures of a closed-loop run (paper Tables I and II, docs/design.md §2).

With e(t) = X_f(t) - X_fR(t) in percentage points, samples every dt = 5 s
(rectangle rule, each sample standing for the 5 s that follow it):

- ISE      = sum e^2 dt                                     [%^2 s]
- IAE 5 %  = sum max(0, |e| - 0.05 X_fR) dt                 [% s]
- IAE 3 %  = the same with 0.03                              [% s]
- Te 95 %  = time from a set-point step until X_f enters the band
             +-5 % of the step size around the new set point and stays in
             it until the next scenario event (or the end)   [s]; NaN if never
- moves    = number of samples at which the actual flap position changed
- travel   = sum |a(k+1) - a(k)| of the actual flap position      [%]
- reversals = moves whose direction is opposite to the previous move's
  (travel, reversals and moves per flap: the wear measures valve
  diagnostics report; :func:`wear`)
- CPU      = mean (and max) wall time of one NMPC execution; MHE likewise

The metrics are computed on the true (noise-free) X_f of the plant, so that
sensor noise does not add a floor to ISE that no controller can remove.
"""

from __future__ import annotations

import numpy as np
import pandas as pd


def ise(e: np.ndarray, dt: float = 5.0) -> float:
    """Integral of the squared error, %^2 s."""
    return float(np.sum(np.asarray(e) ** 2) * dt)


def iae_band(e: np.ndarray, X_fR: np.ndarray, band: float, dt: float = 5.0) -> float:
    """Integral of |e| outside a band of +-``band`` X_fR around the set point, % s."""
    excess = np.abs(np.asarray(e)) - band * np.asarray(X_fR)
    return float(np.sum(np.maximum(0.0, excess)) * dt)


def settling_time(t: np.ndarray, X_f: np.ndarray, X_fR: np.ndarray, t_step: float,
                  t_next: float, fraction: float = 0.05) -> float:
    """Te of a set-point step at ``t_step``: s until X_f stays in the band up to ``t_next``."""
    t, X_f, X_fR = map(np.asarray, (t, X_f, X_fR))
    before = X_fR[t < t_step]
    after = X_fR[t >= t_step]
    if len(before) == 0 or len(after) == 0:
        return float("nan")
    size = abs(after[0] - before[-1])
    window = (t >= t_step) & (t < t_next)
    inside = np.abs(X_f[window] - X_fR[window]) <= fraction * size
    tw = t[window]
    if not inside[-1]:
        return float("nan")
    # the last sample outside the band; settled from the next one on
    outside = np.flatnonzero(~inside)
    first_in = 0 if len(outside) == 0 else outside[-1] + 1
    return float(tw[first_in] - t_step)


def count_moves(pos: np.ndarray, tol: float = 1e-9) -> int:
    """Number of samples at which a position changed."""
    return int(np.sum(np.abs(np.diff(np.asarray(pos))) > tol))


def wear(pos: np.ndarray, tol: float = 1e-9) -> dict:
    """The actuator wear of a position series (valve diagnostics' measures).

    Returns ``travel`` (sum |dpos|, units of the position), ``reversals``
    (moves whose direction is opposite to the previous move's) and
    ``moves`` (samples at which the position changed).
    """
    d = np.diff(np.asarray(pos, dtype=float))
    d = d[np.abs(d) > tol]
    s = np.sign(d)
    return {"travel": float(np.sum(np.abs(d))), "reversals": int(np.sum(s[1:] != s[:-1])),
            "moves": int(len(d))}


#: The wear measures of a dryer run beside the moves: metric -> (flap, measure of :func:`wear`).
WEAR_KEYS = {"travel_a_c": ("a_c", "travel"), "travel_a_f": ("a_f", "travel"),
             "reversals_a_c": ("a_c", "reversals"), "reversals_a_f": ("a_f", "reversals")}


def flap_wear(ts: pd.DataFrame) -> dict:
    """:data:`WEAR_KEYS` of a time series with ``a_c_pos`` and ``a_f_pos`` (the flaps, %).

    travel in % of flap opening, reversals a count (:func:`wear`); NaN for a
    flap whose position column is missing.
    """
    out = {}
    for key, (flap, measure) in WEAR_KEYS.items():
        col = f"{flap}_pos"
        out[key] = wear(ts[col].to_numpy())[measure] if col in ts else float("nan")
    return out


def loop_metrics(ts: pd.DataFrame, events: list[float], deadline: float) -> dict:
    """All metrics of a closed-loop time series (the runner's columns).

    Parameters
    ----------
    ts : the runner's time series (``time_s, X_f_true, X_fR, a_c_pos, a_f_pos,
        nmpc_wall_s, mhe_wall_s, nmpc_ok, mhe_ok``).
    events : times of the scenario's steps, s.
    deadline : the per-sample time budget, s.
    """
    t = ts["time_s"].to_numpy()
    X_f = ts["X_f_true"].to_numpy()
    X_fR = ts["X_fR"].to_numpy()
    e = X_f - X_fR
    sp_steps = [float(t[i]) for i in np.flatnonzero(np.abs(np.diff(X_fR)) > 1e-12) + 1]
    te = float("nan")
    if sp_steps:
        later = [ev for ev in events if ev > sp_steps[0] + 1e-9] + [t[-1] + 5.0]
        te = settling_time(t, X_f, X_fR, sp_steps[0], min(later))
    total = ts["nmpc_wall_s"] + ts["mhe_wall_s"]
    return {
        "ISE": ise(e),
        "IAE5": iae_band(e, X_fR, 0.05),
        "IAE3": iae_band(e, X_fR, 0.03),
        "Te95_s": te,
        "cpu_nmpc_mean_s": float(ts["nmpc_wall_s"].mean()),
        "cpu_nmpc_max_s": float(ts["nmpc_wall_s"].max()),
        "cpu_mhe_mean_s": float(ts["mhe_wall_s"].mean()),
        "moves_a_c": count_moves(ts["a_c_pos"]),
        "moves_a_f": count_moves(ts["a_f_pos"]),
        **flap_wear(ts),
        "deadline_misses": int(np.sum(total > deadline)),
        "solver_failures": int(np.sum(~ts["nmpc_ok"].astype(bool))),
        "mhe_failures": int(np.sum(~ts["mhe_ok"].astype(bool))),
    }


def window_offsets(ts: pd.DataFrame, events: list[float], tail: float = 30.0) -> pd.DataFrame:
    """Largest |e| over the last ``tail`` s before each scenario event and the end."""
    t = ts["time_s"].to_numpy()
    e = (ts["X_f_true"] - ts["X_fR"]).to_numpy()
    ends = sorted(set([ev for ev in events if ev > t[0]] + [t[-1] + 5.0]))
    rows = []
    for end in ends:
        sel = (t >= end - tail) & (t < end)
        if sel.any():
            rows.append({"window_end_s": end, "max_abs_e": float(np.max(np.abs(e[sel])))})
    return pd.DataFrame(rows)


def window_robustness(ts: pd.DataFrame, events: list[float], tail: float = 30.0,
                      ring: float = 120.0) -> pd.DataFrame:
    """Per window between scenario events: its ISE, the end offset and a ringing measure.

    For each window [start, end) (the scenario's events and the run's end):

    - ``ISE``: sum e^2 dt over the window, %^2 s;
    - ``offset``: max |e| over its last ``tail`` s, points;
    - ``ringing``: peak-to-peak of e over its last ``ring`` s, points.

    e is the true X_f's error (noise-free), as in :func:`loop_metrics`.
    """
    t = ts["time_s"].to_numpy()
    e = (ts["X_f_true"] - ts["X_fR"]).to_numpy()
    cuts = sorted(set([t[0]] + [ev for ev in events if t[0] < ev <= t[-1]] + [t[-1] + 5.0]))
    rows = []
    for start, end in zip(cuts[:-1], cuts[1:]):
        w = (t >= start) & (t < end)
        last = w & (t >= end - tail)
        ringing = w & (t >= end - ring)
        if not w.any():
            continue
        rows.append({"window_start_s": float(start), "window_end_s": float(end),
                     "ISE": ise(e[w]), "offset": float(np.max(np.abs(e[last]))),
                     "ringing": float(np.ptp(e[ringing]))})
    return pd.DataFrame(rows)
