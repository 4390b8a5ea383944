"""The detection threshold from stiction-free synthetic loops, per identified process.

Stiction-free loops (f_s = 0) of both kinds at the three noise levels of the
synthetic check and in its disturbance scenarios (``--scenarios``: stationary,
a slow random-walk load, an external oscillation, both), on seeds the check
does not use (``--first`` on, default 3), written as plain CSV (so the process
is chosen by fit, as for a user's CSV).  Prints the score's percentiles per
process the identification chose and writes ``OUT/threshold.csv``.

    .venv/bin/python studies/stiction_id/threshold.py --out results/stiction_threshold --seeds 10
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import pandas as pd

from mdfpyomo.loopid.identify import IdentConfig, identify
from mdfpyomo.loopid.reader import read_loop
from mdfpyomo.loopid.synthetic import (KINDS, SCENARIOS, random_loop, simulate_loop,
                                       write_loop_csv)

NOISE = (0.05, 0.2, 0.5)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", required=True)
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--first", type=int, default=3, help="first seed (the check uses 0..2)")
    ap.add_argument("--scenarios", nargs="+", choices=SCENARIOS, default=SCENARIOS)
    args = ap.parse_args()
    out = Path(args.out)
    (out / "loops").mkdir(parents=True, exist_ok=True)
    cfg = IdentConfig(refine="none")   # the refinement runs only above the threshold
    rows = []
    for scenario in args.scenarios:
        for kind in KINDS:
            for sv in NOISE:
                for seed in range(args.first, args.first + args.seeds):
                    path = out / "loops" / f"{scenario}_{kind}_fs0_n{sv:g}_s{seed}.csv"
                    loop = random_loop(kind, 0.0, sv, seed, scenario=scenario)
                    write_loop_csv(simulate_loop(loop), path)
                    r = identify(read_loop(path), cfg)
                    rows.append({"file": path.name, "scenario": scenario, "kind": kind,
                                 "sigma_v": sv, "seed": seed, "process": r.process,
                                 "score": r.score})
                    print(rows[-1], flush=True)
    df = pd.DataFrame(rows)
    df.to_csv(out / "threshold.csv", index=False)
    for key, g in df.groupby("process"):
        q = np.percentile(g.score, [50, 80, 90, 95, 100])
        print(f"{key}: {len(g)} loops, score median {q[0]:.2f}, 80 % {q[1]:.2f}, "
              f"90 % {q[2]:.2f}, 95 % {q[3]:.2f}, max {q[4]:.2f}")


if __name__ == "__main__":
    main()
