"""Problem (17) for any process that describes itself (:mod:`mdfpyomo.process.interface`).

With the process block over [t0, t0 + ts H] (sample points t_j, moves
k = 0..H_c-1), its steady-state twin (:mod:`mdfpyomo.process.steady_state`)
at (x_s, u_s) and the set points r::

    min  sum_j sum_c w_c (y_c(t_j) - y_s,c)^2 + sum_k sum_i w_u,i du_i(k)^2
       + sum_c w_sp,c |y_s,c - r_c| + sum_i w_reg,i (u_s,i - u_nom,i)^2
       + w_soft sum_j (s_lo(t_j) + s_hi(t_j)) + J_link
    s.t. the process block (the user's builder) over the horizon
         the same block with its derivatives at zero: f(x_s, u_s) = 0, y_s = h(x_s, u_s)
         lb_c - s_lo <= y_c(t_j) <= ub_c + s_hi  (soft),  lb_c <= y_s,c <= ub_c
         lb_i <= u_i(k), u_s,i <= ub_i,  |du_i(k)| <= du_max,i,  |u_s,i - u_i(H_c-1)| <= du_max,i
         input i during sample k = p_i(k - d_i): the past positions p_i(-1..-d_i)
         for k < d_i (dead time d_i), then the link's position of move k - d_i,
         u_s,i from move H_c on.

The flap links (:mod:`mdfpyomo.control.links`) act on the sticky inputs
exactly as on the dryer's flaps: ``Direct`` (problem (17)), ``MPCWindup``
(19)-(21), ``DeadbandPenalty`` (22)-(24), ``Tanh`` (2)-(3).  The
non-sticky inputs reach the block directly.  The L1 offset cost is smooth
with two slacks per output.

Everything that changes between executions (the states at t0, the
measured and estimated disturbances held over the horizon and in the
steady state, the parameters, the set points, the past positions, the last
move) is a Var held by equal bounds in one :class:`~mdfpyomo.kept_nlp.KeptNLP`,
as in the dryer's :class:`~mdfpyomo.control.nmpc.NMPC`; each execution
starts from the previous optimum shifted by one sample with the warm start
(26) on the first move of the sticky inputs, and the previous multipliers.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pyomo.environ as pyo

from mdfpyomo.control.links import Direct, FlapLink
from mdfpyomo.kept_nlp import KeptNLP, SolveStats, time_indexed_vars, time_shift_map
from mdfpyomo.model.discretization import discretize, make_horizon, sample_index, sample_points
from mdfpyomo.model.elimination import substitute, used_vars
from mdfpyomo.process.interface import ProcessModel, differential_states
from mdfpyomo.process.steady_state import POINT, build_steady_block, solve_steady


@dataclass(frozen=True)
class ProcessNMPCConfig:
    """Horizons and options of problem (17) on a process model (the weights are the model's).

    Attributes
    ----------
    H : prediction horizon, samples.
    H_c : control horizon, samples.
    w_soft : weight of output-limit violations, 1/unit.
    warm_start_a : the factor a of the warm start (26).
    max_cpu_time : Ipopt's limit per solve, s.
    ipopt : Ipopt options.
    """

    H: int = 30
    H_c: int = 5
    w_soft: float = 1e3
    warm_start_a: float = 2.5
    max_cpu_time: float = 4.0
    ipopt: dict = field(default_factory=lambda: {
        "tol": 1e-7, "acceptable_tol": 1e-5, "max_iter": 200, "print_level": 0,
        "mu_strategy": "adaptive", "sb": "yes"})


@dataclass(frozen=True)
class ProcessNMPCResult:
    """One execution: the commands to send and the plan behind them."""

    u: dict              # command to send now, input -> value
    decision: dict       # u(0) before a compensation
    u_s: dict            # steady-state inputs of the artificial target
    y_s: dict            # artificial set points of the controlled outputs
    plan: np.ndarray     # (H_c, n_inputs) planned moves
    stats: SolveStats
    success: bool


class ProcessNMPC:
    """Problem (17) (module docstring) for ``model``, on one kept NLP.

    Parameters
    ----------
    model : the process.
    cfg : horizons and options.
    link : how the decisions reach the sticky inputs; default ``Direct``.
    """

    def __init__(self, model: ProcessModel, cfg: ProcessNMPCConfig = ProcessNMPCConfig(),
                 link: FlapLink | None = None):
        self.model = model
        self.cfg = cfg
        self.ts = model.sample_time
        self.names = model.input_names
        if cfg.H <= model.max_delay + cfg.H_c:
            raise ValueError(f"H = {cfg.H} samples must exceed the dead time "
                             f"({model.max_delay}) plus H_c ({cfg.H_c})")
        sticky = [model.input(i) for i in model.sticky_inputs] or list(model.inputs)
        self.link = (link or Direct()).bind(
            model.f_s, cfg.H_c, sticky[0].lb, sticky[0].ub, sticky[0].w_u,
            inputs=model.sticky_inputs, u_s=lambda m, i: m.ss.component(i)[POINT],
            position=lambda m, i: m.u_now[i])
        self.m = self._build()
        self._compile()
        self._initialised = False
        self._last_plan = None

    def _compile(self) -> None:
        """The kept NLP of the built model and the positions of its held numbers."""
        # a held number that no active equation reads (an input at t0 of a block with
        # no algebraic equation there, the position for a link that does not use it)
        # is not in the NLP: it is left out, and so are its values
        self._used = used_vars(self.m)
        self.kept = KeptNLP(self.m, [v for v in self._held() if v in self._used],
                            options={**self.cfg.ipopt, "max_cpu_time": self.cfg.max_cpu_time})
        self._index()

    # ------------------------------------------------------------------ build
    def _build(self):
        model, cfg = self.model, self.cfg
        m = pyo.ConcreteModel(name=f"nmpc-{model.name}")
        make_horizon(m, cfg.H, sample_time=self.ts)
        m.proc = pyo.Block(doc=f"{model.name} over the horizon")
        model.build_block(m.proc, m.time)
        discretize(m, m.time, sample_time=self.ts)
        m.ss = pyo.Block(doc=f"{model.name} in steady state")
        build_steady_block(m.ss, model)
        p, ss, t0 = m.proc, m.ss, m.time.first()
        self.states = [v.local_name for v in differential_states(p, m.time)]
        m.inputs = pyo.Set(initialize=self.names, ordered=True)
        m.flaps = pyo.Set(initialize=model.sticky_inputs, ordered=True,
                          doc="the inputs the link acts on")
        m.moves = pyo.RangeSet(0, cfg.H_c - 1)
        inp = {r.name: r for r in model.inputs}
        m.u = pyo.Var(m.inputs, m.moves, bounds=lambda m, i, k: (inp[i].lb, inp[i].ub),
                      initialize=lambda m, i, k: inp[i].nominal, doc="decisions u(k)")
        m.u_prev = pyo.Var(m.inputs, initialize=lambda m, i: inp[i].nominal,
                           doc="the last move u(0) (before any compensation)")
        m.u_now = pyo.Var(m.inputs, initialize=lambda m, i: inp[i].nominal,
                          doc="the actuator's position now, p(-1)")
        past = [(i, j) for i in self.names for j in range(1, inp[i].delay + 1)]
        m.u_past = pyo.Var(past, initialize=lambda m, i, j: inp[i].nominal,
                           doc="positions applied j samples ago, p(-j), for the dead time")
        cnames = [c.name for c in model.controlled]
        m.r = pyo.Var(cnames, initialize=lambda m, c: next(
            o.setpoint for o in model.controlled if o.name == c), doc="set points")
        m.comp = pyo.Block(doc="what the link adds (mdfpyomo.control.links)")
        self.link.build(m)
        for i in self.names:
            v = ss.component(i)[POINT]
            v.unfix()
            v.setlb(inp[i].lb)
            v.setub(inp[i].ub)
        for name in model.input_names:
            p.component(name)[t0].unfix()

        def position(i, k):
            """The position of input i in sample k of the horizon (before the dead time)."""
            if i in model.sticky_inputs:
                return self.link.applied(m, i, k)
            return m.u[i, k] if k < cfg.H_c else ss.component(i)[POINT]

        later = [t for t in m.time if t > t0]
        inputs_def = []
        for i in self.names:
            d = inp[i].delay
            for t in later:
                k = sample_index(m.time, t, self.ts)
                e = m.u_past[i, d - k] if k < d else position(i, k - d)
                inputs_def.append((p.component(i)[t], e, None))

        def du(m, i, k):
            return m.u[i, k] - (m.u_prev[i] if k == 0 else m.u[i, k - 1])
        m.du = pyo.Expression(m.inputs, m.moves, rule=du, doc="du(k)")
        m.du_eqn = pyo.Constraint(m.inputs, m.moves,
                                  rule=lambda m, i, k: (-inp[i].du_max, m.du[i, k], inp[i].du_max))
        m.du_final_eqn = pyo.Constraint(m.inputs, rule=lambda m, i: (
            -inp[i].du_max, ss.component(i)[POINT] - m.u[i, cfg.H_c - 1], inp[i].du_max))

        self._pts = sample_points(m.time, self.ts)
        pts = [t for t in self._pts if t > t0]
        soft = [(c.name, t) for c in model.controlled for t in pts
                if c.lb is not None or c.ub is not None]
        m.s_lo = pyo.Var(soft, bounds=(0, None), initialize=0.0)
        m.s_hi = pyo.Var(soft, bounds=(0, None), initialize=0.0)
        lim = {c.name: c for c in model.controlled}
        y = {c: p.component(c) for c in cnames}
        y_s = {c: ss.component(c)[POINT] for c in cnames}
        m.y_lo_eqn = pyo.Constraint(
            [s for s in soft if lim[s[0]].lb is not None],
            rule=lambda m, c, t: y[c][t] + m.s_lo[c, t] >= lim[c].lb)
        m.y_hi_eqn = pyo.Constraint(
            [s for s in soft if lim[s[0]].ub is not None],
            rule=lambda m, c, t: y[c][t] - m.s_hi[c, t] <= lim[c].ub)
        m.y_s_eqn = pyo.Constraint(cnames, rule=lambda m, c: pyo.inequality(
            lim[c].lb, y_s[c], lim[c].ub) if (lim[c].lb is not None or lim[c].ub is not None)
            else pyo.Constraint.Skip)
        m.s_pos = pyo.Var(cnames, bounds=(0, None), initialize=0.0)
        m.s_neg = pyo.Var(cnames, bounds=(0, None), initialize=0.0)
        m.offset_eqn = pyo.Constraint(cnames, rule=lambda m, c: y_s[c] - m.r[c]
                                      == m.s_pos[c] - m.s_neg[c])
        m.cost_track = pyo.Expression(expr=sum(
            lim[c].weight * (y[c][t] - y_s[c]) ** 2 for c in cnames for t in self._pts))
        m.cost_du = pyo.Expression(expr=sum(inp[i].w_u * m.du[i, k] ** 2
                                            for i in self.names for k in m.moves))
        m.cost_offset = pyo.Expression(expr=sum(lim[c].w_sp * (m.s_pos[c] + m.s_neg[c])
                                                for c in cnames))
        m.cost_reg = pyo.Expression(expr=sum(
            inp[i].w_reg * (ss.component(i)[POINT] - inp[i].nominal) ** 2 for i in self.names))
        m.cost_soft = pyo.Expression(expr=cfg.w_soft * sum(m.s_lo[s] + m.s_hi[s] for s in soft))
        extra = self.link.cost(m, m.du)
        m.obj = pyo.Objective(expr=m.cost_track + m.cost_du + m.cost_offset + m.cost_reg
                              + m.cost_soft + extra)
        # the positions are explicit in the decisions, and the disturbances and
        # parameters are held: one Var each instead of one per point and per block
        held_d = [d.name for d in model.disturbances]
        substitute(m, inputs_def
                   + [(p.component(n)[t], p.component(n)[t0], None) for n in held_d for t in later]
                   + [(ss.component(n)[POINT], p.component(n)[t0], None) for n in held_d]
                   + [(ss.component(q.name), p.component(q.name), None) for q in model.parameters])
        return m

    def _held(self) -> list:
        """Every Var whose value the loop sets before a solve."""
        m, p, t0 = self.m, self.m.proc, self.m.time.first()
        out = [p.component(s)[t0] for s in self.states]
        out += [p.component(i)[t0] for i in self.names]
        out += [m.u_prev[i] for i in self.names] + [m.u_now[i] for i in self.names]
        out += list(m.u_past.values()) + list(m.r.values())
        out += [p.component(d.name)[t0] for d in self.model.disturbances]
        out += [p.component(q.name) for q in self.model.parameters]
        return out + self.link.held_vars(m)

    def _index(self) -> None:
        m, p, kept, t0 = self.m, self.m.proc, self.kept, self.m.time.first()

        def ix(variables):
            """(positions, mask): the positions of those of ``variables`` in the NLP."""
            variables = list(variables)
            mask = np.array([v in self._used for v in variables], dtype=bool)
            return kept.primal_indices([v for v, k in zip(variables, mask) if k]), mask
        self._idx = {
            "states": ix([p.component(s)[t0] for s in self.states]),
            "input0": ix([p.component(i)[t0] for i in self.names]),
            "u_prev": ix([m.u_prev[i] for i in self.names]),
            "u_now": ix([m.u_now[i] for i in self.names]),
            "r": ix([m.r[c.name] for c in self.model.controlled]),
            "dist": ix([p.component(d.name)[t0] for d in self.model.disturbances]),
            "par": ix([p.component(q.name) for q in self.model.parameters]),
        }
        self._u = np.array([kept.primal_indices([m.u[i, k] for i in self.names])
                            for k in m.moves])
        self._u_s = kept.primal_indices([m.ss.component(i)[POINT] for i in self.names])
        self._past = {i: ix([m.u_past[i, j] for j in range(1, self.model.input(i).delay + 1)])
                      for i in self.names}
        self.link.index(kept, m)
        self._shift = time_shift_map(kept, m.time, time_indexed_vars(m.proc, m.time),
                                     dt=self.ts)

    # ------------------------------------------------------------------ solve
    def initialise(self, positions: dict, disturbances: dict, parameters: dict) -> None:
        """Put the horizon at the steady state of the current positions."""
        ss = solve_steady(self.model, inputs=positions, disturbances=disturbances,
                          parameters=parameters)
        m = self.m
        for name, v in ss.items():
            comp = m.proc.component(name)
            if comp is not None and comp.ctype is pyo.Var:
                for t in m.time:
                    if not comp[t].fixed:
                        comp[t].set_value(v)
            comp = m.ss.component(name)
            if comp is not None and comp.ctype is pyo.Var and not comp[POINT].fixed:
                comp[POINT].set_value(v)
        for i in self.names:
            for k in m.moves:
                m.u[i, k].set_value(positions[i])
        self.link.initialise(m, positions)
        self._initialised = True

    def solve(self, state: dict, history: dict, u_prev: dict, disturbances: dict,
              parameters: dict, setpoints: dict) -> ProcessNMPCResult:
        """One execution.

        Parameters
        ----------
        state : the differential states now (the MHE's estimate), by name.
        history : input -> past positions, newest first: ``history[i][0]`` is the
            position now, p(-1), then p(-2) ...; at least delay + 1 values.
        u_prev : the last decision u(0) per input.
        disturbances : every disturbance's value (measured, or the MHE's estimate).
        parameters : every parameter's value (the MHE's estimates, or the model's).
        setpoints : controlled output -> set point.

        Returns
        -------
        ProcessNMPCResult; after a failed solve ``success`` is False and ``u`` is
        the next move of the previous plan (or the last move held).
        """
        positions = {i: float(history[i][0]) for i in self.names}
        if not self._initialised:
            self.initialise(positions, disturbances, parameters)
            x = self.kept.read_primals()
        else:
            x = self.kept.read_primals()[self._shift]
            self._warm_start(x, positions)
        def put(group, values):
            pos, mask = self._idx[group] if isinstance(group, str) else group
            x[pos] = np.asarray(values, dtype=float)[mask]
        put("states", [state[s] for s in self.states])
        put("input0", [history[i][self.model.input(i).delay] for i in self.names])
        put("u_prev", [u_prev[i] for i in self.names])
        put("u_now", [positions[i] for i in self.names])
        for i in self.names:
            n = self.model.input(i).delay
            if n:
                put(self._past[i], history[i][:n])
        put("r", [setpoints[c.name] for c in self.model.controlled])
        put("dist", [disturbances[d.name] for d in self.model.disturbances])
        put("par", [parameters[q.name] for q in self.model.parameters])
        self.link.load(x, positions, u_prev)
        stats = self.kept.solve(x)
        if not stats.success:
            self.kept.forget_duals()
        return self._result(stats, u_prev, self.link.send)

    def _result(self, stats: SolveStats, u_prev: dict, send) -> ProcessNMPCResult:
        """The solved plan's first move, or after a failure the previous plan's next move
        (or the last move held); ``send`` turns the decision into the command."""
        m = self.m
        if stats.success:
            plan = np.array([[m.u[i, k].value for i in self.names] for k in m.moves])
            self._last_plan = plan
            decision = {i: float(plan[0, j]) for j, i in enumerate(self.names)}
            return ProcessNMPCResult(
                u=send(decision), decision=decision, plan=plan, stats=stats,
                success=True, u_s={i: float(m.ss.component(i)[POINT].value) for i in self.names},
                y_s={c.name: float(pyo.value(m.ss.component(c.name)[POINT]))
                     for c in self.model.controlled})
        if self._last_plan is not None and len(self._last_plan) > 1:
            self._last_plan = np.vstack([self._last_plan[1:], self._last_plan[-1:]])
            move = self._last_plan[0]
        else:
            move = np.array([u_prev[i] for i in self.names])
        decision = {i: float(move[j]) for j, i in enumerate(self.names)}
        nan = float("nan")
        return ProcessNMPCResult(u=send(decision), decision=decision,
                                 plan=self._last_plan, stats=stats, success=False,
                                 u_s={i: nan for i in self.names},
                                 y_s={c.name: nan for c in self.model.controlled})

    def _warm_start(self, x: np.ndarray, positions: dict) -> None:
        """Shift the planned moves by one; the warm start (26) on the sticky inputs' first."""
        plan = x[self._u]
        u_s = x[self._u_s]
        shifted = np.vstack([plan[1:], u_s[None, :]])
        step = self.cfg.warm_start_a * self.model.f_s
        for j, i in enumerate(self.names):
            r = self.model.input(i)
            if r.sticky and step > 0:
                u0 = positions[i]
                shifted[0, j] = u0 + step if u0 >= u_s[j] else u0 - step
            shifted[:, j] = np.clip(shifted[:, j], r.lb, r.ub)
        x[self._u] = shifted

