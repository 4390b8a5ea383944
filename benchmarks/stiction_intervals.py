"""The f_s intervals across the logs of one valve and on synthetic loops of known f_s.

    .venv/bin/python benchmarks/stiction_intervals.py --out results/stiction_intervals \
        --loops ../shared/loops --tag 2411FIC20102 --synthetic --seed 2600

Identifies each sticky-labelled development log of valve ``--tag`` and (with
``--synthetic``) 24 synthetic sticky loops (the four scenarios x both kinds x
{f_s 1 %, sigma_v 0.2; 3 %, 0.2; 2 %, 0.05}, seed ``--seed``, plain CSV so the
kind is chosen by fit), with the command's defaults except ``--load-check``
(``report`` by default: the grid's detection, as the development table of
docs/stiction-id.md).  At the identification's call of
:func:`mdfpyomo.loopid.intervals.widen` the whole log's model (1) profile is
kept, and the intervals of the variants compared in docs/stiction-id.md are
computed from it: the profile's, the Newey-West one (before the blocks), the
blocks' t-interval at B = 3, 5, 8 (5 is the default), the delete-one-block
jackknife and the per-block refit at B = 5, and a fixed-b HAC (Bartlett,
bandwidth b N, Kiefer-Vogelsang critical value) at b = 0.1, 0.5, 1.  Each is
the union with the Newey-West interval, as the default is; every variant is
computed for every loop, sticky or not (the default widens only a sticky one:
the ``shipped`` column).

Prints, for the valve's logs, how many intervals hold the median f_s of the
valve's other logs, and for the synthetic loops how many hold the true f_s,
with the intervals' median width (% of span); writes OUT/intervals.csv.
"""

from __future__ import annotations

import argparse
import itertools
import math
import os
import time
from pathlib import Path

import numpy as np
import pandas as pd

from mdfpyomo.estimation.hac import fixed_b_critical
from mdfpyomo.loopid import intervals
from mdfpyomo.loopid.identify import LOAD_CHECKS, IdentConfig, hac_interval, identify
from mdfpyomo.loopid.reader import read_loop
from mdfpyomo.loopid.synthetic import (
    SCENARIOS,
    random_loop,
    simulate_loop,
    write_loop_csv,
)

#: (f_s %, sigma_v %) of the synthetic sticky loops.
CELLS = ((1.0, 0.2), (3.0, 0.2), (2.0, 0.05))


def fixed_b_interval(prof: dict, fitter, b: float) -> tuple[float, float]:
    """The Newey-West interval of identify.hac_interval with bandwidth b N and c(b)^2."""
    lo, hi = hac_interval(prof, fitter, 0.95, bandwidth_fraction=b, crit=fixed_b_critical(b) ** 2)
    return float(lo), float(hi)


def one(path: Path, cfg: IdentConfig) -> dict:
    """Identify ``path``; the intervals of every variant (module docstring), % of span."""
    kept = {}
    widen = intervals.widen

    def record(res, prof, fitter, span, level, **kw):
        kept.update(prof=prof, fitter=fitter, span=span, nw=(res.f_s_lo, res.f_s_hi),
                    profile=(res.f_s_lo_profile, res.f_s_hi_profile), f_s=res.f_s)
        if kw.get("load_fit") is not None:
            # the drifting-load model gave f_s: its own profile is the one split, and
            # the grid's, scaled to its f_s, is kept as the variant "grid_blocks"
            lo, hi, _ = intervals.block_interval(prof, fitter, level)
            f_ref = min(prof, key=lambda f: prof[f][0])
            kept["grid_blocks"] = (lo * res.f_s / f_ref, hi * res.f_s / f_ref)
            kept["prof"], kept["fitter"] = intervals.load_model_profile(kw["load_fit"], prof,
                                                                        fitter)
        t = time.process_time()
        widen(res, prof, fitter, span, level, **kw)
        kept["widen_cpu_s"] = time.process_time() - t

    intervals.widen = record
    try:
        t, c = time.perf_counter(), time.process_time()
        r = identify(read_loop(path), cfg)
        row = {"file": path.name, "process": r.process, "score": r.score, "sticky": r.sticky,
               "f_s": r.f_s, "valve_model": r.valve_model, "f_s_model1": r.f_s_model1,
               "shipped_lo": r.f_s_lo, "shipped_hi": r.f_s_hi,
               "wall_s": time.perf_counter() - t, "cpu_s": time.process_time() - c}
    finally:
        intervals.widen = widen
    if "prof" not in kept:      # a constant PV, or the drifting-load model's answer
        return row
    prof, fitter, span = kept["prof"], kept["fitter"], kept["span"]
    nw_lo, nw_hi = kept["nw"]
    # the blocks' interval is a spread in ratios about the split profile's minimiser
    # (intervals.widen): He's f_s scales it
    f_ref = min(prof, key=lambda f: prof[f][0])
    scale = 100.0 / span * (kept["f_s"] / (100.0 * f_ref / span) if f_ref > 0 else 1.0)
    row["noise_model"] = getattr(r, "noise_model", "")
    row.update({"widen_cpu_s": kept.get("widen_cpu_s", math.nan),
                "profile_lo": kept["profile"][0], "profile_hi": kept["profile"][1],
                "nw_lo": nw_lo, "nw_hi": nw_hi})

    def put(name, lo, hi):
        row[f"{name}_lo"] = min(nw_lo, lo * scale) if math.isfinite(lo) else nw_lo
        row[f"{name}_hi"] = max(nw_hi, hi * scale) if math.isfinite(hi) else (
            math.inf if hi == math.inf else nw_hi)

    if "grid_blocks" in kept:
        lo, hi = kept["grid_blocks"]
        row["grid_blocks_lo"] = min(nw_lo, 100 * lo / span)
        row["grid_blocks_hi"] = max(nw_hi, 100 * hi / span)
    for B in (3, 5, 8):
        lo, hi, f_b = intervals.block_interval(prof, fitter, cfg.level, B)
        put(f"blocks{B}", lo, hi)
        if B == intervals.BLOCKS:
            row["f_b"] = " ".join(f"{100 * f / span:.3g}" for f in f_b)
    for m in ("jackknife", "refit"):
        if m == "refit" and not hasattr(fitter, "cfg"):     # the load model: no refit
            continue
        t = time.process_time()
        lo, hi, _ = intervals.block_interval(prof, fitter, cfg.level, intervals.BLOCKS, m)
        put(m, lo, hi)
        row[f"{m}_cpu_s"] = time.process_time() - t
    for b in (0.1, 0.5, 1.0):
        lo, hi = fixed_b_interval(prof, fitter, b)
        put(f"fixedb{b:g}", lo, hi)
    if "grid_blocks_lo" not in row:     # the grid's model gave f_s: the same
        row["grid_blocks_lo"], row["grid_blocks_hi"] = row["shipped_lo"], row["shipped_hi"]
    return row


