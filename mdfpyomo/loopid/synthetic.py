"""Synthetic control loops: a first-order-plus-dead-time or integrating process under PI.

Discrete time, sample period ``ts`` (s), sample k = 0..n-1, all signals in %::

    e(k)   = SP(k) - y_m(k)                         control error
    OP(k)  = OP(k-1) + K_c (e(k) - e(k-1)) + K_c ts / T_i e(k)     PI (velocity form)
    x(k)   = stick(OP(k), x(k-1))                   valve position: model (1) with f_s
                                                    (He's (f_s, f_d) with f_d > 0)
    FOPDT:      y(k+1) = a y(k) + (1 - a) K (x(k - d) + w(k)),   a = exp(-ts / T)
    integrator: y(k+1) = y(k) + K ts (x(k - d) + w(k) - OP_0)     (K in %/s per %)
    y_m(k) = y(k) + v(k),  v ~ N(0, sigma_v^2)     measurement noise
    w(k)   load disturbance at the process input, % of valve:
           w(k) = phi w(k-1) + N(0, sigma_w^2), phi = 0.9 (stationary) or 1 (``drift``:
           a random walk, the case docs/stiction-id.md reports apart)
           + L(k), a slow load: a random walk L(k) = L(k-1) + N(0, (load / sqrt(n))^2)
           (so that its spread over the log is about ``load`` % of valve)
           + A sin(2 pi k ts / P + psi), an external oscillation (an upstream loop, a
           recycle, a pump) of amplitude A = ``osc_amp`` % of valve and period P =
           ``osc_period`` s, entering at the valve as the load does

Model (1) (the paper's): the valve moves to OP only when |OP(k) - x(k-1)| > f_s, else
stays.

The PI is tuned by SIMC (tau_c = the dead time or T/2, whichever is larger) and then
made slower or faster by ``aggressiveness``; the set point steps ``n_sp`` times.  The
log is the plain CSV format of :mod:`mdfpyomo.loopid.reader` (time_s, OP, PV, SP, MODE).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from mdfpyomo.stiction.two_parameter import stick_slip_he

#: Process kinds.
KINDS = ("fopdt", "integrating")


@dataclass(frozen=True)
class SyntheticLoop:
    """One synthetic loop.

    Attributes
    ----------
    kind : ``fopdt`` or ``integrating``.
    f_s : stiction band of model (1), % of OP span (0: a linear valve).
    f_d : He's dynamic band, % (0: model (1); :mod:`mdfpyomo.stiction.two_parameter`).
    K : process gain, %/% (FOPDT) or %/s per % (integrating).
    T : time constant, s (FOPDT).
    delay : dead time, s (a multiple of ts).
    sigma_v : measurement noise, % of PV span.
    sigma_w : load disturbance innovation, % of valve per sample.
    drift : the load disturbance is a random walk (phi = 1) instead of AR(1) phi = 0.9.
    load : size of the slow random-walk load over the log, % of valve (0: none).
    osc_amp : amplitude of the external oscillation, % of valve (0: none).
    osc_period : its period, s.
    n : samples.
    ts : sample period, s.
    n_sp : set-point steps.
    sp_step : size of a set-point step, % (signs alternate at random).
    aggressiveness : multiplies the SIMC controller gain.
    seed : seed of the noise, the disturbance and the set-point times.
    """

    kind: str = "fopdt"
    f_s: float = 0.0
    f_d: float = 0.0
    K: float = 1.5
    T: float = 60.0
    delay: float = 20.0
    sigma_v: float = 0.1
    sigma_w: float = 0.1
    drift: bool = False
    load: float = 0.0
    osc_amp: float = 0.0
    osc_period: float = 400.0
    n: int = 751
    ts: float = 10.0
    n_sp: int = 3
    sp_step: float = 3.0
    aggressiveness: float = 1.0
    seed: int = 0

    def __post_init__(self):
        if self.kind not in KINDS:
            raise ValueError(f"unknown process kind {self.kind!r}; use {', '.join(KINDS)}")
        if self.f_s < 0 or self.n < 10 or self.ts <= 0:
            raise ValueError("need f_s >= 0, n >= 10, ts > 0")
        if not 0 <= self.f_d <= self.f_s:
            raise ValueError("need 0 <= f_d <= f_s")
        if self.load < 0 or self.osc_amp < 0 or self.osc_period <= 0:
            raise ValueError("need load >= 0, osc_amp >= 0, osc_period > 0")


def pi_tuning(loop: SyntheticLoop) -> tuple[float, float]:
    """SIMC PI settings (K_c in %/%, T_i in s) of ``loop``'s process."""
    theta = max(loop.delay, loop.ts)
    if loop.kind == "fopdt":
        tau_c = max(theta, 0.5 * loop.T)
        kc = loop.T / (loop.K * (tau_c + theta))
        ti = min(loop.T, 4 * (tau_c + theta))
    else:
        tau_c = max(theta, 3 * loop.ts)
        kc = 1.0 / (loop.K * (tau_c + theta))
        ti = 4 * (tau_c + theta)
    return kc * loop.aggressiveness, ti


