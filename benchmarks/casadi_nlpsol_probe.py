"""What calling the evaluations from C would save: the NMPC's kept NLP re-solved by cyipopt and by CasADi's nlpsol.

Runs the scenario of ``nmpc_model_loop.py`` (60 steps) with mdfpyomo's NMPC
and records every solve's start, held numbers and multipliers. Then each
recorded problem is solved again, alternately, by the kept NLP (cyipopt's
Python callbacks on CasADi's Functions, the package's path) and by
``casadi.nlpsol("ipopt")`` on the same translated expressions
(:attr:`mdfpyomo.casadi_nlp.CasadiEvaluator.symbolic`: Ipopt calls CasADi's
evaluations from C), with the same options and warm start. Prints the CPU
time (``time.process_time``) of both and their iterations. A measurement
of the way toward a ratio of 1.0 (docs/speed.md, "What is left"); the
package does not use nlpsol.

    .venv/bin/python benchmarks/casadi_nlpsol_probe.py [--steps 60]
"""

from __future__ import annotations

import argparse
import time

import casadi as ca
import numpy as np

from nmpc_model_loop import ScenarioRun, make_mdfpyomo
from mdfpyomo.parameters import load_parameters
from mdfpyomo.solver import with_ordering

#: the warm-start options KeptNLP.solve adds when it has multipliers
WARM = {"warm_start_init_point": "yes", "warm_start_bound_push": 1e-6,
        "warm_start_mult_bound_push": 1e-6, "mu_init": 1e-4}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=60)
    args = ap.parse_args(argv)
    params = load_parameters()
    ctl, _ = make_mdfpyomo(params)
    kept = ctl.kept
    if kept.evaluator != "casadi":
        raise SystemExit(f"the kept NLP runs {kept.evaluator} ({kept.evaluator_note})")
    recorded = []
    solve = kept.solve

    def recording(x0=None, load=True):
        recorded.append((np.array(x0, dtype=float), kept._duals))
        return solve(x0, load)

    kept.solve = recording
    run = ScenarioRun(ctl, params)
    for _ in range(args.steps):
        run.step()
    kept.solve = solve
    ev = kept._casadi
    sym = ev.symbolic
    free, held = ev.free_idx, ev.held_idx
    options = {k: v for k, v in with_ordering(kept.options).items()}
    nlp = {"x": sym["x"], "p": sym["p"], "f": sym["f"], "g": sym["g"]}
    solver = ca.nlpsol("warm", "ipopt", nlp, {"print_time": False,
                                                 "ipopt": {**options, **WARM}})
    lbx, ubx = kept._lb[free], kept._ub[free]
    rows = []
    for x0, duals in recorded[1:]:  # the first solve is cold
        if duals is None:
            continue
        kept._duals = duals
        t = time.process_time()
        st = kept.solve(x0, load=False)
        t_cy = time.process_time() - t
        mult_g, zl, zu = duals
        t = time.process_time()
        sol = solver(x0=x0[free], p=x0[held], lbx=lbx, ubx=ubx, lbg=ev.c_lb, ubg=ev.c_ub,
                     lam_x0=zu - zl, lam_g0=mult_g)
        t_ns = time.process_time() - t
        s = solver.stats()
        ev_ns = sum(s.get(f"t_proc_{k}", 0.0) for k in ("nlp_f", "nlp_g", "nlp_grad_f",
                                                         "nlp_jac_g", "nlp_hess_l"))
        rows.append((t_cy, st.iterations, st.objective, t_ns, int(s["iter_count"]),
                     float(sol["f"]), st.eval_s, st.ipopt_s, ev_ns, s.get("t_proc_total", 0.0)))
    r = np.array(rows)
    print(f"{len(r)} warm solves of the recorded problems, CPU s (time.process_time):")
    print(f"  kept NLP (cyipopt, Python callbacks): total {r[:, 0].sum():.3f}, median "
          f"{1e3 * np.median(r[:, 0]):.2f} ms, iterations {int(r[:, 1].sum())}")
    print(f"  casadi.nlpsol (C callbacks):          total {r[:, 3].sum():.3f}, median "
          f"{1e3 * np.median(r[:, 3]):.2f} ms, iterations {int(r[:, 4].sum())}")
    print(f"  kept NLP: inside Ipopt {r[:, 7].sum():.3f} s, of which evaluations (timed in the "
          f"callbacks) {r[:, 6].sum():.3f} s; nlpsol: total {r[:, 9].sum():.3f} s, "
          f"evaluations {r[:, 8].sum():.3f} s")
    rel = np.max(np.abs(r[:, 2] - r[:, 5]) / np.maximum(np.abs(r[:, 2]), 1e-12))
    print(f"  ratio of the totals {r[:, 0].sum() / r[:, 3].sum():.2f}; largest relative "
          f"objective difference {rel:.1e}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
