"""The loop's own PI, today's controller, as a baseline; and Hägglund's knocker on it.

PI in velocity form, sample ts, e = SP - PV::

    u(k) = u(k-1) + Kc (e(k) - e(k-1)) + Kc ts / Ti e(k),   clipped to [lo, hi]

(clipping the velocity form is its anti-windup).  Its tuning is read from
the log where the log shows it (:func:`pi_from_log`: least squares of
du(k) = b1 de(k) + b2 e(k), so Kc = b1, Ti = ts b1 / b2, accepted when
the fit explains at least half of du's variance and Ti > 0); otherwise
SIMC (Skogestad 2003) from the identified model (:func:`simc_pi`), with
tau_c = max(theta, ts)::

    FOPDT (K, T, theta):  Kc = T / (K (tau_c + theta)),  Ti = min(T, 4 (tau_c + theta))
    integrator (K):       Kc = 1 / (K (tau_c + theta)),  Ti = 4 (tau_c + theta)

The knocker (Hägglund 2002, "A friction compensator for pneumatic control
valves", J. Process Control 12) adds to the PI's output a pulse of
amplitude a and one sample's width every h samples, in the direction in
which the PI's output moved since the last pulse::

    u_c(k) = u(k) + a sign(u(k) - u(k_p))   if k - k_p >= h,  else u(k)

with a = the band f_s (the valve then slips as soon as the PI has moved
at all in the pulse's direction) and h = 3 samples, as the classical
settings relative to the identified band.  A model-free method: it trades
valve travel for variability (the paper's section I).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class PITuning:
    """A PI's tuning.

    Attributes
    ----------
    Kc : gain, % per PV unit (its sign is the controller's action).
    Ti : integral time, s.
    source : ``log`` (read from the loop's log) or ``simc`` (from the model).
    r2 : the share of du's variance the log's fit explains (NaN for SIMC).
    """

    Kc: float
    Ti: float
    source: str
    r2: float = math.nan


def pi_from_log(op: np.ndarray, pv: np.ndarray, sp: np.ndarray, ts: float,
                min_r2: float = 0.5) -> PITuning | None:
    """The PI that explains the log's OP from SP - PV, or None if none does (module docstring)."""
    op, pv, sp = (np.asarray(a, dtype=float) for a in (op, pv, sp))
    e = sp - pv
    ok = np.isfinite(op) & np.isfinite(e)
    ok = ok[1:] & ok[:-1]
    du, de, ek = np.diff(op)[ok], np.diff(e)[ok], e[1:][ok]
    if len(du) < 20 or np.var(du) <= 0:
        return None
    A = np.column_stack([de, ek])
    (b1, b2), *_ = np.linalg.lstsq(A, du, rcond=None)
    r2 = 1.0 - float(np.var(du - A @ np.array([b1, b2])) / np.var(du))
    if r2 < min_r2 or b1 == 0 or b2 / b1 <= 0:
        return None
    return PITuning(Kc=float(b1), Ti=float(ts * b1 / b2), source="log", r2=r2)


def simc_pi(kind: str, K: float, T: float, delay_s: float, ts: float) -> PITuning:
    """SIMC tuning (module docstring) for a FOPDT or an integrator, K in PV/% (or PV/(% s))."""
    tau_c = max(delay_s, ts)
    if kind == "integrating":
        return PITuning(Kc=1.0 / (K * (tau_c + delay_s)), Ti=4.0 * (tau_c + delay_s),
                        source="simc")
    return PITuning(Kc=T / (K * (tau_c + delay_s)), Ti=min(T, 4.0 * (tau_c + delay_s)),
                    source="simc")


class PI:
    """The PI in velocity form (module docstring).

    Parameters
    ----------
    tuning : Kc and Ti.
    ts : sample time, s.
    lo, hi : output limits, %.
    u0 : the output at the start (bumpless: the valve's position), %.
    """

    def __init__(self, tuning: PITuning, ts: float, lo: float, hi: float, u0: float):
        self.tuning, self.ts, self.lo, self.hi = tuning, ts, lo, hi
        self.u = float(u0)
        self._e = None

    def __call__(self, sp: float, pv: float) -> float:
        """The output for this sample, %; a non-finite PV holds the output."""
        if not math.isfinite(pv):
            return self.u
        e = sp - pv
        de = 0.0 if self._e is None else e - self._e
        self._e = e
        Kc, Ti = self.tuning.Kc, self.tuning.Ti
        self.u = min(max(self.u + Kc * de + Kc * self.ts / Ti * e, self.lo), self.hi)
        return self.u


class Knocker:
    """Hägglund's knocker on a PI's output (module docstring).

    Parameters
    ----------
    a : pulse amplitude, %.
    h : samples between pulses.
    lo, hi : output limits, %.
    """

    def __init__(self, a: float, h: int = 3, lo: float = 0.0, hi: float = 100.0):
        self.a, self.h, self.lo, self.hi = float(a), int(h), lo, hi
        self._since = self.h
        self._u_pulse = None

    def __call__(self, u: float) -> float:
        """The command for the PI's output ``u``, %."""
        self._since += 1
        if self._u_pulse is None:
            self._u_pulse = u
        if self._since >= self.h and u != self._u_pulse:
            sign = 1.0 if u > self._u_pulse else -1.0
            self._since = 0
            self._u_pulse = u
            return min(max(u + sign * self.a, self.lo), self.hi)
        return u
