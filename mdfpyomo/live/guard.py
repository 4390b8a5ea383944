"""The write guard: no command leaves the controller outside the limits or beyond the rate limit.

Whatever the solver returned (a solution, a shifted plan, NaN), the command
u_k written at sample k satisfies, per flap,

    u_min <= u_k <= u_max,     |u_k - u_ref| <= du_max

with u_ref the command in effect at the control system (the command tag
read back this sample, or the last command written when the read-back is
missing or bad) and u_min, u_max, du_max those of the NMPC
(``NMPCConfig``: 5 %, 100 %, 5 % per sample).  A non-finite proposal
becomes u_ref.  When u_ref itself lies so far outside the limits that no
command satisfies both, nothing is written (``None``) and the control
system holds.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

FLAPS = ("a_c", "a_f")


@dataclass(frozen=True)
class GuardLimits:
    """Limits of the written commands.

    Attributes
    ----------
    u_min, u_max : flap limits, %.
    du_max : largest change per sample, %.
    """

    u_min: float = 5.0
    u_max: float = 100.0
    du_max: float = 5.0

    @classmethod
    def of(cls, nmpc_cfg) -> "GuardLimits":
        """The limits of an ``NMPCConfig``."""
        return cls(nmpc_cfg.u_min, nmpc_cfg.u_max, nmpc_cfg.du_max)


class WriteGuard:
    """Clips proposed commands to the limits and the rate limit (module docstring).

    Parameters
    ----------
    limits : the limits.
    u_last : the commands in effect when the guard starts, %.
    """

    def __init__(self, limits: GuardLimits, u_last: dict):
        self.limits = limits
        self.u_last = dict(u_last)

    def reference(self, read_back: dict | None = None) -> dict:
        """u_ref per flap: the read-back command when finite, else the last one written, %."""
        ref = {}
        for i in FLAPS:
            v = None if read_back is None else read_back.get(i)
            ref[i] = v if v is not None and math.isfinite(v) else self.u_last[i]
        return ref

    def __call__(self, proposed: dict, read_back: dict | None = None) -> tuple[dict | None, str]:
        """The command to write, or None to write nothing, and why it differs.

        Parameters
        ----------
        proposed : a_c, a_f proposed by the controller, % (may be NaN).
        read_back : the command tags as read this sample, % (None or NaN: unknown).

        Returns
        -------
        (command, reason): ``reason`` is "" when the proposal went out as it
        is, else a ``;``-joined list of ``nan``, ``limit`` and ``rate``, or
        ``unreachable`` when nothing is written.
        """
        lim = self.limits
        ref = self.reference(read_back)
        out, why = {}, []
        for i in FLAPS:
            v = proposed.get(i)
            if v is None or not math.isfinite(v):
                v = ref[i]
                why.append("nan")
            lo = max(lim.u_min, ref[i] - lim.du_max)
            hi = min(lim.u_max, ref[i] + lim.du_max)
            if lo > hi:
                return None, "unreachable"
            c = min(max(v, lo), hi)
            if c != v:
                why.append("limit" if not lim.u_min <= v <= lim.u_max else "rate")
            out[i] = c
        self.u_last = dict(out)
        return out, ";".join(dict.fromkeys(why))

    def check(self, command: dict, reference: dict) -> bool:
        """True when ``command`` satisfies the limits and the rate limit from ``reference``."""
        lim = self.limits
        return all(lim.u_min <= command[i] <= lim.u_max
                   and abs(command[i] - reference[i]) <= lim.du_max + 1e-9 for i in FLAPS)
