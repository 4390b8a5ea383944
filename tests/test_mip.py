"""The mixed-integer stick-slip model (1) and the MIP NMPC (real HiGHS, SCIP, cyipopt solves)."""

import numpy as np
import pytest
import pyomo.environ as pyo

from mdfpyomo.plant.actuators import Sticky
from mdfpyomo.plant.parameters import load_plant_parameters
from mdfpyomo.stiction.mip import StickSlipConfig, big_m_values, build_stick_slip, transform

pytest.importorskip("highspy")

PP = load_plant_parameters()
#: A scripted sequence from 30 %: small steps that stick, steps that slip up
#: and down, a reversal inside the band, steps that add up to more than
#: f_s while each is below it (the flap stays), none exactly on +-f_s.
COMMANDS = [30.0, 30.3, 30.6, 29.8, 29.0, 35.0, 34.6, 34.4, 33.7, 40.0, 40.49, 39.2, 39.4,
            39.6, 39.62, 38.75, 5.0, 100.0]


def _fixed_commands(transformation, eps=1e-3, sense=pyo.minimize, commands=COMMANDS, start=30.0):
    m = pyo.ConcreteModel()
    m.K = pyo.RangeSet(0, len(commands) - 1)
    m.u = pyo.Var(["a"], m.K, bounds=(5.0, 100.0))
    m.u0 = pyo.Var(["a"], bounds=(PP.actuators.a_min, PP.actuators.a_max))
    m.b = pyo.Block()
    cfg = StickSlipConfig(f_s=PP.actuators.f_s, transformation=transformation, eps=eps)
    build_stick_slip(m.b, ["a"], len(commands), lambda i, k: m.u[i, k], lambda i: m.u0[i], cfg)
    transform(m, m.b, cfg)
    # any objective: with u fixed the disjunctions leave one u_a feasible,
    # so pushing the positions down and up must give the same sequence
    m.obj = pyo.Objective(expr=sum(m.b.u_a["a", k] for k in m.K), sense=sense)
    for k, c in enumerate(commands):
        m.u["a", k].fix(c)
    m.u0["a"].fix(start)
    res = pyo.SolverFactory("appsi_highs").solve(m)
    assert res.solver.termination_condition == pyo.TerminationCondition.optimal
    return [m.b.u_a["a", k].value for k in m.K]


def _plant(commands=COMMANDS, start=30.0):
    act = Sticky(PP.actuators)
    act.reset(start)
    return [act(c) for c in commands]


@pytest.mark.parametrize("transformation", ["bigm", "hull"])
@pytest.mark.parametrize("sense", [pyo.minimize, pyo.maximize])
def test_disjunctions_reproduce_the_sticky_actuator_exactly(transformation, sense):
    ref = _plant()
    assert len(set(ref)) > 5  # the sequence both sticks and slips
    got = _fixed_commands(transformation, sense=sense)
    # HiGHS's feasibility tolerance (1e-7) bounds how far a solution may be
    assert got == pytest.approx(ref, abs=1e-6)


def test_on_the_band_edge_eps_picks_the_plants_choice():
    # a step of exactly f_s: the plant sticks (strict >), the disjunctions
    # allow both; eps > 0 leaves only "stuck"
    cmds = [30.5, 30.0, 29.5]
    assert _plant(cmds) == [30.0, 30.0, 30.0]
    lo = _fixed_commands("bigm", eps=0.0, sense=pyo.minimize, commands=cmds)
    hi = _fixed_commands("bigm", eps=0.0, sense=pyo.maximize, commands=cmds)
    assert lo != pytest.approx(hi, abs=1e-3)  # ambiguous without eps
    for sense in (pyo.minimize, pyo.maximize):
        got = _fixed_commands("bigm", eps=1e-4, sense=sense, commands=cmds)
        assert got == pytest.approx(_plant(cmds), abs=1e-6)


