"""NMPC and MHE against the grey-box model used as the plant (real cyipopt solves)."""

import numpy as np
import pytest

from mdfpyomo.control.nmpc import NMPC, NMPCConfig
from mdfpyomo.estimation.mhe import MHE
from mdfpyomo.loop.metrics import count_moves, iae_band, ise, settling_time
from mdfpyomo.loop.model_plant import ModelPlant
from mdfpyomo.parameters import load_parameters, with_overrides

P = load_parameters()
OP = P.operating
INPUTS = {"a_c": OP.a_c, "a_f": OP.a_f, "q_f": OP.q_f, "T_amb": OP.T_amb,
          "W_amb": OP.W_amb, "T_hot": OP.T_hot, "X0": OP.X0}
DIST = {k: INPUTS[k] for k in ("q_f", "T_amb", "W_amb", "T_hot")}
EST = {"X0": OP.X0, "gamma1": P.dryer.gamma1, "K_f": P.dryer.K_f, "K_T": P.dryer.K_T}


def test_metrics_on_hand_computed_series():
    e = np.array([0.0, 1.0, -2.0, 0.5])
    assert ise(e, dt=5.0) == pytest.approx(5.0 * (0 + 1 + 4 + 0.25))
    # band 0.05 * 10 = 0.5: excess 0, 0.5, 1.5, 0
    assert iae_band(e, np.full(4, 10.0), 0.05, dt=5.0) == pytest.approx(5.0 * 2.0)
    t = np.arange(10) * 5.0
    X_fR = np.where(t >= 10.0, 13.0, 10.0)
    X_f = np.array([10, 10, 10, 11, 12.9, 13.2, 12.9, 13.1, 13.0, 13.0])
    # band 0.05 * 3 = 0.15 around 13: inside from t = 30 on (12.9 at 20 s is
    # inside too, but 13.2 at 25 s is not)
    assert settling_time(t, X_f, X_fR, 10.0, 50.0) == pytest.approx(20.0)
    assert count_moves(np.array([1.0, 1.0, 1.5, 1.5, 2.0])) == 2


def _loop_on_model(plant, ctl, steps, X_fR_of_t):
    pos = {"a_c": OP.a_c, "a_f": OP.a_f}
    u_prev = dict(pos)
    rows = []
    plant.step(pos, {**DIST, "X0": OP.X0})
    for _ in range(steps):
        tv = plant.true_values()
        r = ctl.solve({"T_t": tv["T_t"], "X_f": tv["X_f"]}, plant.X_history(ctl.history_offsets()),
                      pos, u_prev, DIST, EST, X_fR_of_t(plant.time))
        pos = u_prev = dict(r.u)
        y = plant.step(pos, {**DIST, "X0": OP.X0})
        rows.append((plant.time, y["X_f"], y["T_in"], r.success, r.stats.wall_s, r.u))
    return rows


def test_nmpc_reaches_a_new_set_point_without_offset_on_its_own_model():
    plant = ModelPlant(P, dict(INPUTS))
    ctl = NMPC(P)
    rows = _loop_on_model(plant, ctl, 72, lambda t: 10.1 if t < 30 else 11.5)
    assert all(r[3] for r in rows)
    X_f = np.array([r[1] for r in rows])
    T_in = np.array([r[2] for r in rows])
    # the offset criterion (|e| < 0.05 over the last 30 s of a 300 s
    # window), met here within 300 s and kept over the last minute; a tail of ~0.01
    # remains with the tube wall (time constant ~700 s, longer than the
    # 300 s horizon)
    assert np.max(np.abs(X_f[-6:] - 11.5)) < 0.05
    assert np.max(np.abs(X_f[60:] - 11.5)) < 0.05
    # limits hold to Ipopt's guarantee: constr_viol_tol (default 1e-4) on an
    # inequality, bound_relax_factor 1e-8 x 210 on a bound
    IPOPT_VIOL = 1e-4
    assert T_in.min() > 160.0 - IPOPT_VIOL and T_in.max() < 210.0 + IPOPT_VIOL
    # a wetter set point needs less heat: at the low openings of the nominal
    # point the resting point takes it mostly out of the air flow (both
    # flaps close), with T_in held near the regulariser's target
    u_end = rows[-1][5]
    assert u_end["a_c"] + u_end["a_f"] < OP.a_c + OP.a_f - 2.0
    assert abs(T_in[-1] - NMPCConfig().T_in_ref) < 5.0
    # moves respect the rate limit
    a_c = np.array([OP.a_c] + [r[5]["a_c"] for r in rows])
    assert np.max(np.abs(np.diff(a_c))) <= NMPCConfig().du_max + IPOPT_VIOL


def test_failed_nmpc_solve_applies_the_next_move_of_the_previous_plan():
    plant = ModelPlant(P, dict(INPUTS))
    ctl = NMPC(P)
    pos = {"a_c": OP.a_c, "a_f": OP.a_f}
    plant.step(pos, {**DIST, "X0": OP.X0})
    tv = plant.true_values()
    ok = ctl.solve({"T_t": tv["T_t"], "X_f": tv["X_f"]}, plant.X_history(ctl.history_offsets()),
                   pos, pos, DIST, EST, 12.0)
    assert ok.success
    ctl.kept.options["max_iter"] = 0  # a real Ipopt failure: iteration limit
    bad = ctl.solve({"T_t": tv["T_t"], "X_f": tv["X_f"]}, plant.X_history(ctl.history_offsets()),
                    ok.u, ok.u, DIST, EST, 12.0)
    assert not bad.success
    assert bad.u["a_c"] == pytest.approx(ok.plan[1, 0])
    assert bad.u["a_f"] == pytest.approx(ok.plan[1, 1])
    ctl.kept.options["max_iter"] = 200
    again = ctl.solve({"T_t": tv["T_t"], "X_f": tv["X_f"]}, plant.X_history(ctl.history_offsets()),
                      bad.u, bad.u, DIST, EST, 12.0)
    assert again.success


def test_mhe_recovers_K_T_and_follows_an_X0_step():
    true = with_overrides(P, {"K_T": 1.0})
    plant = ModelPlant(true, dict(INPUTS))
    mhe = MHE(P)
    pos = {"a_c": OP.a_c, "a_f": OP.a_f}
    y = plant.step(pos, {**DIST, "X0": OP.X0})
    mhe.start(y, {**pos, **DIST})
    X0 = OP.X0
    for k in range(80):
        if k == 20:
            X0 = OP.X0 + 5.0
        # a slow flap excursion keeps T_in informative
        pos = {"a_c": OP.a_c + (3.0 if 40 <= k < 60 else 0.0), "a_f": OP.a_f}
        r = mhe.update(y, {**pos, **DIST})
        assert r.success
        y = plant.step(pos, {**DIST, "X0": X0})
    assert r.estimates["K_T"] == pytest.approx(1.0, rel=0.01)
    assert r.estimates["X0"] == pytest.approx(55.0, abs=0.3)
    # X0 and the wall share the slow part of the response, so the wall state
    # can keep a bias of a kelvin or two 300 s after the step (1.6 K measured
    # with sigma_dX0 0.03 %/sample at the low-opening nominal point)
    assert r.state["T_t"] == pytest.approx(plant.true_values()["T_t"], abs=2.0)
