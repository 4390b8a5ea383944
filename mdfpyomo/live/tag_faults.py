"""Faults a server puts on its served tags (``mdfpyomo serve --fault``), to test a client.

``KIND:TAG:START_S:DURATION_S`` acts on tag TAG (a measured output, a flap
position, a measured disturbance or X_fR) at every sample of plant time
t_k with START_S <= t_k < START_S + DURATION_S:

=======  ===================================================================
nan      the value is NaN (status Good: a broken conversion)
frozen   the value repeats the last one before START_S, timestamps go on
stale    neither value nor source timestamp is updated (a frozen input card)
bad      status BadSensorFailure, the value repeats the last good one
=======  ===================================================================

The client's handling (docs/deployment.md, "Bad values"): a NaN or a
frozen measured output goes to the MHE's screen as in simulation
(:mod:`mdfpyomo.loop.faults`); a stale or bad one is a missing sample.
"""

from __future__ import annotations

import math

from mdfpyomo.loop.faults import Fault, FaultError

TAG_FAULT_KINDS = ("nan", "frozen", "stale", "bad")
#: Tags a fault may act on.
FAULT_TAGS = ("X_f", "T_in", "T_out", "F_in", "a_c_pos", "a_f_pos", "q_f", "T_amb", "W_amb",
              "T_hot", "X_fR")


def parse_tag_fault(text: str) -> Fault:
    """``"KIND:TAG:START_S:DURATION_S"`` -> :class:`~mdfpyomo.loop.faults.Fault`.

    Raises
    ------
    FaultError
        With a one-line message saying what is wrong.
    """
    parts = [p.strip() for p in text.split(":")]
    if len(parts) != 4:
        raise FaultError(f"--fault {text!r}: expected KIND:TAG:START_S:DURATION_S")
    kind, tag, start, duration = parts
    if kind not in TAG_FAULT_KINDS:
        raise FaultError(f"--fault {text!r}: unknown kind {kind!r}; use "
                         f"{', '.join(TAG_FAULT_KINDS)}")
    if tag not in FAULT_TAGS:
        raise FaultError(f"--fault {text!r}: unknown tag {tag!r}; use {', '.join(FAULT_TAGS)}")
    try:
        t0, dt = float(start), float(duration)
    except ValueError:
        raise FaultError(f"--fault {text!r}: START_S and DURATION_S must be numbers") from None
    if not (math.isfinite(t0) and t0 >= 0 and math.isfinite(dt) and dt > 0):
        raise FaultError(f"--fault {text!r}: START_S must be >= 0 s and DURATION_S > 0 s")
    return Fault(kind, tag, t0, dt)


class TagFaults:
    """Applies tag faults to each sample's served values.

    Parameters
    ----------
    faults : the faults.
    """

    def __init__(self, faults=()):
        self.faults = tuple(faults)
        self._last = {}

    def __call__(self, t: float, values: dict) -> dict:
        """Per tag: ``(value, how)`` with ``how`` "" (served normally) or the fault's kind."""
        out = {}
        for name, v in values.items():
            kind = next((f.kind for f in self.faults if f.signal == name and f.active(t)), "")
            if kind == "nan":
                out[name] = (math.nan, kind)
            elif kind in ("frozen", "bad", "stale"):
                out[name] = (self._last.get(name, v), kind)
            else:
                out[name] = (v, "")
                self._last[name] = v
        return out