def test_big_m_values_follow_from_the_bounds():
    m = pyo.ConcreteModel()
    m.u = pyo.Var([0, 1], bounds=(5.0, 100.0))
    m.b = pyo.Block()
    cfg = StickSlipConfig(f_s=0.5, lo=0.0, hi=100.0)
    build_stick_slip(m.b, ["a"], 2, lambda i, k: m.u[k], lambda i: 30.0, cfg)
    ms = big_m_values(m.b, cfg)
    assert ms[m.b.stuck["a", 1].band_hi_eqn][1] == pytest.approx(99.5)
    assert ms[m.b.up["a", 1].slip_eqn][0] == pytest.approx(-100.501)
    assert ms[m.b.down["a", 0].follow_eqn] == pytest.approx((-100.0, 100.0))
    with pytest.raises(ValueError, match="transformation"):
        StickSlipConfig(f_s=0.5, transformation="cuts")


# --------------------------------------------------------------- the MIP NMPC
def _mip_loop(solver, duration, time_limit):
    from mdfpyomo.control.mip_nmpc import MIPConfig
    from mdfpyomo.loop.runner import LoopConfig, run_loop
    from mdfpyomo.parameters import load_parameters

    cfg = LoopConfig(method="mip", duration=duration, progress=False,
                     mip=MIPConfig(solver=solver, time_limit=time_limit))
    return run_loop(cfg, load_parameters())


def _check_mip_loop(r, steps):
    ts = r.timeseries
    assert len(ts) == steps
    assert (ts["mip_status"].astype(str) != "").all()
    ok = ts["mip_fallback"] == "none"
    assert ok.all()  # the candidates give an incumbent at every step
    # model (1) in the problem predicts what the plant's sticky flaps do with
    # the move sent (eps = 1e-3 keeps the solvers' 1e-6 off the band edge)
    for i in ("a_c", "a_f"):
        assert ts.loc[ok, f"{i}_pos"].to_numpy() == pytest.approx(
            ts.loc[ok, f"mip_pred_{i}"].to_numpy(), abs=1e-4)
    # the applied objective never exceeds that of (17)'s plan played through model (1),
    # and it is the best candidate's unless the solver found a lower one
    obj, smooth = ts["mip_objective"].to_numpy(), ts["mip_smooth_objective"].to_numpy()
    assert np.isfinite(obj).all() and np.isfinite(smooth).all()
    assert (obj <= smooth + 1e-6 + 1e-6 * np.abs(smooth)).all()
    cands = ts[[f"mip_{n}_objective" for n in ("smooth", "stuck", "shifted", "relaxation")]]
    by_candidate = (ts["mip_source"] == "candidate").to_numpy()
    assert obj[by_candidate] == pytest.approx(np.nanmin(cands.to_numpy(), axis=1)[by_candidate])
    assert set(ts["mip_candidate"]) <= {"smooth", "stuck", "shifted", "relaxation"}
    mip = r.metrics["mip"]
    assert mip["steps_worse_than_smooth"] == 0 and mip["steps_with_smooth_objective"] == steps
    assert sum(mip["candidates"].values()) == steps
    assert mip["steps"] == steps and sum(mip["fallbacks"].values()) == steps
    assert sum(mip["statuses"].values()) == steps
    assert mip["time_limit_hits"] == int(ts["mip_time_limit_hit"].sum())


# 11 s of CPU (85 s under load): SCIP's MINLP in a closed loop; the MIQP closed loop
# (test_miqp.py) checks the same predictions of the sticky plant by default
@pytest.mark.slow
def test_mip_closed_loop_with_scip_predicts_the_sticky_plant():
    pytest.importorskip("pyscipopt")
    # the default 4 s: each candidate NLP has it as max_cpu_time, ample on a loaded machine
    _check_mip_loop(_mip_loop("scip", 10.0, 4.0), 2)


@pytest.mark.slow
def test_mip_closed_loop_with_mindtpy():
    _check_mip_loop(_mip_loop("mindtpy", 20.0, 4.0), 4)


