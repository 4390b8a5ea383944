"""Tests of the independent PDE plant (mdfpyomo.plant).

What the issue judges: balance closure at every sample, settling under
constant inputs, the nominal steady state, the valve models against
hand-computed sequences, reproducibility by seed, and agreement in sign of
the steady-state responses with the grey-box model.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.optimize import brentq
import pandas as pd
import pytest

from mdfpyomo import properties
from mdfpyomo.excitation import make_inputs
from mdfpyomo.logs import LOG_COLUMNS, write_log
from mdfpyomo.parameters import load_parameters
from mdfpyomo.plant import (Plant, PlantParameterError, load_plant_parameters, scenario_table,
                            simulate_log, with_plant_overrides)
from mdfpyomo.plant.actuators import Kano, Perfect, Sticky
from mdfpyomo.plant.cli_support import simulate_pde
from mdfpyomo.plant.cyclone import Cyclone
from mdfpyomo.plant.disturbances import STEP_ORDER, step_times
from mdfpyomo.plant.mixing import flap_loss, mix
from mdfpyomo.plant.tube import _p_ws, equilibrium_moisture, wet_bulb

P = load_plant_parameters()
OP = load_parameters().operating

#: What the plant guarantees about an output computed twice along slightly
#: different paths (a steady state, then steps from it): solve_ivp holds each
#: state along the tube to its relative tolerance ``rtol`` (plant.toml), so an
#: outlet value is exact only to about rtol times its size.  Ten times that
#: allows for the error accumulating along l and through the cyclone.
PLANT_RTOL = 10.0 * P.tube.rtol


@pytest.fixture(scope="module")
def nominal_plant():
    plant = Plant(P, actuator="perfect")
    y0 = plant.initialise(OP.a_c, OP.a_f)
    return plant, y0


# -- parameters ----------------------------------------------------------------

def test_override_changes_one_value_and_bad_names_fail_with_one_line():
    q = with_plant_overrides(P, {"eps_p": "0.07", "tau_c": 35})
    assert q.tube.eps_p == 0.07 and q.cyclone.tau_c == 35.0
    assert q.mixing == P.mixing
    for bad, word in [({"K_f": 1.0}, "K_f"), ({"eps_p": "abc"}, "abc"),
                      ({"eps_p": 1.5}, "eps_p"), ({"t_d": 27.0}, "t_d"),
                      ({"n_seg": 2.5}, "n_seg")]:
        with pytest.raises(PlantParameterError) as exc:
            with_plant_overrides(P, bad)
        assert isinstance(exc.value, ValueError)
        assert word in str(exc.value) and "\n" not in str(exc.value)


def test_simulate_pde_rejects_bad_names_before_simulating():
    inputs = make_inputs(OP, 10.0, "none")
    with pytest.raises(PlantParameterError, match="gamma1"):
        simulate_pde(inputs, {"gamma1": 0.2}, actuator="sticky", scenario=None, noise=False,
                     seed=0)
    with pytest.raises(PlantParameterError, match="wobbly"):
        simulate_pde(inputs, {}, actuator="wobbly", scenario=None, noise=False, seed=0)


def test_simulate_pde_exits_2_on_a_bad_set(tmp_path, capsys):
    from mdfpyomo.cli import main

    assert main(["simulate", "--plant", "pde", "--duration", "20", "--set", "nope=1",
                 "--out", str(tmp_path / "x.csv")]) == 2
    err = capsys.readouterr().err
    assert "nope" in err and err.count("\n") == 1


# -- physics pieces ----------------------------------------------------------------

def test_scalar_psychrometrics_match_the_properties_module():
    for T in (20.0, 47.0, 80.0, 150.0):
        assert _p_ws(T)[0] == pytest.approx(properties.saturation_pressure(T), rel=1e-12)
        # central difference: truncation ~h^2 (3rd/1st derivative) ~ 1e-10,
        # round-off ~eps p / (h p') ~ 1e-10, far below rel=1e-6
        h = 1e-5
        slope = (properties.saturation_pressure(T + h) - properties.saturation_pressure(T - h)) / (2 * h)
        assert _p_ws(T)[1] == pytest.approx(slope, rel=1e-6)
    for T, W in [(80.0, 0.05), (186.0, 0.011), (60.0, 0.02)]:
        r = W / (1 - W)
        # Newton to a 1e-11 K step against bisection to 1e-10 K: 1e-7 K
        # leaves a factor 1000
        assert wet_bulb(T, r, properties.P_ATM) == pytest.approx(
            properties.psychrometric_wet_bulb(T, W), abs=1e-7)


def test_equilibrium_moisture_of_wood_is_the_handbook_value():
    # Wood Handbook: ~12 % at 20 degC and 65 % RH; dry air -> dry wood
    assert equilibrium_moisture(20.0, 65.0) == pytest.approx(0.12, abs=0.002)
    assert equilibrium_moisture(75.0, 1.0) < 0.005


def test_flap_loss_falls_with_opening_and_matches_the_open_value():
    K = [flap_loss(a, P.mixing) for a in range(5, 101, 5)]
    assert all(k1 > k2 for k1, k2 in zip(K, K[1:]))
    assert K[-1] == pytest.approx(P.mixing.K_open)
    # the opening is the open-area fraction: a sharp-edged orifice of area
    # ratio n has K = (1/(C_c n) - 1)^2 (Idelchik: ~4 at n = 0.5, ~100 at 0.14)
    assert 3 < flap_loss(50.0, P.mixing) < 6
    assert 80 < flap_loss(14.0, P.mixing) < 120


def test_mixing_closes_mass_energy_and_the_fan_circuit():
    A = 0.25 * math.pi * P.tube.D**2
    m = mix(OP.a_c, OP.a_f, 330.0, 20.0, 0.008, P.mixing, A)
    assert m.F_in == pytest.approx(m.F_hot + m.F_amb, rel=1e-14)
    W_h = 0.008 + P.mixing.dW_hot
    h_in = (m.F_hot * (1 - W_h) * properties.enthalpy(330.0, W_h / (1 - W_h))
            + m.F_amb * 0.992 * properties.enthalpy(20.0, 0.008 / 0.992) + m.P_fan)
    assert m.F_da * properties.enthalpy(m.T_in, m.r_in) == pytest.approx(h_in, rel=1e-12)
    rho = m.F_in / m.V
    dp_sys = P.mixing.K_sys * rho * (m.V / A) ** 2 / 2
    assert m.dp_fan == pytest.approx(m.dp_b + dp_sys, rel=1e-10)
    # the flaps' laws: opening the hot flap heats, opening the ambient flap cools
    assert mix(OP.a_c + 2, OP.a_f, 330.0, 20.0, 0.008, P.mixing, A).T_in > m.T_in
    assert mix(OP.a_c, OP.a_f + 2, 330.0, 20.0, 0.008, P.mixing, A).T_in < m.T_in
    # low openings: both flaps add air (the rising part of (13))
    assert mix(OP.a_c + 2, OP.a_f, 330.0, 20.0, 0.008, P.mixing, A).F_in > 1.01 * m.F_in
    assert mix(OP.a_c, OP.a_f + 2, 330.0, 20.0, 0.008, P.mixing, A).F_in > 1.01 * m.F_in


def test_cyclone_delays_25_s_then_lags():
    c = Cyclone(P.cyclone, 5.0)
    c.reset(10.0)
    out = [c.advance(12.0) for _ in range(8)]
    assert out[:5] == [10.0] * 5
    a = math.exp(-5.0 / P.cyclone.tau_c)
    assert out[5] == pytest.approx(a * 10.0 + (1 - a) * 12.0, rel=1e-14)
    assert out[6] == pytest.approx(a * out[5] + (1 - a) * 12.0, rel=1e-14)


# -- actuators against hand-computed sequences ---------------------------------------

def test_perfect_actuator_passes_the_command_through():
    act = Perfect(P.actuators)
    act.reset(50.0)
    cmds = [50.0, 50.3, 49.9, 70.0, 101.0, -3.0]
    assert [act(u) for u in cmds] == [50.0, 50.3, 49.9, 70.0, 100.0, 0.0]


def test_sticky_model_1_moves_a_slow_ramp_in_jumps_just_over_f_s():
    act = Sticky(P.actuators)  # f_s = 0.5
    act.reset(50.0)
    cmds = [50.0 + 0.1 * k for k in range(1, 19)]
    pos = [act(u) for u in cmds]
    # |u - u_c| exceeds 0.5 only at 0.6: jumps at k = 6, 12, 18 to the command
    expect = [50.0] * 5 + [cmds[5]] * 6 + [cmds[11]] * 6 + [cmds[17]]
    assert pos == pytest.approx(expect, abs=1e-12)
    jumps = np.diff([50.0] + pos)
    moved = jumps[np.abs(jumps) > 0]
    assert np.allclose(moved, 0.6) and np.all(moved > P.actuators.f_s)
    # a step back of exactly f_s does not move it; a bit more does
    assert act(cmds[17] - 0.5) == pytest.approx(cmds[17])
    assert act(cmds[17] - 0.51) == pytest.approx(cmds[17] - 0.51)


def test_kano_with_no_slip_jump_is_a_pure_deadband_of_width_S():
    p = with_plant_overrides(P, {"S": 1.0, "J": 0.0}).actuators
    act = Kano(p)
    act.reset(50.0)
    up = [50.0 + 0.1 * k for k in range(1, 16)]          # to 51.5
    down = [51.5 - 0.1 * k for k in range(1, 21)]        # to 49.5
    pos = [act(u) for u in up + down]
    # hand-computed: centred band +-S/2 at rest; moving up the flap trails the
    # command by S/2; on reversal it waits for a fall of S, then leads by S/2
    expect_up = [50.0 if u <= 50.5 + 1e-9 else u - 0.5 for u in up]
    expect_down = [51.0 if u >= 50.5 - 1e-9 else u + 0.5 for u in down]
    assert pos == pytest.approx(expect_up + expect_down, abs=1e-9)
    # no jump anywhere: it is backlash, the position is continuous in the command
    assert np.max(np.abs(np.diff([50.0] + pos))) <= 0.1 + 1e-9


def test_kano_with_a_slip_jump_sticks_then_jumps_by_J():
    act = Kano(P.actuators)  # S = 1.0, J = 0.5: moves past u0 + 0.75
    act.reset(50.0)
    pos = [act(50.0 + 0.1 * k) for k in range(1, 11)]
    assert pos[:7] == [50.0] * 7                           # up to 50.7
    assert pos[7] == pytest.approx(50.8 - 0.25)            # jump of 0.55 = J + 0.05
    assert pos[8] == pytest.approx(50.9 - 0.25)            # then follows, 0.25 behind
    # command held: it stops; a small further move of <= J does not move it
    assert act(51.0) == pytest.approx(pos[-1])
    assert act(51.0) == pytest.approx(pos[-1])
    assert act(51.4) == pytest.approx(pos[-1])
    assert act(51.6) == pytest.approx(51.6 - 0.25)


# -- the plant ---------------------------------------------------------------------

def test_nominal_steady_state_is_in_the_required_region(nominal_plant):
    plant, y0 = nominal_plant
    tv = plant.true_values()
    assert 160.0 < y0["T_in"] < 210.0
    assert 8.0 < y0["X_f"] < 12.0
    assert 66.0 < y0["T_out"] < 88.0            # published outlet range
    assert 45.0 < y0["F_in"] < 65.0
    assert 2.0 < tv["E"] < 3.0                   # ~2.5 kg/s evaporated
    # a steady state: the wall loses to ambient what the air gives it, to the
    # integrator's accuracy of the heat the air gives (Q_wall)
    assert tv["Q_loss"] == pytest.approx(tv["Q_wall"], rel=PLANT_RTOL)


def test_initial_steady_state_is_a_fixed_point_of_the_step(nominal_plant):
    plant, y0 = nominal_plant
    y1 = plant.step(OP.a_c, OP.a_f)
    for key in ("T_in", "T_out", "F_in", "X_f"):
        # integrator accuracy, not bit-equality: a sample of 5 s re-solves the
        # tube from a wall that is at rest only to the steady state's tolerance
        assert y1[key] == pytest.approx(y0[key], rel=PLANT_RTOL)


def test_balances_close_at_every_sample_under_excitation_and_noise():
    inputs = make_inputs(OP, 600.0, "prbs", seed=3, disturbance_steps=True)
    plant = Plant(P, actuator="sticky", noise=True, seed=3)
    plant.initialise(inputs["a_c_cmd"][0], inputs["a_f_cmd"][0])
    dev = scenario_table("noise", OP, P, seed=3, duration=600.0)
    errors = []
    for k, row in inputs.iterrows():
        d = {c: row[c] for c in ("q_f", "T_amb", "W_amb", "T_hot", "X0")}
        d["d_f"] = dev["d_f"][k]
        plant.step(row["a_c_cmd"], row["a_f_cmd"], d)
        tv = plant.true_values()
        errors.append((tv["water_error"], tv["energy_error"]))
        # the same balances recomputed from the reported temperatures and
        # humidities with mdfpyomo.properties, not from the integrator's states
        F_da = tv["F_in"] * (1 - tv["W_in"])
        r_in, r_out = tv["W_in"] / (1 - tv["W_in"]), tv["W_out"] / (1 - tv["W_out"])
        q_d = tv["q_f"] / 3.6 * (1 - tv["X0"] / 100)
        x_in, x_out = tv["X0"] / (100 - tv["X0"]), tv["X"] / (100 - tv["X"])
        water_in, water_out = F_da * r_in + q_d * x_in, F_da * r_out + q_d * x_out
        tp = P.tube
        e_in = (F_da * properties.enthalpy(tv["T_in"], r_in)
                + q_d * (tp.C_pf + tp.C_pw * x_in) * tp.T_fin)
        e_out = (F_da * properties.enthalpy(tv["T_out"], r_out)
                 + q_d * (tp.C_pf + tp.C_pw * x_out) * tv["T_p_out"] + tv["Q_wall"])
        errors.append((abs(water_in - water_out) / water_in, abs(e_in - e_out) / e_in))
    errors = np.array(errors)
    # water and energy are linear invariants of the tube's equations, so they
    # close to round-off whatever rtol; 1e-6 leaves room for the
    # properties module's own round-off and for a wider rtol in plant.toml
    assert np.all(errors < 1e-6), errors.max(axis=0)


def test_plant_settles_to_its_steady_state_under_constant_inputs():
    plant = Plant(P, actuator="perfect")
    plant.initialise(OP.a_c, OP.a_f)
    # steps of 1.5 % and 7.5 K: the distance left after 5500 s (~5 wall time
    # constants of ~1200 s) is half that of steps twice the size, so 1100 samples meet
    # the bars below (measured: 0.0009 % X_f, 0.007 K T_out, 0.05 K wall; steps of 3 %
    # and 15 K needed 1400), and X_f still moves by 0.13 points after the first 5 min
    d = {"T_hot": OP.T_hot + 7.5}
    ys = [plant.step(OP.a_c + 1.5, OP.a_f, d) for _ in range(1100)]
    T_ss, _, res = plant.steady_state(OP.a_c + 1.5, OP.a_f, d)
    X_f = np.array([y["X_f"] for y in ys])
    T_out = np.array([y["T_out"] for y in ys])
    assert abs(X_f[-1] - X_f[-13]) < 0.01                  # last minute: flat
    assert abs(X_f[-1] - res.X_out) < 0.02
    assert abs(T_out[-1] - res.T_out) < 0.02
    assert np.max(np.abs(plant.wall.T - T_ss)) < 0.2
    # and it moved: the wall is slow, so X_f keeps changing after the cyclone lag
    assert abs(X_f[60] - X_f[-1]) > 0.05


def test_same_seed_same_bytes_different_seed_different_log(tmp_path):
    inputs = make_inputs(OP, 300.0, "prbs", seed=5, disturbance_steps=True)
    paths = []
    for i, seed in enumerate((7, 7, 8)):
        df = simulate_log(inputs, P, actuator="sticky", noise=True, seed=seed, scenario="noise",
                          op=OP)
        path = tmp_path / f"log{i}.csv"
        write_log(df, path)
        paths.append(path.read_bytes())
    assert paths[0] == paths[1]
    assert paths[0] != paths[2]


def test_log_schema_and_row_convention():
    inputs = make_inputs(OP, 100.0, "none")
    inputs.loc[10:, "a_c_cmd"] = OP.a_c + 5.0
    df = simulate_log(inputs, P, actuator="sticky", noise=False)
    assert list(df.columns[:len(LOG_COLUMNS)]) == list(LOG_COLUMNS)
    assert {"X0_true", "d_f", "X_true", "X_f_true", "T_t_mean"} <= set(df.columns)
    assert len(df) == len(inputs)
    # the flap moves in row 10; T_in measured at t_10 still shows the old flap
    assert df["a_c_pos"][10] == OP.a_c + 5.0 and df["a_c_pos"][9] == OP.a_c
    # T_in is algebraic (the mixing) in the same flaps and disturbances: the
    # same computation on the same numbers, so equal to round-off
    assert df["T_in"][10] == pytest.approx(df["T_in"][0], rel=1e-12)
    assert df["T_in"][11] > df["T_in"][10] + 1.0
    # X_f reacts only after the 25 s delay: the fibre dried from t_10 on
    # reaches the sensor from t_15 on, and the lag shows it at t_16
    # before the delay X_f differs from its start only by the integrator's
    # accuracy (the wall is at rest to that); the first response is 100
    # times larger than that tolerance
    assert df["X_f"][15] == pytest.approx(df["X_f"][0], rel=PLANT_RTOL)
    assert df["X_f"][16] < df["X_f"][0] * (1 - 100 * PLANT_RTOL)


def test_step_scenario_table():
    tab = scenario_table("steps", OP, P).set_index("time_s")
    assert len(tab) == 360
    assert tab.loc[295.0, "X_fR"] == OP.X_fR and tab.loc[300.0, "X_fR"] == OP.X_fR + 3.0
    assert tab.loc[595.0, "T_hot"] == OP.T_hot and tab.loc[600.0, "T_hot"] == OP.T_hot + 15.0
    assert tab.loc[900.0, "q_f"] == OP.q_f + 3.0 and tab.loc[895.0, "q_f"] == OP.q_f
    # 5 points (DESIGN.md section 4; docs/closed-loop.md, "Step sizes")
    assert tab.loc[1200.0, "X0"] == OP.X0 + 5.0 and tab.loc[1195.0, "X0"] == OP.X0
    assert tab.loc[1500.0, "d_f"] == pytest.approx(1.125 * P.tube.d_f)
    assert tab.loc[1495.0, "d_f"] == P.tube.d_f
    assert (tab["dX"] == 0).all()
    noise = scenario_table("noise", OP, P, seed=1)
    assert (noise["X_fR"] == OP.X_fR + 3.0).all()  # the step test's final set point
    assert noise["T_hot"].iloc[-1] != OP.T_hot + 15.0
    assert noise["T_hot"].std() > 1.0 and noise["dX"].std() > 0.01
    pd.testing.assert_frame_equal(noise, scenario_table("noise", OP, P, seed=1))


def test_step_test_seeds_move_each_step_by_whole_samples_within_the_jitter():
    """Seed 0 is the paper's test; seeds >= 1 move each step, reproducibly,
    by a multiple of 5 s within step_jitter; the noise test's steps never move."""
    paper = [300.0, 600.0, 900.0, 1200.0, 1500.0]
    assert step_times("steps", P, 0) == paper
    jitter = P.scenario.step_jitter
    assert jitter == 30.0
    moved = [step_times("steps", P, s) for s in range(1, 21)]
    offsets = np.array(moved) - paper
    assert np.all(np.abs(offsets) <= jitter) and np.all(offsets % 5.0 == 0.0)
    assert (offsets != 0).mean() > 0.5 and len({tuple(t) for t in moved}) == 20
    # both ends of the range are drawn
    assert offsets.min() == -jitter and offsets.max() == jitter
    assert step_times("steps", P, 3) == moved[2]
    assert all(step_times("noise", P, s) == paper for s in range(5))
    # the table follows the moved times, the step sizes are the test's
    t = step_times("steps", P, 3)
    tab = scenario_table("steps", OP, P, seed=3).set_index("time_s")
    for var, t_k, size in zip(STEP_ORDER, t, (3.0, 15.0, 3.0, 5.0)):
        assert tab.loc[t_k - 5.0, var] == getattr(OP, var) and \
            tab.loc[t_k, var] == pytest.approx(getattr(OP, var) + size)
    assert tab.loc[t[4], "d_f"] == pytest.approx(1.125 * P.tube.d_f)
    assert tab.loc[t[4] - 5.0, "d_f"] == P.tube.d_f


