"""Closed-form estimates from a dryer log: the mixing-chamber laws and the stiction bracket.

No solver: numbers straight from the logged columns, the fit's starting
values (:func:`initial_guess`), the f_s bracket of the fit's ``f_s``
(:func:`estimate_stiction`) and the chamber laws the flap-position
identification fits (:mod:`mdfpyomo.estimation.positions`).  Row k's inputs
give the outputs at t_(k+1) (the fit's convention).

Mixing chamber, with positions a_c, a_f in % and H the enthalpy (6)
(:func:`mdfpyomo.properties.enthalpy`)::

    F_in / K_f = 1 - exp(-7.1 (a_c + a_f) / 100)                          (13)
    r = F_hot / F_amb = (H(T_in) - H(T_amb)) / (H(T_hot) - H(T_in))        (4)-(6)
    r = K_T sqrt(a_c / a_f)                                                (14)

so K_f = F_in / (1 - exp(-7.1 (a_c + a_f) / 100)) and K_T = r / sqrt(a_c / a_f)
row by row.

Stiction of model (1): with d_k = |a_cmd,k - a_pos,k-1| the flap moves
(a_pos,k = a_cmd,k) iff d_k > f_s, so::

    max {d_k : stayed, d_k > 0}  <=  f_s  <  min {d_k : moved}
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd

from mdfpyomo import properties
from mdfpyomo.parameters import Parameters


def flow_factor(a_c, a_f):
    """F_in / K_f of (13): 1 - exp(-7.1 (a_c + a_f) / 100) (-).

    Parameters
    ----------
    a_c, a_f : flap positions, % (numbers or arrays of equal shape).

    Returns
    -------
    ndarray of the flow factor, dimensionless, in [0, 1) for positions >= 0.
    """
    return 1.0 - np.exp(-7.1 * (np.asarray(a_c) + np.asarray(a_f)) / 100.0)


def mixing_ratio(df: pd.DataFrame) -> np.ndarray:
    """F_hot / F_amb of each row from the mixing chamber's energy balance (4)-(6) (-).

    r(k) = (H(T_in) - H(T_amb)) / (H(T_hot) - H(T_in)), the disturbances of row
    k and T_in of row k + 1 (the output at t_k+1 of the inputs of row k): one
    value per row but the last; NaN or inf where T_in is not between T_amb and
    T_hot.  (14) says r = K_T sqrt(a_c / a_f).

    Parameters
    ----------
    df : log with ``T_amb``, ``T_hot``, ``T_in`` (degC) and ``W_amb`` (kg/kg);
        every enthalpy takes the ambient humidity W_amb, as (5) does.

    Returns
    -------
    ndarray of length ``len(df) - 1``, r dimensionless.
    """
    W = df["W_amb"].to_numpy(dtype=float)[:-1]
    H_amb = properties.enthalpy(df["T_amb"].to_numpy(dtype=float)[:-1], W)
    H_hot = properties.enthalpy(df["T_hot"].to_numpy(dtype=float)[:-1], W)
    H_in = properties.enthalpy(df["T_in"].to_numpy(dtype=float)[1:], W)
    with np.errstate(divide="ignore", invalid="ignore"):
        return (H_in - H_amb) / (H_hot - H_in)


def initial_guess(df: pd.DataFrame, params: Parameters) -> dict[str, float]:
    """Closed-form estimates of K_f and K_T from the mixing-chamber laws.

    (13) gives K_f = F_in / (1 - exp(-7.1 (a_c + a_f)/100)); (4)-(5) give the
    hot/ambient ratio r = (H(T_in) - H(T_amb)) / (H(T_hot) - H(T_in))
    (:func:`mixing_ratio`) and (14) K_T = r / sqrt(a_c / a_f).  Each is the
    median over the rows, the output at t_k using the inputs of row k-1.
    Falls back to the values in ``params`` where the data give nothing finite.

    Parameters
    ----------
    df : log with ``a_c_pos``, ``a_f_pos`` (%), ``F_in`` (kg/s), ``T_in``,
        ``T_amb``, ``T_hot`` (degC) and ``W_amb`` (kg/kg).
    params : parameter set whose ``K_f`` and ``K_T`` are the fallbacks.

    Returns
    -------
    dict with ``K_f`` (kg/s) and ``K_T`` (-).
    """
    ac = df["a_c_pos"].to_numpy()[:-1]
    af = df["a_f_pos"].to_numpy()[:-1]
    F_in = df["F_in"].to_numpy()[1:]
    r = mixing_ratio(df)
    with np.errstate(divide="ignore", invalid="ignore"):
        K_f = F_in / flow_factor(ac, af)
        K_T = r / np.sqrt(ac / af)
    out = {}
    for name, v, lo, hi in (("K_f", K_f, 1.0, 500.0), ("K_T", K_T, 0.01, 100.0)):
        v = v[np.isfinite(v) & (v > lo) & (v < hi)]
        out[name] = float(np.median(v)) if len(v) else params.get(name)
    return out


def estimate_stiction(df: pd.DataFrame, tol: float = 1e-6) -> dict:
    """Bracket the stiction band f_s of model (1) from commands and positions.

    With d_k = |a_cmd,k - a_pos,k-1|, model (1) moves the flap (a_pos,k =
    a_cmd,k) iff d_k > f_s.  Every sample that stayed put with d_k > 0 is a
    lower bound on f_s, every sample that moved an upper bound.

    Parameters
    ----------
    df : log with ``a_c_cmd``, ``a_c_pos``, ``a_f_cmd``, ``a_f_pos`` (%).
    tol : position change below this counts as "stayed", %.

    Returns
    -------
    dict flap -> {"value", "lower", "upper", "n_stuck", "n_moved"}, % opening;
    "value" is the middle of [lower, upper], None if no sample stuck (then
    stiction is not visible in the log; "lower" is 0).
    """
    out = {}
    for flap in ("a_c", "a_f"):
        cmd = df[f"{flap}_cmd"].to_numpy()[1:]
        pos_prev = df[f"{flap}_pos"].to_numpy()[:-1]
        pos = df[f"{flap}_pos"].to_numpy()[1:]
        d = np.abs(cmd - pos_prev)
        moved = np.abs(pos - pos_prev) > tol
        stuck = ~moved & (d > tol)
        lower = float(d[stuck].max()) if stuck.any() else 0.0
        upper = float(d[moved].min()) if moved.any() else math.inf
        value = 0.5 * (lower + upper) if stuck.any() and math.isfinite(upper) else None
        out[flap] = {"value": value, "lower": lower, "upper": upper,
                     "n_stuck": int(stuck.sum()), "n_moved": int(moved.sum())}
    return out


__all__ = ["estimate_stiction", "flow_factor", "initial_guess", "mixing_ratio"]
