"""The NMPC of the paper's problem (17), built once and re-solved every 5 s.

Problem (17), with sample points t_j = t0 + 5 j, moves k = 0..H_c-1::

    min  sum_{j=0}^{H} [w_X (X_f(t_j) - X_fs)^2 + w_T (T_in(t_j) - T_ins)^2]
       + sum_{k=0}^{H_c-1} w_u |du(k)|^2 + w_sp |X_fs - X_fR|
       + w_Tref (T_ins - T_in_ref)^2 + w_sum (a_c,s + a_f,s - sum_ref)^2
       + w_soft sum_j (s_lo(t_j) + s_hi(t_j))
    s.t. the dryer block (4)-(16) over [t0, t0 + 5 H]      (mdfpyomo.model)
         the steady-state block f(x_s, u_s) = 0, y_s = [X_fs, T_ins]
         160 - s_lo(t_j) <= T_in(t_j) <= 210 + s_hi(t_j),  s >= 0,  j >= 1
         160 <= T_ins <= 210,   5 <= u(k), u_s <= 100
         -5 <= du(k) <= 5  (the paper's du^2 <= 5^2), du(k) = u(k) - u(k-1),
         u(-1) = the last move u(0), and also for the move u_s - u(H_c - 1)
         u(k) = u_s for k >= H_c

- The L1 offset cost is smooth with two slacks: X_fs - X_fR = s_pos - s_neg.
- The T_in limits are an exact L1 penalty (``w_soft`` large): the same
  optimum when they can be met, a solution instead of a failure when a
  disturbance makes them unreachable for a sample or two.
- ``w_Tref`` and ``w_sum`` are the regulariser of docs/design.md section 1.
  Two flaps and one set point leave a curve of resting points u_s with
  X_fs = X_fR; the regulariser picks one, nearest (in its weights) to the
  nominal point's T_in and flap sum.  At the low openings of the nominal
  point F_in is a real second handle, so a load change is shared between
  T_in and the air flow; with the air held (T_in alone) the step test
  would need T_in from 162 to 212 degC, with both terms it rests between
  about 177 and 195 degC (studies/step_feasibility).  The sum term also
  stops the flaps drifting open along the flat part of (13) when T_in_ref
  cannot be reached.  The same for every compared method.
- The dryer's flap Vars ``a_c[t]``, ``a_f[t]`` are the positions that reach
  the plant, linked to the decisions by ``applied_eqn``.  The link is a
  :class:`mdfpyomo.control.links.FlapLink` given to the NMPC: ``Direct``
  is problem (17) as above; ``MPCWindup`` puts chi of (19)-(20) on the
  first move and holds u_0, chi_0, eta like the other changing numbers,
  updated by (21) after each execution; ``DeadbandPenalty`` adds J_p of
  (22)-(23) to the cost; ``StickSlip`` and ``Tanh`` put an actuator model
  between the commands and the positions.  The NMPC itself holds no
  method names.  Once the problem is built, the applied expression is
  substituted for the flap Vars everywhere and ``applied_eqn`` is
  deactivated (:func:`mdfpyomo.model.elimination.substitute`): the same
  problem with 240 variables and equations fewer; those Vars keep stale
  values.
- f_s (the warm start (26) and every link) is the controller's
  ``Parameters.stiction.f_s``.
- Measured disturbances and the estimates (X0, gamma1, K_f, K_T) are held
  at their current values over the horizon and in the steady state: the
  disturbance Vars at t0 are substituted for those at t > t0 (which keep
  stale values).

Speed (docs/speed.md): the model is compiled once into a :class:`KeptNLP`;
every number that changes is a Var held by equal bounds.  The start point of each solve
is the previous optimum shifted by one sample with the warm start (26) on
the first move, plus the previous multipliers.
"""

from __future__ import annotations

import numpy as np
import pyomo.environ as pyo
from pyomo.environ import units as u

from mdfpyomo.control.links import FLAPS, Direct, FlapLink
from mdfpyomo.control.nmpc_config import NMPCConfig, NMPCResult, no_target
from mdfpyomo.kept_nlp import KeptNLP, time_indexed_vars, time_shift_map
from mdfpyomo.model.discretization import discretize, make_horizon, sample_index, sample_points
from mdfpyomo.model.dryer import DISTURBANCES, ESTIMATED_DISTURBANCES, DryerConfig, build_dryer
from mdfpyomo.model.elimination import substitute
from mdfpyomo.model.initialization import apply_values
from mdfpyomo.model.steady_state import build_steady_state, solve_steady_state, steady_values
from mdfpyomo.parameters import Parameters, with_overrides

