"""The plant of an identified loop: its process simulated exactly, a sticky valve, noise, a load.

Per sample k of ts seconds (zero-order hold, exact for the block of
:mod:`mdfpyomo.process.loop_model`), with the command c(k) sent at t_k::

    x(k)    = model (1) of c(k) clipped to [0, 100] from x(k-1), band f_s   (a perfect valve: c(k))
    FOPDT:        PV(k+1) = a PV(k) + (1 - a) (K (x(k-d) + l(k)) + c0),  a = exp(-ts / T)
    integrating:  PV(k+1) = PV(k) + ts K (x(k-d) + l(k) - u_bal)
    r(k+1)  = r(k) + sigma_l w(k)                                        (w ~ N(0, 1))
    l(k+1)  = b l(k) + (1 - b) r(k) + the scenario's load steps,  b = exp(-ts / T_l)
    PV_meas(k) = PV(k) + sigma_v v(k)                                   (v ~ N(0, 1))

The load is slow: the identified random walk r of the residual, seen
through a first-order lag of T_l = 2 (T + theta) (an integrator: 20
theta), at least 5 ts, so that it drifts as the log's load did without
the sample-to-sample part that the residual's estimate of it also holds.
The plant uses the valve law of the package (:func:`mdfpyomo.stiction.law.stick_slip`,
the same as the dryer's flaps) and nothing of the controller's Pyomo model.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mdfpyomo.process.loop_model import LoopModel
from mdfpyomo.stiction.law import clip, stick_slip


@dataclass(frozen=True)
class LoopPlantConfig:
    """Options of the loop plant.

    Attributes
    ----------
    sticky : the valve sticks (model (1) with the band ``f_s``) or is perfect.
    f_s : the plant's band, % (None: the model's identified one).
    noise : add the measurement noise.
    load_sigma : random-walk deviation of the load per sample, % (None: the model's).
    load_steps : (time s, size %) steps of the load.
    seed : seed of the noise and the load.
    """

    sticky: bool = True
    f_s: float | None = None
    noise: bool = True
    load_sigma: float | None = None
    load_steps: tuple = ()
    seed: int = 0


class LoopPlant:
    """The loop's plant (module docstring), at rest at valve ``valve0`` %.

    Parameters
    ----------
    lm : the identified loop.
    cfg : options.
    valve0 : the valve's position at rest, %.
    """

    def __init__(self, lm: LoopModel, cfg: LoopPlantConfig, valve0: float):
        self.lm, self.cfg = lm, cfg
        self.ts = lm.sample_time
        self.f_s = (lm.f_s if cfg.f_s is None else cfg.f_s) if cfg.sticky else 0.0
        self.sigma_l = lm.load_sigma if cfg.load_sigma is None else cfg.load_sigma
        self.rng = np.random.default_rng(cfg.seed)
        self.position = clip(valve0, 0.0, 100.0)
        self._past = [self.position] * (lm.delay + 1)  # x(k-d) .. x(k), oldest first
        self.load = 0.0
        self._walk = 0.0
        theta = lm.delay * lm.sample_time
        T_l = max(2.0 * (lm.T + theta) if lm.kind == "fopdt" else 20.0 * theta,
                  5.0 * lm.sample_time)
        self._b = math.exp(-lm.sample_time / T_l)
        self.time = 0.0
        # an integrator rests only at valve0 = u_bal; it starts at its set point
        self.pv = lm.steady_pv(self.position) if lm.kind == "fopdt" else lm.setpoint
        self._steps = sorted(cfg.load_steps)

    def measure(self) -> dict:
        """The measured PV now (with noise) and the true one."""
        v = self.rng.normal() * self.lm.noise if self.cfg.noise else 0.0
        return {"PV": self.pv + v}

    def true_outputs(self) -> dict:
        """The true PV now."""
        return {"PV": self.pv}

    def step(self, commands: dict) -> dict:
        """Apply command ``commands['valve']`` (%) and advance one sample; returns the position."""
        lm = self.lm
        c = clip(commands["valve"], 0.0, 100.0)
        self.position = stick_slip(c, self.position, self.f_s) if self.f_s > 0 else c
        self._past = self._past[1:] + [self.position]
        x = self._past[0]
        if lm.kind == "fopdt":
            a = math.exp(-self.ts / lm.T)
            self.pv = a * self.pv + (1 - a) * (lm.K * (x + self.load) + lm.c0)
        else:
            self.pv = self.pv + self.ts * lm.K * (x + self.load - lm.u_bal)
        self.time += self.ts
        self.load = self._b * self.load + (1.0 - self._b) * self._walk
        self._walk += self.sigma_l * self.rng.normal()
        for t, size in self._steps:
            if self.time - self.ts < t <= self.time:
                self._walk += size
                self.load += size
        return {"valve": self.position}
