"""The smoothed stiction model (2)-(3) of the paper's reference [8] as constraints.

For flap i and move k = 0..K-1, with u(k) the command and u_a(k) the
position reaching the dryer (u_a(-1) = the measured position), all in %::

    u_a(k) = eta(k) u_a(k-1) + (1 - eta(k)) u(k)                          (2)
    eta(k) = (tanh(tau (du(k) + f_s)) + tanh(tau (f_s - du(k)))) / 2        (3)
    du(k)  = u(k) - u_a(k-1)

eta is ~1 inside the band |du| < f_s (the flap stays) and ~0 outside (it
follows u); tau (1/%) sets the sharpness.  For large tau the constraints
are stiff: the paper found them too slow and prone to poor local minima in
its 4 s budget (docs/mip.md measures it here).  ``eta_eqn`` holds (3) with
eta a Var (so that its Jacobian is one tanh pair, not nested through the
positions), ``position_eqn`` holds (2).

du is a Var bounded to +-``du_bound`` (``du_eqn``).  Why: AMPL's tanh
derivative, 1/cosh^2, overflows for arguments above ~355, and the ASL
evaluation error then ends the process, not just the solve; a bounded du
keeps every argument below tau (du_bound + f_s), which the config checks
(<= 350).  The bound restricts nothing model (1) allows: after a move the
flap is within f_s of its command (stuck) or at it (slipped), so
|u(k) - u_a(k-1)| <= du_max + f_s with the NMPC's rate limit du_max = 5 %;
the default 6.5 % leaves 1 % to spare.
"""

from __future__ import annotations

from dataclasses import dataclass

import pyomo.environ as pyo
from pyomo.environ import units as u

from mdfpyomo.stiction.smoothing import eta


@dataclass(frozen=True)
class TanhModelConfig:
    """Model (2)-(3) in the optimisation.

    Attributes
    ----------
    f_s : stick-slip band, % (no default: the controller's
        ``Parameters.stiction.f_s``).
    tau : sharpness of (3), 1/%.
    lo, hi : bounds of the positions, %.
    du_bound : bound of |u(k) - u_a(k-1)|, %.
    """

    f_s: float
    tau: float = 20.0
    lo: float = 0.0
    hi: float = 100.0
    du_bound: float = 6.5

    def __post_init__(self):
        if not self.tau > 0:
            raise ValueError(f"tau must be > 0, got {self.tau:g}")
        if self.tau * (self.du_bound + self.f_s) > 350.0:
            raise ValueError(f"tau = {self.tau:g} / % is too sharp for du_bound = "
                             f"{self.du_bound:g} %: tau (du_bound + f_s) must be <= 350 "
                             "(AMPL's tanh derivative overflows)")


def build_tanh_model(b, flaps, n_moves: int, command, start, cfg: TanhModelConfig) -> None:
    """Add (2)-(3) for ``n_moves`` moves of each flap to block ``b``.

    Parameters are as :func:`mdfpyomo.stiction.mip.build_stick_slip`:
    ``command(i, k)`` the expression of u(k), ``start(i)`` u_a(-1), %.
    Creates ``b.u_a[i, k]`` (%), ``b.eta[i, k]`` (-) and the constraints.
    """
    b.flaps = pyo.Set(initialize=list(flaps), ordered=True)
    b.moves = pyo.RangeSet(0, n_moves - 1)
    b.u_a = pyo.Var(b.flaps, b.moves, bounds=(cfg.lo, cfg.hi), units=u.percent,
                    initialize=0.5 * (cfg.lo + cfg.hi),
                    doc="position reaching the dryer during move k, %")
    b.eta = pyo.Var(b.flaps, b.moves, bounds=(0.0, 1.0), initialize=1.0,
                    doc="stuck fraction eta of (3)")
    b.du = pyo.Var(b.flaps, b.moves, bounds=(-cfg.du_bound, cfg.du_bound), initialize=0.0,
                   units=u.percent, doc="du(k) = u(k) - u_a(k-1), %")

    def prev(i, k):
        return start(i) if k == 0 else b.u_a[i, k - 1]

    b.du_eqn = pyo.Constraint(b.flaps, b.moves,
                              rule=lambda b, i, k: b.du[i, k] == command(i, k) - prev(i, k))

    def eta_rule(b, i, k):
        return b.eta[i, k] == eta(b.du[i, k], cfg.f_s, cfg.tau)

    def position(b, i, k):
        return b.u_a[i, k] == b.eta[i, k] * prev(i, k) + (1 - b.eta[i, k]) * command(i, k)

    b.eta_eqn = pyo.Constraint(b.flaps, b.moves, rule=eta_rule, doc="(3)")
    b.position_eqn = pyo.Constraint(b.flaps, b.moves, rule=position, doc="(2)")
