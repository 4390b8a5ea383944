"""Measurement noise of the plant's sensors.

Each measured signal gets seeded white Gaussian noise (standard deviations
in ``[sensors]`` of plant.toml) when noise is on::

    y_meas(t) = y(t) + sd_y e_y(t),   e_y ~ N(0, 1) independent

The flap positions are logged without noise (position feedback is read
exactly); the X_f delay and lag are in :mod:`mdfpyomo.plant.cyclone`.  Draws
are made in the fixed order of :data:`MEASURED`, one vector per sample, so a
given seed gives the same noise whatever else the plant does.
"""

from __future__ import annotations

import numpy as np

from mdfpyomo.plant.parameters import SensorParameters

#: Measured signals that get noise, in draw order.
MEASURED = ("T_in", "T_out", "F_in", "X_f", "T_hot", "T_amb", "W_amb", "q_f")


class Sensors:
    """Seeded measurement noise.

    Parameters
    ----------
    p : sensor parameters.
    noise : add noise (otherwise measurements are exact).
    seed : seed of the noise stream.
    """

    def __init__(self, p: SensorParameters, noise: bool, seed: int):
        self.noise = bool(noise)
        self.sd = np.array([getattr(p, f"sd_{name}") for name in MEASURED])
        # stream 1 of this seed: independent of the scenario's streams
        self.rng = np.random.default_rng([int(seed), 1])

    def measure(self, true: dict[str, float]) -> dict[str, float]:
        """Measured values of the signals in :data:`MEASURED` from their true values."""
        out = {name: float(true[name]) for name in MEASURED}
        if self.noise:
            e = self.rng.standard_normal(len(MEASURED))
            for name, sd, ei in zip(MEASURED, self.sd, e):
                out[name] += float(sd * ei)
        return out