@pytest.fixture(scope="module")
def minlp():
    """A MINLP NMPC (SCIP's model) at the nominal rest, and a function solving one step."""
    pytest.importorskip("pyscipopt")
    from mdfpyomo.control.mip_nmpc import MINLPConfig, MIPNMPC
    from mdfpyomo.loop.model_plant import ModelPlant
    from mdfpyomo.parameters import load_parameters

    P = load_parameters()
    OP = P.operating
    dist = {"q_f": OP.q_f, "T_amb": OP.T_amb, "W_amb": OP.W_amb, "T_hot": OP.T_hot}
    est = {"X0": OP.X0, "gamma1": P.dryer.gamma1, "K_f": P.dryer.K_f, "K_T": P.dryer.K_T}
    plant = ModelPlant(P, {"a_c": OP.a_c, "a_f": OP.a_f, **dist, "X0": OP.X0})
    pos = {"a_c": OP.a_c, "a_f": OP.a_f}
    plant.step(pos, {**dist, "X0": OP.X0})
    # 4 s: the candidate NLPs' max_cpu_time, ample on a loaded machine
    ctl = MIPNMPC(P, mip=MINLPConfig(solver="scip", time_limit=4.0))

    def step(u_prev, X_fR=11.0):
        tv = plant.true_values()
        return ctl.solve({"T_t": tv["T_t"], "X_f": tv["X_f"]},
                         plant.X_history(ctl.history_offsets()), pos, u_prev, dist, est, X_fR)

    return ctl, step, pos


def test_minlp_a_stuck_tail_is_the_steady_state(minlp):
    ctl, step, pos = minlp
    step(pos)  # this execution's numbers, loaded and held
    H_c = ctl.cfg.H_c
    # every move stuck: the dryer holds the measured positions over the whole
    # horizon, so the steady-state target must be at them, although the
    # regulariser (the nominal flaps are not its resting point) pulls it away
    for (y_stuck, y_up, y_down) in ctl._binaries.values():
        y_stuck.set_value(1)
        y_up.set_value(0)
        y_down.set_value(0)
    stats = ctl.kept.solve()
    assert stats.success
    m = ctl.m
    for i in ("a_c", "a_f"):
        u_s = getattr(m.ss, i)[0].value
        assert m.stick.u_a[i, H_c].value == pytest.approx(u_s, abs=1e-6)
        assert u_s == pytest.approx(pos[i], abs=1e-4)  # Ipopt on M = 100 rows; f_s = 0.5


def test_time_limit_without_incumbent_falls_back_to_the_plan_then_holds(minlp):
    import dataclasses

    ctl, step, pos = minlp
    ctl._initialised = False
    ctl._have_solution = False
    keep = ctl.mip
    first = step(pos)
    assert first.success and first.fallback == "none" and first.plan.shape == (10, 2)
    # no candidates and 1 ms for SCIP: no incumbent, a real time-limit hit
    ctl.mip = dataclasses.replace(ctl.mip, pattern_nlp=False, time_limit=1e-3,
                                  min_solver_s=1e-3)
    late = step(first.u)
    assert not late.success and late.status == "maxTimeLimit"
    assert late.fallback == "shifted-plan" and late.columns["mip_time_limit_hit"]
    assert [late.u["a_c"], late.u["a_f"]] == pytest.approx(list(first.plan[1]))
    ctl._last_plan = None  # as before any solution: nothing to shift
    held = step(late.u)
    assert held.fallback == "hold" and held.u == pytest.approx(late.u)
    ctl.mip = keep


