"""A simulated plant of any process model: its own block integrated one sample at a time.

For a user's model (:mod:`mdfpyomo.process.interface`) with no plant
simulator of its own: the same Pyomo.DAE block, collocated over one sample
(Radau, 3 points), is kept as a square NLP (:class:`~mdfpyomo.kept_nlp.KeptNLP`)
and solved every sample with the states carried over, at the plant's own
parameter values (which may differ from the controller's).  Per sample::

    p_i(k)   = model (1) of the command from p_i(k-1) with band f_s   (sticky inputs; else the command)
    x(k+1)   = the block integrated over [t_k, t_k + ts] with inputs p(k - d_i), disturbances d(k)
    y_meas   = y(t_k) + sigma_y v,  v ~ N(0, 1)

and the disturbances follow their scheduled steps.  The structural
mismatch a real plant has is not here: this plant tests the control, not
the model (the dryer's independent PDE plant, :mod:`mdfpyomo.plant`, does
that for the dryer).
"""

from __future__ import annotations

import numpy as np
import pyomo.environ as pyo

from mdfpyomo.kept_nlp import KeptNLP
from mdfpyomo.model.discretization import discretize, make_horizon
from mdfpyomo.model.elimination import used_vars
from mdfpyomo.process.interface import ProcessModel, differential_states
from mdfpyomo.process.steady_state import solve_steady
from mdfpyomo.stiction.law import clip, stick_slip


class SimulatedPlant:
    """``model``'s block as a plant (module docstring), at rest at ``positions``.

    Parameters
    ----------
    model : the process.
    positions : the actuators' positions at rest, by input name.
    parameters : the plant's parameter values (default the model's).
    disturbances : the disturbances' values at the start (default nominal).
    sticky : the sticky inputs' actuators stick (else they are perfect).
    f_s : the plant's band (default the model's).
    noise : add measurement noise.
    steps : (time s, disturbance name, new value) steps.
    seed : of the noise.
    """

    def __init__(self, model: ProcessModel, positions: dict, parameters: dict | None = None,
                 disturbances: dict | None = None, sticky: bool = True,
                 f_s: float | None = None, noise: bool = True, steps=(), seed: int = 0):
        self.model = model
        self.ts = model.sample_time
        self.params = {**model.parameter_values(), **(parameters or {})}
        self.dist = {**model.nominal_disturbances(), **(disturbances or {})}
        self.f_s = (model.f_s if f_s is None else f_s) if sticky else 0.0
        self.noise = noise
        self.rng = np.random.default_rng(seed)
        self.steps = sorted(steps)
        self.time = 0.0
        self.positions = {i: float(positions[i]) for i in model.input_names}
        self._past = {i: [self.positions[i]] * (model.input(i).delay + 1)
                      for i in model.input_names}
        m = pyo.ConcreteModel(name=f"plant-{model.name}")
        make_horizon(m, 1, sample_time=self.ts)
        m.proc = pyo.Block()
        model.build_block(m.proc, m.time)
        discretize(m, m.time, sample_time=self.ts, ncp=3)
        for name, v in self.params.items():
            m.proc.component(name).fix(v)
        m.obj = pyo.Objective(expr=0.0)
        self.m = m
        t0 = m.time.first()
        self.states = [v.local_name for v in differential_states(m.proc, m.time)]
        held = [m.proc.component(s)[t0] for s in self.states]
        for name in model.input_names + tuple(self.dist):
            held += [m.proc.component(name)[t] for t in m.time]
        used = used_vars(m)
        self._held = [v for v in held if v in used]
        ss = solve_steady(model, inputs=self.positions, disturbances=self.dist,
                          parameters=self.params)
        self.x = {s: ss[s] for s in self.states}
        self._set(ss)
        self.kept = KeptNLP(m, self._held, options={"tol": 1e-10, "print_level": 0, "sb": "yes",
                                                    "max_iter": 200})
        self.y = {o.name: ss[o.name] for o in model.measured}
        self.y.update({c.name: ss[c.name] for c in model.controlled})

    def _set(self, values: dict) -> None:
        p = self.m.proc
        for name, v in values.items():
            comp = p.component(name)
            if comp is not None and comp.ctype is pyo.Var and comp.is_indexed():
                for t in self.m.time:
                    comp[t].set_value(float(v))

    def measure(self) -> dict:
        """The measured outputs now, with noise."""
        out = {}
        for o in self.model.measured:
            v = self.rng.normal() * o.noise if self.noise else 0.0
            out[o.name] = self.y[o.name] + v
        return out

    def true_outputs(self) -> dict:
        """The controlled and measured outputs now, without noise."""
        return dict(self.y)

    def true_disturbances(self) -> dict:
        """The disturbances now."""
        return dict(self.dist)

    def measured_disturbances(self) -> dict:
        """The measured disturbances of the sample that just ended."""
        return {n: self.dist[n] for n in self.model.measured_disturbances}

    def step(self, commands: dict) -> dict:
        """Apply the commands, advance one sample; returns the positions."""
        model, m, p = self.model, self.m, self.m.proc
        for i in model.input_names:
            r = model.input(i)
            c = clip(commands[i], r.lb, r.ub)
            self.positions[i] = stick_slip(c, self.positions[i], self.f_s) \
                if (r.sticky and self.f_s > 0) else c
            self._past[i] = self._past[i][1:] + [self.positions[i]]
        t0 = m.time.first()
        for s in self.states:
            p.component(s)[t0].set_value(self.x[s])
        self._set({i: self._past[i][0] for i in model.input_names})
        self._set(self.dist)
        stats = self.kept.solve()
        if not stats.success:
            raise RuntimeError(f"plant {model.name}: the sample's integration failed "
                               f"({stats.message})")
        t1 = m.time.last()
        self.x = {s: float(p.component(s)[t1].value) for s in self.states}
        names = {o.name for o in model.measured} | {c.name for c in model.controlled}
        self.y = {n: float(pyo.value(p.component(n)[t1])) for n in names}
        self.time += self.ts
        for t, name, value in self.steps:
            if self.time - self.ts < t <= self.time:
                self.dist[name] = float(value)
        return dict(self.positions)