VARIANTS = ("profile", "nw", "shipped", "grid_blocks", "blocks3", "blocks5", "blocks8", "jackknife", "refit",
            "fixedb0.1", "fixedb0.5", "fixedb1")


def table(df: pd.DataFrame, target: pd.Series, what: str) -> str:
    head = (f"{'variant':10s} {what:>8s} {'median width %':>15s} {'median hi/lo':>13s} "
            f"{'infinite':>8s}")
    lines = [head]
    for v in VARIANTS:
        if f"{v}_lo" not in df:
            continue
        lo, hi = df[f"{v}_lo"].astype(float), df[f"{v}_hi"].astype(float)
        held = int(((lo <= target) & (target <= hi)).sum())
        lines.append(f"{v:10s} {held:>4d}/{len(df):<3d} {float(np.median(hi - lo)):15.3g} "
                     f"{float(np.median(hi / lo.clip(lower=1e-12))):13.3g} "
                     f"{int((~np.isfinite(hi)).sum()):8d}")
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", required=True)
    ap.add_argument("--loops", help="the development set (labels.csv, raw/)")
    ap.add_argument("--tag", default="2411FIC20102")
    ap.add_argument("--synthetic", action="store_true")
    ap.add_argument("--seed", type=int, default=2600)
    ap.add_argument("--load-check", default="report", choices=LOAD_CHECKS,
                    help="report (default): the grid's detection; the command's default "
                         "decides which loops are sticky, and so widened")
    args = ap.parse_args()
    os.nice(10)
    out = Path(args.out)
    (out / "loops").mkdir(parents=True, exist_ok=True)
    cfg = IdentConfig(load_check=args.load_check)
    rows = []
    if args.loops:
        labels = pd.read_csv(Path(args.loops) / "labels.csv")
        for f in labels[(labels.tag == args.tag) & (labels.sticky == 1)].file:
            rows.append({"set": "valve", "f_s_true": math.nan,
                         **one(Path(args.loops) / "raw" / f, cfg)})
            print(rows[-1]["file"], round(rows[-1]["f_s"], 3), flush=True)
    if args.synthetic:
        for sc, kind, (f_s, sv) in itertools.product(SCENARIOS, ("fopdt", "integrating"), CELLS):
            path = out / "loops" / f"{sc}_{kind}_fs{f_s:g}_n{sv:g}_s{args.seed}.csv"
            write_loop_csv(simulate_loop(random_loop(kind, f_s, sv, args.seed, scenario=sc)),
                           path)
            rows.append({"set": "synthetic", "f_s_true": f_s, **one(path, cfg)})
            print(rows[-1]["file"], round(rows[-1]["f_s"], 3), flush=True)
    df = pd.DataFrame(rows)
    df.to_csv(out / "intervals.csv", index=False)
    valve = df[df.set == "valve"]
    if len(valve):
        other = pd.Series([float(np.median(valve.f_s.drop(index=i))) for i in valve.index],
                          index=valve.index)
        print(f"valve {args.tag}: {len(valve)} logs, f_s {valve.f_s.min():.3g}.."
              f"{valve.f_s.max():.3g} % (median {valve.f_s.median():.3g}); "
              f"{int(valve.sticky.sum())} found sticky; holds the other logs' median:")
        print(table(valve, other, "holds"))
    syn = df[df.set == "synthetic"]
    for name, g in (("all", syn), ("found sticky", syn[syn.sticky.astype(bool)])):
        if len(g):
            print(f"synthetic, {name}: holds the true f_s:")
            print(table(g, g.f_s_true, "holds"))
    if "widen_cpu_s" in df:
        s = df[df.sticky.astype(bool)].widen_cpu_s
        print(f"the blocks' CPU time on the sticky loops: median {s.median():.2f} s, "
              f"max {s.max():.2f} s; refit median {df.refit_cpu_s.median():.2f} s")


if __name__ == "__main__":
    main()
