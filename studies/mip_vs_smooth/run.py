"""MIP against the smooth methods: the same loop, plant and scenario, short runs.

Runs ``perfect`` and ``nocomp`` (the smooth problem (17)) and ``mip`` with
each named solver (``pattern``, ``scip``, ``mindtpy``) over the same
scenario and duration, each to ``DIR/LABEL/{timeseries.csv, metrics.json,
figure.png}``, then ``DIR/table.csv`` (ISE, IAE 5/3 %, flap moves, CPU mean
and max per step, time-limit hits, gaps, fallbacks) and prints it.  A
complete run folder (same run recorded in its metrics.json) is read back,
not run again.  The controller's parameters are the nominal ones
(data/parameters/nominal.toml), as ``mdfpyomo loop`` without ``--params``.

Usage::

    .venv/bin/python studies/mip_vs_smooth/run.py --out DIR --scenario noise \\
        --duration 300 --methods perfect nocomp mip:pattern mip:scip mip:mindtpy:60
"""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import pandas as pd  # noqa: E402

from mdfpyomo.atomic import replacing  # noqa: E402
from mdfpyomo.control.mip_nmpc import MIPConfig  # noqa: E402
from mdfpyomo.loop.outputs import read_run, same_run, write_run  # noqa: E402
from mdfpyomo.loop.runner import LoopConfig, run_loop  # noqa: E402
from mdfpyomo.parameters import load_parameters  # noqa: E402

COLUMNS = ("ISE", "IAE5", "IAE3", "moves_a_c", "moves_a_f", "cpu_nmpc_mean_s",
           "cpu_nmpc_max_s", "deadline_misses", "solver_failures")


def parse_method(text: str, duration: float):
    """``perfect``, ``nocomp``, ``mip:SOLVER`` or ``mip:SOLVER:DURATION_S``."""
    parts = text.split(":")
    if parts[0] != "mip":
        return parts[0], parts[0], None, duration
    solver = parts[1]
    return f"mip-{solver}", "mip", solver, float(parts[2]) if len(parts) > 2 else duration


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--scenario", default="noise", choices=("steps", "noise"))
    ap.add_argument("--duration", type=float, default=300.0)
    ap.add_argument("--time-limit", type=float, default=4.0)
    ap.add_argument("--methods", nargs="+",
                    default=["perfect", "nocomp", "mip:pattern", "mip:scip"])
    args = ap.parse_args(argv)
    params = load_parameters()
    rows = []
    for text in args.methods:
        label, method, solver, duration = parse_method(text, args.duration)
        mip = MIPConfig(solver=solver or "scip", time_limit=args.time_limit)
        cfg = LoopConfig(method=method, scenario=args.scenario, duration=duration, mip=mip,
                         progress=True)
        run = {"method": method, "solver": solver, "scenario": args.scenario,
               "duration": duration, "time_limit": args.time_limit}
        folder = args.out / label
        if same_run(folder, run):
            print(f"skip {label}: {folder} holds this run", flush=True)
            metrics = read_run(folder).metrics
        else:
            print(f"run {label} ({args.scenario}, {duration:g} s)", flush=True)
            result = run_loop(cfg, params)
            write_run(result, folder, title=f"{label}, {args.scenario}", run=run)
            metrics = result.metrics
        mipm = metrics.get("mip") or {}
        rows.append({"method": label, "duration_s": duration,
                     **{k: metrics.get(k) for k in COLUMNS},
                     "time_limit_hits": mipm.get("time_limit_hits"),
                     "gap_max": mipm.get("gap_max"),
                     "fallbacks": sum(v for k, v in (mipm.get("fallbacks") or {}).items()
                                      if k != "none") if mipm else None,
                     "statuses": ";".join(f"{k}={v}" for k, v in
                                          (mipm.get("statuses") or {}).items())})
    table = pd.DataFrame(rows)
    with replacing(args.out / "table.csv") as tmp:
        table.to_csv(tmp, index=False, float_format="%.6g", lineterminator="\n")
    print(table.to_string(index=False))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
