"""The linearised, condensed MIQP of model (1) (real Gurobi and SCIP solves)."""

import dataclasses

import numpy as np
import pytest
import pyomo.environ as pyo

pytest.importorskip("gurobipy")
pytest.importorskip("pyscipopt")

from mdfpyomo.control.mip_config import MIPConfig  # noqa: E402
from mdfpyomo.control.miqp_nmpc import (CondensedMIQP, MIQPConfig, MIQPNMPC, build_miqp,  # noqa: E402
                                        first_move, solve_miqp)
from mdfpyomo.control.scip import Scip  # noqa: E402
from mdfpyomo.loop.model_plant import ModelPlant  # noqa: E402
from mdfpyomo.parameters import load_parameters  # noqa: E402

P = load_parameters()
OP = P.operating
DIST = {"q_f": OP.q_f, "T_amb": OP.T_amb, "W_amb": OP.W_amb, "T_hot": OP.T_hot}
EST = {"X0": OP.X0, "gamma1": P.dryer.gamma1, "K_f": P.dryer.K_f, "K_T": P.dryer.K_T}
POS = {"a_c": OP.a_c, "a_f": OP.a_f}
GUROBI = MIQPConfig(solver="gurobi")


def test_scip_keeps_the_constant_of_a_ranged_constraint():
    # Pyomo 6.11 + PySCIPOpt 6.3 shift only one side by the body's constant:
    # 10 <= x <= 60 became infeasible (lhs 160 > rhs 60)
    m = pyo.ConcreteModel()
    m.x = pyo.Var(bounds=(-100, 100))
    m.c = pyo.Constraint(expr=pyo.inequality(160, m.x + 150, 210))
    m.o = pyo.Objective(expr=m.x)
    res = Scip().solve(m, solver_options={"display/verblevel": 0})
    assert res.incumbent_objective == pytest.approx(10.0)
    m.o.sense = pyo.maximize
    assert Scip().solve(m, solver_options={"display/verblevel": 0}).incumbent_objective == \
        pytest.approx(60.0)


def _hand_made(target_offset=0.3, H_c=2):
    """A hand-made MIQP: the cost pulls each u_s ``target_offset`` % above its position."""
    pos = {"a_c": 20.0, "a_f": 30.0}
    n = 2 * H_c + 4
    target = np.zeros(n)
    Q = np.zeros((n, n))
    for j, i in enumerate(("a_c", "a_f")):
        a = 2 * (H_c + 1) + j  # u_s of flap j
        Q[a, a] = 1.0
        target[a] = pos[i] + target_offset
    cfg = {"w_u": 0.5, "w_sp": 1.0, "w_soft": 1000.0, "T_in_min": 160.0, "T_in_max": 210.0,
           "u_min": 5.0, "u_max": 100.0, "du_max": 5.0}
    z0 = np.tile([pos["a_c"], pos["a_f"]], H_c + 2)
    weak = np.full(n, 1e-3)  # outputs that hardly depend on the flaps (no constant rows)
    return CondensedMIQP(H_c=H_c, z0=z0, Q=Q, g=-2.0 * Q @ target, const=float(target @ Q @ target),
                         T_in0=np.array([180.0]), S_T=weak[None, :], X_fs0=11.0,
                         S_Xfs=weak, T_ins0=180.0, S_Ts=weak, pos0=pos,
                         u_prev=dict(pos), X_fR=11.0, cfg=cfg, f_s=0.5)


def test_the_loop_settings_give_each_formulation_its_own_config():
    from mdfpyomo.control.mip_nmpc import MINLPConfig

    loop = MIPConfig(solver="scip", formulation="miqp", rel_gap=1e-4, time_limit=3.0)
    assert loop.miqp() == MIQPConfig(solver="scip", rel_gap=1e-4, time_limit=3.0)
    assert MIPConfig(solver="pattern").minlp() == MINLPConfig(solver="pattern")
    with pytest.raises(ValueError, match="does not take the miqp"):
        MIQPConfig(solver="mindtpy")
    with pytest.raises(ValueError, match="does not take the minlp"):
        MINLPConfig(solver="gurobi")
    with pytest.raises(ValueError, match="formulation"):
        MIQPNMPC.__init__(object.__new__(MIQPNMPC), P, mip=MIPConfig(solver="scip"))