def test_steady_state_responses_agree_in_sign_with_the_grey_box_model(nominal_plant):
    """Steady-state gains of plant and model to each input: same signs."""
    from mdfpyomo.model.steady_state import solve_steady_state, steady_values

    params = load_parameters()
    plant, _ = nominal_plant
    steps = {"a_c": 5.0, "a_f": 5.0, "T_hot": 15.0, "q_f": 3.0, "X0": 5.0}
    base_m = steady_values(solve_steady_state(params).ss)
    _, m0, r0 = plant.steady_state(OP.a_c, OP.a_f)
    for name, size in steps.items():
        kw = {name: getattr(OP, name) + size}
        vm = steady_values(solve_steady_state(params, inputs=kw).ss)
        flaps = {"a_c": kw.get("a_c", OP.a_c), "a_f": kw.get("a_f", OP.a_f)}
        d = {k: v for k, v in kw.items() if k not in flaps}
        _, m1, r1 = plant.steady_state(flaps["a_c"], flaps["a_f"], d)
        plant_d = {"T_in": m1.T_in - m0.T_in, "T_out": r1.T_out - r0.T_out,
                   "X_f": r1.X_out - r0.X_out}
        model_d = {k: vm[k] - base_m[k] for k in ("T_in", "T_out", "X_f")}
        for k in plant_d:
            if abs(model_d[k]) < 1e-6:           # q_f and X0 do not move T_in
                assert abs(plant_d[k]) < 1e-6, (name, k)
            else:
                assert np.sign(plant_d[k]) == np.sign(model_d[k]), (name, k, plant_d, model_d)
                # rough size: within a factor of three
                assert 1 / 3 < plant_d[k] / model_d[k] < 3, (name, k, plant_d, model_d)
        if name in ("a_c", "a_f"):
            assert m1.F_in > m0.F_in                # more opening, more air


