"""Flap links: how the NMPC's decisions u(k) reach the dryer's flap inputs.

Problem (17) is written once (:class:`mdfpyomo.control.nmpc.NMPC`).  What
differs between the compensation methods and the stiction-aware
formulations is only the link between the decisions and the positions
a_i(t) that the dryer block sees during sample k, and what that link adds
to the problem.  One class per link:

``Direct``
    a_i(t) = u_i(k) for k < H_c, u_s,i after: problem (17) as printed
    (methods perfect, nocomp and ext-windup; the external windup (18) sits
    outside the NMPC, between its command and the flap).
``MPCWindup``
    the first move reaches the dryer as chi of (19)-(20); u_0, chi_0 and
    eta are numbers held between solves and updated by (21) after each
    execution (:mod:`mdfpyomo.stiction.windup`).
``DeadbandPenalty``
    a_i(t) = u_i(k) as ``Direct``; the cost gains J_p of (22)-(23)
    (:mod:`mdfpyomo.stiction.deadband`).
``StickSlip``
    a_i(t) = u_a,i(min(k, H_c)) of model (1) as disjunctions
    (:mod:`mdfpyomo.stiction.mip`), the commands u(0..H_c-1) and u_s as
    move H_c, u_a(-1) the measured position, and the tail tied to the
    steady state, u_a(H_c) = u_s (the MINLP and MIQP).
``Tanh``
    the same positions from the smoothed model (2)-(3)
    (:mod:`mdfpyomo.stiction.tanh_model`).

Every link reads the band f_s from the controller's parameters
(``Parameters.stiction.f_s``, the ``[stiction]`` table of the parameter
file): it is passed in by :meth:`FlapLink.bind`.

A link supplies, through these hooks, called by the NMPC in this order:

- :meth:`build`: components it adds before the positions are linked
  (in the block ``m.comp``);
- :meth:`applied`: the expression of the position of flap i in sample k;
- :meth:`cost`: the cost term it adds (0 for none);
- :meth:`held_vars`: Vars whose values it sets before every solve (held by
  equal bounds in the kept NLP), and :meth:`index` their positions;
- :meth:`load`: writes those numbers into the primal start before a solve;
- :meth:`send`: the command sent for the decision u(0) after a solve;
- :meth:`initialise`: a consistent start for what it added.
"""

from __future__ import annotations

import pyomo.environ as pyo

from mdfpyomo.stiction.deadband import DeadbandConfig, build_deadband_penalty
from mdfpyomo.stiction.mip import StickSlipConfig, build_stick_slip
from mdfpyomo.stiction.tanh_model import TanhModelConfig, build_tanh_model
from mdfpyomo.stiction.windup import (WindupConfig, build_mpc_windup, chi_value, eta_value,
                                      windup_update)

FLAPS = ("a_c", "a_f")


