"""The synthetic check of docs/stiction-id.md: known f_s against the estimate.

    python studies/stiction_id/synthetic.py --out results/stiction_synth [--seeds 3]
        [--scenarios stationary load oscillation both] [--first 0]

Loops from :func:`mdfpyomo.loopid.synthetic.random_loop` over f_s, both process
kinds, three noise levels and the disturbance scenarios (a stationary load; a
slow random-walk load of 1..5 % over the log; an external oscillation; both),
written as plain CSV and identified with the command's defaults (the plain CSV
has no tag, so the process kind is chosen by fit).  Writes OUT/synthetic.csv
(one row per loop) and prints the summary: the three rates the issue judges
(clean loops not flagged, f_s within +-30 % or 0.15 points, process kind right),
overall and per scenario.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import pandas as pd

from mdfpyomo.loopid.identify import IdentConfig, identify
from mdfpyomo.loopid.reader import read_loop
from mdfpyomo.loopid.synthetic import (KINDS, SCENARIOS, random_loop, simulate_loop,
                                       write_loop_csv)

F_S = (0.0, 0.2, 0.5, 1.0, 2.0, 4.0)
NOISE = (0.05, 0.2, 0.5)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", required=True)
    ap.add_argument("--seeds", type=int, default=2)
    ap.add_argument("--refine", choices=("none", "smooth", "gdp"), default="gdp",
                    help="refine f_s in Pyomo (slow)")
    ap.add_argument("--select", choices=("stiction", "linear"), default="stiction",
                    help="process of a plain CSV by the fits with or without stiction")
    ap.add_argument("--drift", action="store_true",
                    help="random-walk load disturbance instead of the stationary AR(1)")
    ap.add_argument("--fs", type=float, nargs="+", default=F_S)
    ap.add_argument("--scenarios", nargs="+", choices=SCENARIOS, default=("stationary",))
    ap.add_argument("--first", type=int, default=0, help="first seed")
    args = ap.parse_args()
    out = Path(args.out)
    (out / "loops").mkdir(parents=True, exist_ok=True)
    cfg = IdentConfig(refine=args.refine, select=args.select)
    rows = []
    seeds = range(args.first, args.first + args.seeds)
    for scenario in args.scenarios:
        for kind in KINDS:
            for f_s in args.fs:
                for sv in NOISE:
                    for seed in seeds:
                        loop = random_loop(kind, f_s, sv, seed, drift=args.drift,
                                           scenario=scenario)
                        path = out / "loops" / f"{scenario}_{kind}_fs{f_s:g}_n{sv:g}_s{seed}.csv"
                        write_loop_csv(simulate_loop(loop), path)
                        t = time.perf_counter()
                        r = identify(read_loop(path), cfg)
                        rows.append({"file": path.name, "scenario": scenario, "kind": kind,
                                     "f_s_true": f_s, "sigma_v": sv, "seed": seed,
                                     "load_true": loop.load, "osc_amp_true": loop.osc_amp,
                                     "osc_period_true": loop.osc_period,
                                     "process": r.process, "score": r.score,
                                     "sticky": r.sticky, "f_s": r.f_s, "f_s_lo": r.f_s_lo,
                                     "f_s_hi": r.f_s_hi, "valve_model": r.valve_model,
                                     "S": r.S, "J": r.J, "load": r.load, "osc_amp": r.osc_amp,
                                     "method": r.method, "wall_s": time.perf_counter() - t})
                        print(rows[-1], flush=True)
    df = pd.DataFrame(rows)
    df.to_csv(out / "synthetic.csv", index=False)
    print(summary(df, cfg.threshold))


def rates(df: pd.DataFrame) -> dict:
    """The three judged rates of ``df`` (rows of synthetic.csv) and the flagged rate."""
    sticky = df[df.f_s_true > 0]
    ok = ((sticky.f_s - sticky.f_s_true).abs() <= (0.3 * sticky.f_s_true).clip(lower=0.15))
    clean = df[df.f_s_true == 0]
    return {"clean_not_flagged": float((~clean.sticky.astype(bool)).mean()),
            "n_clean": len(clean), "f_s_within": float(ok.mean()), "n_sticky": len(sticky),
            "flagged": float(sticky.sticky.astype(bool).mean()),
            "process_right": float((df.process == df.kind).mean()), "n": len(df)}


def summary(df: pd.DataFrame, threshold: float) -> str:
    sticky = df[df.f_s_true > 0]
    ok = ((sticky.f_s - sticky.f_s_true).abs()
          <= (0.3 * sticky.f_s_true).clip(lower=0.15))
    clean = df[df.f_s_true == 0]
    lines = [f"sticky loops: f_s within +-30 % (or 0.15 %): {ok.mean():.0%} of {len(sticky)}; "
             f"flagged sticky {sticky.sticky.mean():.0%}",
             f"stiction-free loops: flagged non-sticky {(~clean.sticky).mean():.0%} of "
             f"{len(clean)}",
             f"process kind right: {(df.process == df.kind).mean():.0%} of {len(df)}",
             f"time per loop: median {df.wall_s.median():.1f} s, max {df.wall_s.max():.1f} s"]
    if "scenario" in df:
        for key, g in df.groupby("scenario"):
            r = rates(g)
            lines.append(f"  {key}: clean not flagged {r['clean_not_flagged']:.0%} of "
                         f"{r['n_clean']}, f_s within {r['f_s_within']:.0%} of {r['n_sticky']} "
                         f"(flagged {r['flagged']:.0%}), process right {r['process_right']:.0%}")
    for key, g in sticky.assign(ok=ok).groupby(["kind", "f_s_true"]):
        lines.append(f"  {key}: within {g.ok.mean():.0%}, flagged {g.sticky.mean():.0%}")
    for key, g in clean.groupby(["kind", "sigma_v"]):
        lines.append(f"  clean {key}: max score {g.score.max():.2f}, flagged {g.sticky.mean():.0%}")
    return "\n".join(lines)


if __name__ == "__main__":
    main()
