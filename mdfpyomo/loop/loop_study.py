"""``mdfpyomo study loops``: the methods on identified loops, through dask, one table.

Every (loop, method, seed) is an independent run of
:func:`mdfpyomo.loop.identified_loop.run_identified_loop`, written to
``OUT/<loop>/<method>_seed<N>/`` (timeseries.csv, metrics.json, figure.png); a
folder that already holds the same finished run is read back, not run
again.  The table (``table.csv``, one row per run, sorted; ``table.md``,
the mean over seeds per loop and method) has the ISE, the gap won

    gap won % = 100 (ISE_nocomp - ISE_method) / (ISE_nocomp - ISE_perfect)

(when both perfect and nocomp ran), the valve's wear (travel, reversals,
moves), the largest set-point window offset over the loop's noise, the
NMPC's median step time and the failures.  The runs are deterministic given
their seed, so the table is the same serially and on dask.
"""

from __future__ import annotations

import json
import math
import time
from pathlib import Path

import pandas as pd

#: Methods run by default.
DEFAULT_METHODS = ("perfect", "nocomp", "pi", "pi-knocker", "mpc-windup", "db-penalty")
#: Columns of table.csv after loop, method, seed.
COLUMNS = ("f_s", "ISE", "gap_won_pct", "travel_valve", "reversals_valve", "moves_valve",
           "offset_over_noise", "cpu_nmpc_median_s", "solver_failures", "mhe_failures",
           "deadline_misses")


def _run(task) -> dict:
    """One run (a task of the study): read back if done, else run and write."""
    from mdfpyomo.loop.identified_loop import loop_config, run_identified_loop, write_model_run
    from mdfpyomo.process.loop_model import read_loop_model
    from mdfpyomo.stiction.settings import PROCESS_COMPENSATION_TOML, load_compensation

    model_path, method, seed, duration, comp_settings, folder = task
    run = {"model": str(model_path), "method": method, "seed": seed, "duration": duration,
           "compensation": comp_settings}
    done = Path(folder) / "metrics.json"
    if done.is_file():
        doc = json.loads(done.read_text())
        if doc.get("run") == json.loads(json.dumps(run)):
            return {"task": task, "metrics": doc, "reused": True}
    lm = read_loop_model(model_path)
    cfg = loop_config(lm, method,
                      compensation=load_compensation(PROCESS_COMPENSATION_TOML, comp_settings))
    res = run_identified_loop(lm, method, seed=seed, duration=duration, cfg=cfg)
    write_model_run(res, folder, title=f"{lm.name}: {method}, seed {seed}", run=run)
    doc = json.loads(done.read_text())
    return {"task": task, "metrics": doc, "reused": False}