def test_fine_moves_are_seeded_bounded_and_make_sticky_flaps_stick():
    from mdfpyomo.plant.cli_support import add_fine_moves

    inputs = make_inputs(OP, 600.0, "none")
    a = add_fine_moves(inputs, 1.0, seed=2)
    pd.testing.assert_frame_equal(a, add_fine_moves(inputs, 1.0, seed=2))
    assert not a.equals(add_fine_moves(inputs, 1.0, seed=3))
    dev = a["a_c_cmd"] - inputs["a_c_cmd"]
    assert dev.abs().max() <= 1.0 and dev.std() > 0.2
    df = simulate_log(a, P, actuator="sticky", noise=False)
    stuck = (df["a_c_pos"] - df["a_c_cmd"]).abs()
    assert (stuck > 1e-12).any() and stuck.max() <= P.actuators.f_s + 1e-12


@pytest.mark.slow  # ~2.5 min: some 60 plant steady states at rtol 1e-9
def test_rest_flaps_put_the_plant_at_rest_at_the_set_point():
    from mdfpyomo.control.nmpc import NMPCConfig

    c = NMPCConfig()
    plant = Plant(P, actuator="perfect", op=OP)
    d = {"T_hot": OP.T_hot + 15.0}
    a_c, a_f = plant.rest_flaps(c.rest_target(13.0), d)
    y0 = plant.initialise(a_c, a_f, d)
    # rest_flaps stops within 1e-3 points of X_f (its miss check)
    assert y0["X_f"] == pytest.approx(13.0, abs=1e-3)
    for _ in range(12):
        y = plant.step(a_c, a_f, d)
    assert y["X_f"] == pytest.approx(13.0, abs=1e-3)
    # on the curve X_f = 13 %, the regulariser's choice: a neighbour along the
    # curve (more air and less hot gas per unit) costs more
    def cost(ac, af):
        return (c.w_Tref * (plant.steady_state(ac, af, d)[1].T_in - c.T_in_ref) ** 2
                + c.w_sum * (ac + af - c.sum_ref) ** 2)
    best = cost(a_c, a_f)
    for da_f in (-1.0, 1.0):
        ac = brentq(lambda x: plant.steady_state(x, a_f + da_f, d)[2].X_out - 13.0,
                    a_c - 3.0, a_c + 3.0, xtol=1e-6)
        assert cost(ac, a_f + da_f) > best
    with pytest.raises(ValueError, match="no flap pair"):
        plant.rest_flaps(c.rest_target(1.0), d)


