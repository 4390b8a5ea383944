"""The grey-box model itself as a plant: no structural mismatch.

Used where a study or a test wants the controller's own model on the other
side (to separate the effect of mismatch from that of stiction), and by the
tests of the NMPC.  One 5 s sample of the collocated dryer block is kept as
an NLP (:class:`mdfpyomo.kept_nlp.KeptNLP`) and re-solved every step
with the new inputs, the states carried over and the delay history taken
from the past samples.
"""

from __future__ import annotations

import numpy as np
import pyomo.environ as pyo

from mdfpyomo.kept_nlp import KeptNLP
from mdfpyomo.model.dryer import DISTURBANCES
from mdfpyomo.model.history import TimedValues
from mdfpyomo.model.initialization import initialize_from_steady_state
from mdfpyomo.model.simulate import build_simulation
from mdfpyomo.model.steady_state import set_operating_point
from mdfpyomo.parameters import Parameters


class ModelPlant:
    """Grey-box model stepped 5 s at a time.

    Parameters
    ----------
    params : the plant's parameter set (may differ from the controller's).
    inputs : initial flap positions and disturbances (names of the dryer
        block: a_c, a_f, q_f, T_amb, W_amb, T_hot, X0); the plant starts at
        their steady state.
    """

    def __init__(self, params: Parameters, inputs: dict):
        self.m = build_simulation(1, params)
        b = self.m.dryer
        set_operating_point(b, inputs)
        ss = initialize_from_steady_state(b, params)
        self.times = list(self.m.time)
        t0 = self.times[0]
        # X at absolute times, for the delay: the past was at steady state
        self._X = TimedValues(ss["X"])
        self.time = 0.0
        params_vars = [b.T_t[t0], b.X_f[t0]] + [b.X_hist[t] for t in self.times]
        for name in ("a_c", "a_f") + DISTURBANCES:
            params_vars += [getattr(b, name)[t] for t in self.times]
        self.kept = KeptNLP(self.m, params_vars, options={"tol": 1e-10, "print_level": 0, "sb": "yes"})
        self.inputs = dict(inputs)

    def step(self, positions: dict, disturbances: dict) -> dict:
        """Advance 5 s with the given flap positions and disturbances.

        Returns
        -------
        The measurements at the end of the sample: X_f, T_in, T_out, F_in.
        """
        b = self.m.dryer
        self.inputs.update(positions)
        self.inputs.update(disturbances)
        for name, v in self.inputs.items():
            var = getattr(b, name)
            for t in self.times:
                var[t].set_value(v)
        for t in self.times:
            b.X_hist[t].set_value(self._X.get(self.time + t - b.t_d))
        stats = self.kept.solve()
        if not stats.success:
            raise RuntimeError(f"model plant failed to simulate a step: {stats.message}")
        t0, t1 = self.times[0], self.times[-1]
        for t in self.times[1:]:
            self._X.set(self.time + t, b.X[t].value)
        self._X.forget_before(self.time - 60.0)
        self.time += 5.0
        b.T_t[t0].set_value(b.T_t[t1].value)
        b.X_f[t0].set_value(b.X_f[t1].value)
        return {n: float(pyo.value(getattr(b, n)[t1])) for n in ("X_f", "T_in", "T_out", "F_in")}

    def true_values(self) -> dict:
        """Internal values at the current time (T_t, X, X0 ...)."""
        b, t = self.m.dryer, self.times[0]
        return {"T_t": b.T_t[t].value, "X_f": b.X_f[t].value, "X": b.X[self.times[-1]].value,
                "X0": self.inputs["X0"]}

    def X_history(self, offsets: np.ndarray) -> np.ndarray:
        """X (%) at the given seconds before now (for a controller with perfect knowledge)."""
        return np.array([self._X.get(self.time - o) for o in offsets])
