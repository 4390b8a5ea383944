"""The exact stick-slip model (1) as Pyomo.GDP disjunctions, one per flap and move.

For flap i and move k = 0..K-1, with u(k) the command and u_a(k) the
position that reaches the dryer during move k (u_a(-1) = the measured
position at the start of the horizon), all in % of flap opening::

    [ stuck ]                        [ up ]                     [ down ]
    [ |u(k) - u_a(k-1)| <= f_s ]  v  [ u(k) - u_a(k-1) >= f_s ] v [ u(k) - u_a(k-1) <= -f_s ]
    [ u_a(k) = u_a(k-1)        ]     [ u_a(k) = u(k)          ]   [ u_a(k) = u(k)            ]

exactly one of the three holding (``move_eqn``, a Disjunction of the
Disjuncts ``stuck``, ``up``, ``down``).  This is the law of
:mod:`mdfpyomo.stiction.law` (the paper's (1), f_s from the controller's
parameters) except on the boundary |u(k) - u_a(k-1)| = f_s exactly, where the plant
sticks and both ``stuck`` and a moving disjunct are feasible here.  That
set has measure zero but an optimiser lands on it: the cheapest move that
slips is exactly f_s.  So a move must exceed f_s + eps (``eps`` = 1e-3 %
by default, far above the solvers' feasibility tolerances of 1e-6, far
below anything that matters to the dryer); ``stuck`` keeps |du| <= f_s,
and moves in (f_s, f_s + eps) are left out.

Transformation (``StickSlipConfig.transformation``):

``bigm``
    Each disjunct's constraint g <= 0 becomes g <= M (1 - y).  M is derived
    from the bounds, not guessed: every position and command lies in
    [L, U] = [min(u_min, a_min), max(u_max, a_max)], so d = u(k) - u_a(k-1)
    and u_a(k) - u_a(k-1), u_a(k) - u(k) all lie in [-(U - L), U - L].  The
    smallest M that relaxes each constraint when its disjunct is off is
    then (U - L) - f_s for ``d <= f_s`` and ``d >= -f_s``, (U - L) + f_s
    for ``d >= f_s + eps`` and ``d <= -f_s - eps``, and U - L for the
    equalities (both sides).  With the paper's 5..100 % and a plant travel
    0..100 %: M = 99.5, 100.501 and 100 %.  These values are passed per
    constraint to ``gdp.bigm`` (its own bound-based estimate would read the
    measured position's current value if that Var is fixed at transformation
    time, and the model is transformed once and re-solved with new values).
``hull``
    The convex-hull reformulation (``gdp.hull``): each Var disaggregated per
    disjunct; tighter relaxation, more variables; needs the bounds above.
"""

from __future__ import annotations

from dataclasses import dataclass

import pyomo.environ as pyo
from pyomo.environ import units as u
from pyomo.gdp import Disjunct, Disjunction

from mdfpyomo.stiction import law

#: Transformations accepted by :func:`transform`.
TRANSFORMATIONS = ("bigm", "hull")


@dataclass(frozen=True)
class StickSlipConfig:
    """Model (1) in the optimisation.

    Attributes
    ----------
    f_s : stick-slip band, % (no default: the controller's
        ``Parameters.stiction.f_s``, or the caller's own).
    lo, hi : bounds L, U of every command and position, % (the hull of
        the controller's flap limits and the plant's travel).
    transformation : ``bigm`` or ``hull``.
    eps : margin a move must exceed f_s by, % (0: the boundary is ambiguous).
    """

    f_s: float
    lo: float = 0.0
    hi: float = 100.0
    transformation: str = "bigm"
    eps: float = 1e-3

    def __post_init__(self):
        if self.transformation not in TRANSFORMATIONS:
            raise ValueError(f"unknown transformation {self.transformation!r}; use "
                             f"{', '.join(TRANSFORMATIONS)}")
        if not self.hi > self.lo:
            raise ValueError(f"stick-slip bounds need lo < hi, got {self.lo:g}, {self.hi:g}")
        if self.f_s < 0 or self.eps < 0:
            raise ValueError(f"f_s and eps must be >= 0, got {self.f_s:g}, {self.eps:g}")

    @property
    def span(self) -> float:
        """U - L, %: the largest difference of two positions or commands."""
        return self.hi - self.lo


