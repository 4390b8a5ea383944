"""An independent CasADi + Ipopt build of the NMPC problem (17), for speed ratios.

Benchmark-only: this file restates the dryer equations (4)-(16) and the
NMPC problem (17) in CasADi on purpose, so that mdfpyomo can be timed
against a second implementation of the same problem.  The package never
imports it; casadi is in the .venv after ``scripts/setup.sh`` (the
``ipopt-casadi`` extra: the package's cyipopt is built against the Ipopt
inside its wheel, so both sides then run the same libipopt), or install
it with ``pip install casadi==3.8.2`` / the optional ``bench`` extra).
If the model or the NMPC of mdfpyomo change, this file must follow
(``--check`` compares the two first moves).

The problem is the one of :class:`mdfpyomo.control.nmpc.NMPC` with the
default ``NMPCConfig``: H = 60 samples, H_c = 10 moves, Radau collocation
with 2 points on 5 s elements (pyomo.dae's LAGRANGE-RADAU equations), the
same weights, limits, slacks, the steady-state target block, the 25 s delay
mapped onto collocation points and the delay history before the horizon.
It is written as a CasADi user would write it: the explicit parts of the
model (mixing chamber (4), (5), (13), (14), the insulation (11), F_out, the
delayed X, the derivatives) are expressions, not NLP variables; the
variables are the states T_t, X_f and the tube's implicit algebraic
variables E, X, W_out, T_out, T_wb at every collocation point, the moves,
the steady state and the slacks.  The start of every solve is the previous
optimum shifted by one sample, the warm start (26) on the first move and
the previous multipliers, as in mdfpyomo.

    .venv/bin/python benchmarks/casadi_peer.py [--steps 60] [--json OUT.json]
    .venv/bin/python benchmarks/casadi_peer.py --compare [--steps 60] [--json OUT.json]
    .venv/bin/python benchmarks/casadi_peer.py --check

``--compare`` runs mdfpyomo's NMPC and this peer in one process, each on its
own model plant, alternating step by step (so that both see the same load
of a shared machine), prints both tables and the ratio of the median step
times, and which evaluator mdfpyomo's kept NLP ran (CasADi, translated from
the Pyomo model, or PyNumero; ``MDFPYOMO_NLP_EVALUATOR=pynumero`` forces the
latter).  ``--check`` solves one problem with both and prints the largest
difference of the planned moves, % of flap.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
from dataclasses import dataclass

import casadi as ca
import numpy as np

from nmpc_model_loop import (ScenarioRun, make_mdfpyomo, nlp_size, nominal_estimates,
                             print_table, summary)
from mdfpyomo.control.nmpc import NMPCConfig
from mdfpyomo.parameters import Parameters, load_parameters

NCP = 2
DT = 5.0
# Hyland-Wexler constants of ln p_ws (Pa) over liquid water
_HW = (-5.8002206e3, 1.3914993, -4.8640239e-2, 4.1764768e-5, -1.4452093e-8, 6.5459673)
_EPS = 0.621945

# Bounds of the NLP variables (those of the Pyomo model's Vars)
_BOUNDS = {"T_t": (-50.0, 400.0), "X_f": (0.0, 100.0), "E": (-ca.inf, ca.inf),
           "X": (0.0, 100.0), "W_out": (1e-6, 0.6), "T_out": (0.0, 400.0),
           "T_wb": (-20.0, 150.0)}
ALG = ("E", "X", "W_out", "T_out", "T_wb")


def _H(T, W):
    return 1.006 * T + (2490.0 + 1.86 * T) * W


def _radau_adot():
    """pyomo.dae's Radau derivative matrix for 2 points: adot[j][i] = l_j'(tau_i)."""
    tau = [0.0, 1.0 / 3.0, 1.0]
    adot = np.zeros((3, 3))
    for j in range(3):
        others = [tau[m] for m in range(3) if m != j]
        p = np.poly1d([1.0])
        for tm in others:
            p *= np.poly1d([1.0, -tm]) / (tau[j] - tm)
        dp = p.deriv()
        adot[j] = [dp(t) for t in tau]
    return adot


class DryerEquations:
    """The dryer's equations at one point, CasADi expressions (restated, see module doc)."""

    def __init__(self, params: Parameters):
        p = params.dryer
        self.A, self.A_e, self.U, self.tau = p.A, p.A_e, p.U, p.tau
        self.C_wall = p.m_t * p.C_pt + p.m_w * p.C_pl
        self.R_ins = (p.e_w + p.e_t) / p.k + 1.0 / p.U_e
        self.C_pw, self.C_pf, self.T_fin = p.C_pw, p.C_pf, p.T_fin
        self.dT_scale, self.p_atm = p.dT_scale, p.p_atm
        self.t_d = p.t_d

    def mixing(self, a_c, a_f, K_f, K_T, T_amb, W, T_hot):
        """(13), (14), (4), (5) solved: F_in (kg/s), T_in (degC)."""
        F_in = K_f * (1 - ca.exp(-7.1 * (a_c + a_f) / 100))
        r = K_T * ca.sqrt(a_c / a_f)  # F_hot / F_amb
        H_in = (_H(T_amb, W) + r * _H(T_hot, W)) / (1 + r)
        T_in = (H_in - 2490.0 * W) / (1.006 + 1.86 * W)
        return F_in, T_in

    def point(self, u, d, th, T_t, X_f, X_del, z):
        """Residuals of the tube's implicit equations and the two right-hand sides.

        u = (a_c, a_f); d = (q_f, T_amb, W_amb, T_hot, X0); th = (K_f, K_T,
        gamma1); z = (E, X, W_out, T_out, T_wb).
        """
        a_c, a_f = u
        q_f, T_amb, W, T_hot, X0 = d
        K_f, K_T, gamma1 = th
        E, X, W_out, T_out, T_wb = z
        F_in, T_in = self.mixing(a_c, a_f, K_f, K_T, T_amb, W, T_hot)
        q = q_f / 3.6
        x0, x = X0 / 100, X / 100
        F_out = F_in + E
        Q_T = ((T_in + T_out) / 2 - T_t) * self.A * self.U / 1000
        Q_ins = self.A_e * (T_t - T_amb) / self.R_ins / 1000
        inflow = F_in * _H(T_in, W) + q * ((1 - x0) * self.C_pf + x0 * self.C_pw) * self.T_fin
        outflow = (Q_T + F_out * _H(T_out, W_out) + q * (1 - x0) * self.C_pf * T_out
                   + (q - E) * x * self.C_pw * T_out)
        gamma2 = 0.9 * gamma1 + 0.13
        TK = T_out + 273.15
        c8, c9, c10, c11, c12, c13 = _HW
        p_ws = ca.exp(c8 / TK + c9 + c10 * TK + c11 * TK**2 + c12 * TK**3 + c13 * ca.log(TK))
        RH = 100 * (self.p_atm * W_out / (_EPS + (1 - _EPS) * W_out)) / p_ws
        stull = (T_out * ca.atan(0.151977 * (RH + 8.313659) ** 0.5) + ca.atan(T_out + RH)
                 - ca.atan(RH - 1.676331) + 0.00391838 * RH**1.5 * ca.atan(0.023101 * RH)
                 - 4.686035)
        res = [q * X0 / 100 - (E + (q - E) * X / 100),
               F_out * W_out - (F_in * W + E),
               (inflow - outflow) / 1000,
               X / 100 - (gamma1 - gamma2 * (T_out - T_wb) / self.dT_scale),
               T_wb - stull]
        rhs = ((Q_T - Q_ins) / self.C_wall, (X_del - X_f) / self.tau)
        return res, rhs, T_in


