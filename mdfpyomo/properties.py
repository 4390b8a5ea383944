"""Psychrometric properties of humid air, written once for floats, numpy
arrays and Pyomo expressions.

Conventions (paper, section II-A, and docs/design.md §1):

- temperatures ``T`` in degC, pressures in Pa;
- ``W`` is the *specific* humidity, kg of water per kg of humid air (the
  paper's "mass of water relative to the total air mass");
- relative humidity ``RH`` in % (0..100).

Equations
---------
Specific enthalpy, paper eq. (6), kJ/kg (kept in the paper's form although
the textbook formula is per kg of dry air)::

    H(T, W) = 1.006 T + (2490 + 1.86 T) W

Saturation vapour pressure over liquid water, Hyland & Wexler (1983) as in
the ASHRAE Handbook, valid 0..200 degC, with ``T_K = T + 273.15``::

    ln p_ws = C8/T_K + C9 + C10 T_K + C11 T_K^2 + C12 T_K^3 + C13 ln T_K

Vapour partial pressure from the specific humidity (mixing ratio
``r = W / (1 - W)``, ``p_v = p r / (0.621945 + r)``)::

    p_v = p W / (0.621945 + (1 - 0.621945) W)
    RH  = 100 p_v / p_ws(T)

Stull (2011) wet bulb, fitted for -20..50 degC and RH 5..99 %, T and RH as
plain numbers (degC, %)::

    T_wb = T atan(0.151977 (RH + 8.313659)^0.5) + atan(T + RH)
           - atan(RH - 1.676331) + 0.00391838 RH^1.5 atan(0.023101 RH)
           - 4.686035

Exact (psychrometric) wet bulb: the adiabatic-saturation balance in mixing
ratios (ASHRAE Fundamentals, ch. 1, eq. 35)::

    r (2501 + 1.86 T - 4.186 T_wb) = (2501 - 2.326 T_wb) r_s(T_wb) - 1.006 (T - T_wb)

with ``r_s(T_wb)`` the saturation mixing ratio at ``T_wb``.  For Pyomo it is
available as a residual (:func:`psychrometric_wet_bulb_residual`) to be
imposed as a constraint; for numbers :func:`psychrometric_wet_bulb` solves
it.

Every function takes dimensionless numbers (degC, kg/kg, Pa, %).  Pyomo
callers divide their Vars by their units first (``b.T_out[t] /
units.delta_degC``) and multiply the result back.
"""

from __future__ import annotations

import numpy as np
import pyomo.environ as pyo

#: Standard atmospheric pressure, Pa.
P_ATM = 101325.0
#: Ratio of the molar masses of water and dry air.
EPSILON = 0.621945
#: Celsius to kelvin offset.
T_ZERO = 273.15

#: Hyland-Wexler (1983) coefficients (C8, C9, C10, C11, C12, C13) of the
#: saturation pressure over liquid water, ln p_ws = C8/T_K + C9 + C10 T_K
#: + C11 T_K^2 + C12 T_K^3 + C13 ln T_K (p_ws in Pa, T_K in K; ASHRAE
#: Handbook, valid 0..200 degC); :func:`saturation_pressure` and the PDE
#: plant's tube (:mod:`mdfpyomo.plant.tube`) both read them from here.
HYLAND_WEXLER = (-5.8002206e3, 1.3914993, -4.8640239e-2, 4.1764768e-5, -1.4452093e-8,
                 6.5459673)


def _is_pyomo(*args) -> bool:
    return any(hasattr(a, "is_expression_type") for a in args)


def _fns(*args):
    """Return (exp, log, atan) for Pyomo expressions or numpy values."""
    if _is_pyomo(*args):
        return pyo.exp, pyo.log, pyo.atan
    return np.exp, np.log, np.arctan


def enthalpy(T, W):
    """Specific enthalpy of humid air, paper eq. (6).

    Parameters
    ----------
    T : float, array or Pyomo expression
        Temperature, degC.
    W : float, array or Pyomo expression
        Specific humidity, kg water / kg humid air.

    Returns
    -------
    Enthalpy, kJ/kg (reference: dry air and liquid water at 0 degC).
    """
    return 1.006 * T + (2490.0 + 1.86 * T) * W


