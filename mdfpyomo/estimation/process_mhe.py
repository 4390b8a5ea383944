"""Moving-horizon estimation for any process that describes itself.

Over the window [t_k - ts N, t_k] (sample points j = 0..N), with the logged
positions (shifted by each input's dead time) and measured disturbances as
fixed inputs::

    min  sum_j sum_y w_yj ((y_j^meas - y(t_j)) / sigma_y)^2
       + sum_x ((x(t_0) - x^prior) / sigma_x)^2
       + sum_d [((d_0 - d^prior) / sigma_d0)^2 + sum_{j>=1} ((d_j - d_{j-1}) / sigma_dd)^2]
       + sum_p ((p - p^prior) / sigma_p)^2
    s.t. the process block (the user's builder) over the window

- y: the model's measured outputs, sigma_y their noise; w_yj is 1, or 0
  for a missing or non-finite measurement (left out, the window goes on).
- x: the differential states; sigma_x from :class:`ProcessMHEConfig`
  (default: twice the noise of a measured output of the same name, else
  10 % of the state's steady value, at least 1e-3).
- d: the estimated (unmeasured) disturbances, piecewise constant per
  sample, a random walk (``Disturbance.sigma_step``, ``sigma_prior``): the
  disturbance model of offset-free MPC, which carries what the model
  cannot explain.
- p: the parameters marked ``estimate``, constant over the window and tied
  to the previous estimate with their ``sigma`` (the fit's standard error).
- The arrival cost's priors are the previous execution's estimates at the
  new window start.

One :class:`~mdfpyomo.kept_nlp.KeptNLP`, as for the NMPC: measurements,
weights, priors, inputs and measured disturbances are held numbers.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pyomo.environ as pyo

from mdfpyomo.kept_nlp import KeptNLP, SolveStats, time_indexed_vars, time_shift_map
from mdfpyomo.model.discretization import (discretize, make_horizon, piecewise_constant_eqns,
                                           sample_index, sample_points)
from mdfpyomo.model.elimination import used_vars
from mdfpyomo.process.interface import ProcessModel, differential_states
from mdfpyomo.process.steady_state import solve_steady


@dataclass(frozen=True)
class ProcessMHEConfig:
    """Window and options of the MHE.

    Attributes
    ----------
    N : window length, samples.
    sigma_states : state name -> arrival-cost deviation (module docstring for the default).
    max_cpu_time : Ipopt's limit per execution, s.
    ipopt : Ipopt options.
    """

    N: int = 20
    sigma_states: tuple = ()
    max_cpu_time: float = 4.0
    ipopt: dict = field(default_factory=lambda: {
        "tol": 1e-7, "acceptable_tol": 1e-5, "max_iter": 200, "print_level": 0, "sb": "yes",
        "mu_strategy": "adaptive"})


@dataclass(frozen=True)
class ProcessMHEResult:
    """One execution: the estimates at the window end."""

    state: dict         # differential states
    disturbances: dict  # every disturbance (measured ones as given)
    parameters: dict    # every parameter (the estimated ones updated)
    outputs: dict       # the measured outputs as estimated
    stats: SolveStats
    success: bool


class ProcessMHE:
    """The MHE (module docstring) of ``model`` on one kept NLP.

    Parameters
    ----------
    model : the process.
    cfg : window and options.
    """

    def __init__(self, model: ProcessModel, cfg: ProcessMHEConfig = ProcessMHEConfig()):
        self.model = model
        self.cfg = cfg
        self.ts = model.sample_time
        self.m = self._build()
        m, p = self.m, self.m.proc
        held = [m.y_meas[o, j] for o in self.outputs for j in m.samples]
        held += [m.y_weight[o, j] for o in self.outputs for j in m.samples]
        held += list(m.prior.values())
        for name in model.input_names + model.measured_disturbances:
            held += [p.component(name)[t] for t in m.time]
        used = used_vars(m)
        self._held = [v for v in held if v in used]
        self.kept = KeptNLP(m, self._held, options={**cfg.ipopt,
                                                    "max_cpu_time": cfg.max_cpu_time})
        self._used = used
        self._shift = time_shift_map(self.kept, m.time, time_indexed_vars(p, m.time), dt=self.ts)
        self._sample_of = np.array([sample_index(m.time, t, self.ts) for t in m.time])
        # the held numbers' positions, once: each update only writes them
        p, pts = m.proc, list(m.time)
        self._at = {("meas", o): self._ix([m.y_meas[o, j] for j in m.samples])
                    for o in self.outputs}
        self._at.update({("weight", o): self._ix([m.y_weight[o, j] for j in m.samples])
                         for o in self.outputs})
        self._at.update({("series", n): self._ix([p.component(n)[t] for t in pts])
                         for n in model.input_names + model.measured_disturbances})
        self._at.update({("prior", n): self._ix([m.prior[n]]) for n in self.prior_names})
        self._started = False

    def _ix(self, variables):
        variables = list(variables)
        mask = np.array([v in self._used for v in variables], dtype=bool)
        return self.kept.primal_indices([v for v, k in zip(variables, mask) if k]), mask

    def _build(self):
        model, cfg = self.model, self.cfg
        m = pyo.ConcreteModel(name=f"mhe-{model.name}")
        make_horizon(m, cfg.N, sample_time=self.ts)
        m.proc = pyo.Block()
        model.build_block(m.proc, m.time)
        discretize(m, m.time, sample_time=self.ts)
        p, t0 = m.proc, m.time.first()
        self.states = [v.local_name for v in differential_states(p, m.time)]
        self.outputs = tuple(o.name for o in model.measured)
        self._pts = sample_points(m.time, self.ts)
        m.samples = pyo.RangeSet(0, cfg.N)
        m.y_meas = pyo.Var(self.outputs, m.samples, initialize=0.0, doc="measurements")
        m.y_weight = pyo.Var(self.outputs, m.samples, initialize=1.0,
                             doc="1, or 0 for a measurement left out")
        est_d, est_p = model.estimated_disturbances, model.estimated_parameters
        self.prior_names = tuple(self.states) + est_d + est_p
        m.prior = pyo.Var(self.prior_names, initialize=0.0, doc="arrival-cost priors")
        for name in est_d:
            var = p.component(name)
            for t in m.time:
                var[t].unfix()
            piecewise_constant_eqns(m, var, m.time, f"{name}_piecewise_eqn", self.ts)
        for name in est_p:
            q = next(x for x in model.parameters if x.name == name)
            v = p.component(name)
            v.unfix()
            v.setlb(q.lb)
            v.setub(q.ub)
        sig_y = {o.name: o.noise for o in model.measured}
        m.cost_meas = pyo.Expression(expr=sum(
            m.y_weight[o, j] * ((m.y_meas[o, j] - p.component(o)[self._pts[j]]) / sig_y[o]) ** 2
            for o in self.outputs for j in m.samples))
        self._sig_x = self._state_sigmas()
        ends = [self._pts[j] for j in range(1, cfg.N + 1)]  # d of sample j-1 holds up to t_j
        self._ends = ends
        dist = {d.name: d for d in model.disturbances}
        par = {q.name: q for q in model.parameters}
        m.cost_arrival = pyo.Expression(expr=sum(
            ((p.component(s)[t0] - m.prior[s]) / self._sig_x[s]) ** 2 for s in self.states)
            + sum(((p.component(n)[ends[0]] - m.prior[n]) / dist[n].sigma_prior) ** 2
                  for n in est_d)
            + sum(((p.component(n) - m.prior[n]) / max(par[n].sigma, 1e-9)) ** 2 for n in est_p))
        m.cost_walk = pyo.Expression(expr=sum(
            ((p.component(n)[ends[j]] - p.component(n)[ends[j - 1]]) / dist[n].sigma_step) ** 2
            for n in est_d for j in range(1, len(ends))))
        m.obj = pyo.Objective(expr=m.cost_meas + m.cost_arrival + m.cost_walk)
        return m

    def _state_sigmas(self) -> dict:
        given = dict(self.cfg.sigma_states)
        noise = {o.name: o.noise for o in self.model.measured}
        rest = [s for s in self.states if s not in given and s not in noise]
        ss = solve_steady(self.model) if rest else {}
        return {s: given.get(s, 2.0 * noise[s] if s in noise
                             else max(0.1 * abs(ss.get(s, 1.0)), 1e-3)) for s in self.states}

    # ------------------------------------------------------------------
    def start(self, measurement: dict, positions: dict, disturbances: dict | None = None) -> None:
        """Fill the window as if the plant had rested at ``positions`` before the first sample."""
        model, m, N = self.model, self.m, self.cfg.N
        dist = {**model.nominal_disturbances(), **(disturbances or {})}
        ss = solve_steady(model, inputs=positions, disturbances=dist,
                          parameters=model.parameter_values())
        for name, v in ss.items():
            comp = m.proc.component(name)
            if comp is not None and comp.ctype is pyo.Var:
                for t in m.time:
                    comp[t].set_value(v)
        self._meas = np.tile([self._finite(measurement.get(o), ss.get(o, 0.0))
                              for o in self.outputs], (N + 1, 1))
        self._weights = np.ones((N + 1, len(self.outputs)))
        self._positions = [dict(positions)] * (N + 1 + model.max_delay)
        self._measured_d = [{n: dist[n] for n in model.measured_disturbances}] * (N + 1)
        self._priors = {**{s: ss[s] for s in self.states},
                        **{n: dist[n] for n in model.estimated_disturbances},
                        **{n: model.parameter_values()[n] for n in model.estimated_parameters}}
        self._estimates = {"dist": dist, "par": model.parameter_values()}
        self._started = True

    @staticmethod
    def _finite(v, default: float) -> float:
        return float(v) if v is not None and np.isfinite(v) else float(default)

    def update(self, measurement: dict, positions_last: dict,
               disturbances_last: dict | None = None) -> ProcessMHEResult:
        """One execution with the newest measurement.

        Parameters
        ----------
        measurement : measured output -> value now (None or NaN: left out).
        positions_last : input -> the position that held over the sample that just ended.
        disturbances_last : measured disturbance -> its value over that sample.
        """
        if not self._started:
            raise RuntimeError("call start() first")
        model, m, N = self.model, self.m, self.cfg.N
        row = [measurement.get(o) for o in self.outputs]
        ok = [v is not None and np.isfinite(v) for v in row]
        self._meas = np.vstack([self._meas[1:], [float(v) if k else 0.0 for v, k in zip(row, ok)]])
        self._weights = np.vstack([self._weights[1:], [1.0 if k else 0.0 for k in ok]])
        self._positions = self._positions[1:] + [dict(positions_last)]
        self._measured_d = self._measured_d[1:] + [dict(disturbances_last or self._measured_d[-1])]
        x = self.kept.read_primals()[self._shift]
        for j, o in enumerate(self.outputs):
            self._put(x, ("meas", o), self._meas[:, j])
            self._put(x, ("weight", o), self._weights[:, j])
        # window sample s holds the position of sample s - d (the list's last entry
        # is the sample that just ended, the window's sample N - 1)
        L = len(self._positions)
        for name in model.input_names:
            d = model.input(name).delay
            per_sample = [self._positions[max(L - N + s - d, 0)][name] if s < N
                          else self._positions[-1][name] for s in range(N + 1)]
            self._put(x, ("series", name), np.asarray(per_sample)[self._sample_of])
        for name in model.measured_disturbances:
            per_sample = [self._measured_d[min(s, N - 1) + 1 if s < N else N][name]
                          for s in range(N + 1)]
            self._put(x, ("series", name), np.asarray(per_sample)[self._sample_of])
        for n, v in self._priors.items():
            self._put(x, ("prior", n), [v])
        stats = self.kept.solve(x)
        p, t_end = m.proc, m.time.last()
        t1 = self._pts[1]
        if stats.success:
            self._priors = {**{s: p.component(s)[t1].value for s in self.states},
                            **{n: p.component(n)[self._ends[1]].value
                               for n in model.estimated_disturbances},
                            **{n: p.component(n).value for n in model.estimated_parameters}}
            self._estimates = {
                "dist": {**self._measured_d[-1],
                         **{n: float(p.component(n)[t_end].value)
                            for n in model.estimated_disturbances}},
                "par": {**model.parameter_values(),
                        **{n: float(p.component(n).value) for n in model.estimated_parameters}}}
        else:
            self.kept.forget_duals()
        return ProcessMHEResult(
            state={s: float(p.component(s)[t_end].value) for s in self.states},
            disturbances=dict(self._estimates["dist"]), parameters=dict(self._estimates["par"]),
            outputs={o: float(pyo.value(p.component(o)[t_end])) for o in self.outputs},
            stats=stats, success=stats.success)

    def _put(self, x, key, values) -> None:
        """Write ``values`` into ``x`` at the held numbers of ``key`` that are in the NLP."""
        pos, mask = self._at[key]
        x[pos] = np.asarray(values, dtype=float)[mask]