def build_stick_slip(b, flaps, n_moves: int, command, start, cfg: StickSlipConfig) -> None:
    """Add model (1) for ``n_moves`` moves of each flap to block ``b``.

    Parameters
    ----------
    b : an empty Block.
    flaps : names of the flaps.
    n_moves : K, moves k = 0..K-1.
    command : ``command(i, k)`` -> the expression of u(k) of flap i, %.
    start : ``start(i)`` -> u_a(-1) of flap i (a Var or number), %.
    cfg : the model's options.

    Creates ``b.u_a[i, k]`` (the positions, %), Disjuncts ``b.stuck``,
    ``b.up``, ``b.down`` and the Disjunction ``b.move_eqn``, all indexed by
    (i, k); :func:`transform` turns them into a MI(N)LP.
    """
    b.flaps = pyo.Set(initialize=list(flaps), ordered=True)
    b.moves = pyo.RangeSet(0, n_moves - 1)
    b.u_a = pyo.Var(b.flaps, b.moves, bounds=(cfg.lo, cfg.hi), units=u.percent,
                    initialize=0.5 * (cfg.lo + cfg.hi),
                    doc="position reaching the dryer during move k, %")

    def prev(i, k):
        return start(i) if k == 0 else b.u_a[i, k - 1]

    def stuck(d, i, k):
        step = command(i, k) - prev(i, k)
        d.band_lo_eqn = pyo.Constraint(expr=step >= -cfg.f_s)
        d.band_hi_eqn = pyo.Constraint(expr=step <= cfg.f_s)
        d.hold_eqn = pyo.Constraint(expr=b.u_a[i, k] == prev(i, k))

    def up(d, i, k):
        d.slip_eqn = pyo.Constraint(expr=command(i, k) - prev(i, k) >= cfg.f_s + cfg.eps)
        d.follow_eqn = pyo.Constraint(expr=b.u_a[i, k] == command(i, k))

    def down(d, i, k):
        d.slip_eqn = pyo.Constraint(expr=command(i, k) - prev(i, k) <= -cfg.f_s - cfg.eps)
        d.follow_eqn = pyo.Constraint(expr=b.u_a[i, k] == command(i, k))

    b.stuck = Disjunct(b.flaps, b.moves, rule=stuck, doc="|du| <= f_s: the flap stays")
    b.up = Disjunct(b.flaps, b.moves, rule=up, doc="du >= f_s: the flap slips to u")
    b.down = Disjunct(b.flaps, b.moves, rule=down, doc="du <= -f_s: the flap slips to u")
    b.move_eqn = Disjunction(b.flaps, b.moves,
                             rule=lambda b, i, k: [b.stuck[i, k], b.up[i, k], b.down[i, k]])


def big_m_values(b, cfg: StickSlipConfig, f_s_max: float | None = None) -> dict:
    """The M of every disjunct constraint of block ``b`` (see the module docstring).

    With ``f_s_max`` the band is a Var in [0, f_s_max] (the loop identification,
    :mod:`mdfpyomo.loopid.gdp_fit`), not ``cfg.f_s``: each band and slip constraint
    then gets M = (U - L) + f_s_max + eps, which bounds its body whatever the band.

    Returns
    -------
    ``{ConstraintData: (M_lower, M_upper)}`` as ``gdp.bigm``'s ``bigM``
    argument takes it: the lower M relaxes ``body >= lower``, the upper M
    ``body <= upper`` (Pyomo's sign convention, lower M <= 0 <= upper M;
    the one of a side a constraint does not have is unused).
    """
    span, f_s, eps = cfg.span, cfg.f_s, cfg.eps
    out = {}
    for (i, k) in b.stuck:
        s, up, dn = b.stuck[i, k], b.up[i, k], b.down[i, k]
        if f_s_max is not None:
            wide = span + f_s_max + eps
            for con in (s.band_lo_eqn, s.band_hi_eqn, up.slip_eqn, dn.slip_eqn):
                out[con] = (-wide, wide)
            for con in (s.hold_eqn, up.follow_eqn, dn.follow_eqn):
                out[con] = (-span, span)
            continue
        out[s.band_lo_eqn] = (-(span - f_s), span - f_s)
        out[s.band_hi_eqn] = (-(span - f_s), span - f_s)
        out[s.hold_eqn] = (-span, span)
        out[up.slip_eqn] = (-(span + f_s + eps), span + f_s + eps)
        out[dn.slip_eqn] = (-(span + f_s + eps), span + f_s + eps)
        out[up.follow_eqn] = (-span, span)
        out[dn.follow_eqn] = (-span, span)
    return out


