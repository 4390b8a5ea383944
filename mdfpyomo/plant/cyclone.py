"""Cyclone stage of the plant: transport delay and first-order lag to X_f.

The moisture ``X`` leaving the tube (wet basis, %) reaches the X_f sensor
after ``t_d`` (25 s, five samples) and the cyclone smooths it with a lag
``tau_c``, as in the model's (12) but with the plant's own ``tau_c``::

    tau_c dX_f/dt = X(t - t_d) - X_f

With X held over each 5 s sample the update is exact::

    X_f(t + dt) = a X_f(t) + (1 - a) X(t - t_d),   a = exp(-dt / tau_c)
"""

from __future__ import annotations

import math
from collections import deque

from mdfpyomo.plant.parameters import CycloneParameters


class Cyclone:
    """Delay line plus first-order lag, sampled every ``dt`` s.

    Parameters
    ----------
    p : cyclone parameters (``t_d`` a multiple of ``dt``).
    dt : sample time, s.
    """

    def __init__(self, p: CycloneParameters, dt: float):
        self.n_delay = int(round(p.t_d / dt))
        self.a = math.exp(-dt / p.tau_c)
        self.buffer: deque[float] = deque()
        self.X_f = 0.0

    def reset(self, X: float) -> None:
        """Steady state: every delayed value and X_f equal ``X`` (%)."""
        self.buffer = deque([X] * self.n_delay)
        self.X_f = X

    def advance(self, X: float) -> float:
        """Feed the tube-outlet moisture of this sample; return X_f (%) at its end."""
        self.buffer.append(X)
        delayed = self.buffer.popleft()
        self.X_f = self.a * self.X_f + (1.0 - self.a) * delayed
        return self.X_f
