"""Flap positions a dryer log lacks (mdfpyomo.estimation.positions): f_s of model (1)
identified from the commands and the mixing chamber, on logs of the independent PDE
plant (its own sticky flaps, f_s = 0.5 %), and ``fit`` on such a log.
"""

from __future__ import annotations

import numpy as np
import pytest

from mdfpyomo.estimation.fit import FitConfig, fit_log
from mdfpyomo.estimation.positions import identify_positions
from mdfpyomo.excitation import make_inputs
from mdfpyomo.logs import LogError, read_log, write_log
from mdfpyomo.parameters import load_parameters
from mdfpyomo.plant.cli_support import add_fine_moves, simulate_pde

TRUE_F_S = 0.5   # data/parameters/plant.toml


def pde_log(actuator: str, seed: int, duration: float = 1800.0):
    op = load_parameters().operating
    inputs = add_fine_moves(make_inputs(op, duration, "prbs", seed), 0.3, seed)
    return simulate_pde(inputs, {}, actuator=actuator, noise=True, seed=seed, op=op)


@pytest.fixture(scope="module")
def sticky_log():
    return pde_log("sticky", seed=1)


def test_band_and_positions_of_sticky_flaps_are_recovered(sticky_log):
    commands_only = sticky_log.drop(columns=["a_c_pos", "a_f_pos"])
    ident = identify_positions(commands_only)
    assert ident.sticky and ident.score > 5
    assert ident.f_s == pytest.approx(TRUE_F_S, abs=0.05)
    lo, hi = ident.interval
    assert lo <= TRUE_F_S <= hi
    for flap in ("a_c", "a_f"):
        err = np.abs(ident.positions[flap] - sticky_log[f"{flap}_pos"].to_numpy())
        # the flaps sit on the plant's positions but for a start stuck off its command
        assert np.mean(err < 0.01) > 0.8, flap
        # and model (1) moved them less often than the commands changed
        moves = np.count_nonzero(np.diff(ident.positions[flap]))
        assert moves < 0.5 * np.count_nonzero(np.diff(sticky_log[f"{flap}_cmd"]))


def test_perfect_flaps_show_no_stiction():
    log = pde_log("perfect", seed=2).drop(columns=["a_c_pos", "a_f_pos"])
    ident = identify_positions(log)
    assert not ident.sticky
    assert ident.score < ident.threshold
    # the answer is the fit without stiction, K_f and K_T as in nominal.toml's range
    assert ident.f_s == 0.0 and ident.starts == {"a_c": 0.0, "a_f": 0.0}
    assert 40 < ident.K_f < 100 and 0.5 < ident.K_T < 2


# 20 s of CPU (two fits of a 30 min PDE log): the identification alone is the test above,
# the fit with known positions test_estimation.py's
@pytest.mark.slow
def test_fit_identifies_the_positions_a_log_lacks(tmp_path, sticky_log):
    path = tmp_path / "commands_only.csv"
    write_log(sticky_log, tmp_path / "full.csv")
    sticky_log.drop(columns=["a_c_pos", "a_f_pos"]).to_csv(path, index=False)
    with pytest.raises(LogError, match="missing column 'a_c_pos'"):
        read_log(path)
    df, info = read_log(path, positions="optional")
    assert info.positions_missing == ("a_c_pos", "a_f_pos")
    # with a hold-out: the positions are identified on the fitted rows and played on
    cfg = FitConfig(holdout=0.2)
    result = fit_log(df, load_parameters(), cfg, info=info)
    assert len(result.trajectory) == len(df)
    assert result.values["f_s"] == pytest.approx(TRUE_F_S, abs=0.05)
    lo, hi = result.ci95["f_s"]
    assert lo <= TRUE_F_S <= hi
    assert result.stiction["identified"]["sticky"] is True
    assert any("identified from the commands" in w for w in result.warnings)
    # the same log with its positions: the dryer parameters agree to 2 %
    full_df, full_info = read_log(tmp_path / "full.csv")
    full = fit_log(full_df, load_parameters(), cfg, info=full_info)
    for name in ("K_f", "K_T"):
        assert result.values[name] == pytest.approx(full.values[name], rel=0.02), name
