"""The paper's Tables I and II: every method (and seed) as one closed loop, run by dask.

``table1``: the step test, five methods (perfect, nocomp, ext-windup,
mpc-windup, db-penalty), one run each by default (seed 0, the paper's
test); with ``seeds`` N > 1 also seeds 1..N-1, copies of the test with
moved step times (:func:`mdfpyomo.plant.disturbances.step_times`).
``table2``: the noise test, four methods (perfect, nocomp, mpc-windup,
db-penalty) over ``seeds`` seeds 0..N-1 (default 5).  Each metric is the
mean and standard deviation (ddof 1) over the seeds.  Where perfect and
nocomp ran, the row ``ISE_gap_won_pct`` is each run's share of its seed's
ISE gap, 100 (ISE_nocomp - ISE) / (ISE_nocomp - ISE_perfect), and
table.md adds the share on the mean ISEs and how many seeds reach 50 %
(with gap.png, each seed's share).  ``mip``: the step test with the smooth
methods, tanh-model and the MIP NMPC with each solver
(:data:`MIP_VARIANTS`, docs/mip.md); a variant too slow for the whole
1800 s runs a stated shorter version, and the table's ``ISE over the
first N s`` compares every run over the shortest one's window.
``mip-noise``: the same runs on the noise test, over ``seeds`` noise seeds
(default 5).

The runs are independent tasks of :func:`run_one`: on a
``dask.distributed`` LocalCluster of ``workers`` single-threaded processes
by default, on an existing scheduler given its address, or in this process
(``workers=0``).  A run depends only on its spec (method, scenario, seed,
duration, parameters, settings), so the same seed gives the same numbers
serially and in parallel (timings aside).  The client writes each run's
folder ``OUT/METHOD[/seedN]/{timeseries.csv, metrics.json, figure.png}`` as
soon as it arrives (so workers need no shared disk), prints one progress
line per run, and ends with ``table.csv``, ``table.md`` (ours beside the
paper's, with wall time and workers) and ``figure.png`` (Fig. 6 / 7: X_f
of every method, T_in and the flaps under it).  A folder that already
holds the same run (its metrics.json) is read back, not run again.
"""

from __future__ import annotations

import dataclasses
import json
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from mdfpyomo.atomic import replacing, write_text
from mdfpyomo.loop.outputs import read_run, same_run, write_run
from mdfpyomo.parallel import run_tasks

#: The table rows: metric -> label.
ROWS = {"ISE": "ISE", "IAE5": "IAE 5%", "IAE3": "IAE 3%", "Te95_s": "Te 95% [s]",
        "cpu_nmpc_mean_s": "CPU NMPC [s]", "moves_a_c": "a_c Mov", "moves_a_f": "a_f Mov",
        "travel_a_c": "a_c travel [%]", "travel_a_f": "a_f travel [%]",
        "reversals_a_c": "a_c reversals", "reversals_a_f": "a_f reversals",
        "deadline_misses": "deadline misses", "solver_failures": "solver failures"}

#: The row of the share of the ISE gap won back (tables with perfect and nocomp).
GAP_ROW = {"ISE_gap_won_pct": "ISE gap won back [%]"}

#: The issue's bar on that share, % (docs/compensation.md).
GAP_BAR_PCT = 50.0

#: The paper's values (Table I: step test; Table II: noise test); Te of nocomp is '-'.
PAPER = {
    "table1": {
        "ISE": [399.67, 553.96, 400.76, 392.55, 372.52],
        "IAE5": [120.43, 143.87, 121.2, 116.76, 115.87],
        "IAE3": [274.79, 340.55, 278.28, 270.25, 264.48],
        "Te95_s": [144, None, 147, 154, 145],
        "cpu_nmpc_mean_s": [0.68, 0.34, 0.41, 0.53, 1.44],
        "moves_a_c": [103, 21, 43, 47, 59],
        "moves_a_f": [103, 9, 26, 21, 33],
    },
    "table2": {
        "ISE": [96.5, 130.14, 99.56, 94.4],
        "IAE5": [5.8, 5.63, 7.17, 1.38],
        "IAE3": [50.78, 61.16, 55.07, 37.03],
        "moves_a_c": [104, 31, 62, 42],
        "moves_a_f": [103, 10, 27, 15],
    },
    "mip": {},
    "mip-noise": {},
}
PAPER["table2-paper"] = PAPER["table2"]

