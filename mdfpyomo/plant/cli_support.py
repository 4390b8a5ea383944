"""What the ``mdfpyomo simulate --plant pde`` command calls.

:func:`simulate_pde` loads plant.toml, applies ``--set`` overrides, runs
:func:`mdfpyomo.plant.simulator.simulate_log` and returns the log.  A bad
override raises :class:`~mdfpyomo.plant.parameters.PlantParameterError` (a
``ValueError``, one-line message naming the name or value).
:func:`add_fine_moves` adds small seeded command moves to an inputs table,
so that a log shows the flaps sticking (the +-5 % excitation of
:mod:`mdfpyomo.excitation` always clears the 0.5 % band of model (1)).
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from mdfpyomo.parameters import load_parameters
from mdfpyomo.plant.actuators import ACTUATORS
from mdfpyomo.plant.disturbances import SCENARIOS
from mdfpyomo.plant.parameters import (PlantParameterError, load_plant_parameters,
                                       with_plant_overrides)
from mdfpyomo.plant.simulator import simulate_log


def simulate_pde(inputs_df: pd.DataFrame, overrides: dict, actuator: str = "sticky",
                 scenario: str | None = None, noise: bool = False, seed: int = 0,
                 op=None, plant_params=None) -> pd.DataFrame:
    """Simulate the PDE plant over an inputs table.

    Parameters
    ----------
    inputs_df : inputs table (:mod:`mdfpyomo.excitation`), optional ``d_f`` (m).
    overrides : plant parameter NAME -> value (float or numeric string), from
        ``--set``; names are those of ``data/parameters/plant.toml``.
    actuator : ``perfect``, ``sticky`` or ``kano``.
    scenario : ``None``, ``steps`` or ``noise``.
    noise : measurement noise.
    seed : seed of the noise (and of the noise scenario).
    op : operating point (default: nominal.toml's); it only sets the
        nominal of disturbances missing from the table and X_fR.
    plant_params : plant parameter file (default: data/parameters/plant.toml).

    Raises
    ------
    PlantParameterError
        Unknown plant parameter, bad value, bad actuator or scenario name.
    """
    if actuator not in ACTUATORS:
        raise PlantParameterError(f"unknown actuator {actuator!r}; use {', '.join(ACTUATORS)}")
    if scenario is not None and scenario not in SCENARIOS:
        raise PlantParameterError(f"unknown scenario {scenario!r}; use {', '.join(SCENARIOS)}")
    params = with_plant_overrides(load_plant_parameters(plant_params), dict(overrides))
    op = op if op is not None else load_parameters().operating
    return simulate_log(inputs_df, params, actuator=actuator, noise=noise, seed=int(seed),
                        scenario=scenario, op=op)


def add_fine_moves(inputs: pd.DataFrame, amplitude: float, seed: int,
                   hold_min: float = 20.0, hold_max: float = 90.0) -> pd.DataFrame:
    """Add small random offsets to both flap commands.

    Each flap's offset is redrawn uniformly in ``[-amplitude, amplitude]`` %
    after hold times drawn uniformly in ``[hold_min, hold_max]`` s, from
    seed streams ``[seed, 200]`` (a_c) and ``[seed, 201]`` (a_f), so the
    excitation's own random stream is untouched.  Offsets of the size of
    ``f_s`` make many command changes fall inside the stiction band.

    Returns
    -------
    A copy of ``inputs`` with ``a_c_cmd`` and ``a_f_cmd`` changed.
    """
    if amplitude < 0:
        raise PlantParameterError(f"--fine-moves must be >= 0 %, got {amplitude:g}")
    out = inputs.copy()
    n = len(out)
    for i, col in enumerate(("a_c_cmd", "a_f_cmd")):
        rng = np.random.default_rng([int(seed), 200 + i])
        offset = np.empty(n)
        k = 0
        while k < n:
            hold = max(int(round(rng.uniform(hold_min, hold_max) / 5.0)), 1)
            offset[k:k + hold] = rng.uniform(-amplitude, amplitude)
            k += hold
        out[col] = out[col].to_numpy() + offset
    return out
