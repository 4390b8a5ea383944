"""Refine the grid's f_s in Pyomo: model (2)-(3) and the process as one NLP, with continuation.

With u(k) = OP, the position x(k) and the band f_s (OP units)::

    du(k)  = u(k) - x(k-1),     x(-1) = u(0) + s0 f_s
    eta(k) = eta(du(k), f_s, tau)                      (3), mdfpyomo.stiction.smoothing.eta
    x(k)   = eta(k) x(k-1) + (1 - eta(k)) u(k)          (2)
    FOPDT:      z(k) = a z(k-1) + (1 - a) x(k - 1 - d)    (x before the log: x(-1))
    integrating: z(k) = z(k-1) + ts (x(k - 1 - d) - u(0)),  z(0) = 0
    r(k)   = PV(k) - K z(k) - c0 [- c1 k / n] - phi_1 PV(k-1) - phi_2 PV(k-2)
    e(k)   = r(k) - rho r(k-1) + ma e(k-1)                 (the grid's noise model)
    min  sum_{k > skip} e(k)^2

over f_s, K, c0 (c1), phi, a (FOPDT) and the trajectories, with s0, d, rho, ma held at
the grid's values.  Continuation: tau f_s = 3, 10, 30 and then as sharp as the
AMPL tanh allows (tau (|du| + f_s) <= 350, see mdfpyomo.stiction.tanh_model),
each solve warm-started from the last.  The smoothed optimum is then checked on
the exact model (1): :func:`mdfpyomo.loopid.identify.identify` adds it (and its
neighbourhood) to the profile, so it replaces the grid's f_s only if its exact
SSE is lower, and the refinement can only lower the SSE the score uses.
"""

from __future__ import annotations

import math

import numpy as np
import pyomo.environ as pyo

from mdfpyomo.stiction.smoothing import eta

#: tau f_s of the continuation steps before the sharpest.
CONTINUATION = (3.0, 10.0, 30.0)
#: The bound of tau (|du| + f_s) (AMPL's tanh derivative overflows near 355).
TANH_LIMIT = 300.0


def build_model(u: np.ndarray, y: np.ndarray, ts: float, kind: str, p: dict, skip: int,
                fs_bounds: tuple[float, float]) -> pyo.ConcreteModel:
    """The NLP of the module docstring, initialised at the grid's fit ``p``."""
    n = len(u)
    d, rho, s0 = int(p["d"]), float(p["rho"]), float(p["s0"])
    m = pyo.ConcreteModel()
    m.K = pyo.RangeSet(0, n - 1)
    m.ts = ts
    m.tau = pyo.Param(mutable=True, initialize=3.0 / max(p["f_s"], 1e-6))
    span = float(np.ptp(u))
    du_bound = span + 2 * fs_bounds[1]
    m.f_s = pyo.Var(bounds=fs_bounds, initialize=p["f_s"])
    m.gain = pyo.Var(initialize=p["theta"][0])
    m.c0 = pyo.Var(initialize=p["theta"][1])
    nb = 2 if kind == "fopdt" else 3
    m.c1 = pyo.Var(initialize=p["theta"][2] if kind == "integrating" else 0.0)
    if kind == "fopdt":
        m.c1.fix(0.0)
        m.a = pyo.Var(bounds=(0.0, 0.999), initialize=math.exp(-1.0 / p["lag"]))
    phi0 = list(p["theta"][nb:])
    m.PHI = pyo.RangeSet(1, len(phi0)) if phi0 else pyo.Set(initialize=[])
    m.phi = pyo.Var(m.PHI, initialize=lambda m, i: phi0[i - 1])
    lo, hi = float(u.min()) - fs_bounds[1], float(u.max()) + fs_bounds[1]
    m.x = pyo.Var(m.K, bounds=(lo, hi), initialize=lambda m, k: float(u[k]))
    m.du = pyo.Var(m.K, bounds=(-du_bound, du_bound), initialize=0.0)
    m.eta = pyo.Var(m.K, bounds=(0.0, 1.0), initialize=0.5)
    m.z = pyo.Var(m.K, initialize=float(u[0]) if kind == "fopdt" else 0.0)

    def x_prev(k):
        return u[0] + s0 * m.f_s if k < 0 else m.x[k]

    m.du_eqn = pyo.Constraint(m.K, rule=lambda m, k: m.du[k] == u[k] - x_prev(k - 1))
    m.eta_eqn = pyo.Constraint(m.K, rule=lambda m, k: m.eta[k] == eta(m.du[k], m.f_s, m.tau))
    m.x_eqn = pyo.Constraint(m.K, rule=lambda m, k: m.x[k] == m.eta[k] * x_prev(k - 1)
                             + (1 - m.eta[k]) * u[k])

    def z_rule(m, k):
        xd = x_prev(k - 1 - d)
        if kind == "fopdt":
            zp = u[0] + s0 * m.f_s if k == 0 else m.z[k - 1]
            return m.z[k] == m.a * zp + (1 - m.a) * xd
        if k == 0:
            return m.z[k] == 0.0
        return m.z[k] == m.z[k - 1] + ts * (xd - u[0])

    m.z_eqn = pyo.Constraint(m.K, rule=z_rule)

    def r(k):
        past = sum(m.phi[i] * (y[k - i] if k - i >= 0 else y[0]) for i in m.PHI)
        return y[k] - m.gain * m.z[k] - m.c0 - m.c1 * (k / n) - past

    _initialise(m, u, kind, d, s0, float(p["f_s"]), float(pyo.value(m.tau)))
    ma = float(p.get("ma", 0.0))
    fitted = range(skip + 1, n)
    if ma:
        # e as a Var: the recursion as nested expressions would be N deep
        m.e = pyo.Var(fitted, initialize=0.0)
        m.e_eqn = pyo.Constraint(fitted, rule=lambda m, k: m.e[k] == r(k) - rho * r(k - 1) + (
            ma * m.e[k - 1] if k - 1 in fitted else 0.0))
        m.sse = pyo.Objective(expr=sum(m.e[k] ** 2 for k in fitted))
    else:
        m.sse = pyo.Objective(expr=sum((r(k) - rho * r(k - 1)) ** 2 for k in fitted))
    m.du_bound = du_bound
    return m