#: Extra rows of the mip study: metric -> label.
MIP_ROWS = {"duration_s": "simulated [s]", "ISE_common": "ISE over the first N s",
            "cpu_nmpc_max_s": "CPU NMPC max [s]", "time_limit_hits": "time-limit hits",
            "fallbacks": "fallbacks", "gap_max": "largest gap",
            "solver_source": "steps on the solver's incumbent",
            "proven": "steps proven within the gap",
            "steps_worse_than_smooth": "steps above the smooth plan's objective"}

#: The mip study's runs: label -> how it differs from the method of that name.
#: ``duration`` caps a variant too slow for the whole test (docs/mip.md
#: gives the times per step that set these caps).
MIP_VARIANTS = {
    "perfect": {},
    "mpc-windup": {},
    "db-penalty": {},
    "tanh-model": {"duration": 600.0},
    "mip-pattern": {"loop_method": "mip", "mip": {"solver": "pattern", "formulation": "minlp"}},
    "mip-scip": {"loop_method": "mip", "mip": {"solver": "scip", "formulation": "minlp"}},
    "mip-mindtpy": {"loop_method": "mip", "duration": 360.0,
                    "mip": {"solver": "mindtpy", "formulation": "minlp"}},
    "miqp-gurobi": {"loop_method": "mip", "mip": {"solver": "gurobi", "formulation": "miqp"}},
    "miqp-scip": {"loop_method": "mip", "mip": {"solver": "scip", "formulation": "miqp"}},
    "miqp-highs": {"loop_method": "mip", "mip": {"solver": "highs", "formulation": "miqp"}},
}


@dataclass(frozen=True)
class TableSpec:
    """What one table runs."""

    scenario: str
    methods: tuple
    title: str
    seeds: int = 1  # default number of seeds (--seeds)
    variants: dict = field(default_factory=dict)  # label -> MIP_VARIANTS-style settings
    rows: dict = field(default_factory=dict)      # rows beyond ROWS


TABLES = {
    "table1": TableSpec("steps", ("perfect", "nocomp", "ext-windup", "mpc-windup", "db-penalty"),
                        "Table I: performance under step-type disturbances"),
    "table2": TableSpec("noise", ("perfect", "nocomp", "mpc-windup", "db-penalty"),
                        "Table II: performance under process noise", seeds=5),
    "table2-paper": TableSpec("noise-paper", ("perfect", "nocomp", "mpc-windup", "db-penalty"),
                              "Table II with the paper's noise processes only (sensors, T_hot, "
                              "X before the cyclones)", seeds=5),
    "mip": TableSpec("steps", tuple(MIP_VARIANTS),
                     "MIP against the smooth methods: performance under step-type disturbances",
                     variants=MIP_VARIANTS, rows=MIP_ROWS),
    "mip-noise": TableSpec("noise", tuple(MIP_VARIANTS),
                           "MIP against the smooth methods: performance under process noise",
                           seeds=5, variants=MIP_VARIANTS, rows=MIP_ROWS),
}