# --------------------------------------------------------- the tanh model (2)-(3)
def test_tanh_model_approaches_model_1_for_a_sharp_tau():
    from mdfpyomo.stiction.tanh_model import TanhModelConfig, build_tanh_model

    # every step at least 0.25 % from the band edge: tanh(tau 0.25) = 1 - 4e-9
    # at tau = 40 / %, so (2)-(3) give model (1) to ~1e-8 %; at tau = 2 / %
    # (the smooth end) the small steps leak through
    cmds = [30.2, 29.8, 31.0, 31.2, 30.0, 35.0, 34.8, 34.0, 34.25]
    assert len(set(_plant(cmds))) == 4
    for tau, close in ((40.0, True), (2.0, False)):
        m = pyo.ConcreteModel()
        m.K = pyo.RangeSet(0, len(cmds) - 1)
        m.u = pyo.Var(m.K, initialize=lambda m, k: cmds[k])
        m.u.fix()
        m.b = pyo.Block()
        build_tanh_model(m.b, ["a"], len(cmds), lambda i, k: m.u[k], lambda i: 30.0,
                         TanhModelConfig(f_s=PP.actuators.f_s, tau=tau))
        m.obj = pyo.Objective(expr=0.0)
        res = pyo.SolverFactory("cyipopt").solve(m, options={"print_level": 0, "tol": 1e-10})
        assert pyo.check_optimal_termination(res)
        got = [m.b.u_a["a", k].value for k in m.K]
        if close:
            assert got == pytest.approx(_plant(cmds), abs=1e-5)
        else:
            assert max(abs(g - p) for g, p in zip(got, _plant(cmds))) > 0.05
    with pytest.raises(ValueError, match="too sharp"):
        TanhModelConfig(f_s=0.5, tau=100.0)


def test_a_stuck_first_move_is_kept_inside_the_band():
    from mdfpyomo.stiction.mip import inside_band

    cfg = StickSlipConfig(f_s=0.5)  # eps 1e-3
    got = inside_band({"a_c": 30.5000009, "a_f": 19.4999991, "x": 41.2},
                      {"a_c": 30.0, "a_f": 20.0, "x": 40.0},
                      {"a_c": True, "a_f": True, "x": False}, cfg)
    assert got == pytest.approx({"a_c": 30.499, "a_f": 19.501, "x": 41.2}, abs=1e-12)
    # a stuck move well inside the band is left alone
    assert inside_band({"a_c": 30.2}, {"a_c": 30.0}, {"a_c": True}, cfg) == {"a_c": 30.2}
    # what the plant's actuator does with the kept command: it stays
    act = Sticky(PP.actuators)
    act.reset(30.0)
    assert act(got["a_c"]) == 30.0 and act(30.5000009) != 30.0


def test_playing_model_1_gives_the_plants_positions_and_the_disjuncts():
    from mdfpyomo.stiction.mip import play_stick_slip

    played = play_stick_slip(30.0, COMMANDS, StickSlipConfig(f_s=PP.actuators.f_s))
    assert [p for p, _ in played] == _plant()
    states = [s for _, s in played]
    # 30.3 sticks (0.3 from 30); 30.6 slips up (0.6); 29.8 and 29.0 down; 35.0 up;
    # 34.6 sticks; 5.0 down and 100.0 up at the ends of the travel
    assert states[:7] == ["stuck", "stuck", "up", "down", "down", "up", "stuck"]
    assert states[-1] == "up" and states[-2] == "down"
    prev = [30.0] + [p for p, _ in played[:-1]]
    assert all((s == "stuck") == (p == q) for (p, s), q in zip(played, prev))


