"""The stiction terms (mdfpyomo.stiction) on hand-computed numbers."""

import math

import numpy as np
import pyomo.environ as pyo
import pytest
from pyomo.util.check_units import assert_units_consistent

from mdfpyomo.parameters import ParameterError
from mdfpyomo.plant.actuators import Sticky
from mdfpyomo.plant.parameters import ActuatorParameters
from mdfpyomo.stiction.deadband import DeadbandConfig, J_u, build_deadband_penalty, deadband_L
from mdfpyomo.stiction.settings import load_compensation
from mdfpyomo.stiction.smoothing import eta
from mdfpyomo.stiction.windup import (ExternalWindup, WindupConfig, build_mpc_windup, chi_value,
                                      windup_update)

F_S = 0.5
DB = DeadbandConfig()  # the paper's mu 0.02, tau1 2000, tau2 100; eps 0.0025


def test_eta_inside_on_and_outside_the_band():
    # eta(0) = tanh(tau f_s); at +-f_s one tanh is 0 and the other ~1
    assert eta(0.0, F_S, 2.0) == pytest.approx(math.tanh(1.0), rel=1e-12)
    assert eta(0.0, F_S, 100.0) == pytest.approx(1.0, abs=1e-15)
    for du in (F_S, -F_S):
        assert eta(du, F_S, 10.0) == pytest.approx(0.5 * math.tanh(10.0), rel=1e-12)
    assert eta(5.0, F_S, 100.0) == pytest.approx(0.0, abs=1e-15)
    assert eta(-5.0, F_S, 100.0) == pytest.approx(0.0, abs=1e-15)
    # the same formula as a Pyomo expression
    m = pyo.ConcreteModel()
    m.x = pyo.Var(initialize=0.3)
    assert pyo.value(eta(m.x, F_S, 10.0)) == pytest.approx(
        0.5 * (math.tanh(8.0) + math.tanh(2.0)), rel=1e-12)


def test_deadband_L_has_the_shape_of_fig4():
    mu = DB.mu
    # du = 0: mu (tanh(-eps tau1) + tanh(f_s^2 tau2)) = mu (1 - tanh 5), nearly 0
    assert deadband_L(0.0, F_S, DB) == pytest.approx(mu * (math.tanh(25.0) - math.tanh(5.0)),
                                                     rel=1e-9)
    assert deadband_L(0.0, F_S, DB) < 1e-4 * mu
    # the plateau 2 mu inside the band, half height on its edges, 0 beyond f_s
    for du in (0.1, 0.25, -0.4):
        assert deadband_L(du, F_S, DB) == pytest.approx(2 * mu, rel=1e-6)
    assert deadband_L(math.sqrt(DB.eps), F_S, DB) == pytest.approx(
        mu * math.tanh((F_S ** 2 - DB.eps) * DB.tau2), rel=1e-9)
    assert deadband_L(F_S, F_S, DB) == pytest.approx(
        mu * math.tanh((F_S ** 2 - DB.eps) * DB.tau1), rel=1e-9)
    for du in (1.0, -2.0, 5.0):
        assert abs(deadband_L(du, F_S, DB)) < 1e-12
    grid = np.linspace(-1, 1, 401)
    np.testing.assert_allclose(deadband_L(grid, F_S, DB), deadband_L(-grid, F_S, DB))


def test_J_u_has_the_shape_of_fig5():
    w_u = 3.0
    # a step of 2 mu w_u on top of the parabola inside the band, then a drop
    # beyond f_s: the smallest move that sticks is dearer than one just past f_s
    assert J_u(0.3, w_u, F_S, DB) == pytest.approx(w_u * (2 * DB.mu + 0.09), rel=1e-6)
    grid = np.linspace(0.4, 0.7, 3001)
    J = J_u(grid, w_u, F_S, DB)
    k = int(np.argmin(J[grid > 0.49])) + int(np.sum(grid <= 0.49))
    assert 0.5 < grid[k] < 0.6  # a local minimum just beyond f_s
    assert J[k] < J_u(0.49, w_u, F_S, DB)
    assert J_u(1.0, w_u, F_S, DB) == pytest.approx(w_u, rel=1e-9)