@dataclass
class PeerStats:
    """What one solve cost (the fields the benchmark reads)."""

    success: bool
    status: str
    iterations: int
    wall_s: float
    ipopt_s: float
    eval_s: float


@dataclass
class PeerResult:
    u: dict
    u_s: dict
    plan: np.ndarray
    stats: PeerStats
    success: bool


class CasadiNMPC:
    """Problem (17) in CasADi; the same ``solve`` interface as mdfpyomo's NMPC."""

    def __init__(self, params: Parameters, cfg: NMPCConfig = NMPCConfig(),
                 ipopt_options: dict | None = None):
        self.params, self.cfg = params, cfg
        self._extra = dict(ipopt_options or {})
        self.eq = DryerEquations(params)
        self._build()
        self._prev = None

    # ------------------------------------------------------------------ build
    def _build(self):
        cfg, eq = self.cfg, self.eq
        H, Hc = cfg.H, cfg.H_c
        n_pts = H * NCP + 1
        self.times = np.array([0.0] + [DT * e + DT * f for e in range(H) for f in (1 / 3, 1.0)])
        self.n_pts = n_pts
        hist_pts = [n for n in range(n_pts) if self.times[n] < eq.t_d - 1e-6]
        self.hist_pts = hist_pts
        n_hist = len(hist_pts)
        # parameters: T_t0, X_f0, pos (2), u_prev (2), X_fR, theta (3), d (5), X_hist
        P = ca.SX.sym("p", 10 + 5 + n_hist)
        T_t0, X_f0 = P[0], P[1]
        pos = (P[2], P[3])
        u_prev = (P[4], P[5])
        X_fR = P[6]
        th = (P[7], P[8], P[9])
        d = tuple(P[10 + i] for i in range(5))
        X_hist = P[15:15 + n_hist]
        self._n_p = P.shape[0]

        w, lbw, ubw, names = [], [], [], []

        def var(name, lb, ub, label):
            v = ca.SX.sym(label)
            w.append(v)
            lbw.append(lb)
            ubw.append(ub)
            names.append((name, label))
            return v

        T_t = [T_t0] + [var("T_t", *_BOUNDS["T_t"], f"T_t_{n}") for n in range(1, n_pts)]
        X_f = [X_f0] + [var("X_f", *_BOUNDS["X_f"], f"X_f_{n}") for n in range(1, n_pts)]
        Z = [[var(a, *_BOUNDS[a], f"{a}_{n}") for a in ALG] for n in range(n_pts)]
        U = [[var("u", cfg.u_min, cfg.u_max, f"u_{i}_{k}") for i in range(2)] for k in range(Hc)]
        u_s = [var("u_s", cfg.u_min, cfg.u_max, f"us_{i}") for i in range(2)]
        T_t_s = var("ss", *_BOUNDS["T_t"], "T_t_s")
        X_f_s = var("ss", *_BOUNDS["X_f"], "X_f_s")
        z_s = [var("ss", *_BOUNDS[a], f"{a}_s") for a in ALG]
        sample_n = [NCP * j for j in range(H + 1)]
        s_lo = {n: var("s", 0.0, ca.inf, f"slo_{n}") for n in sample_n[1:]}
        s_hi = {n: var("s", 0.0, ca.inf, f"shi_{n}") for n in sample_n[1:]}
        s_pos = var("s1", 0.0, ca.inf, "s_pos")
        s_neg = var("s1", 0.0, ca.inf, "s_neg")

        g, lbg, ubg = [], [], []

        def eq_(e):
            g.append(e)
            lbg.append(0.0)
            ubg.append(0.0)

        def ineq(e, lo, hi):
            g.append(e)
            lbg.append(lo)
            ubg.append(hi)

        def applied(n):
            if n == 0:
                return pos
            k = int(np.ceil(self.times[n] / DT - 1e-9)) - 1
            return tuple(U[k]) if k < Hc else tuple(u_s)

        adot = _radau_adot()
        n_delay = int(round(eq.t_d / DT)) * NCP  # the delay in collocation points
        T_in = []
        rhs = []
        for n in range(n_pts):
            X_del = X_hist[hist_pts.index(n)] if n in hist_pts else Z[n - n_delay][1]
            res, r, Tin = eq.point(applied(n), d, th, T_t[n], X_f[n], X_del, Z[n])
            for e in res:
                eq_(e)
            T_in.append(Tin)
            rhs.append(r)
        # collocation (pyomo.dae LAGRANGE-RADAU): x'(t_i) h = sum_j x_j adot[j][i]
        for e in range(H):
            lo = NCP * e
            for i in (1, 2):
                n = lo + i
                for x, which in ((T_t, 0), (X_f, 1)):
                    eq_(sum(x[lo + j] * adot[j][i] for j in range(3)) / DT - rhs[n][which])
        # steady state: the same equations, derivatives zero, no delay
        res, r, T_in_s = eq.point(tuple(u_s), d, th, T_t_s, X_f_s, z_s[1], z_s)
        for e in res:
            eq_(e)
        eq_(r[0] * 1.0)
        eq_(r[1] * 1.0)
        ineq(T_in_s, cfg.T_in_min, cfg.T_in_max)
        # moves
        du = []
        for k in range(Hc):
            for i in range(2):
                prev = u_prev[i] if k == 0 else U[k - 1][i]
                du.append(U[k][i] - prev)
                ineq(du[-1], -cfg.du_max, cfg.du_max)
        for i in range(2):
            ineq(u_s[i] - U[Hc - 1][i], -cfg.du_max, cfg.du_max)
        for n in sample_n[1:]:
            ineq(T_in[n] + s_lo[n], cfg.T_in_min, ca.inf)
            ineq(T_in[n] - s_hi[n], -ca.inf, cfg.T_in_max)
        eq_(X_f_s - X_fR - (s_pos - s_neg))
        J = sum(cfg.w_X * (X_f[n] - X_f_s) ** 2 + cfg.w_T * (T_in[n] - T_in_s) ** 2
                for n in sample_n)
        J += sum(cfg.w_u * e ** 2 for e in du)
        J += cfg.w_sp * (s_pos + s_neg)
        J += cfg.w_Tref * (T_in_s - cfg.T_in_ref) ** 2
        J += cfg.w_sum * (u_s[0] + u_s[1] - cfg.sum_ref) ** 2
        J += cfg.w_soft * sum(s_lo[n] + s_hi[n] for n in sample_n[1:])

        W = ca.vertcat(*w)
        G = ca.vertcat(*g)
        self.lbw, self.ubw = np.array(lbw), np.array(ubw)
        self.lbg, self.ubg = np.array(lbg), np.array(ubg)
        self.n_w, self.n_g = W.shape[0], G.shape[0]
        self._names = names
        index = {label: j for j, (_, label) in enumerate(names)}
        self._iu = np.array([[index[f"u_{i}_{k}"] for i in range(2)] for k in range(Hc)])
        self._ius = np.array([index["us_0"], index["us_1"]])
        # shift map: a time-indexed variable at point n takes the value at t_n + 5 s
        shift = np.arange(self.n_w)
        ahead = {n: min(n + NCP, n_pts - 1) for n in range(n_pts)}
        for j, (name, label) in enumerate(names):
            if name in ("T_t", "X_f") + ALG or name == "s":
                base, n = label.rsplit("_", 1)
                n = int(n)
                n2 = ahead[n]
                key = f"{base}_{n2}"
                if key in index:
                    shift[j] = index[key]
        self._shift = shift
        nlp = {"x": W, "p": P, "f": J, "g": G}
        base = {"tol": cfg.ipopt.get("tol", 1e-6),
                "acceptable_tol": cfg.ipopt.get("acceptable_tol", 1e-4),
                "max_iter": cfg.ipopt.get("max_iter", 200), "print_level": 0, "sb": "yes",
                "mu_strategy": cfg.ipopt.get("mu_strategy", "adaptive"),
                "max_cpu_time": cfg.max_cpu_time, **self._extra}
        warm = {**base, "warm_start_init_point": "yes", "warm_start_bound_push": 1e-6,
                "warm_start_mult_bound_push": 1e-6, "mu_init": 1e-4}
        opts = {"print_time": False, "expand": True}
        self._cold = ca.nlpsol("cold", "ipopt", nlp, {**opts, "ipopt": base})
        self._warm = ca.nlpsol("warm", "ipopt", nlp, {**opts, "ipopt": warm})
        # steady state alone (for the first start): flaps fixed, zero objective
        zs = ca.vertcat(T_t_s, X_f_s, *z_s)
        Pss = ca.SX.sym("pss", 2 + 5 + 3)
        res, r, _ = eq.point((Pss[0], Pss[1]), tuple(Pss[2 + i] for i in range(5)),
                             (Pss[7], Pss[8], Pss[9]), zs[0], zs[1], zs[3], [zs[2 + i] for i in range(5)])
        # the same block with the flaps as parameters instead of variables
        self._ss = ca.nlpsol("ss", "ipopt", {"x": zs, "p": Pss, "f": 0,
                                             "g": ca.vertcat(*res, r[0], r[1])},
                             {**opts, "ipopt": {"print_level": 0, "sb": "yes", "tol": 1e-10}})
        self._zs_idx = [index[lbl] for lbl in ["T_t_s", "X_f_s"] + [f"{a}_s" for a in ALG]]

    # ------------------------------------------------------------------ solve
    def history_offsets(self) -> np.ndarray:
        """Seconds before now at which :meth:`solve` wants X for ``X_history``."""
        return np.array([self.eq.t_d - self.times[n] for n in self.hist_pts])

    def _steady(self, positions, dist, est):
        p = [positions["a_c"], positions["a_f"], dist["q_f"], dist["T_amb"], dist["W_amb"],
             dist["T_hot"], est["X0"], est["K_f"], est["K_T"], est["gamma1"]]
        x0 = [130.0, 10.0, 2.5, 10.0, 0.05, 75.0, 46.0]
        sol = self._ss(x0=x0, p=p, lbg=0, ubg=0)
        return np.array(sol["x"]).ravel()

    def _start(self, positions, dist, est):
        zs = self._steady(positions, dist, est)
        x = np.zeros(self.n_w)
        val = {"T_t": zs[0], "X_f": zs[1], **{a: zs[2 + i] for i, a in enumerate(ALG)}}
        for j, (name, _) in enumerate(self._names):
            if name in val:
                x[j] = val[name]
            elif name in ("u", "u_s"):
                pass
            else:
                x[j] = 0.0
        x[self._zs_idx] = zs
        x[self._iu[:, 0]] = positions["a_c"]
        x[self._iu[:, 1]] = positions["a_f"]
        x[self._ius] = [positions["a_c"], positions["a_f"]]
        return x

    def solve(self, state, X_history, positions, u_prev, disturbances, estimates, X_fR):
        """One NMPC execution (the interface of mdfpyomo.control.nmpc.NMPC.solve)."""
        t_start = time.perf_counter()
        cfg = self.cfg
        if self._prev is None:
            x0 = self._start(positions, disturbances, estimates)
            solver, lam = self._cold, {}
        else:
            xp, lam_x, lam_g = self._prev
            x0 = xp[self._shift]
            plan = xp[self._iu]
            shifted = np.vstack([plan[1:], xp[self._ius][None, :]])
            for j, i in enumerate(("a_c", "a_f")):
                u0 = positions[i]
                step = cfg.warm_start_a * self.params.stiction.f_s
                shifted[0, j] = u0 + step if u0 >= xp[self._ius][j] else u0 - step
            x0[self._iu] = np.clip(shifted, cfg.u_min, cfg.u_max)
            solver, lam = self._warm, {"lam_x0": lam_x, "lam_g0": lam_g}
        p = np.concatenate([[state["T_t"], state["X_f"], positions["a_c"], positions["a_f"],
                             u_prev["a_c"], u_prev["a_f"], X_fR, estimates["K_f"],
                             estimates["K_T"], estimates["gamma1"], disturbances["q_f"],
                             disturbances["T_amb"], disturbances["W_amb"],
                             disturbances["T_hot"], estimates["X0"]], X_history])
        t_ip = time.perf_counter()
        sol = solver(x0=x0, p=p, lbx=self.lbw, ubx=self.ubw, lbg=self.lbg, ubg=self.ubg, **lam)
        ipopt_s = time.perf_counter() - t_ip
        st = solver.stats()
        ok = bool(st["success"])
        x = np.array(sol["x"]).ravel()
        ev = sum(st.get(f"t_wall_{f}", 0.0) for f in
                 ("nlp_f", "nlp_g", "nlp_grad_f", "nlp_jac_g", "nlp_hess_l", "nlp_grad"))
        if ok:
            self._prev = (x, np.array(sol["lam_x"]).ravel(), np.array(sol["lam_g"]).ravel())
            plan = x[self._iu]
        else:
            self._prev = None
            plan = np.array([[u_prev["a_c"], u_prev["a_f"]]])
        stats = PeerStats(success=ok, status=st["return_status"], iterations=int(st["iter_count"]),
                          wall_s=time.perf_counter() - t_start, ipopt_s=ipopt_s, eval_s=ev)
        return PeerResult(u={"a_c": float(plan[0, 0]), "a_f": float(plan[0, 1])},
                          u_s={"a_c": float(x[self._ius[0]]), "a_f": float(x[self._ius[1]])},
                          plan=plan, stats=stats, success=ok)


