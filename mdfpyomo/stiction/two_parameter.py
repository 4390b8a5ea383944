"""He's two-parameter valve model: a static band f_s and a dynamic band f_d <= f_s.

For a valve at position x(k-1) (%) and command u(k) (%), He et al. (2007)::

    x(k) = u(k) - sign(u(k) - x(k-1)) f_d    if |u(k) - x(k-1)| > f_s     (slips)
    x(k) = x(k-1)                            otherwise                    (stuck)

A slip lands f_d short of the command, so the valve jumps by about f_s - f_d
and stays f_d behind a command that keeps going.  In Choudhury's terms
(deadband plus stickband S, slip jump J)::

    S = f_s + f_d,    J = f_s - f_d,      f_s = (S + J) / 2,   f_d = (S - J) / 2

Model (1) of the paper, :func:`mdfpyomo.stiction.law.stick_slip`, is f_d = 0
(S = J = f_s); f_s keeps its meaning here (a command more than f_s away from
the position moves the valve), which is the f_s a controller built on model
(1) needs.
"""

from __future__ import annotations

from mdfpyomo.stiction import law


def stick_slip_he(u: float, position: float, f_s: float, f_d: float) -> float:
    """The position after command ``u`` from ``position`` under He's model, %.

    Parameters
    ----------
    u : the command (within the travel), %.
    position : the valve's position before it, %.
    f_s : static band, %.
    f_d : dynamic band, % (0 <= f_d <= f_s; 0 is model (1)).
    """
    if f_d == 0.0:
        return law.stick_slip(u, position, f_s)
    du = u - position
    if abs(du) > f_s:
        return u - f_d if du > 0 else u + f_d
    return position


def s_and_j(f_s: float, f_d: float) -> tuple[float, float]:
    """Choudhury's (S, J) of He's (f_s, f_d), in the same units."""
    return f_s + f_d, f_s - f_d
