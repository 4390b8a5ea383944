"""What the ``mdfpyomo simulate --plant pde`` command calls.

:func:`simulate_pde` loads plant.toml, applies ``--set`` overrides, runs
:func:`mdfpyomo.plant.simulator.simulate_log` and returns the log.  A bad
override raises :class:`~mdfpyomo.plant.parameters.PlantParameterError` (a
``ValueError``, one-line message naming the name or value).
"""

from __future__ import annotations

import pandas as pd

from mdfpyomo.parameters import load_parameters
from mdfpyomo.plant.actuators import ACTUATORS
from mdfpyomo.plant.disturbances import SCENARIOS
from mdfpyomo.plant.parameters import (PlantParameterError, load_plant_parameters,
                                       with_plant_overrides)
from mdfpyomo.plant.simulator import simulate_log


def simulate_pde(inputs_df: pd.DataFrame, overrides: dict, actuator: str = "sticky",
                 scenario: str | None = None, noise: bool = False, seed: int = 0,
                 op=None) -> pd.DataFrame:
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

    Raises
    ------
    PlantParameterError
        Unknown plant parameter, bad value, bad actuator or scenario name.
    """
    if actuator not in ACTUATORS:
        raise PlantParameterError(f"unknown actuator {actuator!r}; use {', '.join(ACTUATORS)}")
    if scenario is not None and scenario not in SCENARIOS:
        raise PlantParameterError(f"unknown scenario {scenario!r}; use {', '.join(SCENARIOS)}")
    params = with_plant_overrides(load_plant_parameters(), dict(overrides))
    op = op if op is not None else load_parameters().operating
    return simulate_log(inputs_df, params, actuator=actuator, noise=noise, seed=int(seed),
                        scenario=scenario, op=op)