def test_a_stuck_tail_puts_the_steady_state_at_the_held_position():
    p = _hand_made(0.3)
    q = build_miqp(p, form="objective")
    H_c = p.H_c
    # the last move (u_s) stuck: the dryer holds u_a(H_c - 1) from H_c on, so
    # the steady state must be there, although the cost wants it 0.3 % higher
    for i in ("a_c", "a_f"):
        q.stick.stuck[i, H_c].binary_indicator_var.fix(1)
    status, obj, bound, found = solve_miqp(q, "gurobi", 30.0, rel_gap=1e-9)
    assert found
    for i in ("a_c", "a_f"):
        held = q.stick.u_a[i, H_c - 1].value
        assert q.stick.u_a[i, H_c].value == pytest.approx(held, abs=1e-6)
        assert q.u_s[i].value == pytest.approx(held, abs=1e-6)
    assert obj == pytest.approx(2 * 0.3 ** 2, abs=1e-4)
    # free binaries: slipping the tail past f_s + eps is cheaper (0.201^2 each, and
    # w_sp times X_fs's weak 1e-3 per % on the tail and u_s of both flaps)
    for i in ("a_c", "a_f"):
        q.stick.stuck[i, H_c].binary_indicator_var.unfix()
    status, obj, bound, found = solve_miqp(q, "gurobi", 30.0, rel_gap=1e-9)
    assert found and obj == pytest.approx(2 * 0.201 ** 2 + 4 * 0.501e-3, abs=1e-5)
    for i in ("a_c", "a_f"):
        assert q.u_s[i].value == pytest.approx(q.stick.u_a[i, H_c].value, abs=1e-6)
        assert q.u_s[i].value == pytest.approx(p.pos0[i] + 0.501, abs=1e-5)


def test_a_kept_model_updated_gives_a_new_builds_optimum():
    from mdfpyomo.control.miqp_nmpc import update_miqp

    first, second = _hand_made(0.3), _hand_made(2.0)
    kept = build_miqp(first, form="objective")
    assert solve_miqp(kept, "gurobi", 30.0, rel_gap=1e-9)[3]
    update_miqp(kept, second)
    fresh = build_miqp(second, form="objective")
    got = [solve_miqp(q, "gurobi", 30.0, rel_gap=1e-9) for q in (kept, fresh)]
    assert got[0][3] and got[1][3]
    assert got[0][1] == pytest.approx(got[1][1], abs=1e-8)
    for i in ("a_c", "a_f"):  # 2 % above: both slip the tail there
        assert kept.u_s[i].value == pytest.approx(fresh.u_s[i].value, abs=1e-6)
        assert kept.u_s[i].value == pytest.approx(second.pos0[i] + 2.0, abs=1e-2)
    with pytest.raises(ValueError, match="differ"):
        update_miqp(kept, _hand_made(0.3, H_c=3))


@pytest.fixture(scope="module")
def rest():
    """A MIQP NMPC at the nominal steady state, and the numbers of one execution."""
    plant = ModelPlant(P, {**POS, **DIST, "X0": OP.X0})
    plant.step(POS, {**DIST, "X0": OP.X0})
    ctl = MIQPNMPC(P, mip=GUROBI)
    tv = plant.true_values()
    state = {"T_t": tv["T_t"], "X_f": tv["X_f"]}
    return ctl, plant, state


def _linearised(ctl, state, plant, z):
    x = ctl.kept.read_primals()
    ctl._load_numbers(x, state, plant.X_history(ctl.history_offsets()), POS, POS, DIST, EST,
                      OP.X_fR)
    H_c = ctl.cfg.H_c
    x[ctl._in_cols] = np.concatenate([z[:2 * H_c], z[-2:]])
    return ctl._linearise(x)


def test_sensitivities_predict_the_collocated_dryer(rest):
    ctl, plant, state = rest
    ctl.initialise(POS, DIST, EST)
    H_c, st, out = ctl.cfg.H_c, ctl._states, ctl._out
    z0 = ctl._shifted_point(POS)
    x0, S, _ = _linearised(ctl, state, plant, z0)
    # the dryer's outputs do not depend on the steady state's input, X_fs not
    # on the tail, and the first H_c samples not on the tail either
    tail, ss = slice(2 * H_c, 2 * H_c + 2), slice(2 * H_c + 2, 2 * H_c + 4)
    assert np.abs(S[out["X_f"]][:, ss]).max() == 0.0
    assert np.abs(S[out["X_fs"], tail]).max() == 0.0
    assert np.abs(S[out["X_f"][:H_c], tail]).max() < 1e-12
    assert np.abs(S[out["X_f"][-1], tail]).max() > 1e-3
    # open a_c by 1 % on every move, the tail and u_s (one Var in the NLP)
    dz = np.zeros(len(z0))
    dz[0::2] = 1.0
    x1, _, _ = _linearised(ctl, state, plant, z0 + dz)
    for name in ("X_f", "T_in"):
        actual = x1[st][out[name]] - x0[st][out[name]]
        predicted = S[out[name]] @ dz
        assert np.abs(actual).max() > 1e-2  # a change worth predicting
        assert np.abs(predicted - actual).max() <= 0.05 * np.abs(actual).max()