def run_one(spec: dict):
    """One closed loop from a JSON-friendly spec; returns (spec, LoopResult, wall s).

    ``spec``: method (the run's label), scenario, seed, duration, params
    (TOML path), compensation (:func:`dataclasses.asdict` of a
    CompensationConfig); optionally ``f_s`` (the controller's band, %, over
    the parameter file's), ``overrides`` (controller parameter name ->
    value), ``estimator`` (a name of :data:`mdfpyomo.estimation.mhe.ESTIMATORS`),
    ``tanh_tau`` and ``nmpc`` (NMPCConfig fields over its defaults, e.g. the
    rate weight ``w_u``); and for a variant, ``loop_method`` (the runner's
    method when the label differs) and ``mip`` (MIPConfig fields).
    """
    from mdfpyomo.control.mip_nmpc import MIPConfig
    from mdfpyomo.control.nmpc_config import NMPCConfig
    from mdfpyomo.estimation.mhe import MHEConfig
    from mdfpyomo.loop.runner import LoopConfig, run_loop
    from mdfpyomo.parameters import load_parameters, with_overrides
    from mdfpyomo.stiction.deadband import DeadbandConfig
    from mdfpyomo.stiction.settings import CompensationConfig
    from mdfpyomo.stiction.windup import WindupConfig

    c = spec["compensation"]
    comp = CompensationConfig(windup=WindupConfig(**c["windup"]),
                              deadband=DeadbandConfig(**c["deadband"]))
    mip = MIPConfig(**spec["mip"]) if "mip" in spec else MIPConfig()
    estimator = ({"mhe": MHEConfig.named(spec["estimator"])} if "estimator" in spec else {})
    cfg = LoopConfig(method=spec.get("loop_method", spec["method"]), scenario=spec["scenario"],
                     seed=spec["seed"], duration=spec["duration"], progress=False,
                     compensation=comp, mip=mip, **estimator,
                     nmpc=NMPCConfig(**spec.get("nmpc", {})),
                     **({"tanh_tau": spec["tanh_tau"]} if "tanh_tau" in spec else {}))
    t = time.perf_counter()
    params = load_parameters(spec["params"])
    over = {**spec.get("overrides", {}), **({"f_s": spec["f_s"]} if "f_s" in spec else {})}
    if over:
        params = with_overrides(params, over)
    result = run_loop(cfg, params)
    return spec, result, time.perf_counter() - t


def run_specs(table: str, seeds: int | None, duration: float | None, params: str | Path,
              compensation, methods: tuple | None = None) -> list[dict]:
    """The runs of a table, one spec each, over seeds 0..seeds-1 (default the table's).

    Seed 0 of the step test is the paper's test; seeds >= 1 move its step
    times (:func:`mdfpyomo.plant.disturbances.step_times`).
    """
    t = TABLES[table]
    methods = methods or t.methods
    comp = dataclasses.asdict(compensation)
    specs = []
    for s in range(t.seeds if seeds is None else seeds):
        for m in methods:
            v = t.variants.get(m, {})
            d = duration
            if "duration" in v:  # a cap: the shorter of it and the asked duration
                d = v["duration"] if duration is None else min(duration, v["duration"])
            spec = {"method": m, "scenario": t.scenario, "seed": s, "duration": d,
                    "params": str(params), "compensation": comp}
            spec.update({k: v[k] for k in ("loop_method", "mip") if k in v})
            specs.append(spec)
    return specs


def check_methods(table: str, methods) -> None:
    """Raise ValueError naming the first of ``methods`` that ``table`` does not have."""
    unknown = [m for m in (methods or ()) if m not in TABLES[table].methods]
    if unknown:
        raise ValueError(f"{table} has no method {unknown[0]!r}; use "
                         f"{', '.join(TABLES[table].methods)}")


def run_folder(out: Path, spec: dict, n_seeds: int) -> Path:
    """``OUT/METHOD`` for one seed, ``OUT/METHOD/seedN`` for several."""
    return out / spec["method"] if n_seeds == 1 else out / spec["method"] / f"seed{spec['seed']}"


