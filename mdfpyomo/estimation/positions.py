"""Flap positions a dryer log lacks: f_s of model (1) from the commands and the mixing chamber.

The fit drives the dryer block with the flaps' *actual* positions.  A log
without ``a_c_pos`` / ``a_f_pos`` (most plants log only the commands) gets
them from the commands through model (1), with the band f_s and the unknown
start positions identified the way ``mdfpyomo stiction`` identifies a loop
(:mod:`mdfpyomo.loopid.identify`): a profile likelihood over f_s, here with
the mixing chamber as the process, because it answers a flap move within
one sample and holds no state.

For a band f_s and start offsets s_c, s_f (x(-1) = u(0) + s f_s, s in
``IdentConfig.starts``) model (1) gives the positions a_c(k), a_f(k) from
the commands (:func:`mdfpyomo.stiction.law.stick_slip`).  The outputs at
t_(k+1), from the inputs of row k (the fit's convention)::

    F_in(k+1)  = K_f (1 - exp(-7.1 (a_c(k) + a_f(k)) / 100))             (13)
    ln r(k+1)  = ln K_T + 1/2 ln(a_c(k) / a_f(k))                        (14)
    r          = (H(T_in) - H(T_amb)) / (H(T_hot) - H(T_in))             (4)-(6)

(r = F_hot / F_amb from the chamber's energy balance).  K_f and ln K_T enter
linearly and are solved for in closed form at every (f_s, s_c, s_f); with
SSE_F and SSE_r the two channels' residual sums of squares, each channel
with its own unknown noise variance, the profile is

    g(f_s) = min over (s_c, s_f; K_f, K_T) of sqrt(SSE_F SSE_r)

and -2 ln L = 2 N ln g + const (N whitened residuals per channel), so:

- score = 100 ln(g(0) / min g), sticky if above ``IdentConfig.threshold``:
  the two channels' per-row log-likelihood ratios averaged, so on the
  scale of a loop's score;
- f_s = the minimiser; its 95 % profile interval {f_s : 2 N ln(g / g_min) <= 3.84}.

One f_s for both flaps, as the paper's 0.5 % and the parameter file's
``[stiction]`` table.  Both flaps are identified from their commands even
when one position column is logged (that column is kept, but not used
here).  Rows whose r is not positive and finite (T_in outside T_amb..T_hot),
whose outputs were filled or whose command shuts a flap are left out, the
same rows for every f_s; each channel is whitened by the best AR(1)
coefficient of ``IdentConfig.rhos``, over pairs of adjacent rows only.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from mdfpyomo.estimation.closed_form import estimate_stiction, flow_factor, mixing_ratio
from mdfpyomo.logs import POSITION_OF
from mdfpyomo.loopid.identify import IdentConfig, profile_fs, profile_optimum, stick_slip
from mdfpyomo.stiction import law

#: Per flap (``a_c``, ``a_f``), its command column and its position column.
FLAPS = {cmd.removesuffix("_cmd"): (cmd, pos) for cmd, pos in POSITION_OF.items()}


@dataclass
class PositionFit:
    """f_s and the positions identified from a dryer log's commands.

    Attributes
    ----------
    f_s, f_s_lo, f_s_hi : band of model (1) and its profile-likelihood interval, %.
    bracket : (lower, upper) that the identified positions' slip pattern allows,
        %: the largest command change the flaps did not follow and the smallest
        they did (:func:`mdfpyomo.estimation.closed_form.estimate_stiction` on them).
        Every f_s in it plays the same pattern; the profile can tell them apart
        only through the start positions, so a bracket wider than the profile
        interval is what the log really knows.
    score : detection score (module docstring); ``sticky`` = score > ``threshold``.
        Not sticky: f_s = 0 and the fit's other values are those without stiction.
    starts : per flap, x(-1) - u(0) in units of f_s.
    K_f : kg/s and ``K_T`` (-) of (13)-(14) at the optimum.
    positions : per flap (``a_c``, ``a_f``), the positions of model (1), %.
    rmse : per channel (``F_in`` kg/s, ``ln_r``) at the optimum.
    n : whitened residuals per channel (pairs of adjacent fitted rows).
    wall_s : time of the identification, s.
    """

    f_s: float
    f_s_lo: float
    f_s_hi: float
    score: float
    sticky: bool
    threshold: float
    bracket: tuple
    starts: dict
    K_f: float
    K_T: float
    positions: dict = field(repr=False)
    rmse: dict = field(default_factory=dict)
    n: int = 0
    wall_s: float = 0.0

    @property
    def interval(self) -> tuple[float, float]:
        """(lo, hi), %: the profile interval widened to ``bracket``."""
        return min(self.f_s_lo, self.bracket[0]), max(self.f_s_hi, self.bracket[1])

    def as_dict(self) -> dict:
        """JSON-friendly summary (without the position series)."""
        return {"method": "identified from the commands, F_in and T_in (model (1))",
                "value": self.f_s, "lower": self.f_s_lo, "upper": self.f_s_hi,
                "bracket": [b if math.isfinite(b) else None for b in self.bracket],
                "score": self.score, "sticky": self.sticky, "threshold": self.threshold,
                "starts": dict(self.starts),
                "K_f": self.K_f, "K_T": self.K_T, "rmse": dict(self.rmse), "n": self.n,
                "wall_s": self.wall_s}


class _ChamberFitter:
    """The inner fit at one f_s: min over the start offsets of sqrt(SSE_F SSE_r)."""

    def __init__(self, df: pd.DataFrame, n_fit: int, skip: dict, cfg: IdentConfig):
        self.cfg = cfg
        self.cmd = {f: df[c].to_numpy(dtype=float)[:n_fit] for f, (c, _) in FLAPS.items()}
        with np.errstate(divide="ignore", invalid="ignore"):
            self.ln_r = np.log(mixing_ratio(df.iloc[:n_fit]))
        self.F_in = df["F_in"].to_numpy(dtype=float)[1:n_fit]
        ok = np.isfinite(self.ln_r) & np.isfinite(self.F_in)
        # a shut flap has no ratio (14): such rows are left out whatever f_s
        for u in self.cmd.values():
            ok &= u[:-1] > 0
        for col in ("F_in", "T_in"):
            # row k's residual uses output row k + 1
            rows = [r - 1 for r in skip.get(col, ()) if 1 <= r < n_fit]
            ok[rows] = False
        self.ok = ok
        # the AR(1) whitening pairs a row with the one before it: only pairs of
        # adjacent fitted rows (a left-out row breaks the chain)
        self.pair = np.diff(np.flatnonzero(ok)) == 1
        self.rhos = np.asarray(cfg.rhos, dtype=float)

    @property
    def n(self) -> int:
        """Whitened residuals per channel."""
        return int(self.pair.sum())

    def _trajectories(self, f_s: float) -> dict:
        starts = self.cfg.starts if f_s > 0 else (0.0,)
        # the start inside the band but within the travel, as the plant's flap
        return {f: [(s, stick_slip(u, f_s, law.clip(u[0] + s * f_s, 0.0, 100.0))
                     if f_s > 0 else u.copy()) for s in starts]
                for f, u in self.cmd.items()}

    def fit(self, a_c: np.ndarray, a_f: np.ndarray):
        """(SSE_F, SSE_r, K_f, ln K_T) for the positions ``a_c``, ``a_f`` (%).

        Each channel's residual is whitened with the best AR(1) coefficient of
        ``IdentConfig.rhos`` (the chamber laws are not the plant's exactly, and
        their misfit is slow); inf if a flap is shut on a fitted row.
        """
        ac, af = a_c[:-1][self.ok], a_f[:-1][self.ok]
        if ac.min() <= 0 or af.min() <= 0:
            return math.inf, math.inf, math.nan, math.nan
        g = flow_factor(ac, af)
        d = self.ln_r[self.ok] - 0.5 * np.log(ac / af)
        F = self.F_in[self.ok]
        best_F = best_r = (math.inf, math.nan)
        pr = self.pair
        for rho in self.rhos:
            gw, Fw = (g[1:] - rho * g[:-1])[pr], (F[1:] - rho * F[:-1])[pr]
            K_f = float(gw @ Fw / (gw @ gw))
            e = Fw - K_f * gw
            best_F = min(best_F, (float(e @ e), K_f))
            dw = (d[1:] - rho * d[:-1])[pr]
            ln_K_T = float(dw.mean() / (1.0 - rho))
            e = dw - (1.0 - rho) * ln_K_T
            best_r = min(best_r, (float(e @ e), ln_K_T))
        return best_F[0], best_r[0], best_F[1], best_r[1]

    def best(self, f_s: float):
        """(sqrt(SSE_F SSE_r), params) of the best start offsets at band f_s (%)."""
        traj = self._trajectories(f_s)
        best = (math.inf, None)
        for s_c, a_c in traj["a_c"]:
            for s_f, a_f in traj["a_f"]:
                sse_F, sse_r, K_f, ln_K_T = self.fit(a_c, a_f)
                g = math.sqrt(sse_F * sse_r)
                if g < best[0] or best[1] is None:
                    best = (g, {"f_s": f_s, "starts": {"a_c": s_c, "a_f": s_f},
                                "K_f": K_f, "K_T": math.exp(ln_K_T) if math.isfinite(ln_K_T)
                                else math.nan, "sse_F": sse_F, "sse_r": sse_r})
        return best


def identify_positions(df: pd.DataFrame, n_fit: int | None = None, skip: dict | None = None,
                       cfg: IdentConfig = IdentConfig()) -> PositionFit:
    """f_s, its interval and the flap positions from a log's commands (module docstring).

    Parameters
    ----------
    df : validated log (:func:`mdfpyomo.logs.read_log`); its position columns,
        if any, are not read.
    n_fit : rows to identify on (the fit's rows before a hold-out); all by default.
    skip : per output column, row indices not measured (``LogInfo.filled_outputs``).
    cfg : the f_s grid, start offsets, level and threshold (those of
        ``mdfpyomo stiction``).

    Returns
    -------
    PositionFit; its ``positions`` cover every row of ``df`` (model (1) played on
    from the identified start).  When the score is not above the threshold the
    positions are the commands (f_s = 0 fits as well as any band).
    """
    t0 = time.perf_counter()
    n_all = len(df)
    n_fit = n_all if n_fit is None else int(n_fit)
    fitter = _ChamberFitter(df, n_fit, skip or {}, cfg)
    if fitter.n < 12:
        raise ValueError(f"only {fitter.n} rows with a usable F_in and T_in: too few to "
                         "identify the flap positions")
    ptp = max(float(np.ptp(u)) for u in fitter.cmd.values())
    if ptp <= 0:
        raise ValueError("the flap commands never change: the log cannot show stiction")
    prof = profile_fs(fitter, ptp, 100.0, cfg)
    fs, _, ib, score, lo, hi = profile_optimum(prof, 2 * fitter.n, cfg.level)
    p1 = prof[fs[ib]][1]
    sticky = score > cfg.threshold
    chosen = p1 if sticky else prof[0.0][1]
    positions = {}
    for f, (c, _) in FLAPS.items():
        u = df[c].to_numpy(dtype=float)
        f_s = chosen["f_s"]
        positions[f] = (stick_slip(u, f_s, law.clip(u[0] + chosen["starts"][f] * f_s,
                                                    0.0, 100.0))
                        if f_s > 0 else u.copy())
    rows = fitter.n
    bracket = (0.0, math.inf)
    if sticky:
        seen = {c: df[c].to_numpy(dtype=float)[:n_fit] for c, _ in FLAPS.values()}
        seen.update({p: positions[f][:n_fit] for f, (_, p) in FLAPS.items()})
        per_flap = estimate_stiction(pd.DataFrame(seen)).values()
        bracket = (max(b["lower"] for b in per_flap), min(b["upper"] for b in per_flap))
    # not sticky: the fit without stiction is the answer (f_s 0, its interval's
    # upper end the profile's), not the best band that the score did not support
    return PositionFit(
        f_s=float(fs[ib]) if sticky else 0.0, f_s_lo=float(lo) if sticky else 0.0,
        f_s_hi=float(hi), bracket=bracket, score=float(score), sticky=bool(sticky),
        threshold=cfg.threshold, starts=dict(chosen["starts"]), K_f=float(chosen["K_f"]),
        K_T=float(chosen["K_T"]), positions=positions,
        rmse={"F_in": math.sqrt(chosen["sse_F"] / rows),
              "ln_r": math.sqrt(chosen["sse_r"] / rows)},
        n=rows, wall_s=time.perf_counter() - t0)


def fill_positions(df: pd.DataFrame, ident: PositionFit, columns=None) -> pd.DataFrame:
    """A copy of ``df`` with the position columns (all, or those named) from ``ident``."""
    out = df.copy()
    for f, (_, pos) in FLAPS.items():
        if columns is None or pos in columns:
            out[pos] = ident.positions[f]
    return out
