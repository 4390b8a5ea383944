"""The deadband penalty (22)-(24): small moves cost extra, so the NMPC avoids them.

    L(du) = mu [tanh((du^2 - eps) tau1) + tanh((f_s^2 - du^2) tau2)]   (23)
    J_p   = sum_{k=0}^{H_c-1} w_u L(du(k))                              (22)
    J_u   = J_p + sum_{k=0}^{H_c-1} w_u du(k)^2                         (24)

L is a plateau of height 2 mu over eps < du^2 < f_s^2 (moves the flap
would not follow), close to 0 at du = 0 (within mu (1 - tanh(eps tau1)))
and falling to 0 beyond f_s (Fig. 4).  du in %, eps and f_s^2 in %^2,
tau1 and tau2 in 1/%^2.

Which du: the paper's footnote to (1) defines du = u(t) - u_c(t-1), the
move from the actuator's last *position*, and that is the move model (1)
ignores when it is inside the band.  With ``origin = "position"`` (the
default) the first move's du(0) = u(0) - a(t0) is measured from the flap's
position and du(k) = u(k) - u(k-1) for k >= 1 (in the prediction the flap
follows u); with ``origin = "command"`` du is (17)'s input rate, du(0) =
u(0) - u(-1) from the last command.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pyomo.environ as pyo
from pyomo.environ import units as un

from mdfpyomo.stiction.smoothing import tanh_above, tanh_below

#: Where du(0) of (23) is measured from (DeadbandConfig.origin).
ORIGINS = ("position", "command")


@dataclass(frozen=True)
class DeadbandConfig:
    """Settings of (23).

    Attributes
    ----------
    mu : height of the step (the paper's 0.02).
    tau1 : slope of the inner edge, 1/%^2 (the paper's 2000).
    tau2 : slope of the outer edge, 1/%^2 (the paper's 100).
    eps : inner edge, %^2 (the paper leaves it open; 0.0025 = a move of
        0.05 %, with eps tau1 = 5 so that L(0) = mu (1 - tanh 5) ~ 1e-4 mu).
    origin : where the first move du(0) is measured from: ``"position"``
        (the flap's, as model (1) does) or ``"command"`` (the last u).
    """

    mu: float = 0.02
    tau1: float = 2000.0
    tau2: float = 100.0
    eps: float = 0.0025
    origin: str = "position"

    def __post_init__(self):
        if self.origin not in ORIGINS:
            raise ValueError(f"deadband origin {self.origin!r}: use {' or '.join(ORIGINS)}")


def deadband_L(du, f_s: float, cfg: DeadbandConfig):
    """L of (23) for a move ``du`` (%): float, array or Pyomo expression."""
    du2 = du ** 2 if isinstance(du, np.ndarray) else du * du
    # du^2 >= 0 bounds the first argument below, the second above
    return cfg.mu * (tanh_below((du2 - cfg.eps) * cfg.tau1, -cfg.eps * cfg.tau1)
                     + tanh_above((f_s ** 2 - du2) * cfg.tau2, f_s ** 2 * cfg.tau2))


def build_deadband_penalty(b, flaps, moves, du, w_u: float, f_s: float,
                           cfg: DeadbandConfig) -> pyo.Expression:
    """Add ``b.L[i, k]`` (23) and ``b.J_p`` (22) to block ``b``; returns ``b.J_p``.

    Parameters
    ----------
    b : block to fill; flaps, moves : index Sets.
    du : the moves du[i, k] the penalty is on, %: (17)'s input rate, or
        with du[i, 0] from the flap's position (``cfg.origin``; the caller
        forms it).
    w_u : weight of du^2 in (17), 1/%^2.
    f_s : stiction band, %.
    cfg : mu, tau1, tau2, eps.
    """
    # (23) is written for numbers in %: du / % is du's number, dimensionless
    b.L = pyo.Expression(flaps, moves,
                         rule=lambda b, i, k: deadband_L(du[i, k] / un.percent, f_s, cfg),
                         doc="deadband penalty L (23), dimensionless")
    b.J_p = pyo.Expression(expr=sum(w_u * b.L[i, k] for i in flaps for k in moves),
                           doc="J_p (22)")
    return b.J_p


def J_u(du, w_u: float, f_s: float, cfg: DeadbandConfig):
    """J_u of (24) for one move (the shape of Fig. 5): w_u (L(du) + du^2)."""
    return w_u * (deadband_L(du, f_s, cfg) + du ** 2)