def test_nominal_point_is_the_regulariser_target():
    """NMPCConfig's T_in_ref and sum_ref are the nominal point's (nominal.toml, plant.toml)."""
    from mdfpyomo.control.nmpc import NMPCConfig

    c = NMPCConfig()
    assert c.sum_ref == pytest.approx(OP.a_c + OP.a_f)
    _, mix_, tube = Plant(P, actuator="perfect", op=OP).steady_state(OP.a_c, OP.a_f)
    assert c.T_in_ref == pytest.approx(mix_.T_in, abs=1.0)
    assert tube.X_out == pytest.approx(OP.X_fR, abs=0.05)
    # flaps on the rising part of (13): F_in well below the plant's open-flap flow
    assert mix_.F_in < 0.92 * Plant(P, actuator="perfect", op=OP).steady_state(100.0, 100.0)[1].F_in


def test_steady_state_memo_on_disk_gives_the_same_bits_and_ignores_a_bad_file(tmp_path,
                                                                             monkeypatch):
    from mdfpyomo.plant import simulator, steady_memo

    monkeypatch.setenv(steady_memo.ENV, str(tmp_path))
    monkeypatch.setattr(simulator, "_STEADY", {})  # as a new process: nothing in memory
    a_c, a_f = OP.a_c + 0.37, OP.a_f - 0.21        # a point no other test rests at
    T1, m1, r1 = Plant(P, actuator="perfect").steady_state(a_c, a_f)
    files = list(tmp_path.glob("*.json"))
    assert len(files) == 1
    simulator._STEADY.clear()
    T2, m2, r2 = Plant(P, actuator="perfect").steady_state(a_c, a_f)  # read back from disk
    assert T2.tobytes() == T1.tobytes() and m2 == m1
    assert r2.Q_seg.tobytes() == r1.Q_seg.tobytes() and r2.X_out == r1.X_out
    # a damaged file is recomputed, not trusted
    files[0].write_text('{"key": ')
    simulator._STEADY.clear()
    T3, _, r3 = Plant(P, actuator="perfect").steady_state(a_c, a_f)
    assert T3.tobytes() == T1.tobytes() and r3.X_out == r1.X_out
    monkeypatch.setenv(steady_memo.ENV, "off")
    assert steady_memo.folder() is None
