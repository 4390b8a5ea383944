"""Disturbance scenarios of the plant: the step test and the noise test.

Step test (docs/design.md §1, paper section IV): starting at
``t_first`` = 300 s and every ``t_every`` = 300 s, in this order::

    X_fR += 3 points, T_hot += 15 degC, q_f += 3 t/h,
    X0 += 5 points, d_f *= 1.125

each held to the end of the test (``t_end`` = 1800 s) and beyond.  With a
seed >= 1 each step time t_k moves by a seeded whole number of samples,
t_k + 5 j_k s with |5 j_k| <= ``step_jitter`` (:func:`step_times`); seed 0
is the paper's test.

Noise test: the same disturbance steps, with the set point constant at
``X_fR + noise_dX_fR`` (the step test's final set point), plus seeded
first-order random processes on T_hot, q_f, X0, d_f, T_amb, W_amb and on the
(unmeasured) moisture X before the cyclones, each an Ornstein-Uhlenbeck
process sampled every 5 s, starting at zero::

    z(k+1) = a z(k) + sd sqrt(1 - a^2) e(k),   a = exp(-dt / tc),  e ~ N(0, 1)

(d_f's process is relative: d_f = d_f,nom (1 + step) (1 + z)).

Paper's noise test (``noise-paper``): the noise test with only the random
processes the paper names (section IV: "random signals ... added to the
sensors as well as to the gasses temperature T_hot and to the fibre
humidity X before the cyclones"): T_hot and X, the others held at zero.
Its T_hot and X sequences are those of the noise test with the same seed.

The scenarios are returned as tables of *deviations* from the nominal
(:func:`scenario_deviations`, to add to any inputs table) or of absolute
values at an operating point (:func:`scenario_table`, for a closed-loop
runner).  Columns of the absolute table: ``time_s, X_fR, q_f, T_amb, W_amb,
T_hot, X0, d_f, dX`` (``dX`` the process noise on X, %).
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd

from mdfpyomo.logs import SAMPLE_TIME
from mdfpyomo.parameters import OperatingPoint
from mdfpyomo.plant.parameters import PlantParameters

#: Scenario names.
SCENARIOS = ("steps", "noise", "noise-paper")
#: The scenarios with random processes and sensor noise.
NOISY = ("noise", "noise-paper")

#: Order of the steps of the step test.
STEP_ORDER = ("X_fR", "T_hot", "q_f", "X0", "d_f")

#: Random processes of the noise test, in seed-stream order.
PROCESSES = ("T_hot", "q_f", "X0", "d_f", "T_amb", "W_amb", "X")
#: The processes of each noisy scenario.
SCENARIO_PROCESSES = {"noise": PROCESSES, "noise-paper": ("T_hot", "X")}


def ou_process(n: int, sd: float, tc: float, rng: np.random.Generator,
               dt: float = SAMPLE_TIME) -> np.ndarray:
    """First-order (Ornstein-Uhlenbeck) random sequence of ``n`` samples from zero.

    Parameters
    ----------
    n : number of samples.
    sd : stationary standard deviation.
    tc : correlation time, s.
    rng : random generator.
    dt : sample time, s.
    """
    a = math.exp(-dt / tc)
    e = rng.standard_normal(n)
    z = np.zeros(n)
    for k in range(1, n):
        z[k] = a * z[k - 1] + sd * math.sqrt(1.0 - a * a) * e[k - 1]
    return z


def step_times(name: str, p: PlantParameters, seed: int = 0) -> list[float]:
    """Times of the five steps of a scenario, in :data:`STEP_ORDER`, s.

    ``t_first + k t_every``; for the step test with ``seed`` >= 1 each one
    moved by a whole number of samples drawn uniformly from
    [-step_jitter, step_jitter] (rounded down to samples), so that seeds
    1, 2, ... are perturbed copies of the test (seed 0).  The noise test's
    steps never move: its seed drives its random processes.
    """
    s = p.scenario
    times = [s.t_first + k * s.t_every for k in range(len(STEP_ORDER))]
    if name != "steps" or int(seed) == 0:
        return times
    reach = int(math.floor(s.step_jitter / SAMPLE_TIME + 1e-9))
    # its own stream: the noise test's processes use [seed, 100 + i]
    j = np.random.default_rng([int(seed), 200]).integers(-reach, reach + 1, len(times))
    return [t + SAMPLE_TIME * float(jk) for t, jk in zip(times, j)]


def scenario_deviations(name: str, times, p: PlantParameters, seed: int = 0) -> pd.DataFrame:
    """Deviations from nominal of a scenario at the sample times ``times`` (s).

    Returns
    -------
    DataFrame with ``time_s`` and ``dX_fR`` (points), ``dT_hot`` (K), ``dq_f``
    (t/h), ``dX0`` (points), ``d_f_factor`` (multiplies d_f), ``dT_amb`` (K),
    ``dW_amb`` (kg/kg), ``dX`` (points, on X before the cyclones).

    Raises
    ------
    ValueError
        For an unknown scenario name.
    """
    if name not in SCENARIOS:
        raise ValueError(f"unknown scenario {name!r}; use {', '.join(SCENARIOS)}")
    s = p.scenario
    t = np.asarray(times, dtype=float)
    n = len(t)
    sizes = {"X_fR": s.step_X_fR, "T_hot": s.step_T_hot, "q_f": s.step_q_f,
             "X0": s.step_X0, "d_f": s.step_d_f}
    steps = {}
    for var, t_step in zip(STEP_ORDER, step_times(name, p, seed)):
        on = t >= t_step - 1e-9
        steps[var] = np.where(on, sizes[var], 0.0)
    out = pd.DataFrame({"time_s": t})
    out["dX_fR"] = steps["X_fR"] if name == "steps" else np.full(n, s.noise_dX_fR)
    out["dT_hot"] = steps["T_hot"]
    out["dq_f"] = steps["q_f"]
    out["dX0"] = steps["X0"]
    out["d_f_factor"] = 1.0 + steps["d_f"]
    out["dT_amb"] = np.zeros(n)
    out["dW_amb"] = np.zeros(n)
    out["dX"] = np.zeros(n)
    if name in NOISY:
        z = {}
        for i, var in enumerate(PROCESSES):
            rng = np.random.default_rng([int(seed), 100 + i])
            z[var] = ou_process(n, getattr(s, f"sd_{var}_proc"), getattr(s, f"tc_{var}_proc"),
                                rng)
            if var not in SCENARIO_PROCESSES[name]:
                z[var] = np.zeros(n)
        out["dT_hot"] += z["T_hot"]
        out["dq_f"] += z["q_f"]
        out["dX0"] += z["X0"]
        out["d_f_factor"] *= 1.0 + z["d_f"]
        out["dT_amb"] += z["T_amb"]
        out["dW_amb"] += z["W_amb"]
        out["dX"] += z["X"]
    return out


def scenario_table(name: str, op: OperatingPoint, p: PlantParameters, seed: int = 0,
                   duration: float | None = None) -> pd.DataFrame:
    """Absolute disturbance and set-point table of a scenario at an operating point.

    Parameters
    ----------
    name : ``"steps"``, ``"noise"`` or ``"noise-paper"``.
    op : operating point (nominal disturbances and X_fR).
    p : plant parameters (step sizes, processes, nominal d_f).
    seed : seed of the noise test's processes.
    duration : length, s (default: the test's ``t_end``).

    Returns
    -------
    DataFrame with ``time_s, X_fR, q_f, T_amb, W_amb, T_hot, X0, d_f, dX``.
    """
    duration = p.scenario.t_end if duration is None else duration
    t = np.arange(int(round(duration / SAMPLE_TIME))) * SAMPLE_TIME
    dev = scenario_deviations(name, t, p, seed)
    return pd.DataFrame({
        "time_s": t,
        "X_fR": op.X_fR + dev["dX_fR"].to_numpy(),
        "q_f": op.q_f + dev["dq_f"].to_numpy(),
        "T_amb": op.T_amb + dev["dT_amb"].to_numpy(),
        "W_amb": op.W_amb + dev["dW_amb"].to_numpy(),
        "T_hot": op.T_hot + dev["dT_hot"].to_numpy(),
        "X0": op.X0 + dev["dX0"].to_numpy(),
        "d_f": p.tube.d_f * dev["d_f_factor"].to_numpy(),
        "dX": dev["dX"].to_numpy(),
    })


def apply_scenario(inputs: pd.DataFrame, name: str, p: PlantParameters, op: OperatingPoint,
                   seed: int = 0) -> pd.DataFrame:
    """Add a scenario's deviations to an inputs table (:mod:`mdfpyomo.excitation`).

    Returns a copy with ``q_f, T_amb, W_amb, T_hot, X0`` shifted, ``d_f``
    (m; nominal if the table had none) scaled, and the columns ``dX`` and
    ``X_fR`` (the set point: ``op.X_fR`` plus the scenario's set-point
    deviation) added.
    """
    out = inputs.copy()
    dev = scenario_deviations(name, out["time_s"].to_numpy() - out["time_s"].iloc[0], p, seed)
    if "d_f" not in out.columns:
        out["d_f"] = p.tube.d_f
    for col in ("q_f", "T_amb", "W_amb", "T_hot", "X0"):
        out[col] = out[col].to_numpy() + dev[f"d{col}"].to_numpy()
    out["d_f"] = out["d_f"].to_numpy() * dev["d_f_factor"].to_numpy()
    out["dX"] = dev["dX"].to_numpy()
    out["X_fR"] = op.X_fR + dev["dX_fR"].to_numpy()
    return out
