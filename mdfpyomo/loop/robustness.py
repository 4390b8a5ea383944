"""``mdfpyomo study robustness``: the step test over controller models that a fit cannot exclude.

A fit gives tau, K_f, gamma1 and K_T with intervals, and across logs of the
same plant they spread further (docs/estimation.md).  The loop's results
mean something only if it holds over that spread.  Around a controller
parameter file P (default data/parameters/fitted_pde.toml) the family
(:data:`VARIANTS`) is:

- ``fitted``: P itself;
- one parameter at a time: tau x 0.5, 0.75, 1.5, 2; K_f, K_T -5 % and
  +5 %; gamma1 -10 % and +10 %;
- jointly: ``joint-slow`` (tau x 2, K_f -5 %, gamma1 +10 %, K_T +5 %) and
  ``joint-fast`` (tau x 0.5, K_f +5 %, gamma1 -10 %, K_T -5 %);
- ``nominal``: data/parameters/nominal.toml (the hand-picked set);

each run with every chosen method on the step test (seed 0), as
independent tasks on the studies' dask runner
(:func:`mdfpyomo.loop.tables.execute_runs`: a LocalCluster by default, a
scheduler's address, or this process; a rerun skips finished runs).

Each run is judged on the windows after the set-point step (the scenario's
events split the test into windows; :func:`mdfpyomo.loop.metrics.window_robustness`):

- ``offset``: max |e| over the last 30 s of each window, points;
- ``ringing``: peak-to-peak of e over the last 120 s of each window, points;
- the ISE of the whole run and its ratio to the same method's ``fitted`` run.

``table.csv`` has one row per run (with each window's offset and ringing),
``table.md`` a table per method, and ``figure.png`` the ISE against each
parameter's relative error, one line per method.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pandas as pd

from mdfpyomo.atomic import replacing, save_figure, write_text
from mdfpyomo.loop.metrics import WEAR_KEYS, window_robustness

#: Variant name -> relative factors of the parameters (or the nominal file).
VARIANTS = {
    "fitted": {},
    "tau x0.5": {"tau": 0.5},
    "tau x0.75": {"tau": 0.75},
    "tau x1.5": {"tau": 1.5},
    "tau x2": {"tau": 2.0},
    "K_f -5%": {"K_f": 0.95},
    "K_f +5%": {"K_f": 1.05},
    "gamma1 -10%": {"gamma1": 0.9},
    "gamma1 +10%": {"gamma1": 1.1},
    "K_T -5%": {"K_T": 0.95},
    "K_T +5%": {"K_T": 1.05},
    "joint-slow": {"tau": 2.0, "K_f": 0.95, "gamma1": 1.1, "K_T": 1.05},
    "joint-fast": {"tau": 0.5, "K_f": 1.05, "gamma1": 0.9, "K_T": 0.95},
    "nominal": None,
}
#: Methods run by default (``--methods`` chooses others).
DEFAULT_METHODS = ("perfect", "nocomp", "mpc-windup")
#: The bars of a robust loop: offset and ringing after the set-point step, points;
#: the ISE against the fitted model's.
BARS = {"offset": 0.1, "ringing": 0.5, "ISE_ratio": 1.25}
#: Windows that count: those that start at or after the set-point step, s.
FROM_S = 300.0


def slug(variant: str) -> str:
    """A folder name for a variant: ``tau x0.5`` -> ``tau_x0.5``."""
    return variant.replace(" ", "_").replace("%", "pct").replace("+", "p").replace("-", "m")


def robustness_specs(params: str | Path, compensation, methods=DEFAULT_METHODS,
                     duration: float | None = None, variants=tuple(VARIANTS)) -> list[dict]:
    """One spec per method and variant (:func:`mdfpyomo.loop.tables.run_one`'s form).

    The overrides are absolute values, computed here from ``params``, so that
    a run's folder states the model it ran with.
    """
    comp = dataclasses.asdict(compensation)
    specs = []
    for v in variants:
        model = variant_model(params, v)
        for m in methods:
            specs.append({"method": f"{m}@{v}", "loop_method": m, "variant": v,
                          "scenario": "steps", "seed": 0, "duration": duration,
                          "compensation": comp, **model})
    return specs


def variant_model(params: str | Path, variant: str) -> dict:
    """The controller model of one variant as spec keys: ``params`` (a TOML path) and,
    but for ``nominal``, ``overrides`` (absolute values: the factors times ``params``' own)."""
    from mdfpyomo.parameters import load_parameters, nominal_path

    factors = VARIANTS[variant]
    if factors is None:
        return {"params": str(nominal_path())}
    base = load_parameters(params)
    return {"params": str(params), "overrides": {k: base.get(k) * f for k, f in factors.items()}}


def run_robustness(out: str | Path, params: str | Path, compensation,
                   methods=DEFAULT_METHODS, duration: float | None = None,
                   workers: int | None = None, scheduler: str | None = None,
                   variants=tuple(VARIANTS), progress=print,
                   controller: dict | None = None) -> dict:
    """Run the family, write table.csv, table.md, figure.png, study.json; returns the summary.

    Parameters are those of :func:`mdfpyomo.loop.tables.run_table`; ``methods``
    any rows of the method table, ``variants`` a subset of :data:`VARIANTS`,
    ``controller`` overrides of every run's f_s (``{"f_s": %}``).
    """
    from mdfpyomo.loop.tables import execute_runs

    out = Path(out)
    specs = robustness_specs(params, compensation, methods, duration, variants)
    for s in specs:
        s.update(controller or {})
    results, summary = execute_runs(
        "robustness", specs,
        lambda s: out / s["loop_method"] / slug(s["variant"]), workers, scheduler, progress)
    summary.update({"table": "robustness", "params": str(params), "duration_s": duration})
    df = robustness_frame(specs, results)
    write_robustness(df, summary, out)
    return summary


def robustness_frame(specs: list[dict], results: dict) -> pd.DataFrame:
    """One row per run: method, variant, its parameters' relative errors and the measures."""
    from mdfpyomo.loop.tables import row_value

    rows = []
    for s in specs:
        r = results[(s["method"], s["seed"])]
        w = window_robustness(r.timeseries, r.events)
        after = w[w["window_start_s"] >= FROM_S]
        factors = VARIANTS[s["variant"]] or {}
        rows.append({
            "method": s["loop_method"], "variant": s["variant"],
            **{f"{k}_factor": factors.get(k, 1.0) for k in ("tau", "K_f", "gamma1", "K_T")},
            "ISE": r.metrics["ISE"],
            "ISE_after_600s": float(w.loc[w["window_start_s"] >= 600.0, "ISE"].sum()),
            "max_offset": float(after["offset"].max()) if len(after) else np.nan,
            "max_ringing": float(after["ringing"].max()) if len(after) else np.nan,
            "offsets": " ".join(f"{x:.3f}" for x in after["offset"]),
            "ringing": " ".join(f"{x:.3f}" for x in after["ringing"]),
            "cpu_nmpc_mean_s": r.metrics["cpu_nmpc_mean_s"],
            "deadline_misses": r.metrics["deadline_misses"],
            "solver_failures": r.metrics["solver_failures"],
            "moves_a_c": r.metrics["moves_a_c"], "moves_a_f": r.metrics["moves_a_f"],
            **{k: row_value(r, k) for k in WEAR_KEYS},
        })
    df = pd.DataFrame(rows)
    fitted = df[df["variant"] == "fitted"].set_index("method")["ISE"]
    df["ISE_ratio"] = [row.ISE / fitted[row.method] if row.method in fitted else np.nan
                       for row in df.itertuples()]
    df["robust"] = ((df["max_offset"] < BARS["offset"]) & (df["max_ringing"] < BARS["ringing"])
                    & (df["ISE_ratio"] <= BARS["ISE_ratio"]))
    return df


def write_robustness(df: pd.DataFrame, summary: dict, out: Path) -> None:
    """table.csv, table.md, figure.png and study.json of a robustness study."""
    with replacing(out / "table.csv") as tmp:
        df.to_csv(tmp, index=False, float_format="%.6g")
    lines = ["# Robustness: the step test over controller models around "
             f"{Path(summary['params']).name}", "",
             "Windows after the set-point step: offset = max |e| over the last 30 s of each "
             f"window (bar {BARS['offset']:g} points), ringing = peak-to-peak of e over its last "
             f"120 s (bar {BARS['ringing']:g}); ISE ratio against the method's fitted run (bar "
             f"{BARS['ISE_ratio']:g}). X_f in %, t in s.", ""]
    for m, g in df.groupby("method", sort=False):
        lines += [f"## {m}", "", "| variant | ISE | ratio | ISE t>=600 | max offset | "
                  "max ringing | robust | NMPC [s] | moves a_c/a_f | travel a_c/a_f [%] | "
                  "reversals a_c/a_f |", "|---|---|---|---|---|---|---|---|---|---|---|"]
        for row in g.itertuples():
            lines.append(f"| {row.variant} | {row.ISE:.1f} | {row.ISE_ratio:.2f} | "
                         f"{row.ISE_after_600s:.1f} | {row.max_offset:.3f} | "
                         f"{row.max_ringing:.3f} | {'yes' if row.robust else 'no'} | "
                         f"{row.cpu_nmpc_mean_s:.3f} | {row.moves_a_c:g}/{row.moves_a_f:g} | "
                         f"{row.travel_a_c:.3g}/{row.travel_a_f:.3g} | "
                         f"{row.reversals_a_c:g}/{row.reversals_a_f:g} |")
        lines += ["", f"{int(g['robust'].sum())} of {len(g)} models meet all three bars.", ""]
    dur = summary["duration_s"]
    lines += [f"{summary['runs']} runs of {'1800' if dur is None else f'{dur:g}'} s "
              f"({summary['ran']} run now), wall time {summary['wall_s']:.0f} s on "
              f"{summary['workers'] or 1} worker(s): {summary['where']}.", ""]
    write_text(out / "table.md", "\n".join(lines))
    plot_robustness(df, out / "figure.png")
    write_text(out / "study.json", json.dumps(summary, indent=1) + "\n")


def plot_robustness(df: pd.DataFrame, path: Path) -> None:
    """ISE against each parameter's relative error (one at a time), one line per method."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = ("tau", "K_f", "gamma1", "K_T")
    fig, axes = plt.subplots(1, len(names), figsize=(12, 3.4), sharey=True)
    for ax, name in zip(axes, names):
        others = [n for n in names if n != name]
        one = df[(df[[f"{n}_factor" for n in others]] == 1.0).all(axis=1)
                 & (df["variant"] != "nominal")]
        for m, g in one.groupby("method", sort=False):
            g = g.sort_values(f"{name}_factor")
            ax.plot(100.0 * (g[f"{name}_factor"] - 1.0), g["ISE"], "o-", label=m)
        ax.set_xlabel(f"{name} error [%]")
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("ISE [%²·s]")
    axes[0].legend(fontsize=8)
    fig.tight_layout()
    save_figure(fig, path)
    plt.close(fig)