def test_miqp_json_round_trip_and_both_forms_give_one_optimum(rest, tmp_path):
    ctl, plant, state = rest
    ctl._initialised = False
    ctl._plan = None
    hist = plant.X_history(ctl.history_offsets())
    r = ctl.solve(state, hist, POS, POS, DIST, EST, OP.X_fR)
    # the nominal flaps are not the regulariser's resting point: a real problem
    assert r.success and r.source == "solver" and r.status in ("convergenceCriteriaSatisfied",
                                                                "maxTimeLimit")
    p = ctl.last_problem
    p.to_json(tmp_path / "p.json")
    p2 = CondensedMIQP.from_json(tmp_path / "p.json")
    assert np.array_equal(p2.Q, p.Q) and p2.pos0 == p.pos0 and p2.cfg == p.cfg
    objs = {}
    for form in ("objective", "epigraph"):
        q = build_miqp(p2, form=form)
        status, obj, bound, found = solve_miqp(q, "gurobi", 30.0, rel_gap=1e-6)
        assert found
        objs[form] = obj
        # the applied positions are model (1) of the commands
        for i in ("a_c", "a_f"):
            d = q.u[i, 0].value - p.pos0[i]
            expect = p.pos0[i] if abs(d) <= 0.5 + 1e-5 else q.u[i, 0].value
            assert q.stick.u_a[i, 0].value == pytest.approx(expect, abs=1e-5)
    assert objs["epigraph"] == pytest.approx(objs["objective"], rel=1e-3)
    # a set point 1 point up: the plan moves a flap by more than the band
    r = ctl.solve(state, hist, POS, r.u, DIST, EST, OP.X_fR + 1.0)
    assert r.success
    assert max(abs(r.plan[:, 0] - POS["a_c"]).max(), abs(r.plan[:, 1] - POS["a_f"]).max()) > 0.5


def test_time_limit_and_a_failed_linearisation_fall_back(rest):
    ctl, plant, state = rest
    ctl._initialised = False
    ctl._plan = None
    hist = plant.X_history(ctl.history_offsets())
    first = ctl.solve(state, hist, POS, POS, DIST, EST, 11.0)
    assert first.success
    # 1 ms: the solver stops at its limit (with the start as incumbent, or none)
    ctl.mip = dataclasses.replace(ctl.mip, time_limit=1e-3, min_solver_s=1e-3, reserve_s=0.0,
                                  pattern_nlp=False)  # no candidates to fall back on
    late = ctl.solve(state, hist, POS, first.u, DIST, EST, 11.0)
    assert late.status == "maxTimeLimit" and late.columns["mip_time_limit_hit"]
    assert late.success == (late.source == "solver")
    # Newton allowed no iteration: the linearisation fails, the previous plan is shifted
    ctl.mip = GUROBI
    ctl.newton_max_iter = 0
    plan = ctl._last_plan.copy()
    failed = ctl.solve({**state, "X_f": state["X_f"] + 0.5}, hist, POS, late.u, DIST, EST, 11.0)
    ctl.newton_max_iter = 10
    assert not failed.success and failed.fallback == "shifted-plan"
    assert failed.status == "linearisation failed"
    assert [failed.u["a_c"], failed.u["a_f"]] == pytest.approx(list(plan[1]))


def test_miqp_closed_loop_predicts_the_sticky_plant():
    from mdfpyomo.loop.runner import LoopConfig, run_loop

    cfg = LoopConfig(method="mip", duration=15.0, progress=False,
                     mip=MIPConfig(solver="gurobi", formulation="miqp"))
    r = run_loop(cfg, P)
    ts = r.timeseries
    assert len(ts) == 3 and (ts["mip_status"].astype(str) != "").all()
    ok = ts["mip_fallback"] == "none"
    assert ok.all()
    for i in ("a_c", "a_f"):
        assert ts[f"{i}_pos"].to_numpy() == pytest.approx(ts[f"mip_pred_{i}"].to_numpy(),
                                                          abs=1e-4)
    # the applied objective never exceeds that of (17)'s plan played through model (1)
    obj, smooth = ts["mip_objective"].to_numpy(), ts["mip_smooth_objective"].to_numpy()
    assert np.isfinite(obj).all() and np.isfinite(smooth).all()
    assert (obj <= smooth + 1e-6 + 1e-6 * np.abs(smooth)).all()
    assert set(ts["mip_candidate"]) <= {"smooth", "stuck", "shifted", "relaxation"}
    # the continuous relaxation's pattern is a candidate at every step
    assert np.isfinite(ts["mip_relaxation_objective"].to_numpy()).all()
    mip = r.metrics["mip"]
    assert mip["steps_worse_than_smooth"] == 0
    assert mip["formulation"] == "miqp" and mip["solver"] == "gurobi" and mip["steps"] == 3