def make_ours(params: Parameters, pivot_order: int | None = None):
    """mdfpyomo's NMPC (default configuration, or another MUMPS ordering) and its NLP size."""
    if pivot_order is None:
        return make_mdfpyomo(params)
    from mdfpyomo.control.nmpc import NMPC

    cfg = NMPCConfig()
    cfg = dataclasses.replace(cfg, ipopt={**cfg.ipopt, "mumps_pivot_order": pivot_order})
    ctl = NMPC(params, cfg)
    return ctl, nlp_size(ctl.kept)


def n_free(peer: CasadiNMPC) -> tuple[int, int]:
    return peer.n_w, peer.n_g


def check(params: Parameters) -> float:
    """Largest difference of the two controllers' planned moves on one problem, % of flap."""
    from mdfpyomo.loop.model_plant import ModelPlant

    ours, _ = make_mdfpyomo(params)
    peer = CasadiNMPC(params)
    op = params.operating
    pos = {"a_c": op.a_c, "a_f": op.a_f}
    dist = {"q_f": op.q_f, "T_amb": op.T_amb, "W_amb": op.W_amb, "T_hot": op.T_hot}
    est = nominal_estimates(params)
    plant = ModelPlant(params, {**pos, **dist, "X0": op.X0})
    plant.step(pos, {**dist, "X0": op.X0})
    tv = plant.true_values()
    state = {"T_t": tv["T_t"], "X_f": tv["X_f"]}
    worst = 0.0
    for X_fR in (op.X_fR + 3.0, op.X_fR - 1.0):
        a = ours.solve(state, plant.X_history(ours.history_offsets()), pos, pos, dist, est, X_fR)
        b = peer.solve(state, plant.X_history(peer.history_offsets()), pos, pos, dist, est, X_fR)
        diff = float(np.max(np.abs(a.plan - b.plan)))
        print(f"X_fR {X_fR:5.2f} %: first move mdfpyomo ({a.u['a_c']:.6f}, {a.u['a_f']:.6f}) %, "
              f"CasADi ({b.u['a_c']:.6f}, {b.u['a_f']:.6f}) %; largest plan difference "
              f"{diff:.2e} %; u_s ({a.u_s['a_c']:.5f}, {a.u_s['a_f']:.5f}) vs "
              f"({b.u_s['a_c']:.5f}, {b.u_s['a_f']:.5f})")
        worst = max(worst, diff)
    return worst


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=60)
    ap.add_argument("--json", default=None, help="write the summary (or both, with --compare)")
    ap.add_argument("--compare", action="store_true",
                    help="run mdfpyomo and the peer alternating in this process; print the ratio")
    ap.add_argument("--pivot-order", type=int, default=None, choices=(0, 2, 6),
                    help="MUMPS ordering of mdfpyomo's NMPC (mumps_pivot_order; default: the "
                         "package's, mdfpyomo.solver.MUMPS_ORDERING); the peer keeps Ipopt's")
    ap.add_argument("--check", action="store_true",
                    help="compare the planned moves of both on one problem")
    args = ap.parse_args(argv)
    params = load_parameters()
    if args.check:
        worst = check(params)
        print(f"largest difference of the planned moves: {worst:.2e} % of flap")
        return 0
    peer = CasadiNMPC(params)
    runs = {"CasADi peer": (ScenarioRun(peer, params), n_free(peer))}
    if args.compare:
        ours, size = make_ours(params, args.pivot_order)
        runs["mdfpyomo NMPC"] = (ScenarioRun(ours, params), size)
        note = f" ({ours.kept.evaluator_note})" if ours.kept.evaluator_note else ""
        print(f"mdfpyomo's evaluations: {ours.kept.evaluator}{note}")
    for _ in range(args.steps):
        for run, _ in runs.values():
            run.step()
    out = {}
    for name, (run, (n_var, n_con)) in runs.items():
        out[name] = summary(run.rows, n_var, n_con)
        print_table(name, out[name])
    if args.compare:
        a, b = out["mdfpyomo NMPC"], out["CasADi peer"]
        moves = max(abs(ra[k] - rb[k]) for ra, rb in zip(runs["mdfpyomo NMPC"][0].rows,
                                                          runs["CasADi peer"][0].rows)
                    for k in ("a_c", "a_f"))
        out["ratio_median"] = a["median_s"] / b["median_s"]
        out["mdfpyomo_evaluator"] = runs["mdfpyomo NMPC"][0].controller.kept.evaluator
        out["largest_move_difference_pct"] = moves
        print(f"ratio of the median step times, mdfpyomo / CasADi: {out['ratio_median']:.2f}; "
              f"largest difference of the applied moves over the run: {moves:.2e} %")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(out if args.compare else out["CasADi peer"], f, indent=2)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
