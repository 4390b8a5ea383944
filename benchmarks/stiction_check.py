"""The development check of `mdfpyomo stiction` on synthetic loops with drifting loads and oscillations.

    .venv/bin/python benchmarks/stiction_check.py --out results/stiction_check --first 100 --seeds 2
    .venv/bin/python benchmarks/stiction_check.py --out results/stiction_check --summary

Loops from :func:`mdfpyomo.loopid.synthetic.random_loop` (a random FOPDT or
integrator under a random PI, model (1) with f_s in ``--fs``, measurement noise
in ``--noise``) in the disturbance scenarios ``load`` (a random walk at the
valve of 1..5 % over the log), ``oscillation`` (a sinusoid at the valve of
0.5..3 %, period 150..1500 s) and ``both`` (``--scenarios``), written as plain
CSV so that the process kind is chosen by fit, and identified with the
command's defaults (``--refine`` and ``--select`` override).  Each seed is a
different process, controller, load and oscillation.  At most ``--workers``
(default 2) processes, at nice 10.

Writes OUT/check.csv (one row per loop, appended as loops finish, so a run
that is stopped keeps its rows) and prints the rates the issue judges: clean
loops not flagged, f_s within +-30 % (or 0.15 points) of the sticky ones, the
process kind right, and the time per loop; per scenario and kind.
"""

from __future__ import annotations

import argparse
import itertools
import os
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path

import pandas as pd

from mdfpyomo.loopid.identify import IdentConfig, identify
from mdfpyomo.loopid.reader import read_loop
from mdfpyomo.loopid.synthetic import (
    KINDS,
    SCENARIOS,
    random_loop,
    simulate_loop,
    write_loop_csv,
)

F_S = (0.0, 0.0, 0.5, 2.0)
NOISE = (0.05, 0.2, 0.5)


def _one(job: dict) -> dict:
    os.nice(10)
    loop = random_loop(job["kind"], job["f_s"], job["sigma_v"], job["seed"],
                       scenario=job["scenario"])
    path = Path(job["path"])
    write_loop_csv(simulate_loop(loop), path)
    # the command's defaults (load_check "select": score and f_s from the disturbance
    # model the BIC chooses); the CPU time beside the wall time (a loaded machine)
    cfg = IdentConfig(refine=job["refine"], select=job["select"])
    t, c = time.perf_counter(), time.process_time()
    r = identify(read_loop(path), cfg)
    return {**{k: job[k] for k in ("scenario", "kind", "f_s_true", "sigma_v", "seed")},
            "file": path.name, "load_true": loop.load, "osc_amp_true": loop.osc_amp,
            "osc_period_true": loop.osc_period, "T_true": loop.T, "K_true": loop.K,
            "process": r.process, "score": r.score, "sticky": r.sticky, "f_s": r.f_s,
            "f_s_lo": r.f_s_lo, "f_s_hi": r.f_s_hi, "valve_model": r.valve_model,
            "S": r.S, "J": r.J, "f_s_model1": r.f_s_model1, "bic_two": r.bic_he,
            "score_load": r.score_load, "noise_model": r.noise_model, "bic_noise": r.bic_noise,
            "threshold": cfg.threshold_of(r.process), "method": r.method,
            "wall_s": time.perf_counter() - t, "cpu_s": time.process_time() - c,
            "load_avg": os.getloadavg()[0]}


def rates(df: pd.DataFrame, threshold_note: str = "") -> dict:
    """The judged rates of rows of check.csv."""
    sticky = df[df.f_s_true > 0]
    ok = (sticky.f_s - sticky.f_s_true).abs() <= (0.3 * sticky.f_s_true).clip(lower=0.15)
    clean = df[df.f_s_true == 0]
    return {"clean_not_flagged": f"{int((~clean.sticky.astype(bool)).sum())}/{len(clean)}",
            "f_s_within": f"{int(ok.sum())}/{len(sticky)}",
            "flagged_sticky": f"{int(sticky.sticky.astype(bool).sum())}/{len(sticky)}",
            "kind_right": f"{int((df.process == df.kind).sum())}/{len(df)}",
            "median_s": round(float(df.wall_s.median()), 1), "max_s": round(float(df.wall_s.max()), 1),
            **({"median_cpu_s": round(float(df.cpu_s.median()), 1),
                "max_cpu_s": round(float(df.cpu_s.max()), 1)} if "cpu_s" in df else {})}


