"""Past values of X by absolute time, for the 25 s delay of eq. (12).

A horizon's first 25 s need X(t - t_d) from before the horizon; whoever
solves consecutive horizons (the MHE, the model used as a plant) keeps the
X it computed at the collocation points, keyed by absolute time, and reads
it back for the next horizon's ``X_hist``.  Collocation points are floats
rounded by pyomo.dae to 6 decimals, so keys are rounded and a lookup
accepts the nearest key within 1 ms.
"""

from __future__ import annotations


class TimedValues:
    """Values by absolute time, s, with a default for times never stored.

    Parameters
    ----------
    default : value returned for a time with no stored value near it.
    """

    def __init__(self, default: float):
        self.default = float(default)
        self._v: dict[float, float] = {}

    def set(self, t: float, value: float) -> None:
        """Store ``value`` at time ``t`` (s)."""
        self._v[round(t, 6)] = float(value)

    def get(self, t: float) -> float:
        """The value at time ``t`` (s), or the default."""
        key = round(t, 6)
        if key in self._v:
            return self._v[key]
        near = [k for k in self._v if abs(k - key) < 1e-3]
        return self._v[near[0]] if near else self.default

    def forget_before(self, t: float) -> None:
        """Drop every value older than ``t`` (s)."""
        for key in [k for k in self._v if k < t]:
            del self._v[key]
