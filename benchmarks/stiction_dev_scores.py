"""The development loops' scores with and without the drifting-load veto: AUC of each.

    .venv/bin/python benchmarks/stiction_dev_scores.py --out results/stiction_dev_scores

Every loop of LOOPS/raw with LOOPS/labels.csv, identified by the grid alone
(``refine="none"``, no He model, no widening: none of them changes the score of
a loop the grid does not find sticky, and the refinement can only raise a
detected loop's) with ``load_check="report"``, so that each loop gets both the
score and the score under the drifting-load model
(:mod:`mdfpyomo.loopid.load_score`) and ``bic_noise``.  Prints the AUC of the
score, of min(score, score_load) (the ``veto``), of the default rule's score
(``load_check="select"``: score_load where bic_noise < 0, else the veto's) and
of stick1_index, and the detections at the thresholds of each (the grid's 6 /
10 for the first, ``IdentConfig.threshold_load*`` for the other two); writes
OUT/dev_scores.csv.  At most ``--workers`` (2) processes at nice 10.
"""

from __future__ import annotations

import argparse
import os
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
import pandas as pd

from mdfpyomo.loopid.identify import IdentConfig, identify
from mdfpyomo.loopid.reader import LoopError, read_loop
from mdfpyomo.loopid.report import auc

CFG = IdentConfig(refine="none", two_parameter=False, hac=False, load_check="report")
#: The default rule (load_check="select") from the same run: the load model's score where
#: its fit without stiction has the lower BIC (bic_noise < 0), else the grid's.


def _one(path: str) -> dict:
    os.nice(10)
    t = time.perf_counter()
    try:
        r = identify(read_loop(path), CFG)
    except LoopError as exc:
        return {"file": Path(path).name, "score": np.nan, "score_load": np.nan,
                "error": str(exc)}
    return {"file": Path(path).name, "process": r.process, "score": r.score,
            "score_load": r.score_load, "bic_noise": r.bic_noise,
            "threshold": CFG.threshold_of(r.process),
            "f_s": r.f_s, "wall_s": time.perf_counter() - t, "error": ""}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", required=True)
    ap.add_argument("--loops",
                    default=str(Path(__file__).resolve().parents[2] / "shared" / "loops"))
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    labels = pd.read_csv(Path(args.loops) / "labels.csv")
    paths = [str(Path(args.loops) / "raw" / f) for f in labels.file]
    with ProcessPoolExecutor(max_workers=max(args.workers, 1)) as pool:
        rows = []
        for row in pool.map(_one, paths):
            rows.append(row)
            print(row, flush=True)
    df = labels.merge(pd.DataFrame(rows), on="file")
    # a dead PV (score inf) has no load score: the veto leaves it
    df["score_veto"] = np.where(np.isfinite(df.score), np.fmin(df.score, df.score_load),
                                df.score)
    df["score_select"] = np.where(df.bic_noise < 0, df.score_load, df.score_veto)
    df.to_csv(out / "dev_scores.csv", index=False)
    print(f"AUC score {auc(df.score, df.sticky):.3f}, with the veto "
          f"{auc(df.score_veto, df.sticky):.3f}, selected (the default) "
          f"{auc(df.score_select, df.sticky):.3f}, stick1_index "
          f"{auc(df.stick1_index, df.sticky):.3f} on {len(df)} loops; load model chosen on "
          f"{int((df.bic_noise < 0).sum())}")
    by_load = IdentConfig(load_check="select")
    for col in ("score", "score_veto", "score_select"):
        cfg = CFG if col == "score" else by_load
        thr = df.process.fillna("fopdt").map(cfg.threshold_of)
        hit = df[col] > thr
        print(f"{col}: sticky detected {int((hit & (df.sticky == 1)).sum())}/"
              f"{int((df.sticky == 1).sum())}, clean flagged {int((hit & (df.sticky == 0)).sum())}/"
              f"{int((df.sticky == 0).sum())}; lowest sticky "
              f"{df[df.sticky == 1][col].min():.2f}, highest clean {df[df.sticky == 0][col].max():.2f}")


if __name__ == "__main__":
    main()