def summary(df: pd.DataFrame) -> str:
    lines = [f"all: {rates(df)}"]
    # the detection at other thresholds of the same score (FOPDT, integrator)
    for thr_f, thr_i in ((3.0, 3.0), (3.5, 3.5), (4.0, 4.0), (5.0, 5.0), (6.0, 10.0)):
        thr = df.process.map({"fopdt": thr_f, "integrating": thr_i})
        hit = df.score > thr
        clean, sticky = df.f_s_true == 0, df.f_s_true > 0
        lines.append(f"  at thresholds {thr_f:g} / {thr_i:g}: clean not flagged "
                     f"{int((clean & ~hit).sum())}/{int(clean.sum())}, sticky flagged "
                     f"{int((sticky & hit).sum())}/{int(sticky.sum())}")
    for key, g in df.groupby("scenario"):
        lines.append(f"  {key}: {rates(g)}")
    for key, g in df.groupby("kind"):
        lines.append(f"  {key}: {rates(g)}")
    clean = df[df.f_s_true == 0].sort_values("score", ascending=False)
    lines.append("highest clean scores: " + ", ".join(
        f"{r.file} {r.score:.2f} ({r.process})" for r in clean.head(6).itertuples()))
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", required=True)
    ap.add_argument("--first", type=int, default=100, help="first seed")
    ap.add_argument("--seeds", type=int, default=2)
    ap.add_argument("--fs", type=float, nargs="+", default=F_S,
                    help="f_s values, % (repeat 0 for more clean loops)")
    ap.add_argument("--noise", type=float, nargs="+", default=NOISE)
    ap.add_argument("--kinds", nargs="+", choices=KINDS, default=KINDS)
    ap.add_argument("--scenarios", nargs="+", choices=SCENARIOS,
                    default=("load", "oscillation", "both"))
    ap.add_argument("--refine", choices=("none", "smooth", "gdp"), default="gdp")
    ap.add_argument("--select", choices=("load", "stiction", "linear"), default="load")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--summary", action="store_true", help="only summarise OUT/check.csv")
    args = ap.parse_args()
    out = Path(args.out)
    csv = out / "check.csv"
    if args.summary:
        print(summary(pd.read_csv(csv)))
        return
    (out / "loops").mkdir(parents=True, exist_ok=True)
    jobs = []
    seeds = range(args.first, args.first + args.seeds)
    for scenario, kind, sv, seed in itertools.product(args.scenarios, args.kinds, args.noise,
                                                      seeds):
        # repeated f_s values (0 twice) get seeds of their own: more clean processes
        for rep, f_s in enumerate(args.fs):
            s = seed + 1000 * rep
            name = f"{scenario}_{kind}_fs{f_s:g}_n{sv:g}_s{s}.csv"
            jobs.append({"scenario": scenario, "kind": kind, "f_s": f_s, "f_s_true": f_s,
                         "sigma_v": sv, "seed": s, "path": str(out / "loops" / name),
                         "refine": args.refine, "select": args.select})
    if csv.exists():
        csv.unlink()
    with ProcessPoolExecutor(max_workers=max(args.workers, 1)) as pool:
        futures = [pool.submit(_one, j) for j in jobs]
        for fut in as_completed(futures):
            row = fut.result()
            pd.DataFrame([row]).to_csv(csv, mode="a", header=not csv.exists(), index=False)
            print({k: (round(v, 3) if isinstance(v, float) else v) for k, v in row.items()
                   if k in ("file", "process", "score", "sticky", "f_s", "wall_s")}, flush=True)
    print(summary(pd.read_csv(csv)))


if __name__ == "__main__":
    main()