def test_deadband_block_matches_the_formula_and_evaluates_far_out():
    """The NLP form (exp instead of tanh) equals (23) and has finite derivatives at du = 5."""
    m = pyo.ConcreteModel()
    m.flaps = pyo.Set(initialize=["a"])
    m.moves = pyo.RangeSet(0, 1)
    m.du = pyo.Var(m.flaps, m.moves, initialize=0.0, bounds=(-5, 5), units=pyo.units.percent)
    J_p = build_deadband_penalty(m, m.flaps, m.moves, m.du, 3.0, F_S, DB)
    for v0, v1 in ((0.0, 0.25), (5.0, -0.6), (0.05, 0.5)):
        m.du["a", 0].set_value(v0)
        m.du["a", 1].set_value(v1)
        want = 3.0 * (deadband_L(v0, F_S, DB) + deadband_L(v1, F_S, DB))
        assert pyo.value(J_p) == pytest.approx(want, rel=1e-9, abs=1e-15)
    m.obj = pyo.Objective(expr=J_p)
    from pyomo.contrib.pynumero.interfaces.pyomo_nlp import PyomoNLP

    nlp = PyomoNLP(m)
    nlp.set_primals(np.array([5.0, -5.0]))
    assert np.isfinite(nlp.evaluate_grad_objective()).all()
    assert np.isfinite(nlp.evaluate_hessian_lag().toarray()).all()
    assert_units_consistent(m)


def test_chi_update_on_stuck_and_moving_samples():
    """(20)-(21): K 0.8, tau 100, f_s 0.5; the flap at rest at 10 %, decisions scripted."""
    cfg = WindupConfig(K=0.8)
    u0, chi0 = 10.0, 10.0
    sent, pos = [], []
    for u in (10.3, 10.3, 10.3, 12.0):
        chi = chi_value(u, u0, chi0, F_S, cfg)
        u0, chi0 = windup_update(chi, chi0, F_S, cfg)
        sent.append(chi)
        pos.append(chi0)
    # 1: no memory, chi = u; a move of 0.3 sticks: chi_0 stays 10
    assert sent[0] == pytest.approx(10.3, abs=1e-12)
    assert pos[0] == pytest.approx(10.0, abs=1e-6)
    # 2: eta(0.3) ~ 1, chi = 10.3 + 0.8 * 0.3 = 10.54; 0.54 > f_s moves: chi_0 = chi
    assert sent[1] == pytest.approx(10.54, abs=1e-9)
    assert pos[1] == sent[1]
    # 3: the flap reached chi: nothing left to compensate, chi = u; 10.3
    #    is 0.24 below the flap: it sticks
    assert sent[2] == pytest.approx(10.3, abs=1e-9)
    assert pos[2] == pytest.approx(pos[1], abs=1e-9)
    # 4: memory -0.24 * 0.8 lowers the big move; it moves (chi_0 = chi)
    assert sent[3] == pytest.approx(12.0 + 0.8 * (sent[2] - pos[2]), abs=1e-9)
    assert pos[3] == pytest.approx(sent[3], abs=1e-12)


def test_mpc_windup_block_units_and_first_move_only():
    m = pyo.ConcreteModel()
    m.flaps = pyo.Set(initialize=["a_c"])
    m.moves = pyo.RangeSet(0, 2)
    m.u = pyo.Var(m.flaps, m.moves, initialize=20.0, units=pyo.units.percent)
    cfg = WindupConfig(K=0.8)
    build_mpc_windup(m, m.flaps, m.moves, m.u, F_S, cfg)
    m.u0["a_c"].set_value(10.3)
    m.chi0["a_c"].set_value(10.0)
    m.eta["a_c"].set_value(eta(0.3, F_S, cfg.tau))
    assert pyo.value(m.chi["a_c", 0]) == pytest.approx(chi_value(20.0, 10.3, 10.0, F_S, cfg))
    assert pyo.value(m.chi["a_c", 0]) == pytest.approx(20.24, abs=1e-9)
    assert pyo.value(m.chi["a_c", 1]) == 20.0 and pyo.value(m.chi["a_c", 2]) == 20.0
    assert_units_consistent(m)


def test_external_windup_on_a_stuck_flap_resets_when_it_moves():
    """(18) with K 0.8 before model (1) (f_s 0.5): a held command of 10.3 % on a flap at 10 %."""
    flap = Sticky(ActuatorParameters(f_s=0.5, S=1.0, J=0.5, a_min=5.0, a_max=100.0))
    flap.reset(10.0)
    comp = ExternalWindup(WindupConfig(K=0.8))
    sent, pos, memory = [], [], []
    for _ in range(5):
        u_c = comp(10.3)
        comp.observe(flap(u_c))
        sent.append(u_c)
        pos.append(flap.position)
        memory.append(comp.memory)
    np.testing.assert_allclose(sent, [10.3, 10.54, 10.3, 10.108, 9.9544], atol=1e-12)
    np.testing.assert_allclose(pos, [10.0, 10.54, 10.54, 10.54, 9.9544], atol=1e-12)
    # the reset: once the flap is at its command the memory is 0 and u passes through
    assert memory[1] == 0.0 and memory[4] == 0.0
    assert memory[0] == pytest.approx(0.3) and memory[3] == pytest.approx(-0.432)
    assert comp(10.3) == 10.3


