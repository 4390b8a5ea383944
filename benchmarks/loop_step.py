"""Per-step time of the closed loop: MHE and NMPC, with the breakdown.

Runs the step scenario (perfect flaps, 600 s by default) and prints, for
the MHE and the NMPC separately, the median, 95th percentile and maximum
of: the wall time of one execution, the time inside Ipopt (including the
function evaluations it calls), the Pyomo-side overhead (the rest: reading
the start point, writing bounds, loading the solution) and the iterations.
Then, on the NMPC's final problem, it compares the kept NLP with a plain
``SolverFactory('cyipopt').solve`` of the same model (a new NL file per
solve), both from the same start, as a ratio measured in one run.

    .venv/bin/python benchmarks/loop_step.py [--duration 600]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from mdfpyomo import solver
from mdfpyomo.control.nmpc import NMPC
from mdfpyomo.loop.runner import LoopConfig, run_loop
from mdfpyomo.parameters import load_parameters


def _stats(x) -> str:
    x = np.asarray(x, dtype=float)
    return f"{np.median(x):8.3f} {np.percentile(x, 95):8.3f} {np.max(x):8.3f}"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=600.0)
    args = ap.parse_args(argv)
    params = load_parameters()
    r = run_loop(LoopConfig(method="perfect", duration=args.duration, progress=False), params)
    ts = r.timeseries
    print(f"closed loop, step scenario, {len(ts)} steps; seconds (median, p95, max)")
    print(f"{'':22s} {'median':>8s} {'p95':>8s} {'max':>8s}")
    for who in ("mhe", "nmpc"):
        wall, ip = ts[f"{who}_wall_s"], ts[f"{who}_ipopt_s"]
        print(f"{who.upper() + ' wall':22s} {_stats(wall)}")
        print(f"{who.upper() + ' inside Ipopt':22s} {_stats(ip)}")
        print(f"{who.upper() + ' Pyomo overhead':22s} {_stats(wall - ip)}")
        print(f"{who.upper() + ' iterations':22s} {_stats(ts[f'{who}_iter'])}")
    total = ts["mhe_wall_s"] + ts["nmpc_wall_s"]
    over = (ts["mhe_wall_s"] - ts["mhe_ipopt_s"]) + (ts["nmpc_wall_s"] - ts["nmpc_ipopt_s"])
    print(f"{'MHE + NMPC wall':22s} {_stats(total)}")
    print(f"Pyomo-side overhead: {100 * over.sum() / total.sum():.1f} % of the step time")
    print(f"steps over 4 s: {int((total > 4.0).sum())}; solver failures: "
          f"{r.metrics['solver_failures']} NMPC, {r.metrics['mhe_failures']} MHE")

    # the same NMPC problem solved both ways, from the same start
    nmpc = NMPC(params)
    op = params.operating
    pos = {"a_c": op.a_c, "a_f": op.a_f}
    dist = {"q_f": op.q_f, "T_amb": op.T_amb, "W_amb": op.W_amb, "T_hot": op.T_hot}
    est = {"X0": op.X0, "gamma1": params.dryer.gamma1, "K_f": params.dryer.K_f,
           "K_T": params.dryer.K_T}
    state = {"T_t": 130.8, "X_f": 10.1}
    hist = np.full(len(nmpc.history_offsets()), 10.1)
    nmpc.solve(state, hist, pos, pos, dist, est, 12.0)
    x_start = nmpc.kept.read_primals()
    kept_t = []
    for _ in range(5):
        for v, val in zip(nmpc.kept.variables, x_start):
            v.set_value(float(val), skip_validation=True)
        t0 = time.perf_counter()
        nmpc.solve(state, hist, pos, pos, dist, est, 12.0)
        kept_t.append(time.perf_counter() - t0)
    for v in nmpc.kept.parameters:
        v.fix()
    plain_t = []
    for _ in range(5):
        for v, val in zip(nmpc.kept.variables, x_start):
            if not v.fixed:
                v.set_value(float(val), skip_validation=True)
        t0 = time.perf_counter()
        solver.solve(nmpc.m, options=dict(nmpc.cfg.ipopt))
        plain_t.append(time.perf_counter() - t0)
    print(f"\nNMPC re-solve of one problem (median of 5): kept NLP {np.median(kept_t):.3f} s, "
          f"SolverFactory('cyipopt') {np.median(plain_t):.3f} s, "
          f"ratio {np.median(plain_t) / np.median(kept_t):.1f}x")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