class FlapLink:
    """The direct link of problem (17): a_i(t) = u_i(k), u_s after H_c.

    Subclasses override the hooks they need (module docstring).  A link
    object serves one controller: :meth:`bind` gives it the band f_s and
    the NMPC's limits before the problem is built.
    """

    #: a short name for the time series and the docs
    name = "direct"

    def bind(self, f_s: float, H_c: int, u_min: float, u_max: float,
             w_u: float, inputs: tuple = FLAPS, u_s=None, position=None) -> "FlapLink":
        """Give the link the controller's f_s, control horizon, input limits and
        rate weight w_u (1/unit^2), and where it finds the model's inputs.

        Parameters
        ----------
        f_s : the band, input units (%).
        H_c : control horizon, moves.
        u_min, u_max : limits of the commands, input units.
        w_u : the rate weight of (17), 1/unit^2.
        inputs : names of the inputs the link acts on (the dryer's flaps by default;
            any model's sticky inputs, :mod:`mdfpyomo.process.interface`); the
            built problem indexes them by its Set ``m.flaps``, in this order.
        u_s : ``u_s(m, i)``, the steady-state input of (17) in the built problem
            (default the dryer NMPC's ``m.ss.<i>[0]``).
        position : ``position(m, i)``, the actuator's position now, u_c(t-1)
            (default the dryer NMPC's ``m.dryer.<i>[t0]``).
        """
        self.f_s, self.H_c, self.u_min, self.u_max = float(f_s), int(H_c), u_min, u_max
        self.w_u = float(w_u)
        self.inputs = tuple(inputs)
        self.u_s = u_s or (lambda m, i: getattr(m.ss, i)[0])
        self.position = position or (lambda m, i: getattr(m.dryer, i)[m.time.first()])
        return self

    def build(self, m) -> None:
        """Add what the link needs to ``m.comp`` before the positions are linked."""

    def applied(self, m, i: str, k: int):
        """The expression of flap ``i``'s position during sample ``k`` (k = 0..H-1), %."""
        return m.u[i, k] if k < self.H_c else self.u_s(m, i)

    def cost(self, m, du):
        """The link's cost term; ``du[i, k]`` is (17)'s input rate (an Expression), %."""
        return 0.0

    def held_vars(self, m) -> list:
        """Vars whose values :meth:`load` sets before every solve."""
        return []

    def index(self, kept, m) -> None:
        """Precompute the positions of :meth:`held_vars` in the kept NLP's primal vector."""

    def load(self, x, positions: dict, u_prev: dict) -> None:
        """Write the held numbers of this execution into the primal start ``x``."""

    def send(self, decision: dict) -> dict:
        """The command for the decision u(0) just found (and update any memory), %."""
        return dict(decision)

    def initialise(self, m, positions: dict) -> None:
        """A consistent start for what :meth:`build` added, the flaps at ``positions``."""


class Direct(FlapLink):
    """Problem (17) as printed: methods perfect, nocomp and ext-windup."""


class MPCWindup(FlapLink):
    """The MPC-aware windup (19)-(21): the first move reaches the flap as chi.

    Parameters
    ----------
    cfg : K and tau of (18)-(21).
    """

    name = "mpc-windup"

    def __init__(self, cfg: WindupConfig = WindupConfig()):
        self.cfg = cfg
        self.state = None  # {"u0": {flap: %}, "chi0": {flap: %}} of (21)

    def build(self, m) -> None:
        build_mpc_windup(m.comp, m.flaps, m.moves, m.u, self.f_s, self.cfg)

    def applied(self, m, i, k):
        return m.comp.chi[i, k] if k < self.H_c else self.u_s(m, i)

    def held_vars(self, m) -> list:
        return [getattr(m.comp, n)[i] for n in ("u0", "chi0", "eta") for i in self.inputs]

    def index(self, kept, m) -> None:
        self._idx = {n: kept.primal_indices([getattr(m.comp, n)[i] for i in self.inputs])
                     for n in ("u0", "chi0", "eta")}

    def load(self, x, positions, u_prev) -> None:
        ix = self._idx
        if self.state is None:  # at rest: the flap at the last command
            self.state = {"u0": dict(u_prev), "chi0": dict(positions)}
        x[ix["u0"]] = [self.state["u0"][i] for i in self.inputs]
        x[ix["chi0"]] = [self.state["chi0"][i] for i in self.inputs]
        x[ix["eta"]] = [eta_value(x[ix["u0"][j]], x[ix["chi0"][j]], self.f_s, self.cfg)
                        for j in range(len(self.inputs))]

    def send(self, decision) -> dict:
        """chi (20) for the first move, clipped to the travel, then the update (21)."""
        st, out = self.state, dict(decision)
        for i in self.inputs:
            chi = chi_value(decision[i], st["u0"][i], st["chi0"][i], self.f_s, self.cfg)
            out[i] = min(max(chi, self.u_min), self.u_max)
            st["u0"][i], st["chi0"][i] = windup_update(out[i], st["chi0"][i], self.f_s, self.cfg)
        return out