@pytest.mark.parametrize("K, moves", [(0.8, False), (1.0, True)])
def test_windup_gain_below_one_leaves_a_dead_zone(K, moves):
    """A command held 0.08 % off a stuck flap (f_s 0.5): (18) and (20)-(21) with K < 1
    converge to a residual 0.08 / (1 - K) = 0.4 < f_s and never move it; K = 1
    integrates the residual and moves the flap within f_s / 0.08 samples."""
    flap = Sticky(ActuatorParameters(f_s=0.5, S=1.0, J=0.5, a_min=5.0, a_max=100.0))
    flap.reset(10.0)
    ext = ExternalWindup(WindupConfig(K=K))
    cfg = WindupConfig(K=K)
    u0, chi0, chi_moved = 10.0, 10.0, False
    for _ in range(30):
        ext.observe(flap(ext(10.08)))
        chi = chi_value(10.08, u0, chi0, F_S, cfg)
        u0, chi0 = windup_update(chi, chi0, F_S, cfg)
        chi_moved |= abs(chi0 - 10.0) > 0.1
    assert (flap.position != 10.0) == moves
    assert chi_moved == moves
    if not moves:
        assert ext.memory == pytest.approx(0.08 / (1 - K), abs=1e-3)


def test_settings_from_toml_and_set(tmp_path):
    c = load_compensation()
    assert (c.windup.K, c.deadband.mu, c.deadband.tau1, c.deadband.tau2) == (0.838, 0.02, 2000, 100)
    assert c.deadband.origin == "position"
    c = load_compensation(overrides={"K": "0.5", "eps": "0.01", "origin": "command"})
    assert c.windup.K == 0.5 and c.deadband.eps == 0.01 and c.deadband.origin == "command"
    with pytest.raises(ParameterError, match=r"--set Kx=1: unknown compensation setting 'Kx'"):
        load_compensation(overrides={"Kx": "1"})
    with pytest.raises(ParameterError, match=r"K = 1.5 is outside \(0, 1\]"):
        load_compensation(overrides={"K": "1.5"})
    with pytest.raises(ParameterError, match="mu = 'abc' is not a number"):
        load_compensation(overrides={"mu": "abc"})
    bad = tmp_path / "c.toml"
    bad.write_text("[compensation]\ntau2 = -1\n")
    with pytest.raises(ParameterError, match=f"{bad}: tau2 = -1 is outside"):
        load_compensation(bad)


def test_table_files_hold_mean_sd_and_the_papers_values(tmp_path):
    """table.csv / table.md of Table II from two runs per method (numbers made up here)."""
    import pandas as pd

    from mdfpyomo.loop.outputs import METRIC_KEYS
    from mdfpyomo.loop.runner import LoopResult
    from mdfpyomo.loop.tables import write_tables

    t = np.arange(0.0, 50.0, 5.0)
    ts = pd.DataFrame({"time_s": t, "X_fR": 10.0, "X_f_true": 10.1, "T_in": 180.0,
                       "a_c_pos": 13.0, "a_f_pos": 12.0})
    results = {}
    for j, m in enumerate(("perfect", "db-penalty")):
        for seed, ise in ((0, 90.0 + j), (1, 100.0 + j)):
            metrics = {k: 1.0 for k in METRIC_KEYS} | {"ISE": ise, "Te95_s": math.nan}
            results[m, seed] = LoopResult(timeseries=ts, metrics=metrics, events=[])
    summary = {"runs": 4, "ran": 4, "seeds": 2, "duration_s": 50.0, "wall_s": 12.0,
               "workers": 2, "where": "dask LocalCluster"}
    write_tables("table2", results, summary, tmp_path)
    df = pd.read_csv(tmp_path / "table.csv", index_col="metric")
    assert df.loc["ISE", "perfect"] == 95.0 and df.loc["ISE", "db-penalty"] == 96.0
    assert df.loc["ISE", "perfect_std"] == pytest.approx(math.sqrt(50.0))
    assert df.loc["ISE", "perfect_paper"] == 96.5 and df.loc["ISE", "db-penalty_paper"] == 94.4
    assert math.isnan(df.loc["Te95_s", "perfect"])  # Table II has no Te, nor do the runs
    md = (tmp_path / "table.md").read_text()
    assert "| ISE | 95 ± 7.1 (96.5) | 96 ± 7.1 (94.4) |" in md
    assert "wall time 12 s on 2 worker(s): dask LocalCluster" in md
    assert (tmp_path / "figure.png").stat().st_size > 10_000
