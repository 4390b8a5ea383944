"""f_s by the disjunctions: model (1) exact, f_s continuous, one MILP over a window of the log.

The grid of :mod:`mdfpyomo.loopid.identify` tries 251 values of f_s; between
two of them a different slip sequence, and so a lower SSE, may hide (the
profile of the exact model (1) is piecewise constant and its dips are narrow).
This module asks the question with f_s a continuous unknown.  With the grid's
process fit held (lag a, dead time d, noise rho and ma, gain K, c0, c1, phi, and the
disturbance estimate D gamma of :mod:`mdfpyomo.loopid.model`) the
predicted PV is linear in the valve positions x, so over the samples
k0..k0+W-1::

    min over f_s, x, y   sum_k |e(k)|,   e(k) = r(k) - rho r(k-1) + ma e(k-1)
    r(k)  = PV(k) - K z(k) - c0 - c1 k/N - phi_1 PV(k-1) - phi_2 PV(k-2) - D(k) gamma
    z(k)  = a z(k-1) + (1 - a) x(k-1-d)   (FOPDT; integrator: z(k-1) + ts (x(k-1-d) - x(0)))
    [ stuck: |u(k) - x(k-1)| <= f_s, x(k) = x(k-1) ]  v  [ up: u(k) - x(k-1) >= f_s + eps,
    x(k) = u(k) ]  v  [ down: u(k) - x(k-1) <= -f_s - eps, x(k) = u(k) ]      (1)

the disjunctions of :func:`mdfpyomo.stiction.mip.build_stick_slip` with f_s a
Var in [0, 3 f_s,grid], transformed by big-M (``gdp.bigm``, M from the bounds,
:func:`mdfpyomo.stiction.mip.big_m_values` with ``f_s_max``), |e| = e+ + e-,
and solved by Gurobi (``gurobi_direct``) warm-started at the grid's slip
sequence.  The least absolute residuals, not the squares, because the bundled
Gurobi licence allows 2000 variables and constraints for an MILP but only 200
variables once anything is quadratic (docs/design.md); with about 6 variables
and 12 constraints per sample, W = 150.  Before the window the valve and the
process follow the grid's fit (z and x enter as numbers); x(k0-1) is a Var.

The window is the W samples with the most slips in the grid's fit (each slip
and each near miss bounds f_s).  The MILP's f_s is only a proposal:
:func:`mdfpyomo.loopid.identify.identify` adds it and its neighbourhood to the
profile of the whole log (exact model (1), the grid's inner search, the
squares), which alone decides f_s, the score and the interval.  It is run only
on loops the grid already finds sticky, so the detection is the grid's.
docs/stiction-id.md compares the grid, this and the smoothed NLP.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
import pyomo.environ as pyo

from mdfpyomo.loopid.model import response
from mdfpyomo.stiction import mip

#: Samples of the window (the Gurobi licence's size limit, module docstring).
WINDOW = 150
#: Gurobi's time limit per loop, s (the issue's budget is 30 s a loop, grid included).
TIME_LIMIT = 10.0


@dataclass(frozen=True)
class _Band:
    """What :func:`mdfpyomo.stiction.mip.build_stick_slip` reads, with f_s a Var."""

    f_s: object
    lo: float
    hi: float
    eps: float = 1e-3


def _window(x: np.ndarray, width: int, start: int) -> int:
    """First sample of the ``width`` samples from ``start`` (>= 1) on with the most slips of ``x``."""
    n = len(x)
    if n - start <= width:
        return start
    moved = np.concatenate([[0], (np.diff(x) != 0).astype(int)])
    c = np.cumsum(moved)
    # slips in samples s .. s + width - 1 = c[s + width - 1] - c[s - 1] (start >= 1)
    counts = c[start + width - 1:] - c[start - 1:n - width]
    return start + int(np.argmax(counts))


def build_model(fitter, p: dict, k0: int, width: int, fs_max: float):
    """The MILP of the module docstring over samples k0 .. k0 + width - 1.

    Parameters
    ----------
    fitter : the grid's inner fit (:class:`mdfpyomo.loopid.identify._Fitter`).
    p : the grid's fit with stiction (``Identification.params``).
    k0, width : the window.
    fs_max : upper bound of f_s, OP units.
    """
    u, y, kind, ts = fitter.u, fitter.y, fitter.kind, fitter.ts
    n = len(u)
    d, rho, ma = int(p["d"]), float(p["rho"]), float(p.get("ma", 0.0))
    theta = np.asarray(p["theta"], dtype=float)
    nb = 2 if kind == "fopdt" else 3
    K, c0 = theta[0], theta[1]
    c1 = theta[2] if kind == "integrating" else 0.0
    phi = theta[nb:]
    x_grid = fitter.simulate(p)[1]
    z_grid = response(x_grid, kind, p["lag"], d, ts)
    # the disturbance estimate (load, oscillation) of the grid's fit, held as the process is
    gamma = np.asarray(p.get("dist", []), dtype=float)
    dist = fitter.D @ gamma if len(gamma) else np.zeros(n)
    lo = float(min(u.min(), x_grid.min())) - fs_max
    hi = float(max(u.max(), x_grid.max())) + fs_max
    m = pyo.ConcreteModel()
    m.f_s = pyo.Var(bounds=(0.0, fs_max), initialize=p["f_s"])
    m.x_start = pyo.Var(bounds=(lo, hi), initialize=float(x_grid[k0 - 1]) if k0 else
                        float(u[0] + p["s0"] * p["f_s"]))
    band = _Band(f_s=m.f_s, lo=lo, hi=hi)
    m.valve = pyo.Block()
    ks = list(range(k0, k0 + width))
    mip.build_stick_slip(m.valve, ["v"], width, lambda i, j: float(u[ks[j]]),
                         lambda i: m.x_start, band)

    def x_at(k):
        if k >= k0:
            return m.valve.u_a["v", k - k0]
        if k == k0 - 1:
            return m.x_start
        return float(x_grid[k]) if k >= 0 else float(x_grid[0])

    a = math.exp(-1.0 / p["lag"]) if kind == "fopdt" else 1.0
    z = {k0 - 1: float(z_grid[k0 - 1]) if k0 else float(z_grid[0])}
    for k in ks:
        xd = x_at(k - 1 - d)
        # as model.response: the integrator's z counts from the first position
        z[k] = ((a * z[k - 1] + (1 - a) * xd) if kind == "fopdt"
                else z[k - 1] + ts * (xd - float(x_grid[0])))
    m.z = pyo.Expression(ks, rule=lambda m, k: z[k])

    def r(k):
        past = sum(phi[i - 1] * (y[k - i] if k - i >= 0 else y[0]) for i in range(1, len(phi) + 1))
        zk = m.z[k] if k in m.z else float(z_grid[k])
        return y[k] - K * zk - c0 - c1 * (k / n) - past - float(dist[k])

    first = max(k0, fitter.skip + 1)
    m.fitted = pyo.Set(initialize=[k for k in ks if k >= first])
    # |e| as e_pos + e_neg: an MILP (module docstring: why not the squares)
    m.e_pos = pyo.Var(m.fitted, bounds=(0, None), initialize=0.0)
    m.e_neg = pyo.Var(m.fitted, bounds=(0, None), initialize=0.0)
    # the noise model's MA part: e(k) - ma e(k-1) is the AR-whitened residual; before
    # the window e is the grid fit's (a number)
    e_grid = fitter.residuals(p)

    def e_prev(k):
        if k - 1 in m.fitted:
            return m.e_pos[k - 1] - m.e_neg[k - 1]
        j = k - 1 - fitter.skip - 1
        return float(e_grid[j]) if j >= 0 else 0.0

    m.e_eqn = pyo.Constraint(m.fitted, rule=lambda m, k: m.e_pos[k] - m.e_neg[k]
                             - ma * e_prev(k) == r(k) - rho * r(k - 1))
    m.sae = pyo.Objective(expr=sum(m.e_pos[k] + m.e_neg[k] for k in m.fitted))
    cfg = mip.StickSlipConfig(f_s=0.0, lo=lo, hi=hi)
    bigm = mip.big_m_values(m.valve, cfg, f_s_max=fs_max)
    pyo.TransformationFactory("gdp.bigm").apply_to(m, targets=[m.valve], bigM=bigm)
    # the grid's slip sequence as the start
    for j, k in enumerate(ks):
        prev = x_grid[k - 1] if k else m.x_start.value
        pattern = "stuck" if x_grid[k] == prev else ("up" if x_grid[k] > prev else "down")
        for name in ("stuck", "up", "down"):
            disjunct = getattr(m.valve, name)["v", j]
            disjunct.binary_indicator_var.set_value(1 if name == pattern else 0)
        m.valve.u_a["v", j].set_value(float(x_grid[k]))
    for k in m.fitted:
        e = pyo.value(r(k) - rho * r(k - 1) + ma * e_prev(k))
        m.e_pos[k].set_value(max(e, 0.0))
        m.e_neg[k].set_value(max(-e, 0.0))
    m.window = (k0, width)
    return m


def refine(res, fitter, cfg, width: int = WINDOW, time_limit: float = TIME_LIMIT):
    """The MILP's f_s for the grid's fit ``res`` (an Identification), OP units, or None.

    None when Gurobi finds nothing; ``res.notes`` says what it did.  The caller
    (:func:`mdfpyomo.loopid.identify.identify`) adds the answer to the profile,
    so it replaces the grid's f_s only if the exact SSE there is lower; it also
    notes a solver or licence error that this raises, and keeps the grid's f_s.
    """
    from pyomo.contrib.solver.common.factory import SolverFactory

    from mdfpyomo.control.mip_config import solve_mip

    t0 = time.perf_counter()
    p = res.params
    # res.x_sim: the grid's positions, simulated from p
    k0 = _window(res.x_sim, min(width, len(fitter.u) - fitter.skip - 1), fitter.skip + 1)
    fs_max = max(3.0 * p["f_s"], 1e-6)
    m = build_model(fitter, p, k0, min(width, len(fitter.u) - k0), fs_max)
    status, incumbent, bound, found = solve_mip(SolverFactory("gurobi_direct"), m, time_limit,
                                                {"OutputFlag": 0, "Threads": 1}, True)
    if not found:
        res.notes.append(f"gdp: no incumbent ({status})")
        return None
    f1 = float(m.f_s.value)
    gap = abs(incumbent - bound) / max(abs(incumbent), 1e-300)
    res.notes.append(f"gdp f_s {100 * f1 / res.span:.4g} % (grid {100 * p['f_s'] / res.span:.4g}"
                     f" %) on samples {k0}..{k0 + m.window[1] - 1}, {status}, gap {gap:.2g}, "
                     f"{time.perf_counter() - t0:.1f} s")
    return f1
