"""The development-set check of docs/stiction-id.md: score against the labels, AUC vs stick1_index.

    python studies/stiction_id/dev.py --out results/stiction_dev [--loops ../shared/loops]

Identifies every loop of LOOPS/raw with the command's defaults, joins
LOOPS/labels.csv and writes OUT/dev.csv, OUT/roc.png; prints both AUCs and the
confusion table at the default threshold.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
import pandas as pd

from mdfpyomo.loopid.identify import IdentConfig, identify
from mdfpyomo.loopid.reader import LoopError, read_loop
from mdfpyomo.loopid.report import auc, confusion, plot_roc


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", required=True)
    ap.add_argument("--loops",
                    default=str(Path(__file__).resolve().parents[3] / "shared" / "loops"))
    ap.add_argument("--refine", choices=("none", "smooth", "gdp"), default="gdp",
                    help="refine f_s in Pyomo (slow)")
    args = ap.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    labels = pd.read_csv(Path(args.loops) / "labels.csv")
    cfg = IdentConfig(refine=args.refine)
    rows = []
    for _, lab in labels.iterrows():
        t = time.perf_counter()
        try:
            r = identify(read_loop(Path(args.loops) / "raw" / lab.file), cfg)
            row = {"score": r.score, "sticky_hat": r.sticky, "f_s": r.f_s, "f_s_lo": r.f_s_lo,
                   "f_s_hi": r.f_s_hi, "process": r.process, "error": ""}
        except LoopError as exc:
            row = {"score": np.nan, "sticky_hat": np.nan, "error": str(exc)}
        row.update({"file": lab.file, "tag": lab.tag, "loop_kind": lab.loop_kind,
                    "sticky": lab.sticky, "stick1_index": lab.stick1_index,
                    "wall_s": time.perf_counter() - t})
        rows.append(row)
        print({k: row[k] for k in ("file", "loop_kind", "sticky", "stick1_index", "score",
                                    "f_s", "wall_s") if k in row}, flush=True)
    df = pd.DataFrame(rows)
    df.to_csv(out / "dev.csv", index=False)
    print(f"AUC score {auc(df.score, df.sticky):.3f}, stick1_index "
          f"{auc(df.stick1_index, df.sticky):.3f} on {len(df)} loops")
    print(confusion(df.sticky_hat, df.sticky))
    plot_roc(df, out / "roc.png")


if __name__ == "__main__":
    main()
