"""The windup compensator (18) and its MPC-aware form (19)-(21).

External windup (18), an actuator-side component between the NMPC and the
flap (Fig. 3); the NMPC does not know it.  At sample k, with the NMPC's
command u(k), the compensated command u_c(k) and the flap position u_a(k)
after it::

    u_c(k) = u(k) + K (u_c(k-1) - u_a(k-1))                       (18)

with the memory e = u_c - u_a reset to zero when the flap reached its
command (|u_c - u_a| <= ``reset_tol``): the compensator then passes u
through unchanged.  While the flap sticks, e grows by the leaky sum
e(k) = u(k) - u_a + K e(k-1), so a held command pushes u_c out of the band
after one or two samples.  u_c is clipped to the flap travel.

MPC-aware windup (19)-(21): the first move of the NMPC reaches the flap as
chi instead of u::

    eta  = eta(u_0 - chi_0)                          (19), eta of (3)
    chi  = eta (u + K (u_0 - chi_0)) + (1 - eta) u   (20)

with u_0 the command sent at the previous execution and chi_0 the model's
position of the flap after it.  u_0, chi_0 and so eta are numbers in each
solve (the paper's remark: no stiff constraint); the NLP holds all three as
Vars with equal bounds, eta computed by :func:`mdfpyomo.stiction.smoothing.eta`.  After each execution, with
chi the command just sent::

    u_0   <- chi
    chi_0 <- chi if |chi - chi_0| > f_s, else chi_0                  (21)

i.e. model (1) (:func:`mdfpyomo.stiction.law.stick_slip`).  The printed
(21), chi_0 = (1 - eta) chi, drops the eta chi_0 term of the stiction
model (2) it mirrors; read literally it makes u_0 - chi_0 swing between ~chi
and 0 from one execution to the next and the compensation never acts
(docs/compensation.md).  Since chi_0 is a number, the update needs no
smoothing: with the smooth model (2) instead, chi_0 = eta' chi_0 +
(1 - eta') chi, a command within ~0.03 % of the band's edge (where an
integrating windup, K = 1, lands often) moved the model's flap part of the
way while the real one stayed, and the next compensation was sized from a
position the flap never had.  The moves after the first (k >= 1)
reach the plant as planned (chi = u): the remark after (21), the MPC knows
the compensator, not that later moves may stick.
"""

from __future__ import annotations

from dataclasses import dataclass

import pyomo.environ as pyo
from pyomo.environ import units as un

from mdfpyomo.stiction.law import stick_slip
from mdfpyomo.stiction.smoothing import eta


@dataclass(frozen=True)
class WindupConfig:
    """Settings of (18)-(21).

    Attributes
    ----------
    K : gain of the compensator, 0 < K <= 1.  The default 1 makes (18) and
        (20) integrate the stuck residual, so any command that stays off a
        stuck flap eventually moves it; with K < 1 the memory is leaky and a
        held command less than f_s (1 - K) off the flap never moves it (0.1 %
        at the paper's 0.8; docs/compensation.md, "The gain K").
    tau : sharpness of eta in (19), 1/% (the paper leaves it open;
        100 puts the edge of the band within +-0.03 % of f_s).
    reset_tol : |u_c - u_a| below which (18) resets its memory, %.
    """

    K: float = 1.0
    tau: float = 100.0
    reset_tol: float = 1e-9


def build_mpc_windup(b, flaps, moves, u, f_s: float, cfg: WindupConfig) -> None:
    """Add the MPC-aware windup (19)-(20) to block ``b``.

    Parameters
    ----------
    b : the block to fill.
    flaps : Set of flap names; moves : Set of move indices 0..H_c-1.
    u : the decisions u[i, k], %.
    f_s : stiction band, %.
    cfg : K and tau.

    Adds ``u0[i]``, ``chi0[i]`` (%), ``eta[i]`` (19) (Vars the caller holds
    and sets, eta from :func:`eta_value`) and the Expression ``chi[i, k]``
    (20) for the first move, ``u[i, k]`` for the later ones.
    """
    b.u0 = pyo.Var(flaps, units=un.percent, initialize=50.0,
                   doc="u_0: the command sent at the previous execution, %")
    b.chi0 = pyo.Var(flaps, units=un.percent, initialize=50.0,
                     doc="chi_0: the modelled flap position after it, %")
    b.eta = pyo.Var(flaps, units=un.dimensionless, initialize=1.0,
                    doc="eta (19) = eta(u_0 - chi_0), set before each solve")
    first = moves.first()

    def chi(b, i, k):
        if k != first:
            return u[i, k]
        return b.eta[i] * (u[i, k] + cfg.K * (b.u0[i] - b.chi0[i])) + (1 - b.eta[i]) * u[i, k]
    b.chi = pyo.Expression(flaps, moves, rule=chi, doc="chi (20): the position applied, %")


def eta_value(u0: float, chi0: float, f_s: float, cfg: WindupConfig) -> float:
    """eta of (19), dimensionless."""
    return float(eta(u0 - chi0, f_s, cfg.tau))


def chi_value(u: float, u0: float, chi0: float, f_s: float, cfg: WindupConfig) -> float:
    """chi of (20) for numbers (the first move), %."""
    e = eta_value(u0, chi0, f_s, cfg)
    return e * (u + cfg.K * (u0 - chi0)) + (1.0 - e) * u


def windup_update(chi: float, chi0: float, f_s: float, cfg: WindupConfig) -> tuple[float, float]:
    """The update rules (21) after sending ``chi``: returns the new ``(u_0, chi_0)``, %.

    chi_0 follows model (1) (module docstring); ``cfg`` is unused, kept so that
    the update takes the same arguments as :func:`chi_value`.
    """
    return chi, stick_slip(chi, chi0, f_s)


class ExternalWindup:
    """The compensator (18) of one flap, with the reset of Fig. 3.

    Parameters
    ----------
    cfg : K and the reset tolerance.
    u_min, u_max : flap travel, %.
    """

    def __init__(self, cfg: WindupConfig, u_min: float = 5.0, u_max: float = 100.0):
        self.cfg, self.lo, self.hi = cfg, u_min, u_max
        self.memory = 0.0  # K-weighted part: u_c(k-1) - u_a(k-1)

    def reset(self) -> None:
        """Clear the memory (the flap is at its command)."""
        self.memory = 0.0

    def __call__(self, u: float) -> float:
        """The command u_c for the NMPC's ``u``, % (call :meth:`observe` after the sample)."""
        self.u_c = min(max(u + self.cfg.K * self.memory, self.lo), self.hi)
        return self.u_c

    def observe(self, u_a: float) -> None:
        """The flap position ``u_a`` after the command: (18)'s memory, or the reset."""
        e = self.u_c - u_a
        self.memory = 0.0 if abs(e) <= self.cfg.reset_tol else e