@pytest.mark.slow
def test_gurobi_and_scip_give_the_same_first_move_on_a_recorded_problem(rest):
    ctl, plant, state = rest
    ctl._initialised = False
    ctl._plan = None
    ctl.solve(state, plant.X_history(ctl.history_offsets()), POS, POS, DIST, EST, OP.X_fR)
    p = ctl.last_problem
    moves = {}
    for solver, form in (("gurobi", "objective"), ("scip", "epigraph")):
        q = build_miqp(p, form=form)
        status, obj, bound, found = solve_miqp(q, solver, 120.0, rel_gap=1e-6)
        assert status == "convergenceCriteriaSatisfied", solver
        moves[solver] = first_move(q)
    for i in ("a_c", "a_f"):
        assert moves["gurobi"][i] == pytest.approx(moves["scip"][i], abs=1e-3)


def test_mip_noise_study_runs_the_mip_methods_on_the_noise_test():
    from mdfpyomo.loop.tables import run_specs
    from mdfpyomo.stiction.settings import load_compensation

    comp = load_compensation()
    steps = {s["method"] for s in run_specs("mip", None, None, "p.toml", comp)}
    noise = run_specs("mip-noise", None, None, "p.toml", comp)
    assert {s["scenario"] for s in noise} == {"noise"}
    assert {s["seed"] for s in noise} == set(range(5))  # five noise seeds by default
    assert {s["method"] for s in noise} == steps


@pytest.mark.slow  # ~80 s: two short loops through the study runner
def test_mip_study_caps_slow_variants_and_tables_the_mip_rows(tmp_path):
    import pandas as pd

    from mdfpyomo.loop.tables import run_specs, run_table
    from mdfpyomo.parameters import nominal_path
    from mdfpyomo.stiction.settings import load_compensation

    comp = load_compensation()
    listed = run_specs("mip", None, None, "p.toml", comp)
    assert {s["seed"] for s in listed} == {0}  # the paper's step test alone by default
    specs = {s["method"]: s for s in listed}
    assert specs["tanh-model"]["duration"] == 600.0 and specs["perfect"]["duration"] is None
    assert specs["mip-mindtpy"]["duration"] == 360.0
    assert specs["miqp-gurobi"]["loop_method"] == "mip"
    assert specs["miqp-gurobi"]["mip"] == {"solver": "gurobi", "formulation": "miqp"}
    # mip-noise (its runs: test_mip_noise_study_runs_the_mip_methods_on_the_noise_test)
    run_table("mip-noise", tmp_path / "noise", nominal_path(), comp, seeds=1, duration=10.0,
              workers=0, methods=("perfect",), progress=lambda line: None)
    assert "process noise" in (tmp_path / "noise" / "table.md").read_text()
    # a cap never lengthens an asked duration
    assert {s["method"]: s["duration"] for s in run_specs("mip", None, 20.0, "p.toml", comp)
            }["tanh-model"] == 20.0
    with pytest.raises(ValueError, match="no method 'nocomp'"):
        run_table("mip", tmp_path, nominal_path(), comp, methods=("nocomp",))
    run_table("mip", tmp_path, nominal_path(), comp, duration=15.0, workers=0,
              methods=("perfect", "miqp-gurobi"), progress=lambda line: None)
    table = pd.read_csv(tmp_path / "table.csv", index_col="metric")
    assert table.loc["duration_s", "perfect"] == 15.0
    assert table.loc["solver_source", "miqp-gurobi"] == 3
    assert np.isnan(table.loc["time_limit_hits", "perfect"])
    md = (tmp_path / "table.md").read_text()
    assert "ISE over the first 15 s" in md and "miqp-gurobi" in md


def test_a_recording_made_before_problems_carried_f_s_is_read_with_the_fixed_band():
    from pathlib import Path

    from mdfpyomo.control.miqp_problem import RECORDED_F_S

    rec = Path(__file__).resolve().parents[1] / "studies" / "mip_vs_smooth" / "recorded"
    p = CondensedMIQP.from_json(rec / "step0030.json")
    assert p.f_s == RECORDED_F_S == 0.5
    q = build_miqp(p)
    assert len(q.stick.u_a) == 2 * (p.H_c + 1)
