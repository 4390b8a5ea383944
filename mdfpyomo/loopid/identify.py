"""Stiction from OP and PV: the process fitted with and without the valve's model (1).

Valve (model (1) of the paper, in OP units)::

    x(k) = x(k-1)   if |u(k) - x(k-1)| <= f_s        (stuck)
    x(k) = u(k)     otherwise                         (slips to the command)

with u = OP and x(-1) = u(0) + s0 f_s, s0 in {-1, -1/2, 0, 1/2, 1} (the unknown
position at the log's start, inside the band).  f_s = 0 is a linear valve.

Process (discrete, sample k, dead time d samples), output-error form:

    self-regulating (FOPDT): z(k) = a z(k-1) + (1 - a) x(k - 1 - d),  PV^(k) = K z(k) + c0
    integrating:             z(k) = z(k-1) + ts x(k - 1 - d),          PV^(k) = K z(k) + c0 + c1 k

(c1 k: the unmeasured inflow's imbalance), plus ``ar_pv`` = 2 past PVs among the
regressors, PV^(k) += phi_1 PV(k-1) + phi_2 PV(k-2) (an ARX part: in closed loop OP
is a function of past PV, and without these terms a fast linear fit wins by
using OP as a stand-in for PV's own past; measured in docs/stiction-id.md), plus
the disturbance D(k) gamma (:mod:`mdfpyomo.loopid.model`): sin/cos at PV's dominant
frequency for an oscillation entering from outside (``oscillation``, on by default)
and ``load_terms`` slow cosines for a load that drifts over the log (0 by default:
on the real sticky loops they explain the stuck valve's OP wander as a load;
docs/stiction-id.md).  D is the
same in the fits with and without stiction, so the score asks whether the valve
explains more than "no stiction plus that disturbance".
The residual r = PV - PV^ is taken as AR(1) noise (ARMA(1, 1) with ``mas``: e(k) =
r(k) - rho r(k-1) + ma e(k-1); off by default), so the fit minimises the
whitened residual e(k) = r(k) - rho r(k-1), rho on a grid: up to 0.9 for a
self-regulating process (a stationary disturbance), up to 0.995 for an integrating
one (its load disturbance is integrated)::

    SSE(f_s) = min over (s0, a, d, rho; K, c0, c1, phi, gamma) of sum_k e(k)^2

(a, d, rho, s0 on grids; K, c0, c1, phi, gamma by linear least squares at every grid
point).

Detection score: the log-likelihood ratio of the Gaussian fits per sample,

    score = 100 ln(SSE(0) / min_{f_s} SSE(f_s))      (>= 0; % of residual variance, roughly)

normalised per sample so that loops of different lengths compare; ``sticky``
is score > :data:`THRESHOLD` for a self-regulating process, > :data:`THRESHOLD_INTEGRATING`
for an integrating one (docs/stiction-id.md: chosen on stiction-free synthetic loops
of seeds the synthetic check does not use, and checked on the development set).  The
interval of f_s is the profile-likelihood interval
{f_s : N ln(SSE(f_s) / SSE_min) <= chi2_1(level)} (Wilks, chi-square with one degree of
freedom; N the samples fitted), widened on a sticky loop by the persistence of
the residuals' loss differences (Newey-West, :func:`hac_interval`).  With ``refine``
the grid optimum is refined in Pyomo: ``smooth``, the smoothed model (2)-(3) as one
NLP (:mod:`mdfpyomo.loopid.pyomo_fit`), or ``gdp`` (the default), the disjunctions of
model (1) with f_s continuous as one MILP over a window (:mod:`mdfpyomo.loopid.gdp_fit`);
either only proposes an f_s, which joins the profile.  On a sticky loop He's
two-parameter model (f_s, f_d) (:mod:`mdfpyomo.stiction.two_parameter`) is fitted too
and replaces model (1) if its BIC, N ln SSE + ln N for the extra f_d, is lower
(:func:`_two_parameter`; f_s is then He's static band).

A loop of unknown kind (a plain CSV) is fitted as both processes with stiction; the
kind is then chosen by output-error fits with one ARIMA-type noise family and the
load at the valve through each process (:mod:`mdfpyomo.loopid.kind`), because in the
fits above the FOPDT's PV lags nest the integrator.

The disturbance model (``load_check="select"``, the default): the same positions
are also judged by a drifting-load model (:mod:`mdfpyomo.loopid.load_score`:
output error, ARIMA-type noise), and the model whose fit *without* stiction has
the lower BIC, ``N ln(SSE / N) + p ln N`` (both SSEs of one-step prediction errors
of PV), gives the score, f_s and its interval: "stiction against no stiction plus
that disturbance".  Where the grid's model wins, its score is kept only as far as
the load model agrees (score = min(grid, load): a drifting load is the grid's
classic false alarm); the refinement, the widening and He's model then run on it
as before.  Where the load model wins, the score and f_s are its own, He's model is
fitted under it, and the grid-model steps are skipped.  The thresholds of that
score are ``threshold_load*`` (``load_check="veto"``: always the lower of the two
scores; ``report``/``off``: the grid's score and ``threshold*``).

A PV that never changes while OP moves is a valve that never slipped
(:func:`_never_moved`).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
from scipy.signal import lfilter
from scipy.stats import chi2

from mdfpyomo.estimation.hac import andrews_bandwidth, long_run_sum
from mdfpyomo.loopid import intervals
from mdfpyomo.loopid.kind import select_kind
from mdfpyomo.loopid.load_score import load_fit
from mdfpyomo.loopid.model import (
    disturbance_basis,
    oscillation_frequency,
    response,
    stick_slip,
)
from mdfpyomo.loopid.reader import LoopLog

#: Default detection threshold of the score for a self-regulating process (docs/stiction-id.md).
THRESHOLD = 6.0
#: That of an integrating process: its stiction-free scores run higher (the fit with
#: stiction explains part of an integrated load disturbance; docs/stiction-id.md).
THRESHOLD_INTEGRATING = 10.0
#: The thresholds of the score min(grid, drifting load) (load_check "select", the default,
#: or "veto"): a lower score by construction, re-chosen on the development check with
#: loads and oscillations (docs/stiction-id.md).
THRESHOLD_LOAD = 4.0
THRESHOLD_LOAD_INTEGRATING = 4.0
#: Kinds of process model.
PROCESS_KINDS = ("fopdt", "integrating")
#: Refinements of the grid's f_s (IdentConfig.refine).
REFINEMENTS = ("none", "smooth", "gdp")
#: Uses of the drifting-load model (IdentConfig.load_check).
LOAD_CHECKS = ("select", "veto", "report", "off")


@dataclass(frozen=True)
class IdentConfig:
    """Grids and options of the identification.

    Attributes
    ----------
    n_fs : points of the coarse f_s grid (geometric, plus f_s = 0).
    fs_min : smallest f_s of the grid, % of OP span.
    fs_max_frac : largest f_s as a fraction of OP's range in the log.
    lags : time constants T / ts of the FOPDT, samples.
    delays : dead times d, samples.
    kind_delays : those of the process-kind model (:mod:`mdfpyomo.loopid.kind`): every
        short one, because there a dead time off the grid is taken up by a FOPDT's lag
        and by nothing in an integrator (docs/stiction-id.md: integrators with a dead
        time of 4 samples were taken for FOPDT with the grid above).
    rhos : AR(1) coefficients of the noise model of a self-regulating process
        (a stationary disturbance: rho <= 0.9; measured in docs/stiction-id.md, a
        rho near 1 lets a drifting disturbance explain every OP move the PV does
        not follow, and the sticky real loops score as linear ones).
    rhos_integrating : those of an integrating process (its load disturbance is
        integrated: rho up to 0.995).
    starts : x(-1) - u(0) in units of f_s.
    level : confidence level of the f_s interval.
    threshold : score above which a loop with a self-regulating process is sticky, for
        the grid's score alone (``load_check`` ``report`` or ``off``; also the dryer
        flaps' threshold, :mod:`mdfpyomo.estimation.positions`).
    threshold_integrating : that for an integrating process.
    threshold_load, threshold_load_integrating : those of the score min(grid, drifting
        load) that ``load_check`` ``select`` (the default) and ``veto`` give.
    refine : refine the f_s of a loop the grid finds sticky in Pyomo: ``gdp`` (the
        default) with the disjunctions of model (1) and Gurobi, ``smooth`` with the
        smoothed model (2)-(3) and continuation, or ``none`` (docs/stiction-id.md
        measures their cost and gain).
    ar_pv : past PV values among the regressors (an ARX noise model on top of the
        AR(1) whitening).
    process : ``auto`` (by the tag's kind letter, L -> integrating, else by fit),
        ``fopdt`` or ``integrating``.
    select : how a loop of unknown kind gets its process: ``load`` (the default), both
        kinds fitted with stiction and then judged by output-error models with one
        ARIMA-type noise family and a load at the valve through each process
        (:mod:`mdfpyomo.loopid.kind`); ``stiction``, the lower BIC of the two fits with
        stiction themselves; or ``linear``, that of the fits without
        (:func:`select_process`; measured in docs/stiction-id.md).
    load_terms : cosines of the slow-load basis shared by the fits with and without
        stiction (:func:`mdfpyomo.loopid.model.disturbance_basis`; 0, the default: none;
        measured in docs/stiction-id.md).
    oscillation : add sin/cos at PV's dominant frequency to that basis (an external
        oscillation, :func:`mdfpyomo.loopid.model.oscillation_frequency`).
    two_parameter : on a loop found sticky, also fit He's (f_s, f_d) model and keep it
        if its BIC (one parameter more) is lower.
    fd_ratios : f_d / f_s values tried for He's model.
    hac : widen the f_s interval by what the residuals show (the likelihood ratio
        deflated by the Newey-West inflation of the loss differences,
        :func:`hac_interval`).
    load_check : the drifting-load model (:mod:`mdfpyomo.loopid.load_score`):
        ``select`` (the default: the disturbance model, the grid's or the drifting
        load's, by the BIC of their fits without stiction; score, f_s and interval
        are the chosen one's), ``veto`` (on a loop the grid finds sticky, the score
        becomes the lower of the two), ``report`` (``Identification.score_load`` on
        every loop, the grid's score decides), or ``off``.
    mas : MA roots of the grid's noise model, ``e = (1 - rho B) r / (1 - ma B)``
        (one value, 0: the AR(1) model alone).
    """

    n_fs: int = 240
    fs_min: float = 0.02
    fs_max_frac: float = 1.5
    lags: tuple = (0.5, 1.0, 2.0, 3.5, 6.0, 10.0, 16.0, 25.0, 40.0, 70.0, 120.0)
    delays: tuple = (0, 1, 2, 3, 5, 8, 12, 18)
    kind_delays: tuple = (0, 1, 2, 3, 4, 5, 6, 7, 8, 10, 12, 15, 18)
    rhos: tuple = (0.0, 0.5, 0.8, 0.9)
    rhos_integrating: tuple = (0.0, 0.5, 0.8, 0.9, 0.95, 0.98, 0.995)
    mas: tuple = (0.0,)
    starts: tuple = (-1.0, -0.5, 0.0, 0.5, 1.0)
    level: float = 0.95
    threshold: float = THRESHOLD
    threshold_integrating: float = THRESHOLD_INTEGRATING
    threshold_load: float = THRESHOLD_LOAD
    threshold_load_integrating: float = THRESHOLD_LOAD_INTEGRATING
    refine: str = "gdp"
    ar_pv: int = 2
    process: str = "auto"
    select: str = "load"
    load_terms: int = 0
    oscillation: bool = True
    two_parameter: bool = True
    fd_ratios: tuple = (0.25, 0.5, 0.75)
    hac: bool = True
    load_check: str = "select"

    def threshold_of(self, process: str) -> float:
        """The detection threshold for a loop with ``process`` (a PROCESS_KINDS name):
        ``threshold_load*`` where the score is the lower of the grid's and the
        drifting-load model's (``load_check`` ``select`` or ``veto``), else ``threshold*``."""
        if self.load_check in ("select", "veto"):
            return (self.threshold_load_integrating if process == "integrating"
                    else self.threshold_load)
        return self.threshold_integrating if process == "integrating" else self.threshold

    def __post_init__(self):
        if self.process not in ("auto",) + PROCESS_KINDS:
            raise ValueError(f"unknown process {self.process!r}")
        if self.select not in ("load", "stiction", "linear"):
            raise ValueError(f"unknown process selection {self.select!r}")
        if self.load_check not in LOAD_CHECKS:
            raise ValueError(f"unknown load_check {self.load_check!r}; use "
                             f"{', '.join(LOAD_CHECKS)}")
        if self.refine not in REFINEMENTS:
            raise ValueError(f"unknown refinement {self.refine!r}; use {', '.join(REFINEMENTS)}")


@dataclass
class Identification:
    """The result for one loop (units: f_s in % of OP span).

    Attributes
    ----------
    process : ``fopdt`` or ``integrating``.
    score : detection score (module docstring).
    sticky : score > the process's threshold.
    f_s, f_s_lo, f_s_hi : estimate and profile-likelihood interval, % of OP span.
    sse0, sse1 : SSE of the fits without and with stiction.
    params : the fit with stiction: K, a or T_s, d, rho, s0, c.
    profile : (f_s grid in % of span, SSE) of the profile.
    pv_sim, x_sim : simulated PV (output-error, without the noise model) and valve
        position of the fit with stiction, over the whole segment.
    pv_lin : simulated PV of the fit without stiction.
    span : OP span, OP units.
    n : samples fitted.
    wall_s : time of the identification, s.
    method : ``grid``, ``grid+gdp`` / ``grid+smooth`` (the refinement moved f_s) or
        ``constant PV``.
    valve_model : ``model1`` or ``he``: which valve model the BIC prefers on a sticky
        loop (He's (f_s, f_d), :func:`_two_parameter`).  Where ``he``, f_s, its
        interval, params (with ``f_d``), x_sim and pv_sim are He's: f_s is the static
        band (a command more than f_s from the position moves the valve), the f_s a
        controller built on model (1) needs.
    S, J : Choudhury's deadband+stickband and slip jump of that model, % of OP span
        (He's: S = f_s + f_d, J = f_s - f_d; model (1): S = J = f_s).
    f_s_model1 : the f_s of the model (1) fit, % of span (= f_s unless He's won).
    f_s_he, f_d_he : He's fit, % of span (nan where it was not fitted).
    bic_he : BIC of He's fit minus model (1)'s (< 0: He's is preferred; nan: not fitted).
    f_s_lo_profile, f_s_hi_profile : the profile-likelihood interval before the
        widening (``IdentConfig.hac``), % of span.
    load : peak-to-peak of the fitted slow load (the cosines of D), PV units.
    osc_amp, osc_period : amplitude (PV units) and period (s) of the fitted
        oscillation term (0 and inf without one).
    score_load : the score under the drifting-load model (``IdentConfig.load_check``;
        nan where it was not computed).
    noise_model : ``grid`` or ``load``: the disturbance model score and f_s come
        from (``load_check="select"``).
    bic_noise : BIC of the drifting-load model's fit without stiction minus the
        grid's (< 0: the load model; nan where not computed).
    """

    process: str
    score: float
    sticky: bool
    f_s: float
    f_s_lo: float
    f_s_hi: float
    sse0: float
    sse1: float
    params: dict
    profile: tuple
    pv_sim: np.ndarray
    x_sim: np.ndarray
    pv_lin: np.ndarray
    span: float
    n: int
    wall_s: float = 0.0
    method: str = "grid"
    notes: list = field(default_factory=list)
    valve_model: str = "model1"
    S: float = math.nan
    J: float = math.nan
    f_s_model1: float = math.nan
    f_s_he: float = math.nan
    f_d_he: float = math.nan
    bic_he: float = math.nan
    f_s_lo_profile: float = math.nan
    f_s_hi_profile: float = math.nan
    load: float = 0.0
    osc_amp: float = 0.0
    osc_period: float = math.inf
    score_load: float = math.nan
    noise_model: str = "grid"
    bic_noise: float = math.nan
    load_fit: object = field(default=None, repr=False)


def op_span(op: np.ndarray) -> tuple[float, float]:
    """(low, span) of OP: 0..100 if OP lies in -5..105 % (a valve in %), else its range.

    Why: the historian's OP is % of valve travel for a valve; a loop whose OP is
    outside 0..100 (a cascade master's output in engineering units) has no span
    to refer to but its own range.
    """
    if op.min() >= -5.0 and op.max() <= 105.0:
        return 0.0, 100.0
    return float(op.min()), float(max(np.ptp(op), 1e-9))


def _regressors(z: np.ndarray, kind: str) -> np.ndarray:
    n = len(z)
    cols = [z, np.ones(n)]
    if kind == "integrating":
        cols.append(np.arange(n) / n)
    return np.column_stack(cols)


class _Fitter:
    """The inner fit at one f_s: min over s0, lag, d, rho of the whitened SSE.

    The regressors every (lag, d) shares (1, k / n, the past PVs, the
    disturbance basis D) are profiled out in closed form (Frisch-Waugh on the
    Gram matrices): with W = [shared columns, PV] and its lag W', the whitened
    Gram matrix is G11 - rho (G10 + G01) + rho^2 G00, and each combo's fit is
    the one-column regression of PV on its z once the shared columns are
    projected out.
    """

    def __init__(self, u, y, ts, kind, cfg: IdentConfig, D: np.ndarray | None = None):
        self.u, self.y, self.ts, self.kind, self.cfg = u, y, ts, kind, cfg
        self.rhos = np.asarray(cfg.rhos if kind == "fopdt" else cfg.rhos_integrating,
                               dtype=float)
        self.mas = tuple(float(t) for t in cfg.mas)
        # the noise configurations, in the order of _fit_all's rows: (ma, rho)
        self.noise = [(t, float(r)) for t in self.mas for r in self.rhos]
        self.skip = max(cfg.delays) + 1
        self.lags = cfg.lags if kind == "fopdt" else (math.inf,)
        self.D = np.empty((len(y), 0)) if D is None else D
        self._cache = {}
        # for the SSEs only (the coefficients come from _theta): PV and its lags
        # about PV's mean and every regressor to unit norm, which changes no fit (the
        # constant is a column) but keeps the Gram matrices well conditioned
        F = self._fixed()
        lagged = slice(F.shape[1] - 1 - self.cfg.ar_pv - self.D.shape[1],
                       F.shape[1] - 1 - self.D.shape[1])
        F[:, lagged] -= y.mean()
        F[:, -1] -= y.mean()
        F[:, :-1] /= np.maximum(np.linalg.norm(F[:, :-1], axis=0), 1e-300)
        q = F.shape[1] - 1
        self._F = {}
        self._shared = []
        for t in self.mas:
            Ft = _ma_filter(F, t)
            F1, F0 = Ft[self.skip + 1:], Ft[self.skip:-1]
            self._F[t] = (F1, F0)
            for rho in self.rhos:
                Fw = F1 - rho * F0
                G = Fw.T @ Fw
                Gff, gfy = G[:q, :q], G[:q, q]
                M = np.linalg.pinv(Gff, rcond=1e-12)
                w = M @ gfy
                self._shared.append((M, w, float(G[q, q] - gfy @ w)))

    def best(self, f_s: float, f_d: float = 0.0):
        """(sse, params) of the best fit with static band f_s (and He's f_d), OP units."""
        best = (math.inf, None, None)
        starts = self.cfg.starts if f_s > 0 else (0.0,)
        for s0 in starts:
            x = self.positions(f_s, s0, f_d)
            # neighbouring bands and start positions often play the same positions
            # (the profile is piecewise constant): fit each sequence once
            key = x.tobytes()
            if key not in self._cache:
                sse = self._fit_all(x)
                r, j = np.unravel_index(int(np.argmin(sse)), sse.shape)
                self._cache[key] = (float(sse[r, j]), int(r), int(j))
            v, r, j = self._cache[key]
            if v < best[0]:
                best = (v, (s0, r, j), x)
        sse, (s0, r, j), x = best
        lag, d = self.combos[j]
        ma, rho = self.noise[r]
        theta = self._theta(x, lag, d, rho, ma)
        nb = 2 if self.kind == "fopdt" else 3
        nt = nb + self.cfg.ar_pv
        p = {"s0": s0, "lag": lag, "d": d, "rho": rho, "ma": ma,
             "theta": theta[:nt].tolist(), "dist": theta[nt:].tolist(), "f_s": f_s,
             "K": float(theta[0]), "c0": float(theta[1])}
        if f_d:
            p["f_d"] = f_d
        return sse, p

    def positions(self, f_s: float, s0: float, f_d: float = 0.0) -> np.ndarray:
        """The valve positions for band f_s (He's f_d) from x(-1) = u(0) + s0 f_s, OP units."""
        if f_s <= 0:
            return self.u.copy()
        return stick_slip(self.u, f_s, self.u[0] + s0 * f_s, f_d)

    @property
    def combos(self) -> list:
        return [(lag, d) for lag in self.lags for d in self.cfg.delays]

    def _z(self, x: np.ndarray) -> np.ndarray:
        """z of every (lag, d), one column each (N x combos)."""
        n = len(self.y)
        cols = []
        for lag in self.lags:
            z_0 = response(x, self.kind, lag, 0, self.ts)
            for d in self.cfg.delays:
                # a dead time shifts the steady-start response
                cols.append(np.concatenate([np.full(d, z_0[0]), z_0[:n - d]]) if d else z_0)
        return np.column_stack(cols)

    def _fit_all(self, x: np.ndarray) -> np.ndarray:
        """Whitened SSE for every rho and (lag, d): sse[rho, combo] (class docstring)."""
        Z0_all = self._z(x) - x[0]       # a shift the constant takes (precision)
        sse = np.empty((len(self.noise), Z0_all.shape[1]))
        i = 0
        for t in self.mas:
            Z = _ma_filter(Z0_all, t)
            Z1, Z0 = Z[self.skip + 1:], Z[self.skip:-1]
            F1, F0 = self._F[t]
            q = F1.shape[1] - 1
            z11 = np.einsum("nj,nj->j", Z1, Z1)
            z10 = np.einsum("nj,nj->j", Z1, Z0)
            z00 = np.einsum("nj,nj->j", Z0, Z0)
            # (N x combos)' (N x q+1) products by BLAS: at these sizes OpenBLAS stays on
            # one thread, and einsum's own loop cost 8 times the CPU (measured 2026-12-22)
            c11 = Z1.T @ F1
            c00 = Z0.T @ F0
            c10 = Z1.T @ F0 + Z0.T @ F1
            for rho in self.rhos:
                M, w, yy = self._shared[i]
                zz = z11 - 2 * rho * z10 + rho ** 2 * z00
                zF = c11 - rho * c10 + rho ** 2 * c00
                zf, zy = zF[:, :q], zF[:, q]
                num = zy - zf @ w
                den = zz - np.einsum("jp,jp->j", zf @ M, zf)
                # a z inside the shared columns' span explains nothing more
                ok = den > 1e-9 * np.maximum(zz, 1e-300)
                sse[i] = yy - np.where(ok, num ** 2 / np.where(ok, den, 1.0), 0.0)
                i += 1
        return np.maximum(sse, 0.0)

    def _theta(self, x, lag, d, rho, ma=0.0) -> np.ndarray:
        """[K, the shared columns' coefficients] of one combo by whitened least squares."""
        z = response(x, self.kind, lag, d, self.ts)
        A = _ma_filter(np.column_stack([z, self._fixed()]), ma)
        A1, A0 = A[self.skip + 1:], A[self.skip:-1]
        Aw = A1 - rho * A0
        theta, *_ = np.linalg.lstsq(Aw[:, :-1], Aw[:, -1], rcond=None)
        return theta

    def residuals(self, p: dict) -> np.ndarray:
        """The whitened residuals e(k) of the fit ``p`` (the samples the SSE sums)."""
        x = self.positions(p["f_s"], p["s0"], p.get("f_d", 0.0))
        z = response(x, self.kind, p["lag"], p["d"], self.ts)
        A = _ma_filter(np.column_stack([z, self._fixed()]), p.get("ma", 0.0))
        A1, A0 = A[self.skip + 1:], A[self.skip:-1]
        Aw = A1 - p["rho"] * A0
        theta = np.concatenate([p["theta"], p.get("dist", [])])
        return Aw[:, -1] - Aw[:, :-1] @ theta

    def _fixed(self) -> np.ndarray:
        """The regressors every combo shares: 1, (k / n), past PV (ar_pv of them), D, and PV."""
        n, y = len(self.y), self.y
        cols = [np.ones(n)] + ([np.arange(n) / n] if self.kind == "integrating" else [])
        for i in range(1, self.cfg.ar_pv + 1):
            cols.append(np.concatenate([np.full(i, y[0]), y[:n - i]]))
        return np.column_stack(cols + [self.D, y[:, None]])

    def simulate(self, p: dict) -> tuple[np.ndarray, np.ndarray]:
        """(PV^, x) of the fit ``p``: simulated from x and the disturbance estimate alone
        (past PV^ for past PV)."""
        x = self.positions(p["f_s"], p["s0"], p.get("f_d", 0.0))
        z = response(x, self.kind, p["lag"], p["d"], self.ts)
        theta = np.asarray(p["theta"])
        nb = 2 if self.kind == "fopdt" else 3
        base = _regressors(z, self.kind) @ theta[:nb]
        dist = np.asarray(p.get("dist", []), dtype=float)
        if len(dist):
            base = base + self.D @ dist
        phi = theta[nb:]
        if not len(phi):
            return base, x
        pv = np.empty_like(base)
        for k in range(len(base)):
            past = [pv[k - i] if k - i >= 0 else self.y[0] for i in range(1, len(phi) + 1)]
            pv[k] = base[k] + float(np.dot(phi, past))
        return pv, x

    @property
    def n(self) -> int:
        return len(self.y) - self.skip - 1


def _ma_filter(a: np.ndarray, ma: float) -> np.ndarray:
    """``a`` filtered by 1 / (1 - ma B) along axis 0 (the noise model's MA root; 0: a copy)."""
    if ma == 0.0:
        return a.copy()
    return lfilter([1.0], [1.0, -ma], a, axis=0)


def choose_process(log: LoopLog, cfg: IdentConfig) -> str:
    """``integrating`` for a level loop (kind L), ``fopdt`` for F, P, PD, T; else by fit."""
    if cfg.process != "auto":
        return cfg.process
    if log.kind == "L":
        return "integrating"
    if log.kind in ("F", "P", "PD", "T", "FD", "TD"):
        return "fopdt"
    return "by-fit"


def disturbance_of(y: np.ndarray, cfg: IdentConfig) -> tuple[np.ndarray, float]:
    """(D, omega): the disturbance basis of PV ``y`` under ``cfg`` and its oscillation's
    frequency, rad per sample (0 without one); :mod:`mdfpyomo.loopid.model`."""
    omega = oscillation_frequency(y) if cfg.oscillation else 0.0
    return disturbance_basis(len(y), cfg.load_terms, omega), omega


def identify(log: LoopLog, cfg: IdentConfig = IdentConfig()) -> Identification:
    """Fit the loop with and without stiction; the score, f_s and its interval.

    Parameters
    ----------
    log : the loop (:func:`mdfpyomo.loopid.reader.read_loop`).
    cfg : grids and options.

    Returns
    -------
    Identification (f_s in % of OP span).
    """
    t0 = time.perf_counter()
    _, span = op_span(log.op)
    u = log.op.astype(float)
    y = log.pv.astype(float)
    if np.ptp(y) <= 1e-9 * max(1.0, float(np.abs(y).max())):
        return _never_moved(log, u, span, cfg, t0)
    kind = choose_process(log, cfg)

    D, omega = disturbance_of(y, cfg)
    if kind == "by-fit" and cfg.select == "linear":
        kind = select_process(u, y, log.ts, cfg, D)

    def identify_as(k: str):
        fk = _Fitter(u, y, log.ts, k, cfg, D)
        pk = profile_fs(fk, float(np.ptp(u)), span, cfg)
        rk = _from_profile(pk, fk, k, span, cfg)
        if cfg.load_check == "select" and math.isfinite(rk.score):
            # the disturbance model by the fits without stiction: the grid's (AR(1)
            # noise, PV lags) or the drifting load's (output error, ARIMA-type noise);
            # score, f_s, interval and positions are then the chosen model's, and so
            # are the positions the process kind is judged at (docs/stiction-id.md: on
            # sticky loops with a load the grid's f_s was a stuck valve of 5-10 %)
            lf = load_fit(fk, pk, k, cfg, omega)
            rk.score_load, rk.bic_noise = lf.score, _bic_noise(fk, pk, lf)
            if rk.bic_noise < 0:
                _use_load_fit(rk, lf, pk, fk, span, cfg)
            else:
                # the grid's model, whose classic false alarm is a drifting load: its
                # score is kept only as far as the load model agrees (as "veto")
                _veto(rk, cfg, lf.score)
        return fk, pk, rk

    if kind == "by-fit":
        # both processes with stiction, then the kind by a model that judges them with
        # one disturbance family (select="load", mdfpyomo.loopid.kind), or by the lower
        # BIC of these fits themselves (select="stiction"; the FOPDT's ARX part nests
        # the integrator there: docs/stiction-id.md)
        fits = {k: identify_as(k) for k in PROCESS_KINDS}
        if cfg.select == "load":
            kind, _ = select_kind(y, {k: r.x_sim for k, (_, _, r) in fits.items()}, log.ts,
                                  cfg.lags, cfg.kind_delays, omega)
        else:
            # judged at each one's f_s without the disturbance basis: its slow cosines
            # let an integrator follow a self-regulating loop (measured: 3 of 9 FOPDT
            # loops with a drifting load taken for integrators with them)
            bic = {}
            for k, (_, _, r) in fits.items():
                sse_k = _Fitter(u, y, log.ts, k, cfg).best(r.params["f_s"])[0]
                bic[k] = r.n * math.log(max(sse_k, 1e-300)) + (
                    math.log(r.n) if k == "integrating" else 0.0)
            kind = min(PROCESS_KINDS, key=bic.get)
        fitter, prof, res = fits[kind]
    else:
        fitter, prof, res = identify_as(kind)
    if res.noise_model == "load":
        # the drifting-load model's answer (load_check="select"): the refinement and the
        # Newey-West widening below are the grid model's; He's model is fitted under
        # this one
        if cfg.two_parameter and res.sticky:
            res = _two_parameter(res, fitter, span, cfg, res.load_fit)
        if cfg.hac:
            # the spread between the log's blocks (intervals.py, on this model's own
            # profile) widens this interval too
            intervals.widen(res, prof, fitter, span, cfg.level, load_fit=res.load_fit)
        _describe_disturbance(res, fitter, cfg, omega, log.ts)
        res.wall_s = time.perf_counter() - t0
        return res
    # with "veto", model (1) against "a healthy valve plus a drifting load"
    # (load_score.py) before the refinement, so that a vetoed loop does not pay for it:
    # it clears clean loops with a load that the grid flags (31.4 -> 1.2) at the cost of
    # real sticky logs that slip once (docs/stiction-id.md)
    score_load = res.score_load if cfg.load_check == "select" else math.nan
    if cfg.load_check in ("veto", "report") and (cfg.load_check == "report" or res.sticky) \
            and math.isfinite(res.score):
        lf = load_fit(fitter, prof, kind, cfg, omega)
        score_load, res.bic_noise = lf.score, _bic_noise(fitter, prof, lf)
    _veto(res, cfg, score_load)
    if cfg.refine != "none" and res.sticky:
        if cfg.refine == "smooth":
            from mdfpyomo.loopid.pyomo_fit import refine
        else:
            from mdfpyomo.loopid.gdp_fit import refine
        try:
            f_new = refine(res, fitter, cfg)
        except Exception as exc:  # a solver, licence or model error: the grid's answer stands
            first = (str(exc).splitlines() or [""])[0]
            res.notes.append(f"{cfg.refine}: {type(exc).__name__}: {first[:100]}")
            f_new = None
        if f_new is not None and f_new > 0:
            # the refinement's f_s and its neighbourhood join the profile, which
            # alone decides f_s, the score and the interval
            for f in np.append(np.geomspace(f_new / 1.05, f_new * 1.05, 13), f_new):
                prof.setdefault(float(f), fitter.best(float(f)))
            old, grid_f_s = res, res.f_s
            res = _from_profile(prof, fitter, kind, span, cfg)
            res.notes, res.score_load, res.bic_noise = old.notes, old.score_load, old.bic_noise
            if res.f_s != grid_f_s:
                res.method = f"grid+{cfg.refine}"
    _veto(res, cfg, score_load)
    if cfg.hac:
        _widen(res, prof, fitter, span, cfg)
    res.f_s_model1, res.S, res.J = res.f_s, res.f_s, res.f_s
    if cfg.two_parameter and res.sticky:
        res = _two_parameter(res, fitter, span, cfg)
    if cfg.hac:
        # a valve's band spreads across days more than one log's residuals show: the
        # spread between the log's blocks widens a sticky loop's interval (intervals.py)
        intervals.widen(res, prof, fitter, span, cfg.level)
    _describe_disturbance(res, fitter, cfg, omega, log.ts)
    res.wall_s = time.perf_counter() - t0
    return res


def _grid_n_params(fitter: _Fitter) -> int:
    """The grid model's parameters besides f_s and s0: K, c0 (c1), the PV lags, the
    disturbance columns, the lag (FOPDT), d, rho (and the MA root if it has a grid)."""
    nb = 2 if fitter.kind == "fopdt" else 3
    return (nb + fitter.cfg.ar_pv + fitter.D.shape[1] + (1 if fitter.kind == "fopdt" else 0)
            + 2 + (1 if len(fitter.mas) > 1 else 0))


def _bic_noise(fitter: _Fitter, prof: dict, lf) -> float:
    """BIC of the drifting-load model's fit without stiction minus the grid's.

    Both SSEs are of one-step prediction errors of PV (monic whitening filters),
    so N ln(SSE / N) + p ln N compares them as Gaussian likelihoods.
    """
    n1, n2 = fitter.n, lf.n
    b1 = n1 * math.log(max(prof[0.0][0], 1e-300) / n1) + _grid_n_params(fitter) * math.log(n1)
    b2 = n2 * math.log(max(lf.sse0, 1e-300) / n2) + lf.n_params * math.log(n2)
    return float(b2 - b1)


def _use_load_fit(res: Identification, lf, prof: dict, fitter: _Fitter, span: float,
                  cfg: IdentConfig) -> None:
    """res becomes the drifting-load model's: score, f_s, its profile interval, positions."""
    fs = np.array(sorted(lf.profile))
    sse = np.array([lf.profile[f] for f in fs])
    ib = int(np.argmin(sse))
    lo, hi = profile_interval(fs, sse, lf.n, ib, cfg.level)
    p = dict(prof[fs[ib]][1])
    res.noise_model, res.method, res.load_fit = "load", "load", lf
    res.score = lf.score
    res.sticky = res.score > cfg.threshold_of(res.process)
    res.f_s = res.f_s_model1 = res.S = res.J = 100 * fs[ib] / span
    res.f_s_lo = res.f_s_lo_profile = 100 * lo / span
    res.f_s_hi = res.f_s_hi_profile = 100 * hi / span
    res.sse0, res.sse1, res.params = lf.sse0, lf.sse_min, p
    res.profile = (100 * fs / span, sse)
    res.pv_sim, res.x_sim = fitter.simulate(p)


def _veto(res: Identification, cfg: IdentConfig, score_load: float) -> None:
    """res.score_load; with ``load_check`` ``veto`` or ``select`` the score the lower of
    the two, and ``sticky`` by the thresholds of that score."""
    res.score_load = score_load
    if cfg.load_check in ("veto", "select") and math.isfinite(score_load):
        if res.score > score_load:
            res.notes.append(f"grid score {res.score:.3g}, under a drifting load "
                             f"{score_load:.3g} (load_check {cfg.load_check})")
            res.score = score_load
        res.sticky = res.score > cfg.threshold_of(res.process)


def _describe_disturbance(res: Identification, fitter: _Fitter, cfg: IdentConfig,
                          omega: float, ts: float) -> None:
    """res.load, osc_amp, osc_period from the fitted disturbance coefficients."""
    gamma = np.asarray(res.params.get("dist", []), dtype=float)
    m = cfg.load_terms
    if m and len(gamma) >= m:
        res.load = float(np.ptp(fitter.D[:, :m] @ gamma[:m]))
    if omega > 0 and len(gamma) == m + 2:
        res.osc_amp = float(math.hypot(gamma[m], gamma[m + 1]))
        res.osc_period = 2 * math.pi / omega * ts


def _widen(res: Identification, prof: dict, fitter: _Fitter, span: float,
           cfg: IdentConfig) -> None:
    """Widen res's interval to :func:`hac_interval` (kept: the profile's, in *_profile)."""
    res.f_s_lo_profile, res.f_s_hi_profile = res.f_s_lo, res.f_s_hi
    if not res.sticky:
        return
    lo, hi = hac_interval(prof, fitter, cfg.level)
    res.f_s_lo = min(res.f_s_lo, 100 * lo / span)
    res.f_s_hi = max(res.f_s_hi, 100 * hi / span)


def hac_interval(prof: dict, fitter, level: float, *, bandwidth_fraction: float | None = None,
                 crit: float | None = None) -> tuple[float, float]:
    """The profile interval with the likelihood ratio deflated by the residuals' persistence.

    For each f_s of the profile, outward from its minimiser f^, the loss
    differences d(k) = e_f(k)^2 - e_f^(k)^2 of the whitened residuals
    (``fitter.residuals``) give the inflation

        phi(f) = V_NW(d) / V_0(d)   (>= 1 taken),

    the Newey-West long-run variance of d (Bartlett kernel, Andrews' bandwidth;
    :mod:`mdfpyomo.estimation.hac`, the dryer fit's) over its plain variance:
    how much a misfit that persists over neighbouring samples overstates the
    evidence of N independent ones.  The interval is where

        N ln(SSE(f) / SSE_min) / phi(f) <= chi2_1(level).

    ``bandwidth_fraction`` b and ``crit`` replace Andrews' bandwidth by
    b N samples and chi2_1(level) by another critical value (a fixed-b
    comparison, ``benchmarks/stiction_intervals.py``).

    Returns
    -------
    (lo, hi); the smallest f_s > 0 of the profile / inf where it never crosses.
    """
    crit = chi2.ppf(level, 1) if crit is None else crit
    fs = np.array(sorted(prof))
    sse = np.array([prof[f][0] for f in fs])
    ib = int(np.argmin(sse))
    e_best = fitter.residuals(prof[fs[ib]][1])
    n = len(e_best)

    def rejected(j: int) -> bool:
        lr = n * math.log(max(sse[j], 1e-300) / max(sse[ib], 1e-300))
        if lr <= crit:
            return False
        d = fitter.residuals(prof[fs[j]][1]) ** 2 - e_best ** 2
        dc = (d - d.mean())[:, None]
        v0 = float(dc[:, 0] @ dc[:, 0])
        if v0 <= 0:
            return True
        bw = andrews_bandwidth(dc) if bandwidth_fraction is None else int(bandwidth_fraction * n)
        phi = float(long_run_sum(dc, bw)[0, 0]) / v0
        return lr / max(phi, 1.0) > crit

    lo = fs[fs > 0][0]
    for j in range(ib - 1, -1, -1):
        if fs[j] <= 0:
            break
        if rejected(j):
            lo = fs[j]
            break
    hi = math.inf
    for j in range(ib + 1, len(fs)):
        if rejected(j):
            hi = fs[j]
            break
    return float(lo), float(hi)


def _two_parameter(res: Identification, fitter: _Fitter, span: float,
                   cfg: IdentConfig, lf=None) -> Identification:
    """He's (f_s, f_d) against model (1) on a sticky loop: the lower BIC names the valve.

    f_s on 17 geometric points over 0.6..2.5 times model (1)'s, f_d = r f_s for
    r in ``cfg.fd_ratios`` (He's f_s is larger than model (1)'s when f_d > 0:
    fitted to a He valve, model (1) takes about the jump J = f_s - f_d for its
    band).  BIC = N ln SSE + ln N for the extra f_d.  Where He's wins, f_s, its
    interval (the profile over f_s with f_d profiled out, widened as model (1)'s),
    params, x_sim and pv_sim become He's: f_s is then He's static band, the band a
    command must leave to move the valve, which is what f_s means in model (1).
    With ``lf`` (the drifting-load model's fit, where ``load_check="select"`` chose
    it) the SSEs are that model's and the interval is not widened.
    """
    f1 = res.params["f_s"]
    if not (f1 > 0 and math.isfinite(res.score)):
        return res
    n = fitter.n if lf is None else lf.n
    best = fitter.best if lf is None else (lambda f, fd: _load_best(lf, fitter, res, f, fd))
    he = {}
    for f in np.geomspace(0.6 * f1, 2.5 * f1, 17):
        he[float(f)] = min((best(float(f), r * float(f)) for r in cfg.fd_ratios),
                           key=lambda b: b[0])
    f_he = min(he, key=lambda f: he[f][0])
    sse_he, p_he = he[f_he]
    f_d = p_he["f_d"]
    res.f_s_he, res.f_d_he = 100 * f_he / span, 100 * f_d / span
    res.bic_he = n * math.log(max(sse_he, 1e-300) / max(res.sse1, 1e-300)) + math.log(n)
    if res.bic_he >= 0:
        return res
    fs = np.array(sorted(he))
    sse = np.array([he[f][0] for f in fs])
    ib = int(np.argmin(sse))
    lo, hi = profile_interval(fs, sse, n, ib, cfg.level)
    res.f_s_lo_profile, res.f_s_hi_profile = 100 * lo / span, 100 * hi / span
    if cfg.hac and lf is None:
        lo_h, hi_h = hac_interval(he, fitter, cfg.level)
        lo, hi = min(lo, lo_h), max(hi, hi_h)
    res.valve_model = "he"
    res.f_s, res.f_s_lo, res.f_s_hi = res.f_s_he, 100 * lo / span, 100 * hi / span
    res.S, res.J = res.f_s_he + res.f_d_he, res.f_s_he - res.f_d_he
    res.sse1, res.params = float(sse_he), p_he
    res.pv_sim, res.x_sim = fitter.simulate(p_he)
    return res


def _load_best(lf, fitter: _Fitter, res: Identification, f_s: float, f_d: float):
    """(SSE_a, params) of He's (f_s, f_d) under the drifting-load model, over the starts;
    params are the grid fit's at the model (1) optimum with the band, start and f_d."""
    best = (math.inf, None)
    for s0 in fitter.cfg.starts:
        v = lf.model.sse(fitter.positions(f_s, s0, f_d))
        if v < best[0]:
            best = (v, {**res.params, "f_s": f_s, "f_d": f_d, "s0": s0})
    return best


def _from_profile(prof: dict, fitter: _Fitter, kind: str, span: float,
                  cfg: IdentConfig) -> Identification:
    """The Identification that the profile ``prof`` (f_s -> (SSE, params)) gives."""
    sse0, p0 = prof[0.0]
    n = fitter.n
    fs, sse, ib, score, lo, hi_i = profile_optimum(prof, n, cfg.level)
    sse1, p1 = sse[ib], prof[fs[ib]][1]
    pv_sim, x_sim = fitter.simulate(p1)
    return Identification(
        process=kind, score=score, sticky=score > cfg.threshold_of(kind),
        f_s=100 * fs[ib] / span, f_s_lo=100 * lo / span, f_s_hi=100 * hi_i / span,
        sse0=float(sse0), sse1=float(sse1), params=p1, profile=(100 * fs / span, sse),
        pv_sim=pv_sim, x_sim=x_sim, pv_lin=fitter.simulate(p0)[0], span=span, n=n)


def select_process(u: np.ndarray, y: np.ndarray, ts: float, cfg: IdentConfig,
                   D: np.ndarray | None = None) -> str:
    """FOPDT or integrator for a loop of unknown kind: BIC of the fits without stiction.

    Both fits get the same noise model grid (the integrator's, rho up to 0.995) so
    that the comparison is of the process alone; the integrator's extra c1 costs ln N.
    """
    import dataclasses

    same = dataclasses.replace(cfg, rhos=cfg.rhos_integrating)
    bic = {}
    for k in PROCESS_KINDS:
        f = _Fitter(u, y, ts, k, same, D)
        bic[k] = f.n * math.log(max(f.best(0.0)[0], 1e-300)) + (
            math.log(f.n) if k == "integrating" else 0.0)
    return min(PROCESS_KINDS, key=bic.get)


def _never_moved(log: LoopLog, u, span, cfg: IdentConfig, t0: float) -> Identification:
    """A PV that never changes while OP moves: under model (1) the valve never slipped.

    No slip over the log means |u(k) - x(-1)| <= f_s for every k, so f_s >= ptp(OP) / 2
    (x(-1) mid-range); nothing bounds it above.  The score is +inf (the linear model
    cannot explain a PV deaf to its OP; neither can any f_s below the bound).  The
    same data fit a dead transmitter or a closed line (gain 0): the note says so.
    """
    f = 100 * 0.5 * float(np.ptp(u)) / span
    kind = "integrating" if choose_process(log, cfg) == "integrating" else "fopdt"
    y = log.pv.astype(float)
    return Identification(
        process=kind, score=math.inf, sticky=True, f_s=f, f_s_lo=f, f_s_hi=math.inf,
        sse0=0.0, sse1=0.0, params={"f_s": f * span / 100, "s0": 0.0}, profile=(np.array([f]),
                                                                                 np.array([0.0])),
        pv_sim=y.copy(), x_sim=np.full_like(u, 0.5 * (u.min() + u.max())), pv_lin=y.copy(),
        span=span, n=len(u), wall_s=time.perf_counter() - t0, method="constant PV",
        notes=[f"PV constant ({y[0]:.4g}) while OP moved {np.ptp(u):.3g}: the valve never "
               f"slipped (f_s >= {f:.3g} % of span), or the PV is dead / the line closed"])


def profile_fs(fitter, ptp: float, span: float, cfg: IdentConfig) -> dict:
    """f_s -> (SSE, params): a geometric grid, then 11 points about its best.

    Parameters
    ----------
    fitter : anything with ``best(f_s) -> (sse, params)``, the inner fit at one
        band (for :func:`identify` the loop's process; for a dryer log the
        mixing chamber, :mod:`mdfpyomo.estimation.positions`).
    ptp : range of the commands, OP units; the grid ends at ``cfg.fs_max_frac`` of it.
    span : OP span, OP units (``cfg.fs_min`` is in % of it).
    cfg : grids.

    Returns
    -------
    dict f_s (OP units, 0 included) -> what ``fitter.best`` returned.
    """
    hi = max(cfg.fs_max_frac * ptp, 2 * cfg.fs_min * span / 100)
    prof = {0.0: fitter.best(0.0)}
    for f in np.geomspace(cfg.fs_min * span / 100, hi, cfg.n_fs):
        prof[float(f)] = fitter.best(float(f))
    keys = sorted(prof)
    kbest = min(keys, key=lambda k: prof[k][0])
    i = keys.index(kbest)
    if kbest > 0:
        lo_n, hi_n = keys[max(i - 1, 1)], keys[min(i + 1, len(keys) - 1)]
        for f in np.geomspace(lo_n, hi_n, 13)[1:-1]:
            prof[float(f)] = fitter.best(float(f))
    return prof


def profile_optimum(prof: dict, n: int, level: float):
    """The optimum of a profile ``prof`` (f_s -> (SSE, params), f_s = 0 included).

    Returns
    -------
    (fs, sse, ib, score, lo, hi): the profile as sorted arrays, the index of its
    minimum, the score 100 ln(SSE(0) / SSE_min) and the interval of
    :func:`profile_interval` with ``n`` samples at ``level``.
    """
    fs = np.array(sorted(prof))
    sse = np.array([prof[f][0] for f in fs])
    ib = int(np.argmin(sse))
    score = 100.0 * math.log(prof[0.0][0] / sse[ib]) if sse[ib] > 0 else math.inf
    lo, hi = profile_interval(fs, sse, n, ib, level)
    return fs, sse, ib, score, lo, hi


def profile_interval(fs, sse, n, ib, level):
    """The f_s where N ln(SSE / SSE_min) crosses chi2_1(level), either side of the optimum.

    Parameters
    ----------
    fs, sse : the profile, sorted by f_s.
    n : samples behind each SSE (twice that for the geometric mean of two
        channels' SSEs, each with its own unknown noise variance).
    ib : index of the optimum.
    level : confidence level.

    Returns
    -------
    (lo, hi) in the units of ``fs``; ``fs[0]`` / inf where the profile never crosses.
    """
    crit = chi2.ppf(level, 1)
    stat = n * np.log(sse / sse[ib])
    lo = fs[0]
    for j in range(ib, -1, -1):
        if stat[j] > crit:
            lo = _cross(fs[j], fs[j + 1], stat[j], stat[j + 1], crit)
            break
    hi = math.inf
    for j in range(ib, len(fs)):
        if stat[j] > crit:
            hi = _cross(fs[j - 1], fs[j], stat[j - 1], stat[j], crit)
            break
    return lo, hi


def _cross(f0, f1, s0, s1, crit):
    if s1 == s0:
        return 0.5 * (f0 + f1)
    return float(f0 + (crit - s0) * (f1 - f0) / (s1 - s0))