# ------------------------------------------------------ the candidate incumbents
def _toy_solver(r, w_u=0.01, start=30.0):
    """The fixed-pattern NLP of a toy problem: one flap, 3 moves and u_s, cost sum (u_a - r)^2."""
    from mdfpyomo.stiction.mip import DISJUNCTS

    cfg = StickSlipConfig(f_s=0.5)
    m = pyo.ConcreteModel()
    m.K = pyo.RangeSet(0, 3)
    m.u = pyo.Var(m.K, bounds=(5.0, 100.0), initialize=start)  # u(3) is u_s
    m.b = pyo.Block()
    build_stick_slip(m.b, ["a"], 4, lambda i, k: m.u[k], lambda i: start, cfg)
    transform(m, m.b, cfg)
    m.tail_eqn = pyo.Constraint(expr=m.b.u_a["a", 3] == m.u[3])
    m.obj = pyo.Objective(expr=sum((m.b.u_a["a", k] - r[k]) ** 2 for k in m.K)
                          + w_u * sum((m.u[k] - (start if k == 0 else m.u[k - 1])) ** 2
                                      for k in range(3)))
    calls = []

    def solve(pattern):
        calls.append(pattern.states)
        for k in m.K:
            m.u[k].set_value(pattern.commands[k, 0])
            m.b.u_a["a", k].set_value(pattern.positions[k, 0])
            for d in DISJUNCTS:
                getattr(m.b, d)["a", k].binary_indicator_var.fix(int(pattern.states[k][0] == d))
        res = pyo.SolverFactory("cyipopt").solve(m, options={"print_level": 0, "tol": 1e-10})
        if not pyo.check_optimal_termination(res):
            return float("nan"), None
        return pyo.value(m.obj), [m.u[k].value for k in m.K]

    return solve, cfg, calls


#: Each candidate's commands (u(0..2), u_s) from 30 %, with distinct patterns.
TOY_PLANS = {"smooth": [32.0, 32.0, 32.0, 32.0],       # up, stuck, stuck, stuck
             "stuck": [30.0, 30.0, 30.0, 30.0],        # stuck throughout
             "shifted": [30.0, 32.0, 32.0, 32.0],      # stuck, up, stuck, stuck
             "relaxation": [32.0, 30.0, 32.0, 32.0]}   # up, down, up, stuck


@pytest.mark.parametrize("winner,r", [
    ("stuck", [30.2, 30.2, 30.2, 30.2]),        # every slip costs more than 0.2 % off
    ("smooth", [33.0, 33.0, 33.0, 33.0]),       # one move up at once
    ("shifted", [30.0, 33.0, 33.0, 33.0]),      # one move up, a sample later
    ("relaxation", [33.0, 30.0, 33.0, 33.0]),   # up, back down, up again
])
def test_each_candidate_wins_where_its_pattern_is_best(winner, r):
    import numpy as np

    from mdfpyomo.control.mip_candidates import choose

    solve, cfg, calls = _toy_solver(r)
    plans = {n: np.array(c)[:, None] for n, c in TOY_PLANS.items()}
    out = choose(plans, np.array([30.0]), cfg, solve)
    assert out.best == winner and len(calls) == 4
    assert out.objective == pytest.approx(min(out.objectives.values()))
    # the winner tracks r, paying little more than w_u du^2 of its moves (3 x 3 % at most)
    assert out.objective < 0.3
    assert all(out.objectives[n] > out.objective + 1e-3 for n in TOY_PLANS if n != winner)


def test_candidates_of_one_pattern_are_solved_once_and_a_stuck_tail_holds():
    import numpy as np

    from mdfpyomo.control.mip_candidates import choose, play

    solve, cfg, calls = _toy_solver([30.2] * 4)
    # the smooth plan's moves all inside the band: played, it is the stuck pattern,
    # and its u_s (0.4 above) becomes the held position (the tail is the steady state)
    smooth = np.array([30.1, 30.2, 30.3, 30.4])[:, None]
    p = play(smooth, [30.0], cfg)
    assert p.states == (("stuck",),) * 4 and p.commands[-1, 0] == 30.0
    out = choose({"smooth": smooth, "stuck": np.full((4, 1), 30.0)}, np.array([30.0]), cfg,
                 solve)
    assert len(calls) == 1 and out.best == "smooth"
    assert out.objectives["stuck"] == out.objectives["smooth"]
    assert np.isnan(out.objectives["shifted"]) and np.isnan(out.objectives["relaxation"])