def _initialise(m, u, kind, d, s0, f_s, tau) -> None:
    """Every trajectory at the values (2)-(3) and the process give from the start values."""
    x_prev = u[0] + s0 * f_s
    xs = []
    for k in range(len(u)):
        du = u[k] - x_prev
        e = float(eta(du, f_s, tau))
        x_prev = e * x_prev + (1 - e) * u[k]
        m.du[k].set_value(du)
        m.eta[k].set_value(e)
        m.x[k].set_value(x_prev)
        xs.append(x_prev)
    z = u[0] + s0 * f_s if kind == "fopdt" else 0.0
    a = pyo.value(m.a) if kind == "fopdt" else 1.0
    x0 = u[0] + s0 * f_s
    for k in range(len(u)):
        xd = x0 if k - 1 - d < 0 else xs[k - 1 - d]
        if kind == "fopdt":
            z = a * z + (1 - a) * xd
        elif k > 0:
            z = z + m.ts * (xd - u[0])
        m.z[k].set_value(z)


def refine(res, fitter, cfg):
    """The smoothed NLP's f_s for the grid's fit ``res`` (an Identification), OP units, or None.

    None when a solve fails; ``res.notes`` says what happened.  The caller
    (:func:`mdfpyomo.loopid.identify.identify`) adds the answer to the profile,
    so it replaces the grid's f_s only if the exact SSE there is lower.
    """
    from mdfpyomo.solver import ipopt

    p = res.params
    f0 = p["f_s"]
    # the grid's disturbance estimate (load, oscillation) taken off PV: the NLP has
    # no D columns, and its f_s is only a proposal that the exact profile judges
    gamma = p.get("dist", [])
    y = fitter.y - fitter.D @ gamma if len(gamma) else fitter.y
    m = build_model(fitter.u, y, fitter.ts, fitter.kind, p, fitter.skip,
                    (0.5 * f0, 2.0 * f0))
    solver = ipopt({"tol": 1e-7, "max_iter": 300})
    tau_max = TANH_LIMIT / (m.du_bound + 2.0 * f0)
    steps = [c / f0 for c in CONTINUATION if c / f0 < tau_max] + [tau_max]
    try:
        for tau in steps:
            m.tau.set_value(tau)
            out = solver.solve(m, load_solutions=False)
            ok = str(out.solver.termination_condition) in ("optimal", "locallyOptimal")
            if not ok:
                res.notes.append(f"pyomo: {out.solver.termination_condition} at tau {tau:.3g}")
                return None
            m.solutions.load_from(out)
    except (ValueError, RuntimeError, OverflowError) as exc:
        res.notes.append(f"pyomo: {type(exc).__name__}: {str(exc)[:80]}")
        return None
    f1 = float(m.f_s.value)
    res.notes.append(f"pyomo f_s {100 * f1 / res.span:.4g} % (grid {100 * f0 / res.span:.4g} %)")
    return f1
