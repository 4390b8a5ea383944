"""f_s and the flap positions identified from the commands of closed-loop dryer logs.

Every ``timeseries.csv`` under the given folders (the runs of ``mdfpyomo study
table1`` / ``table2``: the PDE plant's flaps, sticky with f_s = 0.5 % or perfect)
is read as a log without its position columns; :func:`mdfpyomo.estimation.positions.
identify_positions` then gives f_s, its interval and the positions, compared here with
the plant's logged ones.  Prints a Markdown table and writes ``OUT.csv``.

    .venv/bin/python studies/stiction_id/dryer_positions.py results/table1 results/table2 \
        --out results/dryer_positions.csv
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import pandas as pd

from mdfpyomo.estimation.positions import identify_positions
from mdfpyomo.logs import read_log

PLANT_F_S = 0.5   # data/parameters/plant.toml, [actuators]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("folders", nargs="+")
    ap.add_argument("--out", required=True)
    args = ap.parse_args()
    rows = []
    for folder in args.folders:
        for path in sorted(Path(folder).rglob("timeseries.csv")):
            df, _ = read_log(path)
            ident = identify_positions(df.drop(columns=["a_c_pos", "a_f_pos"]))
            perfect = "perfect" in path.parts
            agree = min(float(np.mean(np.abs(ident.positions[f] - df[f"{f}_pos"]) < 0.01))
                        for f in ("a_c", "a_f"))
            lo, hi = ident.interval
            true = 0.0 if perfect else PLANT_F_S
            rows.append({"log": str(path.parent.relative_to(Path(folder).parent)),
                         "f_s_true": true, "score": ident.score, "sticky": ident.sticky,
                         "f_s": ident.f_s if ident.sticky else 0.0, "lo": lo, "hi": hi,
                         "covers": (lo <= true <= hi) if ident.sticky else true == 0.0,
                         "positions_agree": agree, "wall_s": ident.wall_s})
            print(rows[-1], flush=True)
    out = pd.DataFrame(rows)
    out.to_csv(args.out, index=False)
    sticky, clean = out[out.f_s_true > 0], out[out.f_s_true == 0]
    print(f"\nsticky flaps: {len(sticky)} logs, detected {sticky.sticky.sum()}, "
          f"|f_s - 0.5| <= 0.05 in {(abs(sticky.f_s - PLANT_F_S) <= 0.05).sum()}, "
          f"interval covers 0.5 in {sticky.covers.sum()}, positions within 0.01 % on "
          f"{sticky.positions_agree.median():.0%} of samples (median)")
    print(f"perfect flaps: {len(clean)} logs, flagged sticky {clean.sticky.sum()}, "
          f"largest score {clean.score.max():.2f}")
    print(f"time per log: median {out.wall_s.median():.2f} s, max {out.wall_s.max():.2f} s")
    with pd.option_context("display.width", 200):
        print(out.to_string(index=False, float_format=lambda v: f"{v:.4g}"))


if __name__ == "__main__":
    main()