def run_table(table: str, out: str | Path, params: str | Path, compensation,
              seeds: int | None = None, duration: float | None = None,
              workers: int | None = None,
              scheduler: str | None = None, methods: tuple | None = None,
              progress=print, controller: dict | None = None) -> dict:
    """Run every spec of ``table``, write its files; returns the summary (also study.json).

    Parameters
    ----------
    table : ``table1`` or ``table2``.
    out : output folder.
    params : the controller's parameter TOML.
    compensation : CompensationConfig of the compensators' settings.
    seeds : seeds 0..seeds-1 (default the table's: 5 for table2, 1 otherwise);
        of table2 the noise, of table1 and mip the step times (seed 0 the
        paper's test, >= 1 moved step times).
    duration : simulated time per run, s (default the scenario's 1800 s).
    workers : LocalCluster processes (default min(runs, CPUs)); 0 runs in this process.
    scheduler : address of an existing dask scheduler (``workers`` is then ignored).
    methods : a subset of the table's methods (default all).
    progress : called with one line per finished run.
    controller : overrides of the controller's parameters (``f_s``, %).
    """
    out = Path(out)
    check_methods(table, methods)
    specs = run_specs(table, seeds, duration, params, compensation, methods)
    for s in specs:
        s.update(controller or {})
    n_seeds = len({s["seed"] for s in specs})
    results, summary = execute_runs(table, specs, lambda s: run_folder(out, s, n_seeds),
                                    workers, scheduler, progress)
    summary.update({"table": table, "seeds": n_seeds, "duration_s": duration})
    write_tables(table, results, summary, out)
    return summary


def execute_runs(name: str, specs: list[dict], folder_of, workers: int | None = None,
                 scheduler: str | None = None, progress=print):
    """Run the specs that no folder holds yet, through dask or in this process.

    Parameters
    ----------
    name : the study's name, for the progress lines.
    specs : the runs (:func:`run_one`'s specs).
    folder_of : spec -> its run folder; a folder holding the same run is read back.
    workers, scheduler, progress : as :func:`run_table`.

    Returns
    -------
    (results, summary): ``{(spec["method"], spec["seed"]): LoopResult}`` and
    ``{"runs", "ran", "wall_s", "workers", "where"}``.
    """
    results, todo = {}, []
    for s in specs:
        folder = folder_of(s)
        if same_run(folder, s):
            results[(s["method"], s["seed"])] = read_run(folder)
            progress(f"skip {s['method']} seed {s['seed']}: {folder} holds this run")
        else:
            todo.append(s)
    wall0 = time.perf_counter()
    done = len(results)

    def finished(spec, result, wall):
        nonlocal done
        done += 1
        write_run(result, folder_of(spec), title=f"{spec['method']}, {spec['scenario']}, seed "
                  f"{spec['seed']}", run=spec)
        results[(spec["method"], spec["seed"])] = result
        m = result.metrics
        progress(f"[{done}/{len(specs)}] {spec['method']} seed {spec['seed']}: "
                 f"ISE {m['ISE']:.4g}, moves {m['moves_a_c']}/{m['moves_a_f']}, "
                 f"travel {m['travel_a_c']:.3g}/{m['travel_a_f']:.3g} %, "
                 f"reversals {m['reversals_a_c']}/{m['reversals_a_f']}, "
                 f"NMPC {m['cpu_nmpc_mean_s']:.3f} s/step, failures {m['solver_failures']}, "
                 f"run {wall:.0f} s (elapsed {time.perf_counter() - wall0:.0f} s)")

    def started(n, where):
        if todo:
            progress(f"{name}: {len(todo)} runs " + (f"on {n} workers ({where})" if n
                                                     else "in this process"))

    n_workers, where = run_tasks(run_one, todo, lambda res: finished(*res), workers, scheduler,
                                 started)
    return results, {"runs": len(specs), "ran": len(todo),
                     "wall_s": time.perf_counter() - wall0, "workers": n_workers,
                     "where": where}


