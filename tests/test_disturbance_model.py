"""The MHE's disturbance model: an integrating moisture bias makes a wrong model offset-free.

The controller's gamma1 is 15 % off, and the MHE may neither estimate a
parameter (empty ``sigma_theta``) nor move X0 (its deviations 1e-3 %): the
paper's set then has no channel left for the error, and X_f keeps an
offset.  With the disturbance model the bias X_bias takes the error (T_out
does not see it), and the loop comes back to its set point.
"""

from __future__ import annotations

import numpy as np
import pytest

from mdfpyomo.estimation.mhe import MHEConfig
from mdfpyomo.loop.runner import LoopConfig, run_loop
from mdfpyomo.parameters import DEFAULT_CONTROLLER_PARAMS, load_parameters, with_overrides

BASE = load_parameters(DEFAULT_CONTROLLER_PARAMS)
WRONG = with_overrides(BASE, {"gamma1": 1.15 * BASE.dryer.gamma1})


def _final_error(disturbance: str) -> tuple[float, np.ndarray]:
    cfg = LoopConfig(method="perfect", duration=240.0, progress=False,
                     mhe=MHEConfig(disturbance=disturbance, sigma_theta=(), sigma_X0=1e-3,
                                   sigma_dX0=1e-3))
    ts = run_loop(cfg, WRONG).timeseries
    e = (ts["X_f_true"] - ts["X_fR"]).to_numpy()
    return float(np.mean(np.abs(e[-6:]))), ts["X_bias_hat"].to_numpy()


def test_the_bias_makes_a_mismatched_model_offset_free_and_the_paper_set_does_not():
    err_bias, bias = _final_error("bias")
    err_paper, bias_paper = _final_error("paper")
    assert err_bias < 0.05
    assert err_paper > 3 * err_bias and err_paper > 0.1
    # the bias carried the error; without the model it stays at zero
    assert abs(bias[-1]) > 0.1
    assert np.all(bias_paper == 0.0)


def test_an_unknown_disturbance_model_is_refused():
    with pytest.raises(ValueError, match="unknown MHE disturbance model 'output'"):
        MHEConfig(disturbance="output")
