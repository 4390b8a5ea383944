"""Open-loop simulation of the grey-box model: the collocated dryer block
solved as a square system over the whole inputs table.

The inputs table (:mod:`mdfpyomo.excitation`) gives the flap commands; with
the model as plant the flaps are perfect, so the positions equal the
commands.  The result is a plant log (:mod:`mdfpyomo.logs`) with the extra
columns ``X0_true`` and ``X_true`` (moisture before the cyclone, %).
"""

from __future__ import annotations

import time as _time

import numpy as np
import pandas as pd
import pyomo.environ as pyo

from mdfpyomo import solver
from mdfpyomo.logs import add_measurement_noise
from mdfpyomo.model.discretization import discretize, make_horizon, sample_points, set_piecewise
from mdfpyomo.model.dryer import DryerConfig, build_dryer
from mdfpyomo.model.initialization import initialize_from_steady_state
from mdfpyomo.parameters import Parameters

#: Inputs-table column feeding each dryer input/disturbance Var.
INPUT_MAP = {"a_c": "a_c_cmd", "a_f": "a_f_cmd", "q_f": "q_f", "T_amb": "T_amb",
             "W_amb": "W_amb", "T_hot": "T_hot", "X0": "X0"}


def build_simulation(n_samples: int, params: Parameters, cfg: DryerConfig = DryerConfig()):
    """A ConcreteModel ``m`` with ``m.time`` over ``n_samples`` and the collocated ``m.dryer``."""
    m = pyo.ConcreteModel()
    make_horizon(m, n_samples)
    m.dryer = pyo.Block()
    build_dryer(m.dryer, m.time, params.dryer, cfg)
    discretize(m, m.time)
    m.obj = pyo.Objective(expr=0.0)
    return m


def simulate_model(inputs: pd.DataFrame, params: Parameters, cfg: DryerConfig = DryerConfig(),
                   noise: bool = False, seed: int = 0, timings: dict | None = None) -> pd.DataFrame:
    """Simulate the grey-box model over an inputs table.

    Parameters
    ----------
    inputs : inputs table (one row per 5 s sample).
    params : parameter set (``with_overrides`` for ``--set``).
    cfg : dryer options.
    noise : add seeded measurement noise to T_in, T_out, F_in, X_f.
    seed : noise seed.
    timings : if given, filled with ``build_s``, ``init_s``, ``solve_s``.

    Returns
    -------
    A plant-log DataFrame; the model starts at the steady state of the first
    row's inputs.
    """
    n = len(inputs)
    t_start = _time.perf_counter()
    m = build_simulation(max(n - 1, 1), params, cfg)
    b = m.dryer
    for var_name, col in INPUT_MAP.items():
        set_piecewise(getattr(b, var_name), inputs[col].to_numpy(), m.time)
    t_built = _time.perf_counter()
    initialize_from_steady_state(b, params, cfg)
    t_init = _time.perf_counter()
    solver.solve(m)
    t_solved = _time.perf_counter()
    if timings is not None:
        timings.update(build_s=t_built - t_start, init_s=t_init - t_built,
                       solve_s=t_solved - t_init)
    points = sample_points(m.time)[:n]
    out = pd.DataFrame({
        "time_s": inputs["time_s"].to_numpy()[:len(points)],
        "a_c_cmd": inputs["a_c_cmd"].to_numpy()[:len(points)],
        "a_f_cmd": inputs["a_f_cmd"].to_numpy()[:len(points)],
    })
    out["a_c_pos"] = out["a_c_cmd"]
    out["a_f_pos"] = out["a_f_cmd"]
    for col in ("q_f", "T_amb", "W_amb", "T_hot"):
        out[col] = inputs[col].to_numpy()[:len(points)]
    for name in ("T_in", "T_out", "F_in", "X_f"):
        out[name] = np.array([pyo.value(getattr(b, name)[t]) for t in points])
    if noise:
        out = add_measurement_noise(out, seed)
    out["X0_true"] = inputs["X0"].to_numpy()[:len(points)]
    out["X_true"] = np.array([pyo.value(b.X[t]) for t in points])
    return out
