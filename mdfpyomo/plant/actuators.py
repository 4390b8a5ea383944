"""Flap actuators of the plant: commanded opening in, actual position out.

One actuator object per flap, called once per 5 s sample.  Positions are
clipped to the travel ``[a_min, a_max]`` (%).

``perfect``
    ``u_a(t) = u(t)``.
``sticky``
    The paper's model (1) as read in docs/design.md §1 (He et al.'s model
    with f_d = 0, pure stick-slip)::

        u_a(t) = u(t)         if |u(t) - u_a(t-1)| > f_s
        u_a(t) = u_a(t-1)     otherwise

    A slow ramp therefore moves the flap in jumps of just over ``f_s``.
``kano``
    Kano, Maruta, Kugemoto and Shimizu (2004), "Practical model and
    detection algorithm for valve stiction" (IFAC DYCOPS): ``S`` is the
    deadband plus stickband, ``J`` the slip jump.  State: ``stp`` (1 at
    rest), ``u_s`` (command at which the flap stuck), ``d`` (direction of
    the last motion, +-1)::

        if moving and (u - u_prev)(u_prev - u_prev2) <= 0: stp = 1, u_s = u_prev
        if moving:                      u_a = u - d (S - J)/2
        elif -d (u - u_s) > S:          d = -d; u_a = u - d (S - J)/2; moving
        elif  d (u - u_s) > J:          u_a = u - d (S - J)/2; moving
        else:                           u_a stays

    ``J = 0`` is a pure deadband (backlash) of width ``S``; ``J = S`` has no
    offset.  At rest initially, the flap sits at the first command with
    ``u_s`` placed so that the band is centred on it: it moves once the
    command leaves ``u_0 +- (S + J)/2``.
"""

from __future__ import annotations

from mdfpyomo.plant.parameters import ActuatorParameters
from mdfpyomo.stiction.law import stick_slip

#: Actuator kinds accepted by :func:`make_actuator`.
ACTUATORS = ("perfect", "sticky", "kano")


class Perfect:
    """Passes the command through (clipped to the travel)."""

    def __init__(self, p: ActuatorParameters):
        self.lo, self.hi = p.a_min, p.a_max
        self.position = 0.0

    def _clip(self, u: float) -> float:
        return min(max(float(u), self.lo), self.hi)

    def reset(self, u0: float) -> float:
        """Put the flap at rest at command ``u0`` (%); returns the position."""
        self.position = self._clip(u0)
        return self.position

    def __call__(self, u: float) -> float:
        """Apply the command of this sample; returns the actual position (%)."""
        self.position = self._clip(u)
        return self.position


class Sticky(Perfect):
    """Model (1): stick-slip with band ``f_s`` (%)."""

    def __init__(self, p: ActuatorParameters):
        super().__init__(p)
        self.f_s = p.f_s

    def __call__(self, u: float) -> float:
        self.position = stick_slip(self._clip(u), self.position, self.f_s)
        return self.position


class Kano(Perfect):
    """Kano et al. (2004) two-parameter stiction model (S, J in %)."""

    def __init__(self, p: ActuatorParameters):
        super().__init__(p)
        self.S, self.J = p.S, p.J

    def reset(self, u0: float) -> float:
        u0 = self._clip(u0)
        self.position = u0
        self.moving = False
        self.d = 1.0
        # at rest after a move upwards, so u_a = u_s - (S - J)/2
        self.u_s = u0 + 0.5 * (self.S - self.J)
        self.u_prev = u0
        self.du_prev = 0.0
        return u0

    def __call__(self, u: float) -> float:
        u = self._clip(u)
        S, J = self.S, self.J
        du = u - self.u_prev
        if self.moving and du * self.du_prev <= 0.0:
            # the command stopped or reversed: the flap sticks where it is
            self.moving = False
            self.u_s = self.u_prev
        if self.moving:
            self.position = u - self.d * 0.5 * (S - J)
        elif -self.d * (u - self.u_s) > S:
            self.d = -self.d
            self.position = u - self.d * 0.5 * (S - J)
            self.moving = True
        elif self.d * (u - self.u_s) > J:
            self.position = u - self.d * 0.5 * (S - J)
            self.moving = True
        self.position = self._clip(self.position)
        self.u_prev, self.du_prev = u, du
        return self.position


def make_actuator(kind: str, p: ActuatorParameters) -> Perfect:
    """An actuator of kind ``perfect``, ``sticky`` or ``kano``.

    Raises
    ------
    ValueError
        For another kind.
    """
    classes = {"perfect": Perfect, "sticky": Sticky, "kano": Kano}
    if kind not in classes:
        raise ValueError(f"unknown actuator {kind!r}; use {', '.join(ACTUATORS)}")
    return classes[kind](p)