def run_loops_study(models, out, methods=DEFAULT_METHODS, seeds: int = 1,
                    duration: float | None = None, workers: int | None = None,
                    scheduler: str | None = None, compensation=None, progress=None) -> dict:
    """Run every model x method x seed; write table.csv, table.md, study.json into ``out``.

    ``compensation`` is a mapping of compensation settings (name -> text, as ``--set``),
    or a :class:`~mdfpyomo.stiction.settings.CompensationConfig` (its fields are used).
    """
    import dataclasses

    from mdfpyomo.atomic import write_text
    from mdfpyomo.parallel import run_tasks
    from mdfpyomo.process.loop_model import read_loop_model

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    if compensation is not None and dataclasses.is_dataclass(compensation):
        settings = {**dataclasses.asdict(compensation.windup),
                    **dataclasses.asdict(compensation.deadband)}
        settings = {k: str(v) for k, v in settings.items()}
    else:
        settings = dict(compensation or {})
    names = unique_names(models)
    tasks = [(str(p), m, s, duration, settings,
              str(out / _safe(names[str(p)]) / f"{m}_seed{s}"))
             for p in models for m in methods for s in range(seeds)]
    results = []
    t0 = time.perf_counter()

    def done(r):
        results.append(r)
        if progress:
            p, m, s = r["task"][:3]
            what = "read back" if r["reused"] else f"ISE {r['metrics']['ISE']:.4g}"
            progress(f"[{len(results)}/{len(tasks)}] {names[p]} {m} seed {s}: {what} "
                     f"({time.perf_counter() - t0:.0f} s)")
    n_workers, where = run_tasks(_run, tasks, done, workers, scheduler)
    rows = []
    for r in results:
        p, m, s = r["task"][:3]
        d = r["metrics"]
        noise = d.get("noise_PV") or math.nan
        rows.append({"loop": names[p], "method": m, "seed": s,
                     "f_s": read_loop_model(p).f_s, "ISE": d["ISE"],
                     "travel_valve": d["travel_valve"], "reversals_valve": d["reversals_valve"],
                     "moves_valve": d["moves_valve"],
                     "offset_over_noise": (d["max_window_offset_PV"] or math.nan) / noise,
                     "cpu_nmpc_median_s": d["cpu_nmpc_median_s"],
                     "solver_failures": d["solver_failures"], "mhe_failures": d["mhe_failures"],
                     "deadline_misses": d["deadline_misses"]})
    table = pd.DataFrame(rows).sort_values(["loop", "method", "seed"]).reset_index(drop=True)
    table["gap_won_pct"] = [_gap(table, r) for r in table.itertuples()]
    table = table[["loop", "method", "seed", *COLUMNS]]
    from mdfpyomo.atomic import replacing

    with replacing(out / "table.csv") as tmp:
        table.to_csv(tmp, index=False, float_format="%.6g", lineterminator="\n")
    write_text(out / "table.md", markdown(table))
    wall = time.perf_counter() - t0
    summary = {"runs": len(tasks), "reused": sum(r["reused"] for r in results),
               "wall_s": wall, "workers": n_workers, "where": where,
               "methods": list(methods), "seeds": seeds, "models": [str(p) for p in models]}
    write_text(out / "study.json", json.dumps(summary, indent=1) + "\n")
    return summary


def unique_names(models) -> dict:
    """path -> the loop's name, with the file's stem added where two loops share a name
    (several logs of one valve)."""
    from mdfpyomo.process.loop_model import read_loop_model

    names = {str(p): read_loop_model(p).name for p in models}
    counts = {n: list(names.values()).count(n) for n in names.values()}
    return {p: (n if counts[n] == 1 else f"{n}-{Path(p).stem}") for p, n in names.items()}


def _gap(table: pd.DataFrame, r) -> float:
    """The gap won of row ``r`` against its loop's and seed's perfect and nocomp runs."""
    same = table[(table["loop"] == r.loop) & (table["seed"] == r.seed)]
    ise = dict(zip(same["method"], same["ISE"]))
    if "perfect" not in ise or "nocomp" not in ise or ise["nocomp"] <= ise["perfect"]:
        return math.nan
    return 100.0 * (ise["nocomp"] - r.ISE) / (ise["nocomp"] - ise["perfect"])


def markdown(table: pd.DataFrame) -> str:
    """The mean over seeds per loop and method, as a Markdown table."""
    g = table.groupby(["loop", "method"], sort=True).mean(numeric_only=True).reset_index()
    cols = ["loop", "method", "f_s", "ISE", "gap_won_pct", "travel_valve", "reversals_valve",
            "offset_over_noise", "cpu_nmpc_median_s", "solver_failures"]
    head = "| " + " | ".join(cols) + " |\n|" + "---|" * len(cols) + "\n"
    lines = []
    for r in g.itertuples():
        vals = []
        for c in cols:
            v = getattr(r, c)
            vals.append(v if isinstance(v, str) else ("" if not math.isfinite(v) else f"{v:.4g}"))
        lines.append("| " + " | ".join(str(v) for v in vals) + " |")
    return head + "\n".join(lines) + "\n"


def _safe(name: str) -> str:
    return "".join(c if c.isalnum() or c in "-_." else "_" for c in name)
