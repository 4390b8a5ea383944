"""The method table: a new method is one link class and one row, nothing else.

The toy link below exists only here: a fixed bias b on the first move,
known to the NMPC (its prediction applies u(0) + b) and added to the
command it sends.  It runs in a short closed loop through the table
without any change to the package.
"""

from __future__ import annotations

import numpy as np
import pytest

from mdfpyomo.control.links import FlapLink
from mdfpyomo.loop.methods import METHODS, Method, method
from mdfpyomo.loop.runner import LoopConfig, run_loop
from mdfpyomo.parameters import load_parameters

BIAS = 0.2  # %


class FirstMoveBias(FlapLink):
    """u(0) reaches the flap as u(0) + b; the NMPC plans with it."""

    name = "first-move-bias"

    def __init__(self, bias: float):
        self.bias = bias

    def applied(self, m, i, k):
        return m.u[i, k] + self.bias if k == 0 else super().applied(m, i, k)

    def send(self, decision):
        return {i: v + self.bias for i, v in decision.items()}


def test_a_toy_link_runs_through_the_method_table(monkeypatch):
    monkeypatch.setitem(METHODS, "toy-bias",
                        Method("perfect", lambda cfg: FirstMoveBias(BIAS), "a toy link"))
    res = run_loop(LoopConfig(method="toy-bias", duration=30.0, progress=False),
                   load_parameters())
    ts = res.timeseries
    assert len(ts) == 6 and ts["nmpc_ok"].all()
    # the command is the decision plus the bias, and the perfect flap follows it
    np.testing.assert_allclose(ts["a_c_cmd"] - ts["u_a_c"], BIAS, atol=1e-12)
    np.testing.assert_allclose(ts["a_f_cmd"] - ts["u_a_f"], BIAS, atol=1e-12)
    np.testing.assert_allclose(ts["a_c_pos"], ts["a_c_cmd"], atol=1e-12)
    # at rest the NMPC knows the bias: it plans u(0) = rest - b, so that the flap stays
    assert ts["u_a_c"].iloc[0] == pytest.approx(ts["a_c_pos"].iloc[0] - BIAS, abs=0.05)


def test_every_row_names_a_plant_actuator_and_builds_its_link():
    cfg = LoopConfig()
    for name, row in METHODS.items():
        assert row.actuator in ("perfect", "sticky"), name
        assert isinstance(row.link(cfg), FlapLink), name
        assert row.help, name
    with pytest.raises(ValueError, match="unknown method 'bogus'; use perfect, nocomp"):
        method("bogus")
