"""Configuration and result of one NMPC of problem (17) (:mod:`mdfpyomo.control.nmpc`).

The weights, horizons and limits of (17) (:class:`NMPCConfig`,
docs/closed-loop.md justifies each value) and what one execution returns
(:class:`NMPCResult`).  The band f_s of the warm start (26) and of every
flap link is not here: it is the controller's parameter
``Parameters.stiction.f_s``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from mdfpyomo.control.links import FLAPS
from mdfpyomo.kept_nlp import SolveStats
from mdfpyomo.targets import RestTarget


def no_target() -> dict:
    """The steady-state fields of a result without a solution (NaN)."""
    return {"u_s": {i: float("nan") for i in FLAPS}, "X_fs": float("nan"), "T_ins": float("nan")}


@dataclass(frozen=True)
class NMPCConfig:
    """Horizons and weights of problem (17) (docs/closed-loop.md justifies them).

    Attributes
    ----------
    H : prediction horizon, samples of 5 s.
    H_c : control horizon, samples.
    w_X : weight of (X_f - X_fs)^2, 1/%^2.
    w_T : weight of (T_in - T_ins)^2, 1/K^2.
    w_u : weight of du^2 per flap, 1/%^2.
    w_sp : weight of |X_fs - X_fR|, 1/%.
    w_Tref : weight of the regulariser's (T_ins - T_in_ref)^2, 1/K^2.
    T_in_ref : its T_in target, degC: the nominal point's (the plant at the
        nominal flaps of nominal.toml, 180.2 degC; a test checks the link).
    w_sum : weight of its (a_c,s + a_f,s - sum_ref)^2, 1/%^2.
    sum_ref : its flap-sum target, %: the nominal a_c + a_f (13.2 + 12.0).
    w_soft : weight of T_in limit violations, 1/K.
    T_in_min, T_in_max : T_in limits, degC.
    u_min, u_max : flap limits, %.
    du_max : largest move per sample, %.
    warm_start_a : the factor a of the warm start (26) (a > 2); its band
        f_s is the controller's (``Parameters.stiction.f_s``).
    max_cpu_time : Ipopt's limit per solve, s (the deadline).
    ipopt : extra Ipopt options.
    """

    H: int = 60
    H_c: int = 10
    w_X: float = 1.0
    w_T: float = 3e-2
    w_u: float = 0.5
    w_sp: float = 200.0
    w_Tref: float = 1e-2
    T_in_ref: float = 180.0
    w_sum: float = 1e-2
    sum_ref: float = 25.2
    w_soft: float = 100.0
    T_in_min: float = 160.0
    T_in_max: float = 210.0
    u_min: float = 5.0
    u_max: float = 100.0
    du_max: float = 5.0
    warm_start_a: float = 2.5
    max_cpu_time: float = 4.0
    ipopt: dict = field(default_factory=lambda: {
        "tol": 1e-6, "acceptable_tol": 1e-4, "max_iter": 200, "print_level": 0,
        "mu_strategy": "adaptive", "sb": "yes"})

    def rest_target(self, X_f: float) -> RestTarget:
        """The resting point this controller's regulariser picks at set point ``X_f`` (%)."""
        return RestTarget(X_f=X_f, T_in_ref=self.T_in_ref, sum_ref=self.sum_ref,
                          w_T=self.w_Tref, w_sum=self.w_sum)


@dataclass(frozen=True)
class NMPCResult:
    """One NMPC execution."""

    u: dict            # the move to send now, name -> %
    u_s: dict          # steady-state input of the artificial target, %
    X_fs: float        # artificial set point of X_f, %
    T_ins: float       # artificial set point of T_in, degC
    plan: np.ndarray   # (H_c, 2) planned moves, %
    stats: SolveStats
    success: bool
    decision: dict | None = None  # u(0) before a compensation (== u without one), %

    def __post_init__(self):
        # a controller whose link sends its decision as it is
        if self.decision is None:
            object.__setattr__(self, "decision", dict(self.u))
