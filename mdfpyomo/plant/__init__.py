"""The independent PDE plant simulator of the MDF dryer (numpy/scipy, not Pyomo).

It shares no equations with the controller's model (:mod:`mdfpyomo.model`):
flap characteristics of butterfly flaps and a fan curve
(:mod:`~mdfpyomo.plant.mixing`), the tube along its length with the paper's
drying law (25) (:mod:`~mdfpyomo.plant.tube`), a segmented wall
(:mod:`~mdfpyomo.plant.wall`), the cyclone delay and lag
(:mod:`~mdfpyomo.plant.cyclone`), stiction models
(:mod:`~mdfpyomo.plant.actuators`), sensors and scenarios.  The mismatch with
the model is the point.  Equations and numbers: docs/plant.md.

Main entry points: :class:`Plant` (step API, every 5 s), :func:`simulate_log`
(open loop over an inputs table), :func:`load_plant_parameters`.
"""

from mdfpyomo.plant.disturbances import apply_scenario, scenario_deviations, scenario_table
from mdfpyomo.plant.parameters import (PlantParameterError, PlantParameters,
                                       load_plant_parameters, with_plant_overrides)
from mdfpyomo.plant.simulator import Plant, simulate_log

__all__ = ["Plant", "simulate_log", "PlantParameters", "PlantParameterError",
           "load_plant_parameters", "with_plant_overrides", "scenario_table",
           "scenario_deviations", "apply_scenario"]