class DeadbandPenalty(FlapLink):
    """The deadband penalty (22)-(24): J_p on the moves (``cfg.origin`` says which du).

    Parameters
    ----------
    cfg : mu, tau1, tau2, eps of (23) and the origin of du(0).

    The weight w_u that (22) multiplies is the NMPC's own rate weight of
    (17), given by :meth:`FlapLink.bind`, so that (24) adds the two terms
    with one w_u.
    """

    name = "db-penalty"

    def __init__(self, cfg: DeadbandConfig = DeadbandConfig()):
        self.cfg = cfg

    def cost(self, m, du):
        if self.cfg.origin == "position":
            m.comp.du_flap = pyo.Expression(
                m.flaps, m.moves,
                rule=lambda b, i, k: (m.u[i, 0] - self.position(m, i)) if k == 0 else du[i, k],
                doc="the move the flap sees, u(k) - u_c(k-1) (footnote to (1)), %")
            du = m.comp.du_flap
        return build_deadband_penalty(m.comp, m.flaps, m.moves, du, self.w_u, self.f_s, self.cfg)


class _ModelledPositions(FlapLink):
    """Positions u_a(min(k, H_c)) of an actuator model in block ``m.stick``."""

    builder = None

    def config(self):
        """The actuator model's configuration (with this link's f_s)."""
        raise NotImplementedError

    def applied(self, m, i, k):
        if not hasattr(m, "stick"):
            H_c = self.H_c
            m.stick = pyo.Block(doc="actuator model: the positions reaching the process")
            type(self).builder(m.stick, self.inputs, H_c + 1,
                               command=lambda i, k: m.u[i, k] if k < H_c else self.u_s(m, i),
                               start=lambda i: self.position(m, i), cfg=self.config())
        return m.stick.u_a[i, min(k, self.H_c)]


class StickSlip(_ModelledPositions):
    """Model (1) as disjunctions (the MINLP and the MIQP).

    Parameters
    ----------
    transformation : ``bigm`` or ``hull``.
    eps : margin a slipping move must exceed f_s by, %.
    lo, hi : bounds of every command and position, %.
    """

    name = "stick-slip"
    builder = staticmethod(build_stick_slip)

    def __init__(self, transformation: str = "bigm", eps: float = 1e-3, lo: float = 0.0,
                 hi: float = 100.0):
        self.transformation, self.eps, self.lo, self.hi = transformation, eps, lo, hi

    def config(self) -> StickSlipConfig:
        return StickSlipConfig(f_s=self.f_s, lo=self.lo, hi=self.hi,
                               transformation=self.transformation, eps=self.eps)

    def applied(self, m, i, k):
        """u_a(min(k, H_c)), with the tail tied to the steady state: u_a(H_c) = u_s.

        Without the tie a stuck last move leaves the dryer at u_a(H_c - 1)
        for the rest of the horizon while the steady-state target (x_s,
        T_ins, the regulariser, du_final) sits at a command up to f_s away
        (docs/mip.md, "The tail").  With it, the steady state is the one the
        dryer holds: a stuck last move puts u_s at the held position.
        """
        first = not hasattr(m, "stick")
        out = super().applied(m, i, k)
        if first:
            m.stick.tail_eqn = pyo.Constraint(
                m.stick.flaps, rule=lambda b, j: b.u_a[j, self.H_c] == self.u_s(m, j),
                doc="the tail position is the steady-state input, %")
        return out


class Tanh(_ModelledPositions):
    """The smoothed model (2)-(3) as constraints (the paper's reference [8]).

    Parameters
    ----------
    tau : sharpness of (3), 1/%.
    du_bound : bound of |u(k) - u_a(k-1)|, %.
    """

    name = "tanh"
    builder = staticmethod(build_tanh_model)

    def __init__(self, tau: float = 20.0, du_bound: float = 6.5):
        self.tau, self.du_bound = tau, du_bound

    def config(self) -> TanhModelConfig:
        return TanhModelConfig(f_s=self.f_s, tau=self.tau, du_bound=self.du_bound)

    def initialise(self, m, positions) -> None:
        """The flaps at rest (eta = 1) at their positions."""
        st = m.stick
        for i in self.inputs:
            for k in st.moves:
                st.u_a[i, k].set_value(positions[i])
                st.eta[i, k].set_value(1.0)
