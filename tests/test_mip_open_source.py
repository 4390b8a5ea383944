"""The condensed MIQP as matrices: HiGHS's tangent MILP and QPs, SCIP's epigraph (real solves)."""

import json
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("highspy")
pytest.importorskip("pyscipopt")

from mdfpyomo.control.mip_candidates import play  # noqa: E402
from mdfpyomo.control.mip_config import MIPConfig  # noqa: E402
from mdfpyomo.control.miqp_matrix import (compile_miqp, search_highs, search_scip,  # noqa: E402
                                          solve_qp)
from mdfpyomo.control.miqp_problem import CondensedMIQP, build_miqp  # noqa: E402
from mdfpyomo.parameters import load_parameters  # noqa: E402
from mdfpyomo.stiction.mip import StickSlipConfig  # noqa: E402

FLAPS = ("a_c", "a_f")
STICK = StickSlipConfig(f_s=0.5)
RECORDED = Path(__file__).resolve().parents[1] / "studies" / "mip_vs_smooth" / "recorded"


def _pulled(offset, H_c=2):
    """An MIQP whose cost pulls each u_s ``offset`` % above its measured position:
    (u_s - pos - offset)^2 per flap, outputs that hardly depend on the flaps."""
    pos = {"a_c": 20.0, "a_f": 30.0}
    n = 2 * H_c + 4
    target, Q = np.zeros(n), np.zeros((n, n))
    for j, i in enumerate(FLAPS):
        a = 2 * (H_c + 1) + j
        Q[a, a] = 1.0
        target[a] = pos[i] + offset
    cfg = {"w_u": 0.5, "w_sp": 1.0, "w_soft": 1000.0, "T_in_min": 160.0, "T_in_max": 210.0,
           "u_min": 5.0, "u_max": 100.0, "du_max": 5.0}
    weak = np.full(n, 1e-3)
    return CondensedMIQP(H_c=H_c, z0=np.tile([pos["a_c"], pos["a_f"]], H_c + 2), Q=Q,
                         g=-2.0 * Q @ target, const=float(target @ Q @ target),
                         T_in0=np.array([180.0]), S_T=weak[None, :], X_fs0=11.0, S_Xfs=weak,
                         T_ins0=180.0, S_Ts=weak, pos0=pos, u_prev=dict(pos), X_fR=11.0,
                         cfg=cfg, f_s=0.5)


def _stuck(p):
    pos = np.array([p.pos0[i] for i in FLAPS])
    pattern = play(np.tile(pos, (p.H_c + 1, 1)), pos, STICK)
    ind = pattern.indicators()
    return {(i, k): tuple(ind[k, j]) for j, i in enumerate(FLAPS) for k in range(p.H_c + 1)}


# the optimum of _pulled(0.3): slip the tail to f_s + eps above (0.201^2 left per
# flap) and pay w_sp times the weak offset 1e-3 per % on tail and u_s of both flaps
PULLED_OPTIMUM = 2 * 0.201 ** 2 + 4 * 0.501e-3


def test_highs_qp_of_a_pattern():
    p = _pulled(0.3)
    comp = compile_miqp(build_miqp(p, form="tangent"))
    obj, x = solve_qp(comp, _stuck(p), 5.0)
    assert obj == pytest.approx(2 * 0.3 ** 2, abs=1e-6)  # everything held: the whole pull
    comp.load(x)
    assert comp.cost(comp.values()) == pytest.approx(obj, abs=1e-9)


def test_relaxation_and_blocked_search_on_a_recorded_problem():
    # step 61 of a Gurobi run, just after the set-point step: Gurobi's optimum
    # 65.00965 (docs/mip.md); the relaxation lies below it, the stuck plan above
    p = CondensedMIQP.from_json(RECORDED / "step0061.json")
    comp = compile_miqp(build_miqp(p, form="tangent"))
    relaxed, _ = solve_qp(comp, None, 5.0)
    stuck, start = solve_qp(comp, _stuck(p), 5.0)
    assert relaxed <= 65.00965 <= stuck
    out = search_highs(comp.blocked(1), start, 3.0, 1e-3, 1e-3)
    assert out["bound"] <= out["objective"] < stuck