def transform(model, b, cfg: StickSlipConfig) -> None:
    """Turn the disjunctions of ``b`` (inside ``model``) into binaries and constraints.

    Every other Disjunction of ``model`` is left alone; a deactivated
    Disjunction of ``b`` (with its Disjuncts) is skipped, its binaries fixed at 0.
    """
    if cfg.transformation == "bigm":
        # the M of disjuncts left out (deactivated: a move-blocked MIQP's
        # later moves) would be reported unused
        big_m = {con: m for con, m in big_m_values(b, cfg).items() if con.parent_block().active}
        pyo.TransformationFactory("gdp.bigm").apply_to(model, targets=[b], bigM=big_m)
    else:
        pyo.TransformationFactory("gdp.hull").apply_to(model, targets=[b])


def binaries(b) -> dict:
    """``{(i, k): (y_stuck, y_up, y_down)}``, the binary indicators after :func:`transform`."""
    return {(i, k): (b.stuck[i, k].binary_indicator_var, b.up[i, k].binary_indicator_var,
                     b.down[i, k].binary_indicator_var) for (i, k) in b.stuck}


def inside_band(u0: dict, positions: dict, stuck: dict, cfg: StickSlipConfig) -> dict:
    """The first commands, each move a solution says sticks kept eps inside the band.

    Within a solver's tolerances (Ipopt's 1e-6 on the fixed binaries' rows,
    a MIP solver's integrality 1e-5 times M = 100 %) a "stuck" move can end
    a hair beyond f_s, where the plant's flap slips (docs/mip.md: 7 of 720
    predictions of a MINLP step test, 3 of 720 of a MIQP one, all at
    |du| = 0.5 % exactly).

    Parameters
    ----------
    u0 : the solution's first command per flap, %.
    positions : the measured positions u_a(-1), %.
    stuck : per flap, whether the solution chose ``stuck`` for move 0.
    cfg : f_s and eps.
    """
    lim = cfg.f_s - cfg.eps
    return {i: (min(max(v, positions[i] - lim), positions[i] + lim) if stuck[i] else v)
            for i, v in u0.items()}


#: The disjuncts of a move, in the order of :func:`binaries`.
DISJUNCTS = ("stuck", "up", "down")


def play_stick_slip(start: float, commands, cfg: StickSlipConfig) -> list[tuple[float, str]]:
    """Model (1) played forward from position ``start`` (%) over ``commands`` (%).

    Returns, per command, the position it leaves (%) and which disjunct of
    :func:`build_stick_slip` holds (``stuck``, ``up`` or ``down``):
    :func:`mdfpyomo.stiction.law.play_stick_slip` with this model's band and bounds.
    """
    return law.play_stick_slip(start, commands, cfg.f_s, cfg.lo, cfg.hi)


def play_plan(start: float, commands, cfg: StickSlipConfig) -> list[tuple[float, float, str]]:
    """A plan u(0..H_c-1), u_s played through model (1) with the tail tied to u_s.

    ``commands`` holds the moves and, last, u_s.  Returns per move the
    command, the position and the disjunct, as :func:`play_stick_slip`, but
    if the last move (u_s) sticks, its command becomes the held position:
    the problems tie the tail position to the steady-state input,
    u_a(H_c) = u_s (docs/mip.md, "The tail"), so that is the plan's u_s.
    The moves' commands are clipped to [lo, hi].
    """
    cmds = [min(max(float(c), cfg.lo), cfg.hi) for c in commands]
    played = play_stick_slip(start, cmds, cfg)
    out = [(c, pos, state) for c, (pos, state) in zip(cmds, played)]
    if out and out[-1][2] == "stuck":
        out[-1] = (out[-1][1], out[-1][1], "stuck")
    return out


def stuck_first(b) -> dict:
    """Per flap, whether the solution loaded into block ``b`` holds move 0 stuck."""
    return {i: (b.stuck[i, 0].binary_indicator_var.value or 0.0) > 0.5 for i in b.flaps}
