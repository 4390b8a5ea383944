"""The loop model's pieces as arrays: the valve, the process response, the disturbance basis.

Valve, played over the commands u (OP units) from x(-1) = x0:

- model (1): x(k) = u(k) if |u(k) - x(k-1)| > f_s, else x(k-1)
  (:func:`mdfpyomo.stiction.law.stick_slip`);
- He's (f_s, f_d): a slip lands at u(k) - sign(u(k) - x(k-1)) f_d
  (:func:`mdfpyomo.stiction.two_parameter.stick_slip_he`).

Process response z to the positions x (steady start, dead time d samples, ts s)::

    FOPDT:       z(k) = a z(k-1) + (1 - a) x(k-1-d),   a = exp(-1 / lag)
    integrating: z(k) = z(k-1) + ts (x(k-1-d) - x(0))

Disturbance basis D (N x m), columns shared by the fits with and without
stiction (so that the score compares like with like):

- a slow load: the DCT-II cosines cos(pi j (k + 1/2) / N), j = 1..m_load
  (periods 2N/j: the part of a random walk that a PI loop cannot reject
  within the log);
- an external oscillation: sin and cos of omega k at the frequency of the
  periodogram's peak of PV (:func:`oscillation_frequency`).
"""

from __future__ import annotations

import math

import numpy as np
from scipy.signal import lfilter

from mdfpyomo.stiction import law
from mdfpyomo.stiction.two_parameter import stick_slip_he


def stick_slip(u: np.ndarray, f_s: float, x0: float, f_d: float = 0.0) -> np.ndarray:
    """Model (1) (``f_d`` = 0) or He's model played over the commands ``u`` from ``x0``.

    Parameters
    ----------
    u : commands, OP units (already within the span: no clipping).
    f_s : static band, OP units.
    x0 : position before the first command, OP units.
    f_d : dynamic band of He's model, OP units (0: model (1)).

    Returns
    -------
    positions x(k), OP units.
    """
    # Python floats, not numpy scalars: the per-sample law costs a third as much
    # (the grid plays about 2400 sequences a loop)
    cmds = np.asarray(u, dtype=float).tolist()
    out = []
    pos = float(x0)
    if f_d == 0.0:
        for uk in cmds:
            pos = law.stick_slip(uk, pos, f_s)
            out.append(pos)
    else:
        for uk in cmds:
            pos = stick_slip_he(uk, pos, f_s, f_d)
            out.append(pos)
    return np.array(out, dtype=float)


def response(x: np.ndarray, kind: str, lag: float, d: int, ts: float) -> np.ndarray:
    """z of the module docstring for the positions x (``kind`` fopdt or integrating)."""
    xd = np.concatenate([np.full(d + 1, x[0]), x[:len(x) - d - 1]])
    if kind == "fopdt":
        a = math.exp(-1.0 / lag)
        z, _ = lfilter([1 - a], [1, -a], xd - x[0], zi=[0.0])
        return z + x[0]
    return np.cumsum(xd - x[0]) * ts


def oscillation_frequency(y: np.ndarray, min_period: float = 8.0,
                          max_period_frac: float = 1 / 3) -> float:
    """The angular frequency (rad per sample) of the largest periodogram peak of ``y``.

    ``y`` is detrended (a line) first; periods from ``min_period`` samples to
    ``max_period_frac`` of the log; the peak is refined on an 8-times
    zero-padded FFT.
    """
    n = len(y)
    k = np.arange(n)
    yd = y - np.polyval(np.polyfit(k, y, 1), k)
    nf = 8 * n
    p = np.abs(np.fft.rfft(yd * np.hanning(n), nf)) ** 2
    f = np.fft.rfftfreq(nf)
    ok = (f >= 1.0 / (max_period_frac * n)) & (f <= 1.0 / min_period)
    if not ok.any():
        return 0.0
    return float(2 * math.pi * f[ok][np.argmax(p[ok])])


def disturbance_basis(n: int, load_terms: int, omega: float = 0.0) -> np.ndarray:
    """D of the module docstring: ``load_terms`` cosines, then sin/cos of ``omega`` if > 0."""
    k = np.arange(n) + 0.5
    cols = [np.cos(math.pi * j * k / n) for j in range(1, load_terms + 1)]
    if omega > 0:
        cols += [np.sin(omega * k), np.cos(omega * k)]
    return np.column_stack(cols) if cols else np.empty((n, 0))