def simulate_loop(loop: SyntheticLoop) -> pd.DataFrame:
    """Simulate ``loop`` in closed loop; returns time_s, OP, PV, SP, MODE and the position x.

    OP starts at 50 %, PV at 50 % (the steady state of a FOPDT with its offset).
    """
    rng = np.random.default_rng(loop.seed)
    n, ts = loop.n, loop.ts
    d = int(round(loop.delay / ts))
    kc, ti = pi_tuning(loop)
    sp = np.full(n, 50.0)
    if loop.n_sp:
        times = np.sort(rng.choice(np.arange(n // 10, n - n // 10), loop.n_sp, replace=False))
        level = 50.0
        for t in times:
            level += loop.sp_step * rng.choice((-1.0, 1.0))
            sp[t:] = level
    a = np.exp(-ts / loop.T) if loop.kind == "fopdt" else 1.0
    op0 = 50.0
    y = 50.0
    x_hist = [op0] * (d + 1)
    x = op0
    op = np.empty(n)
    pv = np.empty(n)
    pos = np.empty(n)
    w = 0.0
    # the slow load and the oscillation's phase from their own stream: a loop
    # without them draws exactly what it drew before they existed
    rng_d = np.random.default_rng((loop.seed, 7))
    load = np.cumsum(loop.load / np.sqrt(n) * rng_d.standard_normal(n))
    psi = rng_d.uniform(0.0, 2 * np.pi)
    ext = load + loop.osc_amp * np.sin(2 * np.pi * np.arange(n) * ts / loop.osc_period + psi)
    e_prev = 0.0
    u = op0
    offset = 50.0 - loop.K * op0 if loop.kind == "fopdt" else 0.0
    for k in range(n):
        ym = y + loop.sigma_v * rng.standard_normal()
        e = sp[k] - ym
        u = float(np.clip(u + kc * (e - e_prev) + kc * ts / ti * e, 0.0, 100.0))
        e_prev = e
        # model (1) (He's with f_d > 0); f_s = 0: the valve follows OP
        x = stick_slip_he(u, x, loop.f_s, loop.f_d)
        op[k], pv[k], pos[k] = u, ym, x
        x_hist.append(x)
        xd = x_hist[-1 - d]
        w = (1.0 if loop.drift else 0.9) * w + loop.sigma_w * rng.standard_normal()
        wk = w + ext[k]
        if loop.kind == "fopdt":
            y = a * y + (1 - a) * (loop.K * (xd + wk) + offset)
        else:
            # the operating inflow balances the outflow at OP = 50 %
            y = y + loop.K * ts * (xd + wk - op0)
    return pd.DataFrame({"time_s": np.arange(n) * ts, "OP": op, "PV": pv, "SP": sp,
                         "MODE": 1, "x": pos})


def write_loop_csv(df: pd.DataFrame, path: str | Path) -> None:
    """Write the loop's log in the plain CSV format (time_s, OP, PV, SP, MODE)."""
    df[["time_s", "OP", "PV", "SP", "MODE"]].to_csv(path, index=False, float_format="%.6g")


#: Disturbance scenarios of :func:`random_loop`.
SCENARIOS = ("stationary", "load", "oscillation", "both")


def random_loop(kind: str, f_s: float, sigma_v: float, seed: int,
                drift: bool = False, scenario: str = "stationary",
                f_d: float = 0.0) -> SyntheticLoop:
    """A loop with seeded random process, tuning and set-point steps (the synthetic check).

    K in 0.5..3 %/% (FOPDT) or 0.002..0.02 %/s per % (integrating), T in 20..300 s,
    dead time 0..40 s, controller 0.6..1.5 x SIMC, 1..4 set-point steps of 1..5 %,
    load disturbance innovations 0..0.2 % of valve per sample (AR(1) 0.9, or a random
    walk with ``drift``).  ``scenario`` adds (drawn from a stream of their own, so the
    loop is otherwise the stationary one of the same seed):

    - ``load``: a slow random-walk load at the valve of 1..5 % over the log;
    - ``oscillation``: an external oscillation at the valve, amplitude 0.5..3 %,
      period 150..1500 s (15..150 samples at 10 s);
    - ``both``.

    ``f_d`` > 0 makes the valve He's (f_s, f_d) instead of model (1).
    """
    if scenario not in SCENARIOS:
        raise ValueError(f"unknown scenario {scenario!r}; use {', '.join(SCENARIOS)}")
    rng = np.random.default_rng(10_000 + seed)
    K = rng.uniform(0.5, 3.0) if kind == "fopdt" else rng.uniform(0.002, 0.02)
    extra = np.random.default_rng((20_000 + seed, SCENARIOS.index(scenario),
                                   KINDS.index(kind)))
    load = float(extra.uniform(1.0, 5.0)) if scenario in ("load", "both") else 0.0
    osc = scenario in ("oscillation", "both")
    osc_amp = float(extra.uniform(0.5, 3.0)) if osc else 0.0
    osc_period = float(np.exp(extra.uniform(np.log(150.0), np.log(1500.0)))) if osc else 400.0
    return SyntheticLoop(kind=kind, f_s=f_s, f_d=f_d, K=float(K), T=float(rng.uniform(20, 300)),
                         delay=float(rng.choice((0.0, 10.0, 20.0, 40.0))), sigma_v=sigma_v,
                         sigma_w=float(rng.uniform(0.0, 0.2)), drift=drift, load=load,
                         osc_amp=osc_amp, osc_period=osc_period,
                         n_sp=int(rng.integers(1, 5)),
                         sp_step=float(rng.uniform(1.0, 5.0)),
                         aggressiveness=float(rng.uniform(0.6, 1.5)), seed=seed)