#: Numbers held over the horizon and in the steady state: the measured
#: disturbances, X0 and the MHE's disturbance model (X_bias, 0 without one).
HELD = DISTURBANCES + ESTIMATED_DISTURBANCES


class NMPC:
    """Problem (17) on one kept NLP.

    Parameters
    ----------
    params : parameter set of the model (the fitted one, usually); its
        ``stiction.f_s`` is the band the warm start and the link assume.
    cfg : horizons and weights.
    dryer_cfg : dryer block options.
    link : how the decisions reach the flaps (:mod:`mdfpyomo.control.links`);
        default :class:`~mdfpyomo.control.links.Direct`, problem (17).
    """

    def __init__(self, params: Parameters, cfg: NMPCConfig = NMPCConfig(),
                 dryer_cfg: DryerConfig = DryerConfig(), link: FlapLink | None = None):
        self.params = params
        self.cfg = cfg
        self.dryer_cfg = dryer_cfg
        self.f_s = params.stiction.f_s
        self.link = (link or Direct()).bind(self.f_s, cfg.H_c, cfg.u_min, cfg.u_max, cfg.w_u)
        self.m = self._build()
        self._compile()
        self._initialised = False
        self._last_plan = None

    def _compile(self) -> None:
        """The kept NLP of the built model and the positions of its numbers."""
        self.kept = KeptNLP(self.m, self._parameter_vars(),
                            options={**self.cfg.ipopt, "max_cpu_time": self.cfg.max_cpu_time})
        self._index_maps()

    # ------------------------------------------------------------------ build
    def _build(self):
        cfg = self.cfg
        m = pyo.ConcreteModel(name="nmpc")
        make_horizon(m, cfg.H)
        m.dryer = pyo.Block()
        build_dryer(m.dryer, m.time, self.params.dryer, self.dryer_cfg)
        discretize(m, m.time)
        m.ss = pyo.Block()
        build_steady_state(m.ss, self.params, self.dryer_cfg)
        d, ss, t0 = m.dryer, m.ss, m.time.first()
        m.flaps = pyo.Set(initialize=FLAPS, ordered=True)
        m.moves = pyo.RangeSet(0, cfg.H_c - 1)
        m.u = pyo.Var(m.flaps, m.moves, bounds=(cfg.u_min, cfg.u_max), units=u.percent,
                      initialize=50.0, doc="controller decisions u(k), %")
        m.u_prev = pyo.Var(m.flaps, units=u.percent, initialize=50.0,
                           doc="the last move u(0) (before any compensation), %")
        m.X_fR = pyo.Var(units=u.percent, initialize=self.params.operating.X_fR,
                         doc="set point of X_f, %")
        m.comp = pyo.Block(doc="what the flap link adds (mdfpyomo.control.links)")
        self.link.build(m)
        for i in FLAPS:
            getattr(ss, i)[0].unfix()
            getattr(ss, i)[0].setlb(cfg.u_min)
            getattr(ss, i)[0].setub(cfg.u_max)
        m.T_ins_eqn = pyo.Constraint(expr=pyo.inequality(
            cfg.T_in_min * u.delta_degC, ss.T_in[0], cfg.T_in_max * u.delta_degC))
        # the steady state shares the estimated parameters with the horizon
        for name in ("K_f", "K_T", "gamma1"):
            getattr(ss, name).unfix()
        m.ss_param_eqn = pyo.Constraint(
            ["K_f", "K_T", "gamma1"], rule=lambda m, n: getattr(m.ss, n) == getattr(m.dryer, n))
        m.ss_dist_eqn = pyo.Constraint(
            list(HELD), rule=lambda m, n: getattr(m.ss, n)[0] == getattr(m.dryer, n)[t0])
        for name in HELD:
            getattr(ss, name)[0].unfix()

        self._sample_pts = sample_points(m.time)
        later = [t for t in m.time if t > t0]
        for i in FLAPS:
            for t in later:
                getattr(d, i)[t].unfix()

        def applied(m, i, t):
            return getattr(m.dryer, i)[t] == self.link.applied(m, i, sample_index(m.time, t))
        m.applied_eqn = pyo.Constraint(m.flaps, later, rule=applied,
                                       doc="position reaching the plant = decision")

        def du(m, i, k):
            prev = m.u_prev[i] if k == 0 else m.u[i, k - 1]
            return m.u[i, k] - prev
        m.du = pyo.Expression(m.flaps, m.moves, rule=du, doc="du(k), %")
        m.du_eqn = pyo.Constraint(m.flaps, m.moves,
                                  rule=lambda m, i, k: (-cfg.du_max, m.du[i, k], cfg.du_max))
        m.du_final_eqn = pyo.Constraint(
            m.flaps, rule=lambda m, i: (-cfg.du_max,
                                        getattr(m.ss, i)[0] - m.u[i, cfg.H_c - 1], cfg.du_max))

        pts = [t for t in self._sample_pts if t > t0]
        m.s_lo = pyo.Var(pts, bounds=(0, None), initialize=0.0, units=u.K)
        m.s_hi = pyo.Var(pts, bounds=(0, None), initialize=0.0, units=u.K)
        deg = u.delta_degC
        m.T_in_lo_eqn = pyo.Constraint(pts, rule=lambda m, t: m.dryer.T_in[t] + m.s_lo[t] >= cfg.T_in_min * deg)
        m.T_in_hi_eqn = pyo.Constraint(pts, rule=lambda m, t: m.dryer.T_in[t] - m.s_hi[t] <= cfg.T_in_max * deg)
        m.s_pos = pyo.Var(bounds=(0, None), initialize=0.0, units=u.percent)
        m.s_neg = pyo.Var(bounds=(0, None), initialize=0.0, units=u.percent)
        m.offset_eqn = pyo.Constraint(expr=ss.X_f[0] - m.X_fR == m.s_pos - m.s_neg)

        m.cost_track = pyo.Expression(expr=sum(
            cfg.w_X * (d.X_f[t] - ss.X_f[0]) ** 2 + cfg.w_T * (d.T_in[t] - ss.T_in[0]) ** 2
            for t in self._sample_pts))
        m.cost_du = pyo.Expression(expr=sum(cfg.w_u * m.du[i, k] ** 2
                                            for i in FLAPS for k in m.moves))
        m.cost_offset = pyo.Expression(expr=cfg.w_sp * (m.s_pos + m.s_neg))
        m.cost_reg = pyo.Expression(expr=cfg.w_Tref * (ss.T_in[0] - cfg.T_in_ref * deg) ** 2
                                    + cfg.w_sum * (ss.a_c[0] + ss.a_f[0] - cfg.sum_ref) ** 2)
        m.cost_soft = pyo.Expression(expr=cfg.w_soft * sum(m.s_lo[t] + m.s_hi[t] for t in pts))
        extra = self.link.cost(m, m.du)
        m.obj = pyo.Objective(expr=m.cost_track + m.cost_du + m.cost_offset + m.cost_reg
                              + m.cost_soft + extra)
        # the positions are explicit in the decisions: substitute them (the
        # Pyomo Vars a_c[t], a_f[t], t > t0, keep stale values)
        substitute(m, [(getattr(d, i)[t], m.applied_eqn[i, t].expr.args[1], m.applied_eqn[i, t])
                       for i in FLAPS for t in later])
        # the disturbances are held over the horizon: one Var each (the one at
        # t0) instead of one per point, so ~600 held numbers leave the NLP and
        # the AMPL evaluator's Hessian halves (docs/speed.md)
        substitute(m, [(getattr(d, n)[t], getattr(d, n)[t0], None)
                       for n in HELD for t in later])
        # the steady state reads the same held numbers: its copies of the
        # estimates and disturbances leave the NLP too (Ipopt took 18 more
        # iterations over a 60-step benchmark with them, docs/speed.md)
        substitute(m, [(getattr(ss, n), getattr(d, n), m.ss_param_eqn[n])
                       for n in ("K_f", "K_T", "gamma1")]
                   + [(getattr(ss, n)[0], getattr(d, n)[t0], m.ss_dist_eqn[n]) for n in HELD])
        return m

    def _parameter_vars(self):
        """Every Var whose value the loop sets before a solve."""
        m, d = self.m, self.m.dryer
        t0 = m.time.first()
        out = [d.T_t[t0], d.X_f[t0], d.a_c[t0], d.a_f[t0], m.u_prev["a_c"], m.u_prev["a_f"],
               m.X_fR, d.K_f, d.K_T, d.gamma1, d.tau]
        out += [d.X_hist[t] for t in m.time if t < t0 + d.t_d - 1e-6]
        out += [getattr(d, name)[t0] for name in HELD]
        return out + self.link.held_vars(m)

    def _index_maps(self):
        """Precompute positions in the primal vector: parameters and the shift map."""
        m, d, kept = self.m, self.m.dryer, self.kept
        t0 = m.time.first()
        self._idx = {
            "T_t": kept.primal_indices([d.T_t[t0]])[0],
            "X_f": kept.primal_indices([d.X_f[t0]])[0],
            "pos": kept.primal_indices([d.a_c[t0], d.a_f[t0]]),
            "u_prev": kept.primal_indices([m.u_prev[i] for i in FLAPS]),
            "X_fR": kept.primal_indices([m.X_fR])[0],
            "K_f": kept.primal_indices([d.K_f])[0],
            "K_T": kept.primal_indices([d.K_T])[0],
            "gamma1": kept.primal_indices([d.gamma1])[0],
            "tau": kept.primal_indices([d.tau])[0],
            "u": np.array([[kept.primal_indices([m.u[i, k]])[0] for i in FLAPS]
                           for k in m.moves]),
            "u_s": kept.primal_indices([m.ss.a_c[0], m.ss.a_f[0]]),
        }
        self._hist_times = [t for t in m.time if t < t0 + d.t_d - 1e-6]
        self._idx["X_hist"] = kept.primal_indices([d.X_hist[t] for t in self._hist_times])
        for name in HELD:
            self._idx[name] = kept.primal_indices([getattr(d, name)[t0]])[0]
        self.link.index(kept, m)
        # warm start: the previous optimum one sample ahead
        self._shift = time_shift_map(kept, m.time, time_indexed_vars(d, m.time) + [m.s_lo, m.s_hi])

    # ------------------------------------------------------------------ solve
    def initialise(self, positions: dict, disturbances: dict, estimates: dict) -> None:
        """Put the whole horizon at the steady state of the current inputs."""
        over = {k: estimates[k] for k in ("gamma1", "K_f", "K_T")}
        inputs = {**positions, **disturbances, "X0": estimates["X0"],
                  "X_bias": estimates.get("X_bias", 0.0)}
        ss = steady_values(solve_steady_state(with_overrides(self.params, over), self.dryer_cfg,
                                              inputs=inputs).ss)
        m = self.m
        apply_values(m.dryer, ss)
        apply_values_ss(m.ss, ss)
        for i in FLAPS:
            for k in m.moves:
                m.u[i, k].set_value(positions[i])
            getattr(m.dryer, i).set_values({t: positions[i] for t in m.time})
        self.link.initialise(m, positions)
        self._initialised = True

    def solve(self, state: dict, X_history: np.ndarray, positions: dict, u_prev: dict,
              disturbances: dict, estimates: dict, X_fR: float) -> NMPCResult:
        """One NMPC execution.

        Parameters
        ----------
        state : ``{"T_t": degC, "X_f": %}`` at the current time.
        X_history : X (%) at the times t - t_d of the horizon's first 25 s,
            i.e. at ``self.history_offsets()`` s before now (oldest first).
        positions : current flap positions, %.
        u_prev : the NMPC's last move u(0), before any compensation (the
            ``decision`` of the last result), %.
        disturbances : q_f (t/h), T_amb, W_amb, T_hot.
        estimates : X0 (%), gamma1, K_f (kg/s), K_T; optionally X_bias (%),
            the MHE's disturbance estimate (0 when absent).
        X_fR : set point, %.

        Returns
        -------
        NMPCResult; on failure ``success`` is False and ``u`` is the next
        move of the previous plan (the caller logs and counts it).
        """
        if not self._initialised:
            self.initialise(positions, disturbances, estimates)
            x = self.kept.read_primals()
        else:
            x = self.kept.read_primals()[self._shift]
            self._warm_start_moves(x, positions)
        self._load_numbers(x, state, X_history, positions, u_prev, disturbances, estimates, X_fR)
        stats = self.kept.solve(x)
        if stats.success:
            target = self._solution_target()
            decision = {i: float(target["plan"][0, j]) for j, i in enumerate(FLAPS)}
            return NMPCResult(u=self._send(decision), decision=decision, stats=stats,
                              success=True, **target)
        move, _ = self._fallback_move(u_prev)
        self.kept.forget_duals()
        decision = {i: float(move[j]) for j, i in enumerate(FLAPS)}
        return NMPCResult(u=self._send(decision), decision=decision, plan=self._last_plan,
                          stats=stats, success=False, **no_target())

    def _load_numbers(self, x: np.ndarray, state: dict, X_history: np.ndarray, positions: dict,
                      u_prev: dict, disturbances: dict, estimates: dict, X_fR: float) -> None:
        """Write this execution's numbers (the arguments of :meth:`solve`) into primal ``x``."""
        ix = self._idx
        x[ix["T_t"]] = state["T_t"]
        x[ix["X_f"]] = state["X_f"]
        x[ix["pos"]] = [positions[i] for i in FLAPS]
        x[ix["u_prev"]] = [u_prev[i] for i in FLAPS]
        x[ix["X_fR"]] = X_fR
        for name in ("K_f", "K_T", "gamma1"):
            x[ix[name]] = estimates[name]
        x[ix["X_hist"]] = X_history
        for name in ("q_f", "T_amb", "W_amb", "T_hot"):
            x[ix[name]] = disturbances[name]
        x[ix["X0"]] = estimates["X0"]
        x[ix["X_bias"]] = estimates.get("X_bias", 0.0)
        x[ix["tau"]] = estimates.get("tau", self.params.dryer.tau)
        self.link.load(x, positions, u_prev)

    def _solution_target(self) -> dict:
        """The solved plan (kept for a later fallback) and the artificial steady state."""
        m = self.m
        plan = np.array([[m.u[i, k].value for i in FLAPS] for k in m.moves])
        self._last_plan = plan
        return {"plan": plan, "u_s": {i: float(getattr(m.ss, i)[0].value) for i in FLAPS},
                "X_fs": float(m.ss.X_f[0].value), "T_ins": float(pyo.value(m.ss.T_in[0]))}

    def _fallback_move(self, u_prev: dict) -> tuple[np.ndarray, str]:
        """After a failure: the next move of the previous plan, or hold the last command."""
        if self._last_plan is not None and len(self._last_plan) > 1:
            self._last_plan = np.vstack([self._last_plan[1:], self._last_plan[-1:]])
            return self._last_plan[0], "shifted-plan"
        return np.array([u_prev[i] for i in FLAPS]), "hold"

    def _send(self, decision: dict) -> dict:
        """The command for the first move, as the link sends it."""
        return self.link.send(decision)

    def history_offsets(self) -> np.ndarray:
        """Seconds before now at which :meth:`solve` wants X for ``X_history``."""
        t0 = self.m.time.first()
        return np.array([t0 + self.m.dryer.t_d - t for t in self._hist_times])

    def _warm_start_moves(self, x: np.ndarray, positions: dict) -> None:
        """Shift the planned moves by one and apply the warm start (26) to the first."""
        ix, cfg = self._idx, self.cfg
        plan = x[ix["u"]]  # (H_c, 2), already the previous solution
        shifted = np.vstack([plan[1:], x[ix["u_s"]][None, :]])
        u_s_prev = x[ix["u_s"]]
        for j, i in enumerate(FLAPS):
            u0 = positions[i]
            step = cfg.warm_start_a * self.f_s
            shifted[0, j] = u0 + step if u0 >= u_s_prev[j] else u0 - step
        shifted = np.clip(shifted, cfg.u_min, cfg.u_max)
        x[ix["u"]] = shifted


def apply_values_ss(b, values: dict) -> None:
    """Set the free variables of a steady-state block from a values dict."""
    for name, v in values.items():
        var = getattr(b, name, None)
        if var is not None and var.ctype is pyo.Var and not var[0].fixed:
            var[0].set_value(v)