def table_frame(table: str, results: dict) -> pd.DataFrame:
    """Rows ROWS; per method the mean, its standard deviation (ddof 1) and the paper's value."""
    spec = TABLES[table]
    paper = PAPER[table]
    rows = {**ROWS, **spec.rows}
    common = common_window(results) if "ISE_common" in spec.rows else None
    gaps = gap_shares(paired_ise(results))
    if gaps:
        rows.update(GAP_ROW)
    cols = {}
    for m in ran_methods(spec, results):
        j = spec.methods.index(m)
        runs = [r for (meth, _), r in sorted(results.items()) if meth == m]
        vals = {k: np.array([row_value(r, k, common) for r in runs], dtype=float)
                for k in rows if k not in GAP_ROW}
        if gaps:
            vals["ISE_gap_won_pct"] = np.array(
                [gaps.get((m, s), np.nan) for (meth, s) in sorted(results) if meth == m])
        cols[m] = {k: float(np.nanmean(v)) if np.isfinite(v).any() else np.nan
                   for k, v in vals.items()}
        cols[f"{m}_std"] = {k: float(np.nanstd(v, ddof=1)) if np.isfinite(v).sum() > 1 else np.nan
                            for k, v in vals.items()}
        cols[f"{m}_paper"] = {k: (np.nan if k not in paper or paper[k][j] is None
                                  else float(paper[k][j])) for k in rows}
        if gaps and "ISE" in paper:
            ise_p = dict(zip(spec.methods, paper["ISE"]))
            cols[f"{m}_paper"]["ISE_gap_won_pct"] = round(gap_share(
                ise_p[m], ise_p["perfect"], ise_p["nocomp"]), 1)
    df = pd.DataFrame(cols)
    df.index.name = "metric"
    return df


def gap_share(ise: float, ise_perfect: float, ise_nocomp: float) -> float:
    """Share of the ISE gap between nocomp and perfect that a run wins back, %.

    100 (ISE_nocomp - ISE) / (ISE_nocomp - ISE_perfect): 0 for nocomp, 100
    for perfect, >= :data:`GAP_BAR_PCT` meets the bar ISE <= perfect + 0.5
    (nocomp - perfect).  NaN when the gap is not positive.
    """
    gap = ise_nocomp - ise_perfect
    return 100.0 * (ise_nocomp - ise) / gap if gap > 0 else np.nan


def paired_ise(results: dict) -> dict:
    """(method, seed) -> the ISE the gap shares compare: over the common window
    if the runs' lengths differ; empty unless every seed has perfect and nocomp."""
    seeds = {s for _, s in results}
    if not all(("perfect", s) in results and ("nocomp", s) in results for s in seeds):
        return {}
    lengths = {float(r.timeseries["time_s"].iloc[-1]) for r in results.values()}
    common = common_window(results) if len(lengths) > 1 else None
    key = "ISE" if common is None else "ISE_common"
    return {ms: row_value(r, key, common) for ms, r in results.items()}


def gap_shares(ise: dict) -> dict:
    """(method, seed) -> :func:`gap_share` of its ISE (:func:`paired_ise`)
    against the same seed's perfect and nocomp runs."""
    # rounded so that perfect's 100 % has no round-off spread
    return {(m, s): round(gap_share(ise[(m, s)], ise[("perfect", s)], ise[("nocomp", s)]), 9)
            for (m, s) in ise}


def common_window(results: dict) -> float:
    """The shortest simulated time of the runs, s (the window of ``ISE_common``)."""
    return min(float(r.timeseries["time_s"].iloc[-1]) + 5.0 for r in results.values())


def row_value(result, key: str, common: float | None = None) -> float:
    """One table cell of a run: a metric, or a mip-study row (NaN where it has none).

    ``duration_s`` is the simulated time; ``ISE_common`` the ISE over the
    first ``common`` s; the MIP rows come from metrics.json's ``mip`` counts.
    """
    from mdfpyomo.loop.metrics import WEAR_KEYS, flap_wear, ise

    ts, m = result.timeseries, result.metrics
    mip = m.get("mip") if isinstance(m.get("mip"), dict) else None
    if key == "duration_s":
        return float(ts["time_s"].iloc[-1]) + 5.0
    if key == "ISE_common":
        part = ts[ts["time_s"] < common - 1e-9]
        return ise((part["X_f_true"] - part["X_fR"]).to_numpy())
    if key in ("time_limit_hits", "gap_max", "steps_worse_than_smooth", "proven"):
        return np.nan if mip is None or mip.get(key) is None else float(mip[key])
    if key == "fallbacks":
        return np.nan if mip is None else float(sum(v for f, v in mip["fallbacks"].items()
                                                    if f != "none"))
    if key == "solver_source":
        return np.nan if "mip_source" not in ts else float((ts["mip_source"] == "solver").sum())
    if key in WEAR_KEYS and key not in m:  # a result made without them (hand-made)
        return float(flap_wear(ts)[key])
    v = m.get(key)
    return np.nan if v is None else float(v)