@pytest.mark.parametrize("search", [search_highs, search_scip], ids=["highs", "scip"])
def test_open_source_searches_find_the_miqp_optimum_with_a_bound(search):
    p = _pulled(0.3)
    comp = compile_miqp(build_miqp(p, form="tangent"))
    _, start = solve_qp(comp, _stuck(p), 5.0)
    args = (1e-4 * PULLED_OPTIMUM,) if search is search_highs else ()
    out = search(comp, start, 5.0, 1e-4, *args)
    assert out["objective"] == pytest.approx(PULLED_OPTIMUM, abs=1e-5)
    # the bound (tangents below the squares for HiGHS) is below the optimum; HiGHS's
    # closes to the gap, SCIP's stays at 0.061 in 5-10 s on this degenerate problem
    assert out["bound"] <= PULLED_OPTIMUM + 1e-7
    if search is search_highs:
        assert out["bound"] >= PULLED_OPTIMUM - 1e-5
    u_s = out["x"][[comp.direct["a_c", p.H_c][1], comp.direct["a_f", p.H_c][1]]]
    assert u_s == pytest.approx([20.501, 30.501], abs=1e-5)


def test_a_move_blocked_search_lets_small_late_moves_through():
    # model (1) on no move: the direct link moves the tail by the 0.3 % that model (1)
    # would hold; played through model (1) that plan sticks
    p = _pulled(0.3)
    comp = compile_miqp(build_miqp(p, form="tangent"))
    _, start = solve_qp(comp, _stuck(p), 5.0)
    blocked = comp.blocked(0)
    out = search_highs(blocked, start, 20.0, 1e-6, 1e-8)
    x = out["x"]
    for (i, k), (ua, cmd) in comp.direct.items():
        assert x[ua] == pytest.approx(x[cmd], abs=1e-7)
    assert x[comp.direct["a_c", p.H_c][0]] == pytest.approx(20.3, abs=2e-3)
    assert out["objective"] < PULLED_OPTIMUM
    assert comp.blocked(p.H_c + 1) is comp


@pytest.mark.slow  # ~60 s on the loaded machine: the loop's build and 3 steps
def test_highs_closed_loop_records_every_step(tmp_path):
    from mdfpyomo.loop.runner import LoopConfig, run_loop

    cfg = LoopConfig(method="mip", duration=15.0, progress=False,
                     mip=MIPConfig(solver="highs", formulation="miqp", record=str(tmp_path)))
    r = run_loop(cfg, load_parameters())
    ts = r.timeseries
    assert len(ts) == 3 and (ts["mip_fallback"] == "none").all()
    for i in FLAPS:
        assert ts[f"{i}_pos"].to_numpy() == pytest.approx(ts[f"mip_pred_{i}"].to_numpy(),
                                                          abs=1e-4)
    obj, smooth = ts["mip_objective"].to_numpy(), ts["mip_smooth_objective"].to_numpy()
    assert (obj <= smooth + 1e-6 + 1e-6 * np.abs(smooth)).all()
    # the solver's own point is recorded at every step; applied when it is no worse
    solver = ts["mip_solver_objective"].to_numpy()
    assert np.isfinite(solver).all()
    assert ((ts["mip_source"] == "solver") == (solver <= obj + 1e-9 + 1e-9 * abs(obj))).all()
    out = json.loads((tmp_path / "step0002.outcome.json").read_text())
    assert out["solver"] == "highs" and out["binary_moves"] == 1
    assert out["objective"] == pytest.approx(obj[2])
    assert CondensedMIQP.from_json(tmp_path / "step0002.json").H_c == 10


def test_binary_moves_are_checked():
    with pytest.raises(ValueError, match="binary_moves applies"):
        MIPConfig(solver="gurobi", formulation="miqp", binary_moves=2)
    with pytest.raises(ValueError, match=">= 0"):
        MIPConfig(solver="highs", formulation="miqp", binary_moves=-1)
    with pytest.raises(ValueError, match="does not take the minlp"):
        MIPConfig(solver="highs")
