"""The MIQP's Pyomo model built every step against built once and updated.

Loads MIQPs recorded by ``--mip-record`` (default
``studies/mip_vs_smooth/recorded``), and for each of ``--repeat`` passes over
them times, in both ways, (a) the model step: ``build_miqp`` (build and
``gdp.bigm``) or ``update_miqp`` (the numbers into the kept model's Params),
and (b) the solve (Gurobi, the ``objective`` form, 1e-3 gap, ``--time-limit``
s), and checks that both give the same objective.  Prints a markdown table
of the mean and largest times.  Run:
``.venv/bin/python benchmarks/miqp_keep.py [DIR] [--repeat 5]``.
"""

from __future__ import annotations

import argparse
import math
import time
from pathlib import Path

import numpy as np

from mdfpyomo.control.miqp_problem import CondensedMIQP, build_miqp, solve_miqp, update_miqp


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("folder", nargs="?", default="studies/mip_vs_smooth/recorded")
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--time-limit", type=float, default=10.0)
    ap.add_argument("--form", default="objective", choices=("objective", "epigraph"))
    ap.add_argument("--solver", default="gurobi", choices=("gurobi", "scip"))
    args = ap.parse_args(argv)
    problems = [CondensedMIQP.from_json(f) for f in sorted(Path(args.folder).glob("*.json"))]
    if not problems:
        raise SystemExit(f"no recorded problems in {args.folder}")
    times = {"rebuild": {"model": [], "solve": []}, "keep": {"model": [], "solve": []}}
    diff, kept, both = [], None, 0
    for _ in range(args.repeat):
        for p in problems:
            objs, done = {}, {}
            for way in ("rebuild", "keep"):
                t0 = time.perf_counter()
                if way == "rebuild" or kept is None:
                    q = build_miqp(p, form=args.form)
                    if way == "keep":
                        kept = q
                else:
                    q = kept
                    update_miqp(q, p)
                t1 = time.perf_counter()
                status, obj, _, found = solve_miqp(q, args.solver, args.time_limit, rel_gap=1e-3)
                t2 = time.perf_counter()
                times[way]["model"].append(t1 - t0)
                times[way]["solve"].append(t2 - t1)
                objs[way] = obj if found else math.nan
                done[way] = status == "convergenceCriteriaSatisfied"
            if done["rebuild"] and done["keep"]:  # at the time limit the incumbents differ
                both += 1
                diff.append(abs(objs["rebuild"] - objs["keep"]) / max(abs(objs["rebuild"]), 1e-9))
    n = len(times["keep"]["model"])
    print(f"{len(problems)} recorded problems x {args.repeat} passes = {n} steps per way, "
          f"{args.solver} on the {args.form} form")
    print("| way | model step mean [s] | model step max [s] | solve mean [s] | solve max [s] |")
    print("|---|---|---|---|---|")
    for way in ("rebuild", "keep"):
        t = {k: np.array(v) for k, v in times[way].items()}
        print(f"| {way} | {t['model'].mean():.4f} | {t['model'].max():.4f} | "
              f"{t['solve'].mean():.4f} | {t['solve'].max():.4f} |")
    print(f"{both} of {n} steps solved to the 1e-3 gap both ways; largest relative objective "
          f"difference among them: {max(diff) if diff else math.nan:.2e}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
