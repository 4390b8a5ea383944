"""The development-set check of docs/stiction-id.md: score against the labels, AUC vs stick1_index.

    python studies/stiction_id/dev.py --out results/stiction_dev [--loops ../shared/loops]

Identifies every loop of LOOPS/raw with the command's defaults, joins
LOOPS/labels.csv and writes OUT/dev.csv, OUT/roc.png; prints both AUCs, the
confusion table at the default threshold, and how well the f_s intervals hold
across the logs of one valve (:func:`coverage`).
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
                   "f_s_hi": r.f_s_hi, "f_s_lo_profile": r.f_s_lo_profile,
                   "f_s_hi_profile": r.f_s_hi_profile, "process": r.process,
                   "valve_model": r.valve_model, "S": r.S, "J": r.J,
                   "f_s_model1": r.f_s_model1, "f_s_he": r.f_s_he, "f_d_he": r.f_d_he,
                   "bic_he": r.bic_he, "load": r.load, "osc_amp": r.osc_amp,
                   "osc_period": r.osc_period, "error": ""}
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
    print(coverage(df))
    plot_roc(df, out / "roc.png")


def coverage(df: pd.DataFrame, min_logs: int = 3) -> str:
    """How often a sticky log's f_s interval holds the valve's f_s from its other logs.

    For each valve with at least ``min_logs`` sticky-labelled logs with a finite
    f_s, each log's interval is checked against the median f_s of the valve's
    other logs: once with the widened interval (f_s_lo, f_s_hi) and once with
    the profile's alone.
    """
    lines = []
    for tag, g in df[(df.sticky == 1) & np.isfinite(df.score.astype(float))].groupby("tag"):
        if len(g) < min_logs:
            continue
        hit = {"widened": 0, "profile": 0}
        for i, row in g.iterrows():
            other = float(np.median(g.drop(index=i).f_s))
            hit["widened"] += row.f_s_lo <= other <= row.f_s_hi
            hit["profile"] += row.f_s_lo_profile <= other <= row.f_s_hi_profile
        lines.append(f"{tag}: {len(g)} sticky logs, f_s {g.f_s.min():.3g}..{g.f_s.max():.3g} %; "
                     f"interval holds the other logs' median f_s: widened {hit['widened']}, "
                     f"profile alone {hit['profile']}")
    return "\n".join(lines)


if __name__ == "__main__":
    main()