def ran_methods(spec: TableSpec, results: dict) -> list[str]:
    """The table's methods that have results, in the table's order."""
    return [m for m in spec.methods if any(meth == m for meth, _ in results)]


def _cell(v: float, sd: float, paper: float) -> str:
    if np.isnan(v):
        s = "-"
    else:
        s = f"{v:.4g}" + ("" if np.isnan(sd) else f" ± {sd:.2g}")
    return s + ("" if np.isnan(paper) else f" ({paper:g})")


def write_tables(table: str, results: dict, summary: dict, out: Path) -> None:
    """table.csv, table.md, figure.png and study.json of a finished table."""
    spec = TABLES[table]
    df = table_frame(table, results)
    methods = ran_methods(spec, results)
    with replacing(out / "table.csv") as tmp:
        df.to_csv(tmp, float_format="%.6g")
    head = "| metric | " + " | ".join(methods) + " |"
    lines = [f"# {spec.title}", "",
             f"Ours (mean ± standard deviation over {summary['seeds']} seed(s))"
             + (", the paper's value in brackets" if PAPER[table] else " (the paper has no "
                "such table)")
             + ". Metrics as in docs/design.md section 2; X_f in %, t in s.", "",
             head, "|" + "---|" * (len(methods) + 1)]
    rows = {**ROWS, **spec.rows, **{k: v for k, v in GAP_ROW.items() if k in df.index}}
    if "ISE_common" in rows:
        rows["ISE_common"] = f"ISE over the first {common_window(results):g} s"
    for k, label in rows.items():
        cells = [_cell(df.loc[k, m], df.loc[k, f"{m}_std"], df.loc[k, f"{m}_paper"])
                 for m in methods]
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    if "ISE_gap_won_pct" in df.index and summary["seeds"] > 1:
        ise = paired_ise(results)
        lines += ["", gap_summary(ise, methods)]
        plot_gaps(gap_shares(ise), methods, out / "gap.png")
    dur = summary["duration_s"]
    capped = {m: v["duration"] for m, v in spec.variants.items() if "duration" in v
              and m in methods}
    lines += ["", f"{summary['runs']} runs of {'1800 (the scenario)' if dur is None else f'{dur:g}'}"
              f" s each" + ("".join(f", {m} at most {d:g} s" for m, d in capped.items()))
              + f" ({summary['ran']} run now), wall time {summary['wall_s']:.0f} s on "
              f"{summary['workers'] or 1} worker(s): {summary['where']}. " + runs_wall(results),
              ""]
    write_text(out / "table.md", "\n".join(lines))
    plot_methods(results, spec, out / "figure.png")
    write_text(out / "study.json", json.dumps(summary, indent=1) + "\n")


def runs_wall(results: dict) -> str:
    """One sentence: the sum of the runs' own wall times (metrics ``run_wall_s``), s."""
    walls = [r.metrics.get("run_wall_s") for r in results.values()]
    known = [float(w) for w in walls if w is not None and np.isfinite(w)]
    text = f"The runs' own wall times sum to {sum(known):.0f} s"
    if len(known) < len(walls):
        text += f" ({len(walls) - len(known)} run(s) written before runs recorded theirs)"
    return text + "."


