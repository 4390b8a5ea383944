"""The smoothing function eta of the paper's (3), shared by (19) and the position model.

    eta(du) = 1/2 [tanh(tau (du + f_s)) + tanh(tau (f_s - du))]

eta is ~1 inside the stiction band |du| < f_s (the flap sticks), ~0 outside
(it moves), and exactly 1/2 at du = +-f_s.  ``du`` and ``f_s`` in %, ``tau``
in 1/%.  :func:`eta` takes floats, numpy arrays or Pyomo expressions, so the
same formula serves the NLP, the update rules (21) and the tests.

In the NLP, tanh of a large argument is an evaluation error of the AMPL
library (its derivative 1/cosh^2 overflows near |z| ~ 350), so a tanh
whose argument is bounded on one side only is written with the exponential
of that side (:func:`tanh_above`, :func:`tanh_below`): exp then underflows
to 0 harmlessly instead of overflowing.
"""

from __future__ import annotations

import numpy as np
import pyomo.environ as pyo


def _tanh(x):
    if isinstance(x, (int, float, np.floating, np.integer, np.ndarray)):
        return np.tanh(x)
    return pyo.tanh(x)


def eta(du, f_s: float, tau: float):
    """Smoothed stick indicator (3).

    Parameters
    ----------
    du : move relative to the position, % (float, array or Pyomo expression).
    f_s : stiction band, %.
    tau : sharpness, 1/%.

    Returns
    -------
    eta of the same kind as ``du`` (dimensionless, in (0, 1)).
    """
    return 0.5 * (_tanh(tau * (du + f_s)) + _tanh(tau * (f_s - du)))


def tanh_below(z, z_min: float):
    """tanh(z) for ``z >= z_min``: (1 - exp(-2z)) / (1 + exp(-2z)) in a Pyomo expression."""
    if isinstance(z, (int, float, np.floating, np.integer, np.ndarray)):
        return np.tanh(z)
    _check_bound(z_min)
    w = pyo.exp(-2 * z)
    return (1 - w) / (1 + w)


def tanh_above(z, z_max: float):
    """tanh(z) for ``z <= z_max``: (exp(2z) - 1) / (exp(2z) + 1) in a Pyomo expression."""
    if isinstance(z, (int, float, np.floating, np.integer, np.ndarray)):
        return np.tanh(z)
    _check_bound(-z_max)
    w = pyo.exp(2 * z)
    return (w - 1) / (w + 1)


def _check_bound(z_min: float) -> None:
    # exp(-2 z_min) must not overflow (exp(709) is the largest double)
    if z_min < -300.0:
        raise ValueError(f"tanh argument bound {z_min:g} too far out: exp(2 * {-z_min:g}) "
                         "overflows; lower the sharpness or the band")