def temperature(H, W):
    """Temperature, degC, of humid air of enthalpy H (kJ/kg) and specific humidity
    W (kg/kg): the inverse of :func:`enthalpy` at fixed W (linear in T)."""
    return (H - 2490.0 * W) / (1.006 + 1.86 * W)


def saturation_pressure(T):
    """Saturation vapour pressure over liquid water (Hyland-Wexler).

    Parameters
    ----------
    T : temperature, degC (valid 0..200 degC).

    Returns
    -------
    Pressure, Pa.
    """
    exp, log, _ = _fns(T)
    T_K = T + T_ZERO
    c8, c9, c10, c11, c12, c13 = HYLAND_WEXLER
    return exp(c8 / T_K + c9 + c10 * T_K + c11 * T_K**2 + c12 * T_K**3
               + c13 * log(T_K))


def vapour_pressure(W, p=P_ATM):
    """Partial pressure of water vapour, Pa, from specific humidity W (kg/kg)."""
    return p * W / (EPSILON + (1.0 - EPSILON) * W)


def relative_humidity(T, W, p=P_ATM):
    """Relative humidity, %, of air at T (degC) with specific humidity W (kg/kg)."""
    return 100.0 * vapour_pressure(W, p) / saturation_pressure(T)


def specific_humidity(T, RH, p=P_ATM):
    """Specific humidity, kg/kg, of air at T (degC) and relative humidity RH (%)."""
    p_v = RH / 100.0 * saturation_pressure(T)
    return EPSILON * p_v / (p - (1.0 - EPSILON) * p_v)


def wet_bulb_stull(T, RH):
    """Wet-bulb temperature by Stull (2011).

    Parameters
    ----------
    T : dry-bulb temperature, degC.
    RH : relative humidity, %.

    Returns
    -------
    Wet-bulb temperature, degC.  Stull fitted it for -20..50 degC and
    RH 5..99 %; at a dryer outlet (70..90 degC, RH 10..30 %) it is an
    extrapolation (see docs/model.md for its error there).
    """
    _, _, atan = _fns(T, RH)
    return (T * atan(0.151977 * (RH + 8.313659) ** 0.5)
            + atan(T + RH) - atan(RH - 1.676331)
            + 0.00391838 * RH**1.5 * atan(0.023101 * RH) - 4.686035)


def _saturation_mixing_ratio(T, p=P_ATM):
    p_ws = saturation_pressure(T)
    return EPSILON * p_ws / (p - p_ws)


def psychrometric_wet_bulb_residual(T, W, T_wb, p=P_ATM):
    """Residual of the adiabatic-saturation balance, kJ/kg dry air.

    Zero when ``T_wb`` is the thermodynamic wet bulb of air at ``T`` (degC)
    with specific humidity ``W`` (kg/kg).  Multiplied through by the
    denominator so that it stays smooth for Pyomo.
    """
    r = W / (1.0 - W)
    r_s = _saturation_mixing_ratio(T_wb, p)
    return (r * (2501.0 + 1.86 * T - 4.186 * T_wb)
            - (2501.0 - 2.326 * T_wb) * r_s + 1.006 * (T - T_wb))


def psychrometric_wet_bulb(T, W, p=P_ATM, tol=1e-10):
    """Thermodynamic wet-bulb temperature, degC (floats or numpy arrays).

    Solved by bisection on :func:`psychrometric_wet_bulb_residual`, which
    falls monotonically in ``T_wb`` between -40 degC and ``T``.
    """
    T = np.asarray(T, dtype=float)
    W = np.asarray(W, dtype=float)
    lo = np.full(np.broadcast(T, W).shape, -40.0)
    hi = np.broadcast_to(T, lo.shape).astype(float).copy()
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        f = psychrometric_wet_bulb_residual(T, W, mid, p)
        # f > 0 means the guess is too cold (residual falls as T_wb rises)
        lo = np.where(f > 0, mid, lo)
        hi = np.where(f > 0, hi, mid)
        if np.max(hi - lo) < tol:
            break
    out = 0.5 * (lo + hi)
    return float(out) if out.ndim == 0 else out
