"""The plant a server steps: the PDE plant or the grey-box model, with a scenario.

One :meth:`ServedPlant.step` is one sample [t_k, t_k + 5 s) with the flap
commands in effect and the scenario's disturbances of row k (held at the
last row after the scenario's end), exactly as :func:`mdfpyomo.loop.runner.run_loop`
steps its plant; it returns the reading at t_{k+1} in the log's names
(outputs at t_{k+1}, positions and measured disturbances over the sample),
plus the noise-free ``X_f_true`` and the set point ``X_fR`` of row k+1.
The plant starts at rest at the scenario's first set point
(:func:`mdfpyomo.loop.runner.rest_start`), like the in-process loop, and
stays on the scenario's first row until :meth:`ServedPlant.start_scenario`
(the server calls it at the controller's first heartbeat, so that a
test's steps come at the same time after the controller's start as in
``mdfpyomo loop``).

``model``: the controller's grey-box model (:class:`mdfpyomo.loop.model_plant.ModelPlant`)
behind the same actuator model; its parameters are a model parameter file.
"""

from __future__ import annotations

from mdfpyomo.control.nmpc_config import NMPCConfig
from mdfpyomo.loop.runner import plant_disturbances, rest_start
from mdfpyomo.model.dryer import DISTURBANCES as MODEL_DISTURBANCES
from mdfpyomo.parameters import load_parameters
from mdfpyomo.plant.actuators import make_actuator
from mdfpyomo.plant.disturbances import NOISY, scenario_table
from mdfpyomo.plant.parameters import load_plant_parameters
from mdfpyomo.plant.simulator import Plant

PLANTS = ("pde", "model")


class ServedPlant:
    """A plant and its scenario, stepped a sample at a time.

    Parameters
    ----------
    kind : ``pde`` (mdfpyomo.plant) or ``model`` (the grey-box model).
    scenario : ``steps``, ``noise`` or ``noise-paper``.
    seed : the scenario's seed (as ``mdfpyomo loop --seed``).
    actuator : ``sticky`` (model (1)) or ``perfect`` flaps.
    params : model parameter file of ``model`` (default nominal.toml).
    start_flaps : (a_c, a_f) to start at rest at, %, instead of the resting
        point of the first set point (whose search takes 10-60 s).
    resume : ``(k0, row0)``: start as plant sample k0 with the scenario at
        row ``row0`` (None: not started), at rest at ``start_flaps`` under
        that row's disturbances (a server restarted on its record).
    """

    def __init__(self, kind: str = "pde", scenario: str = "steps", seed: int = 0,
                 actuator: str = "sticky", params=None, start_flaps=None, resume=None):
        if kind not in PLANTS:
            raise ValueError(f"unknown plant {kind!r}; use {', '.join(PLANTS)}")
        pp = load_plant_parameters()
        op = load_parameters().operating
        self.kind = kind
        self.sc = scenario_table(scenario, op, pp, seed=seed)
        # the PDE plant finds the resting flaps for both kinds: the model
        # plant then starts at its own steady state at the same flaps
        self.pde = Plant(pp, actuator=actuator, noise=scenario in NOISY, seed=seed, op=op)
        self.k = 0
        self.offset = None  # the scenario waits (row 0) until start_scenario
        if resume is not None:
            self.k, row0 = resume
            self.offset = None if row0 is None else self.k - row0
        if start_flaps is None:
            a_c0, a_f0, d0 = rest_start(self.pde, self.sc, NMPCConfig())
        else:
            (a_c0, a_f0), d0 = start_flaps, plant_disturbances(self._row(self.k))
        self.u0 = {"a_c": a_c0, "a_f": a_f0}
        if kind == "pde":
            self.reading = dict(self.pde.initialise(a_c0, a_f0, d0))
            self.reading["X_f_true"] = self.pde.true_values()["X_f"]
        else:
            import pyomo.environ as pyo

            from mdfpyomo.loop.model_plant import ModelPlant

            self.act = {i: make_actuator(actuator, pp.actuators) for i in ("a_c", "a_f")}
            pos = {i: self.act[i].reset(self.u0[i]) for i in ("a_c", "a_f")}
            d = self._model_inputs(d0)
            self.model = ModelPlant(load_parameters(params), {**pos, **d})
            b, t0 = self.model.m.dryer, self.model.times[0]
            y = {n: float(pyo.value(getattr(b, n)[t0])) for n in ("X_f", "T_in", "T_out", "F_in")}
            self.reading = {"a_c_pos": pos["a_c"], "a_f_pos": pos["a_f"],
                            **{n: d[n] for n in ("q_f", "T_amb", "W_amb", "T_hot")},
                            **y, "X_f_true": y["X_f"]}
        self.reading["X_fR"] = self.set_point(self.k)

    def _row(self, k: int):
        return self.sc.iloc[min(self.scenario_index(k), len(self.sc) - 1)]

    def scenario_index(self, k: int) -> int:
        """The scenario row of plant sample k: 0 until :meth:`start_scenario`, then k - offset."""
        return 0 if self.offset is None else max(0, k - self.offset)

    def start_scenario(self) -> None:
        """Let the scenario run from the current sample on (row 0 is the sample now stepped)."""
        if self.offset is None:
            self.offset = self.k

    def set_point(self, k: int) -> float:
        """X_fR of sample k, %."""
        return float(self._row(k)["X_fR"])

    @staticmethod
    def _model_inputs(d: dict) -> dict:
        return {n: d[n] for n in MODEL_DISTURBANCES}

    def step(self, a_c_cmd: float, a_f_cmd: float) -> dict:
        """Run sample k with these commands (%); returns the reading at t_{k+1}."""
        d = plant_disturbances(self._row(self.k))
        if self.kind == "pde":
            y = dict(self.pde.step(a_c_cmd, a_f_cmd, d))
            y["X_f_true"] = self.pde.true_values()["X_f"]
        else:
            pos = {"a_c": self.act["a_c"](a_c_cmd), "a_f": self.act["a_f"](a_f_cmd)}
            out = self.model.step(pos, self._model_inputs(d))
            y = {"a_c_pos": pos["a_c"], "a_f_pos": pos["a_f"],
                 **{n: d[n] for n in ("q_f", "T_amb", "W_amb", "T_hot")}, **out,
                 "X_f_true": out["X_f"]}
        self.k += 1
        y["X_fR"] = self.set_point(self.k)
        self.reading = y
        return y
