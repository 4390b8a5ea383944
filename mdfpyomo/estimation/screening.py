"""Screening of each new measurement before the MHE uses it.

For each measured output y in X_f, T_in, F_in, T_out at sample k, in order:

- ``dropout``: no value arrived (None);
- ``nan``: the value is NaN or infinite;
- ``range``: outside the log schema's plausible range
  (:data:`mdfpyomo.logs.PLAUSIBLE_RANGES`);
- ``spike``: the innovation |y_k - y_hat_{k-1}| exceeds ``max_step[y]``,
  where y_hat_{k-1} is the MHE's estimate of y at the previous sample and
  ``max_step`` the largest change the dryer makes in one 5 s sample (X_f
  is lagged by the cyclone, tau = 40 s: a 3-point step of X moves it
  0.35 points per sample; T_in and F_in follow the flaps at once).  If
  the next value agrees with the flagged one within ``max_step`` the
  change is real (a level change, not a spike) and is accepted;
- ``frozen``: the value repeats bit for bit for ``frozen_run[y]`` samples
  or more while the flap positions or the measured disturbances changed
  (a live sensor on a moving plant never repeats exactly; with every input
  constant a noise-free value may, and is then right).  X_f needs 7
  samples (35 s): behind its 25 s measurement delay it stays put for 5
  samples after any move.

A flagged measurement gets weight 0 in the MHE (its value is replaced by
the estimate, so the NLP stays finite); every other gets weight 1.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from mdfpyomo.logs import PLAUSIBLE_RANGES

SIGNALS = ("X_f", "T_in", "F_in", "T_out")


@dataclass(frozen=True)
class ScreenConfig:
    """Thresholds of the measurement screen.

    Attributes
    ----------
    max_step : largest plausible change per sample of each output (log units).
    frozen_run : identical samples in a row that make a frozen sensor.
    """

    max_step: tuple = (("X_f", 1.0), ("T_in", 20.0), ("F_in", 12.0), ("T_out", 8.0))
    frozen_run: tuple = (("X_f", 7), ("T_in", 3), ("F_in", 3), ("T_out", 3))


class SensorScreen:
    """Flags bad measurements one sample at a time (module docstring)."""

    def __init__(self, cfg: ScreenConfig = ScreenConfig()):
        self.cfg = cfg
        self._step = dict(cfg.max_step)
        self._frozen = dict(cfg.frozen_run)
        self._prev = {s: None for s in SIGNALS}      # last value received
        self._run = {s: 1 for s in SIGNALS}          # identical values in a row
        self._moved = {s: False for s in SIGNALS}    # inputs changed during the run
        self._pending = {s: None for s in SIGNALS}   # value of a flagged spike
        self._inputs = None

    def __call__(self, measurement: dict, inputs: dict, estimate: dict | None
                 ) -> tuple[dict, dict, dict]:
        """Screen one sample.

        Parameters
        ----------
        measurement : signal -> value (None: dropout).
        inputs : the flap positions and measured disturbances of the sample.
        estimate : the MHE's estimate of each signal at the previous sample
            (None before the first execution).

        Returns
        -------
        (values, weights, flags): finite values for the MHE, weight 0 or 1
        per signal, and the reason per flagged signal.
        """
        inputs_changed = self._inputs is not None and any(
            inputs[k] != self._inputs[k] for k in inputs)
        self._inputs = dict(inputs)
        values, weights, flags = {}, {}, {}
        for s in SIGNALS:
            y = measurement.get(s)
            reason = self._reason(s, y, estimate, inputs_changed)
            flags[s] = reason
            weights[s] = 0.0 if reason else 1.0
            if reason:
                fallback = estimate[s] if estimate else self._prev_finite(s)
                values[s] = fallback
            else:
                values[s] = float(y)
        return values, weights, {s: r for s, r in flags.items() if r}

    def _prev_finite(self, s):
        v = self._prev[s]
        return v if v is not None and math.isfinite(v) else 0.0

    def _reason(self, s, y, estimate, inputs_changed) -> str:
        if y is None:
            return "dropout"
        if not math.isfinite(y):
            return "nan"
        prev = self._prev[s]
        if prev is not None and y == prev:
            self._run[s] += 1
            self._moved[s] = self._moved[s] or inputs_changed
        else:
            self._run[s], self._moved[s] = 1, False
        self._prev[s] = y
        lo, hi = PLAUSIBLE_RANGES[s]
        if not lo <= y <= hi:
            return "range"
        if self._run[s] >= self._frozen[s] and self._moved[s]:
            return "frozen"
        pending, self._pending[s] = self._pending[s], None
        if estimate is not None and abs(y - estimate[s]) > self._step[s]:
            if pending is not None and abs(y - pending) <= self._step[s]:
                return ""   # the flagged value was a real level change
            self._pending[s] = y
            return "spike"
        return ""
