"""One problem, two solvers: recorded MIQPs of the loop solved by Gurobi and by SCIP.

Each ``stepNNNN.json`` of a folder written by ``mdfpyomo loop --method mip
--solver gurobi --mip-record DIR`` (:class:`mdfpyomo.control.miqp_nmpc.CondensedMIQP`)
is built once per cost form (:func:`~mdfpyomo.control.miqp_nmpc.build_miqp`)
and solved by each solver with the same time limit.  Prints and writes
``OUT.csv``: status, objective, bound, relative gap, solver wall time, the
first move u(0) and the first position u_a(0) per solver, and per problem
the largest difference of u(0) and of u_a(0) between the solvers, %.

Usage::

    .venv/bin/python studies/mip_vs_smooth/same_problem.py DIR --steps 0 62 63 64 \\
        --time-limit 60 --out studies/mip_vs_smooth/same_problem.csv
"""

from __future__ import annotations

import argparse
import math
import time
from pathlib import Path

import pandas as pd

from mdfpyomo.atomic import replacing
from mdfpyomo.control.mip_nmpc import relative_gap
from mdfpyomo.control.miqp_nmpc import (COST_FORMS, CondensedMIQP, build_miqp, first_move,
                                        solve_miqp)
from mdfpyomo.control.nmpc import FLAPS

SOLVERS = ("gurobi", "scip")


def solve_recorded(path: Path, solver: str, form: str, time_limit: float) -> dict:
    """One recorded problem, one solver and cost form: what it returned."""
    p = CondensedMIQP.from_json(path)
    q = build_miqp(p, form=form)
    t = time.perf_counter()
    status, incumbent, bound, found = solve_miqp(q, solver, time_limit)
    wall = time.perf_counter() - t
    gap = relative_gap(incumbent, bound) if found else math.nan
    row = {"problem": path.stem, "form": form, "solver": solver, "status": status,
           "objective": incumbent, "bound": bound, "gap": gap, "wall_s": wall}
    if found:
        u0 = first_move(q)
        row.update({f"u0_{i}": u0[i] for i in FLAPS})
        row.update({f"ua0_{i}": float(q.stick.u_a[i, 0].value) for i in FLAPS})
    return row


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("folder", type=Path, help="folder of recorded stepNNNN.json problems")
    ap.add_argument("--steps", type=int, nargs="+", required=True, help="steps to solve")
    ap.add_argument("--time-limit", type=float, default=60.0, metavar="S")
    ap.add_argument("--forms", nargs="+", default=list(COST_FORMS), choices=COST_FORMS)
    ap.add_argument("--out", type=Path, required=True, help="CSV file to write")
    args = ap.parse_args(argv)
    rows = []
    for step in args.steps:
        path = args.folder / f"step{step:04d}.json"
        if not path.is_file():
            raise SystemExit(f"{path}: no such recorded problem")
        for form in args.forms:
            for solver in SOLVERS:
                row = solve_recorded(path, solver, form, args.time_limit)
                rows.append(row)
                print(f"{path.stem} {form:9s} {solver:6s} {row['status']:30s} "
                      f"obj {row['objective']:.6g} gap {row['gap']:.2e} "
                      f"{row['wall_s']:6.2f} s  u0 "
                      + " ".join(f"{row.get(f'u0_{i}', math.nan):.5f}" for i in FLAPS),
                      flush=True)
    df = pd.DataFrame(rows)
    diffs = []
    for (prob, form), g in df.groupby(["problem", "form"], sort=False):
        if len(g) == 2 and g[[f"u0_{i}" for i in FLAPS]].notna().all().all():
            a, b = g.iloc[0], g.iloc[1]
            diffs.append({"problem": prob, "form": form,
                          "du0_max": max(abs(a[f"u0_{i}"] - b[f"u0_{i}"]) for i in FLAPS),
                          "dua0_max": max(abs(a[f"ua0_{i}"] - b[f"ua0_{i}"]) for i in FLAPS),
                          "dobj_rel": abs(a["objective"] - b["objective"])
                          / max(abs(a["objective"]), 1e-10)})
    df = df.merge(pd.DataFrame(diffs), on=["problem", "form"], how="left") if diffs else df
    with replacing(args.out) as tmp:
        df.to_csv(tmp, index=False, float_format="%.10g")
    if diffs:
        print(pd.DataFrame(diffs).to_string(index=False))
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
