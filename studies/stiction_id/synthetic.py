"""The synthetic check of docs/stiction-id.md: known f_s against the estimate.

    python studies/stiction_id/synthetic.py --out results/stiction_synth [--seeds 3]

Loops from :func:`mdfpyomo.loopid.synthetic.random_loop` over f_s, both process
kinds and three noise levels, written as plain CSV and identified with the
command's defaults (the plain CSV has no tag, so the process kind is chosen by
fit).  Writes OUT/synthetic.csv (one row per loop) and prints the summary.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import pandas as pd

from mdfpyomo.loopid.identify import IdentConfig, identify
from mdfpyomo.loopid.reader import read_loop
from mdfpyomo.loopid.synthetic import KINDS, random_loop, simulate_loop, write_loop_csv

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
    args = ap.parse_args()
    out = Path(args.out)
    (out / "loops").mkdir(parents=True, exist_ok=True)
    cfg = IdentConfig(refine=args.refine, select=args.select)
    rows = []
    for kind in KINDS:
        for f_s in args.fs:
            for sv in NOISE:
                for seed in range(args.seeds):
                    loop = random_loop(kind, f_s, sv, seed, drift=args.drift)
                    path = out / "loops" / f"{kind}_fs{f_s:g}_n{sv:g}_s{seed}.csv"
                    write_loop_csv(simulate_loop(loop), path)
                    t = time.perf_counter()
                    r = identify(read_loop(path), cfg)
                    rows.append({"file": path.name, "kind": kind, "f_s_true": f_s,
                                 "sigma_v": sv, "seed": seed, "process": r.process,
                                 "score": r.score, "sticky": r.sticky, "f_s": r.f_s,
                                 "f_s_lo": r.f_s_lo, "f_s_hi": r.f_s_hi,
                                 "method": r.method, "wall_s": time.perf_counter() - t})
                    print(rows[-1], flush=True)
    df = pd.DataFrame(rows)
    df.to_csv(out / "synthetic.csv", index=False)
    print(summary(df, cfg.threshold))


def summary(df: pd.DataFrame, threshold: float) -> str:
    sticky = df[df.f_s_true > 0]
    ok = ((sticky.f_s - sticky.f_s_true).abs()
          <= (0.3 * sticky.f_s_true).clip(lower=0.15))
    clean = df[df.f_s_true == 0]
    lines = [f"sticky loops: f_s within +-30 % (or 0.15 %): {ok.mean():.0%} of {len(sticky)}; "
             f"flagged sticky {sticky.sticky.mean():.0%}",
             f"stiction-free loops: flagged non-sticky {(~clean.sticky).mean():.0%} of "
             f"{len(clean)}",
             f"time per loop: median {df.wall_s.median():.1f} s, max {df.wall_s.max():.1f} s"]
    for key, g in sticky.assign(ok=ok).groupby(["kind", "f_s_true"]):
        lines.append(f"  {key}: within {g.ok.mean():.0%}, flagged {g.sticky.mean():.0%}")
    for key, g in clean.groupby(["kind", "sigma_v"]):
        lines.append(f"  clean {key}: max score {g.score.max():.2f}, flagged {g.sticky.mean():.0%}")
    return "\n".join(lines)


if __name__ == "__main__":
    main()
