"""The grey-box dryer block: structure, units, balances and step responses."""

import numpy as np
import pyomo.environ as pyo
import pytest
from pyomo.contrib.incidence_analysis import IncidenceGraphInterface
from pyomo.util.check_units import assert_units_consistent

from mdfpyomo import properties, solver
from mdfpyomo.excitation import make_inputs
from mdfpyomo.model.discretization import (assert_units_consistent_dae, make_horizon,
                                          sample_points, set_piecewise)
from mdfpyomo.model.dryer import DryerConfig, build_dryer
from mdfpyomo.model.initialization import initialize_from_steady_state
from mdfpyomo.model.simulate import INPUT_MAP, build_simulation, simulate_model
from mdfpyomo.model.steady_state import solve_steady_state, steady_values
from mdfpyomo.parameters import load_parameters, with_overrides

#: Ipopt's tol (mdfpyomo.solver): every equation of a converged solve holds
#: to about this residual (scaled).  A value read from the solution is exact
#: to the residual times the conditioning of the square system, hence the
#: margins of 100 below; the equations are scaled to order one by hand.
IPOPT_TOL = solver.DEFAULT_OPTIONS["tol"]


@pytest.fixture(scope="module")
def params():
    return load_parameters()


def _built(params, n=24, inputs=None, cfg=DryerConfig()):
    m = build_simulation(n, params, cfg)
    inputs = make_inputs(params.operating, 5.0 * (n + 1), "none") if inputs is None else inputs
    for var, col in INPUT_MAP.items():
        set_piecewise(getattr(m.dryer, var), inputs[col].to_numpy(), m.time)
    initialize_from_steady_state(m.dryer, params, cfg)
    return m


def _step_inputs(params, name, size, n=121, at=10):
    inputs = make_inputs(params.operating, 5.0 * n, "none")
    col = INPUT_MAP[name]
    inputs.loc[at:, col] = inputs.loc[at:, col] + size
    return inputs


@pytest.fixture(scope="module")
def step_a_c(params):
    m = _built(params, n=120, inputs=_step_inputs(params, "a_c", 5.0))
    solver.solve(m)
    return m


def test_nominal_point_in_published_ranges(params):
    v = steady_values(solve_steady_state(params).ss)
    assert 170 < v["T_in"] < 185
    assert v["X_f"] == pytest.approx(10.0, abs=0.1)
    # the published outlet range is 66-88 degC; the model runs ~5 K cooler
    # than the plant (68 degC) at the nominal point (docs/plant.md)
    assert 60 < v["T_out"] < 88
    # low openings, on the rising part of (13): F_in clearly below K_f
    assert v["F_in"] <= 0.92 * params.dryer.K_f
    assert 5 <= params.operating.a_c <= 20 and 5 <= params.operating.a_f <= 20


@pytest.mark.parametrize("wet_bulb", ["stull", "psychrometric"])
def test_units_consistent_dynamic_and_steady(params, wet_bulb):
    cfg = DryerConfig(wet_bulb=wet_bulb)
    # before collocation: the whole block
    m = pyo.ConcreteModel()
    make_horizon(m, 4)
    m.dryer = pyo.Block()
    build_dryer(m.dryer, m.time, params.dryer, cfg)
    assert_units_consistent(m)
    # after: all but pyomo.dae's own collocation equations
    assert_units_consistent_dae(build_simulation(4, params, cfg))
    assert_units_consistent(solve_steady_state(params, cfg))


def test_square_simulation_has_zero_dof_and_full_matching(params):
    m = _built(params, n=12)
    igraph = IncidenceGraphInterface(m, include_inequality=False)
    assert len(igraph.variables) == len(igraph.constraints)
    vdm, cdm = igraph.dulmage_mendelsohn()
    assert not vdm.unmatched and not cdm.unmatched
    assert not vdm.underconstrained and not cdm.overconstrained


def _balances(b, t, p):
    """Residuals of the mass, water and energy balances computed in numpy."""
    v = {n: pyo.value(getattr(b, n)[t]) for n in
         ("F_in", "F_hot", "F_amb", "F_out", "E", "W_amb", "W_out", "T_in", "T_out",
          "T_amb", "T_hot", "T_t", "q_f", "X0", "X")}
    q = v["q_f"] / 3.6
    x0, x = v["X0"] / 100, v["X"] / 100
    H = properties.enthalpy
    Q_T = ((v["T_in"] + v["T_out"]) / 2 - v["T_t"]) * p.A * pyo.value(b.U) / 1000
    e_in = v["F_in"] * H(v["T_in"], v["W_amb"]) + q * ((1 - x0) * p.C_pf + x0 * p.C_pw) * p.T_fin
    e_out = (Q_T + v["F_out"] * H(v["T_out"], v["W_out"])
             + q * (1 - x0) * p.C_pf * v["T_out"] + (q - v["E"]) * x * p.C_pw * v["T_out"])
    mix_e = (v["F_in"] * H(v["T_in"], v["W_amb"]) - v["F_amb"] * H(v["T_amb"], v["W_amb"])
             - v["F_hot"] * H(v["T_hot"], v["W_amb"]))
    return {
        "air mass": (v["F_out"] - v["F_in"] - v["E"]) / v["F_out"],
        "mixing mass": (v["F_in"] - v["F_hot"] - v["F_amb"]) / v["F_in"],
        "fibre water": (q * x0 - v["E"] - (q - v["E"]) * x) / (q * x0),
        "dry wood": (q * (1 - x0) - (q - v["E"]) * (1 - x)) / (q * (1 - x0)),
        "water vapour": (v["F_out"] * v["W_out"] - v["F_in"] * v["W_amb"] - v["E"]) / v["E"],
        "tube energy": (e_in - e_out) / e_in,
        "mixing energy": mix_e / (v["F_in"] * H(v["T_in"], v["W_amb"])),
    }