def gap_summary(ise: dict, methods: list[str]) -> str:
    """One line: per method the share of the gap on the mean ISEs and how
    many seeds meet the bar (>= :data:`GAP_BAR_PCT` %); ``ise`` from :func:`paired_ise`."""
    gaps = gap_shares(ise)
    parts = []
    for m in methods:
        if m in ("perfect", "nocomp"):
            continue
        seeds = sorted(s for meth, s in ise if meth == m)
        mean = {c: np.mean([ise[(c, s)] for s in seeds]) for c in (m, "perfect", "nocomp")}
        share = gap_share(mean[m], mean["perfect"], mean["nocomp"])
        met = sum(gaps[(m, s)] >= GAP_BAR_PCT for s in seeds)
        parts.append(f"{m} {share:.0f} % ({met} of {len(seeds)} seeds at >= {GAP_BAR_PCT:g} %)")
    return ("Share of the ISE gap (nocomp - perfect) won back, on the mean ISEs: "
            + "; ".join(parts) + ".")


def plot_gaps(gaps: dict, methods: list[str], path: Path) -> None:
    """Each seed's share of the ISE gap won back (:func:`gap_shares`), per
    compensation method, with the 50 % bar."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from mdfpyomo.atomic import save_figure

    shown = [m for m in methods if m not in ("perfect", "nocomp")]
    fig, ax = plt.subplots(figsize=(6, 3.5))
    for j, m in enumerate(shown):
        seeds = sorted(s for meth, s in gaps if meth == m)
        v = np.array([gaps[(m, s)] for s in seeds])
        ax.plot(np.full(len(v), j) + np.linspace(-0.15, 0.15, len(v)), v, "o", ms=5,
                color=f"C{j}", alpha=0.8)
        ax.plot([j - 0.25, j + 0.25], [np.nanmean(v)] * 2, color="k", lw=1.5)
        if 0 in seeds:  # the paper's test
            ax.plot(j - 0.15, gaps[(m, 0)], "s", mfc="none", mec="k", ms=9)
    ax.axhline(GAP_BAR_PCT, color="r", lw=1, ls="--", label=f"bar ({GAP_BAR_PCT:g} %)")
    ax.axhline(100.0, color="0.5", lw=0.8, label="perfect")
    ax.axhline(0.0, color="0.5", lw=0.8, ls=":", label="nocomp")
    ax.set_xticks(range(len(shown)), shown)
    ax.set_ylabel("ISE gap won back [%]")
    ax.set_title("each seed (dots), mean (bar), seed 0 (square)", fontsize=9)
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    save_figure(fig, path, dpi=100)
    plt.close(fig)


def plot_methods(results: dict, spec: TableSpec, path: Path) -> None:
    """Fig. 6 / 7: X_f of every method on one time axis, T_in and the flaps below (first seed)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from mdfpyomo.atomic import save_figure

    seed = min(s for _, s in results)
    fig, axes = plt.subplots(3, 1, figsize=(9, 8), sharex=True,
                             gridspec_kw={"height_ratios": [2, 1, 1]})
    first = True
    for j, m in enumerate(spec.methods):
        r = results.get((m, seed))
        if r is None:
            continue
        ts, color = r.timeseries, f"C{j}"
        if first:
            axes[0].step(ts["time_s"], ts["X_fR"], where="post", color="k", lw=1.0, label="X_fR")
            first = False
        axes[0].plot(ts["time_s"], ts["X_f_true"], color=color, lw=1.1, label=m)
        axes[1].plot(ts["time_s"], ts["T_in"], color=color, lw=0.9)
        axes[2].step(ts["time_s"], ts["a_c_pos"], where="post", color=color, lw=0.9)
        axes[2].step(ts["time_s"], ts["a_f_pos"], where="post", color=color, lw=0.9, ls="--")
    axes[0].set_ylabel("X_f [%]")
    axes[1].set_ylabel("T_in [°C]")
    axes[2].set_ylabel("a_c (solid), a_f (dashed) [%]")
    axes[2].set_xlabel("t [s]")
    axes[0].legend(fontsize=8, ncol=3)
    axes[0].set_title(f"{spec.title} (seed {seed})", fontsize=10)
    for a in axes:
        a.grid(alpha=0.3)
    fig.tight_layout()
    save_figure(fig, path, dpi=100)
    plt.close(fig)
