"""The f_s interval from the spread between blocks of one log (mdfpyomo.loopid.intervals)."""

import math

import numpy as np
import pytest

from mdfpyomo.loopid.identify import IdentConfig, _Fitter, _from_profile, profile_fs
from mdfpyomo.loopid.intervals import (
    block_interval,
    block_sse,
    load_model_profile,
    widen,
)
from mdfpyomo.loopid.load_score import load_fit
from mdfpyomo.loopid.model import response, stick_slip

#: A small grid: the tests check the blocks, not the grid's resolution.
CFG = IdentConfig(lags=(4.0, 8.0), delays=(0, 2), rhos=(0.0,),
                  oscillation=False)


def _open_loop(f_first: float, f_second: float, n: int = 750, seed: int = 0):
    """(profile, inner fit) of an open-loop log: commands u (a wandering OP, %), positions of model (1) with f_s f_first for the first
    half of the log and f_second for the second, PV = FOPDT (K 2, lag 8 samples) + noise."""
    rng = np.random.default_rng(seed)
    u = 50 + np.cumsum(rng.normal(0, 0.35, n))
    h = n // 2
    x1 = stick_slip(u[:h], f_first, u[0])
    x = np.concatenate([x1, stick_slip(u[h:], f_second, x1[-1])])
    y = 2.0 * response(x, "fopdt", 8.0, 2, 10.0) + rng.normal(0, 0.02, n)
    fitter = _Fitter(u, y, 10.0, "fopdt", CFG)
    return profile_fs(fitter, float(np.ptp(u)), 100.0, CFG), fitter


@pytest.fixture(scope="module")
def same_valve():
    return _open_loop(1.0, 1.0)


@pytest.fixture(scope="module")
def changed_valve():
    return _open_loop(0.8, 1.6)


def test_blocks_split_the_profile(same_valve):
    prof, fitter = same_valve
    fs, S = block_sse(prof, fitter, blocks=5)
    assert S.shape == (5, len(fs)) and fs[0] > 0
    # the blocks' SSEs add up to the whole log's, band by band
    np.testing.assert_allclose(S.sum(axis=0), [prof[f][0] for f in fs], rtol=1e-7)
    # a log too short for two blocks of min_block samples has none
    assert block_sse(prof, fitter, blocks=5, min_block=fitter.n)[1].shape[0] == 0
    assert math.isnan(block_interval(prof, fitter, min_block=fitter.n)[0])
    with pytest.raises(ValueError, match="unknown method"):
        block_interval(prof, fitter, method="bootstrap")


def test_one_valve_gives_a_narrow_interval_about_its_band(same_valve):
    lo, hi, f_b = block_interval(*same_valve)
    assert len(f_b) == 5
    assert np.all(np.abs(f_b - 1.0) < 0.15), f_b
    # every block plays the same positions: the interval shrinks to the grid point of the band
    assert 0.95 < lo <= hi < 1.05, (lo, hi)


def test_a_valve_that_changed_gives_an_interval_over_both_bands(same_valve, changed_valve):
    lo, hi, f_b = block_interval(*changed_valve)
    # the blocks in time order: the first two with the first band, the last two the second
    assert np.all(np.abs(f_b[:2] - 0.8) < 0.1) and np.all(np.abs(f_b[-2:] - 1.6) < 0.2), f_b
    assert lo < 0.8 and hi > 1.6, (lo, hi)
    lo1, hi1, _ = block_interval(*same_valve)
    assert hi / lo > 2 * (hi1 / lo1)
    # the delete-one-block variant is centred on the whole log's band
    lo_j, hi_j, _ = block_interval(*changed_valve, method="jackknife")
    assert lo_j < hi_j


def test_widen_never_narrows_and_leaves_a_linear_valve_alone(changed_valve):
    prof, fitter = changed_valve
    res = _from_profile(prof, fitter, "fopdt", 100.0, CFG)
    res.f_s_model1 = res.f_s
    res.sticky = True   # as identify finds a loop (this one's score is below the threshold)
    before = (res.f_s_lo, res.f_s_hi)
    widen(res, prof, fitter, 100.0, CFG.level)
    lo, hi, _ = block_interval(prof, fitter, CFG.level)
    assert res.f_s_lo == pytest.approx(min(before[0], lo))
    assert res.f_s_hi == pytest.approx(max(before[1], hi))
    assert res.f_s_lo < 0.8 and res.f_s_hi > 1.6
    res.sticky = False
    res.f_s_lo, res.f_s_hi = before
    widen(res, prof, fitter, 100.0, CFG.level)
    assert (res.f_s_lo, res.f_s_hi) == before


def test_the_load_model_is_split_by_block_as_it_sums(changed_valve):
    prof, fitter = changed_valve
    lf = load_fit(fitter, prof, "fopdt", CFG, 0.0)
    lprof, lfit = load_model_profile(lf, prof, fitter)
    fs, S = block_sse(lprof, lfit)
    # the residuals that the blocks split add up to the drifting-load model's SSE_a
    np.testing.assert_allclose(S.sum(axis=0), [lf.profile[f] for f in fs], rtol=1e-7)
    lo, hi, f_b = block_interval(lprof, lfit)
    assert lo <= min(lprof, key=lambda f: lprof[f][0]) * 1.5 and hi > lo and len(f_b) == 5