def test_balances_close_at_every_point(params, step_a_c):
    b = step_a_c.dryer
    worst = {}
    for t in step_a_c.time:
        for name, r in _balances(b, t, params.dryer).items():
            worst[name] = max(worst.get(name, 0.0), abs(r))
    assert max(worst.values()) < 100 * IPOPT_TOL, worst


def test_wall_energy_balance_integrates(params, step_a_c):
    # Integral of (10): the change of wall heat equals the integral of Q_T - Q_ins
    # (Radau is exact for the piecewise-quadratic collocation polynomial).
    b, time = step_a_c.dryer, step_a_c.time
    pts = sample_points(time)
    C = pyo.value(b.C_wall)
    stored = C * (pyo.value(b.T_t[pts[-1]]) - pyo.value(b.T_t[pts[0]]))
    # Radau weights of the 2-point rule: 3/4 at 1/3, 1/4 at 1
    flow = 0.0
    tl = list(time)
    for i in range(1, len(tl), 2):
        h = tl[i + 1] - tl[i - 1]
        net = [pyo.value(b.Q_T[tt] - b.Q_ins[tt]) for tt in (tl[i], tl[i + 1])]
        flow += h * (0.75 * net[0] + 0.25 * net[1])
    # (the quadrature is exact; what is left is the collocation residual)
    assert stored == pytest.approx(flow, rel=100 * IPOPT_TOL)


def test_run_from_steady_state_stays_there(params):
    m = _built(params, n=60)
    solver.solve(m)
    b = m.dryer
    t0 = m.time.first()
    for name in ("T_in", "T_out", "F_in", "X_f", "T_t", "X", "E"):
        var = getattr(b, name)
        vals = np.array([pyo.value(var[t]) for t in m.time])
        np.testing.assert_allclose(vals, pyo.value(var[t0]), rtol=100 * IPOPT_TOL,
                                   atol=100 * IPOPT_TOL)


def _final_change(params, name, size):
    # 250 s after the step: past the 25 s delay and the cyclone's lag, and the wall
    # (time constant ~700 s) has moved the same way
    m = _built(params, n=60, inputs=_step_inputs(params, name, size, n=61))
    solver.solve(m)
    b = m.dryer
    t0, tf = m.time.first(), m.time.last()
    return {o: pyo.value(getattr(b, o)[tf] - getattr(b, o)[t0])
            for o in ("X_f", "T_in", "F_in", "T_out")}


def test_step_signs_a_c(step_a_c):
    b, t0, tf = step_a_c.dryer, step_a_c.time.first(), step_a_c.time.last()
    assert pyo.value(b.T_in[tf] - b.T_in[t0]) > 1.0
    assert pyo.value(b.X_f[tf] - b.X_f[t0]) < -0.1


@pytest.mark.parametrize("name,size,expect", [
    ("a_f", 5.0, {"T_in": -1, "F_in": +1}),
    ("q_f", 3.0, {"X_f": +1, "T_in": 0}),
    ("X0", 5.0, {"X_f": +1, "T_in": 0}),
    ("T_hot", 15.0, {"X_f": -1, "T_in": +1}),
])
def test_step_signs(params, name, size, expect):
    d = _final_change(params, name, size)
    for out, sign in expect.items():
        if sign == 0:
            # q_f and X0 do not reach the mixing chamber
            assert abs(d[out]) < 100 * IPOPT_TOL, (name, out, d[out])
        else:
            assert np.sign(d[out]) == sign and abs(d[out]) > 1e-4, (name, out, d[out])


def test_delay_is_exactly_25_s(params, step_a_c):
    b, time = step_a_c.dryer, step_a_c.time
    t_step = 50.0  # the step enters after sample 10
    for t in time:
        if t >= 25.0:
            k = time.find_nearest_index(t - 25.0, tolerance=1e-6)
            # a linear equation with unit coefficients: its residual is Ipopt's
            assert pyo.value(b.X_delayed[t]) == pytest.approx(pyo.value(b.X[time.at(k)]),
                                                              abs=10 * IPOPT_TOL)
    X_base = pyo.value(b.X[time.first()])
    moved = [t for t in time if abs(pyo.value(b.X[t]) - X_base) > 1e-6]
    moved_delayed = [t for t in time if abs(pyo.value(b.X_delayed[t]) - X_base) > 1e-6]
    assert moved[0] > t_step and moved[0] <= t_step + 5.0
    assert moved_delayed[0] == pytest.approx(moved[0] + 25.0, abs=1e-6)


def test_psychrometric_option_solves_near_stull(params):
    v_s = steady_values(solve_steady_state(params).ss)
    v_p = steady_values(solve_steady_state(params, DryerConfig(wet_bulb="psychrometric")).ss)
    # the wet-bulb equation solved by Ipopt against bisection to 1e-10 K
    assert v_p["T_wb"] == pytest.approx(properties.psychrometric_wet_bulb(v_p["T_out"], v_p["W_out"]),
                                        abs=100 * IPOPT_TOL)
    assert abs(v_s["T_wb"] - v_p["T_wb"]) < 3.0


def test_K_f_scales_air_flow_exactly(params):
    inputs = make_inputs(params.operating, 60.0, "steps")
    a = simulate_model(inputs, params)
    b = simulate_model(inputs, with_overrides(params, {"K_f": 50.0}))
    # two Ipopt solves, each holding (13) to its tolerance
    np.testing.assert_allclose(b["F_in"] / a["F_in"], 50.0 / params.dryer.K_f,
                               rtol=100 * IPOPT_TOL)
