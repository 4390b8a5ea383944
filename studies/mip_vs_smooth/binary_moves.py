"""How many moves keep model (1)'s binaries in the real-time search: N measured on recorded MIQPs.

Each recorded problem (``stepNNNN.json`` of ``loop --method mip --record-mip DIR``)
is searched by HiGHS (tangent MILP) and SCIP (epigraph) with model (1) on the
first N moves (``Compiled.blocked``), from the plan that holds every flap
(the ``stuck`` candidate, the weakest start: what the search adds on its own),
with a time limit per search.  The search's point is played through model (1)
and re-solved as the MIQP with that pattern (as the NMPC does), and its
objective compared with the proven optimum of ``study mip-gap`` (its
``mip_gap.csv``).  Writes OUT.csv: problem, solver, N, wall time, the polished
objective and its gap to the optimum.

Usage::

    .venv/bin/python studies/mip_vs_smooth/binary_moves.py DIR --certificate GAP_DIR/mip_gap.csv \\
        --moves 1 2 3 11 --time-limit 2 --max-problems 20 --out OUT.csv
"""

from __future__ import annotations

import argparse
import math
import time
from pathlib import Path

import numpy as np
import pandas as pd

from mdfpyomo.control.mip_candidates import play
from mdfpyomo.control.miqp_matrix import compile_miqp, search_highs, search_scip, solve_qp
from mdfpyomo.control.miqp_problem import CondensedMIQP, build_miqp
from mdfpyomo.stiction.mip import StickSlipConfig

FLAPS = ("a_c", "a_f")


def indicators(plan, pos, stick):
    ind = play(plan, pos, stick).indicators()
    return {(i, k): tuple(ind[k, j]) for j, i in enumerate(FLAPS) for k in range(len(ind))}


def polished(comp, q, x, pos, stick):
    """The search's point played through model (1) and re-solved with that pattern."""
    comp.load(x)
    H_c = q.structure[0]
    plan = np.array([[(q.u[i, k] if k < H_c else q.u_s[i]).value for i in FLAPS]
                     for k in range(H_c + 1)])
    return solve_qp(comp, indicators(plan, pos, stick), 1.0)[0]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("folder", type=Path)
    ap.add_argument("--certificate", type=Path, required=True, help="mip_gap.csv of study mip-gap")
    ap.add_argument("--moves", type=int, nargs="+", default=[1, 2, 3, 11])
    ap.add_argument("--time-limit", type=float, default=2.0)
    ap.add_argument("--max-problems", type=int, default=20)
    ap.add_argument("--out", type=Path, required=True)
    args = ap.parse_args(argv)
    cert = pd.read_csv(args.certificate)
    cert = cert[cert["folder"] == str(args.folder)].set_index("problem")
    if cert.empty:
        raise SystemExit(f"{args.certificate}: no problems of {args.folder}")
    rows = []
    for name in cert.index[:args.max_problems]:
        p = CondensedMIQP.from_json(args.folder / f"{name}.json")
        stick = StickSlipConfig(f_s=p.f_s)
        q = build_miqp(p, stick, form="tangent")
        comp = compile_miqp(q)
        pos = [p.pos0[i] for i in FLAPS]
        stuck, start = solve_qp(comp, indicators(np.tile(pos, (p.H_c + 1, 1)), pos, stick), 1.0)
        opt = float(cert.loc[name, "optimum"])
        for n in args.moves:
            blocked = comp.blocked(n)
            x0 = comp.blocked_start(start, n)
            for solver in ("highs", "scip"):
                t = time.perf_counter()
                if solver == "highs":
                    out = search_highs(blocked, x0, args.time_limit, 1e-3,
                                       1e-4 * max(abs(stuck), 1e-6))
                else:
                    out = search_scip(blocked, x0, args.time_limit, 1e-3)
                wall = time.perf_counter() - t
                obj = polished(comp, q, out["x"], pos, stick) if out["x"] is not None else math.nan
                obj = min(obj, stuck) if math.isfinite(obj) else stuck  # the start stays
                rows.append({"problem": name, "solver": solver, "binary_moves": n, "wall_s": wall,
                             "status": out["status"], "objective": obj, "optimum": opt,
                             "stuck": stuck, "gap": (obj - opt) / max(abs(opt), 1e-9)})
                print(f"{name} {solver:5s} N={n:2d} {wall:5.2f} s gap {rows[-1]['gap']:.2e} "
                      f"(stuck start {(stuck - opt) / max(abs(opt), 1e-9):.2e})", flush=True)
    df = pd.DataFrame(rows)
    df.to_csv(args.out, index=False)
    print(df.groupby(["solver", "binary_moves"])["gap"].describe(percentiles=[0.5, 0.9]))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
