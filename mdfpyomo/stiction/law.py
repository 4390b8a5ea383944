"""Model (1) for numbers: the stick-slip law that the controllers believe in.

For one flap with position u_a(t-1) and command u(t), both in % and the
command clipped to the travel [lo, hi]::

    u_a(t) = u(t)        if |u(t) - u_a(t-1)| > f_s
    u_a(t) = u_a(t-1)    otherwise                                       (1)

(docs/design.md: He's model with f_d = 0, pure stick-slip).  This module is
the controller side's copy of the law: the MIP formulations play candidate
commands through it, the identification of f_s from loop data simulates
with it.  The plant simulator's sticky flap (:mod:`mdfpyomo.plant.actuators`)
uses the same function, so the two cannot drift apart, but nothing here
imports the plant: what a controller believes about its actuators must not
depend on the simulator that plays the real plant.
"""

from __future__ import annotations


def clip(u: float, lo: float, hi: float) -> float:
    """``u`` clipped to the travel [lo, hi], %."""
    return min(max(float(u), lo), hi)


def stick_slip(u: float, position: float, f_s: float) -> float:
    """The position after command ``u`` from ``position`` under model (1), %.

    Parameters
    ----------
    u : the command (already within the travel), %.
    position : the flap's position before it, %.
    f_s : the stiction band, %.
    """
    return u if abs(u - position) > f_s else position


def play_stick_slip(start: float, commands, f_s: float, lo: float = 0.0,
                    hi: float = 100.0) -> list[tuple[float, str]]:
    """Model (1) played forward from position ``start`` over ``commands`` (%).

    Returns, per command, the position it leaves (%) and what the flap did:
    ``stuck``, ``up`` or ``down`` (the disjuncts of
    :func:`mdfpyomo.stiction.mip.build_stick_slip`).
    """
    pos = clip(start, lo, hi)
    out = []
    for cmd in commands:
        new = stick_slip(clip(cmd, lo, hi), pos, f_s)
        out.append((new, "stuck" if new == pos else ("up" if new > pos else "down")))
        pos = new
    return out
