"""Sensor faults injected between the plant's sensors and the estimator.

A fault ``KIND:SIGNAL:START_S:DURATION_S`` acts on the measured ``SIGNAL``
(X_f, T_in, F_in or T_out) at every sample t_k with
START_S <= t_k < START_S + DURATION_S:

========  ===========================================================
nan       the sensor reads NaN
frozen    it repeats the last value it read before START_S
spike     one outlier at the first sample: value + size, with size
          ``spike_sigmas`` noise deviations of the signal (the rest of
          the window reads normally)
drift     a ramp: value + rate (t_k - START_S), rate ``drift_sigmas_per_min``
          noise deviations per minute
dropout   the sample does not arrive (the estimator gets no value)
========  ===========================================================

The noise deviations are those of :data:`mdfpyomo.logs.MEASUREMENT_NOISE_STD`
(X_f 0.05 %, T_in 0.5 K, F_in 0.3 kg/s, T_out 0.3 K).  What the estimator
detects is :mod:`mdfpyomo.estimation.screening`; :func:`fault_summary`
compares the two for metrics.json.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pandas as pd

from mdfpyomo.logs import MEASUREMENT_NOISE_STD, SAMPLE_TIME

FAULT_KINDS = ("nan", "frozen", "spike", "drift", "dropout")
FAULT_SIGNALS = ("X_f", "T_in", "F_in", "T_out")


class FaultError(ValueError):
    """A fault specification that cannot be used; one-line message."""


@dataclass(frozen=True)
class Fault:
    """One injected fault (module docstring); times in s."""

    kind: str
    signal: str
    start: float
    duration: float

    def active(self, t: float) -> bool:
        """True at sample time ``t`` (s) inside the fault's window."""
        return self.start - 1e-9 <= t < self.start + self.duration - 1e-9

    @property
    def label(self) -> str:
        """The fault as given on the command line."""
        return f"{self.kind}:{self.signal}:{self.start:g}:{self.duration:g}"


def parse_fault(text: str) -> Fault:
    """``"KIND:SIGNAL:START_S:DURATION_S"`` -> :class:`Fault`.

    Raises
    ------
    FaultError
        With a one-line message saying what is wrong.
    """
    parts = text.split(":")
    if len(parts) != 4:
        raise FaultError(f"--fault {text!r}: expected KIND:SIGNAL:START_S:DURATION_S")
    kind, signal, start, duration = (p.strip() for p in parts)
    if kind not in FAULT_KINDS:
        raise FaultError(f"--fault {text!r}: unknown kind {kind!r}; use {', '.join(FAULT_KINDS)}")
    if signal not in FAULT_SIGNALS:
        raise FaultError(f"--fault {text!r}: unknown signal {signal!r}; "
                         f"use {', '.join(FAULT_SIGNALS)}")
    try:
        t0, dt = float(start), float(duration)
    except ValueError:
        raise FaultError(f"--fault {text!r}: START_S and DURATION_S must be numbers") from None
    if not (math.isfinite(t0) and t0 >= 0):
        raise FaultError(f"--fault {text!r}: START_S must be a time >= 0 s")
    if not (math.isfinite(dt) and dt >= SAMPLE_TIME):
        raise FaultError(f"--fault {text!r}: DURATION_S must be at least one sample "
                         f"({SAMPLE_TIME:g} s)")
    return Fault(kind, signal, t0, dt)


@dataclass(frozen=True)
class FaultSizes:
    """Sizes of spike and drift faults, in noise deviations of the signal.

    Attributes
    ----------
    spike_sigmas : spike height (60: 3 points of X_f, 30 K of T_in).
    drift_sigmas_per_min : drift rate (4: 0.2 points of X_f per minute).
    """

    spike_sigmas: float = 60.0
    drift_sigmas_per_min: float = 4.0


class FaultInjector:
    """Applies faults to each sample's measurements, in time order.

    Parameters
    ----------
    faults : the faults.
    sizes : spike and drift sizes.
    """

    def __init__(self, faults=(), sizes: FaultSizes = FaultSizes()):
        self.faults = tuple(faults)
        self.sizes = sizes
        self._last = {}   # signal -> last value read (for frozen)
        self._held = {}   # fault -> frozen value

    def __call__(self, t: float, measurement: dict) -> tuple[dict, dict]:
        """Faulted copy of ``measurement`` at sample time ``t``, and what was injected.

        Returns
        -------
        (values, injected): ``values`` maps each signal to its reading (NaN,
        or None for a dropout); ``injected`` maps a faulted signal to its
        fault's index in ``faults``.
        """
        out = dict(measurement)
        injected = {}
        for i, f in enumerate(self.faults):
            if not f.active(t):
                continue
            sig = MEASUREMENT_NOISE_STD[f.signal]
            if f.kind == "nan":
                out[f.signal] = math.nan
            elif f.kind == "dropout":
                out[f.signal] = None
            elif f.kind == "frozen":
                held = self._held.setdefault(i, self._last.get(f.signal, measurement[f.signal]))
                out[f.signal] = held
            elif f.kind == "spike":
                if t >= f.start + SAMPLE_TIME - 1e-9:
                    continue   # one outlier; the rest of the window reads normally
                out[f.signal] = measurement[f.signal] + self.sizes.spike_sigmas * sig
            elif f.kind == "drift":
                rate = self.sizes.drift_sigmas_per_min * sig / 60.0
                out[f.signal] = measurement[f.signal] + rate * (t - f.start)
            injected[f.signal] = i
        for s in FAULT_SIGNALS:
            if s not in injected or self.faults[injected[s]].kind != "frozen":
                self._last[s] = measurement[s]
        return out, injected


def fault_summary(faults, ts: pd.DataFrame) -> dict:
    """What was injected and what the estimator flagged, for metrics.json.

    Parameters
    ----------
    faults : the injected faults.
    ts : the runner's time series with ``fault_<signal>`` (index of the
        fault or -1) and ``flag_<signal>`` (the screen's reason or "").

    Returns
    -------
    dict with ``injected`` and ``detected`` (number of faults per kind; a
    fault is detected when at least one of its samples was flagged),
    ``faults`` (one entry per fault: samples, samples flagged, the reasons)
    and ``false_flags`` (flags on samples without a fault, per signal).
    """
    injected = {k: 0 for k in FAULT_KINDS}
    detected = {k: 0 for k in FAULT_KINDS}
    entries = []
    for i, f in enumerate(faults):
        hit = ts[f"fault_{f.signal}"].to_numpy() == i
        flags = ts[f"flag_{f.signal}"].to_numpy()[hit]
        flagged = [r for r in flags if isinstance(r, str) and r]
        injected[f.kind] += 1
        detected[f.kind] += int(bool(flagged))
        entries.append({"fault": f.label, "samples": int(hit.sum()),
                        "samples_flagged": len(flagged),
                        "detected_as": sorted(set(flagged))})
    false_flags = {}
    for s in FAULT_SIGNALS:
        col = ts[f"flag_{s}"].astype(str).replace("nan", "")
        clean = ts[f"fault_{s}"].to_numpy() < 0
        false_flags[s] = int(np.sum((col.to_numpy() != "") & clean))
    return {"injected": injected, "detected": detected, "faults": entries,
            "false_flags": false_flags}
