"""Closed-loop study: MHE + NMPC against the PDE plant, perfect and sticky flaps.

The main job of ``make demo`` (short form: the set-point step at 300 s and
the T_hot step at 600 s, 900 s in all); ``--duration 1800`` runs the whole
step test of the paper's Table I, ``--scenario noise`` the noise test of
Table II.  For each method (``perfect``: perfect flaps; ``nocomp``: sticky
flaps, model (1) with f_s = 0.5 %, the controller unaware) it writes
``DIR/METHOD/{timeseries.csv, metrics.json, figure.png}``, then
``DIR/table.csv`` and ``DIR/comparison.png``, and prints the metrics table.

Every file appears whole or not at all; a method's folder is complete once
its ``metrics.json`` exists (written last), so a rerun into the same folder
skips those methods, says so, and reads their results back.  Ctrl-C or
SIGTERM stops with one line and exit code 130 / 143.
"""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

from mdfpyomo import interrupt

if __name__ == "__main__":
    interrupt.install_early("closed_loop")  # a signal while importing: one line, 130 / 143

import matplotlib  # noqa: E402

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import pandas as pd  # noqa: E402

from mdfpyomo.atomic import replacing, save_figure  # noqa: E402
from mdfpyomo.loop.metrics import flap_wear  # noqa: E402
from mdfpyomo.loop.outputs import METRIC_KEYS, read_run, run_complete, same_run, write_run  # noqa: E402,E501
from mdfpyomo.loop.runner import LoopConfig, run_loop  # noqa: E402
from mdfpyomo.parameters import DATA_DIR, load_parameters  # noqa: E402

METHODS = ("perfect", "nocomp")
#: The controller starts from the fit to a PDE-plant log (docs/estimation.md).
FITTED = DATA_DIR / "parameters" / "fitted_pde.toml"


def closed_loop_study(duration: float = 900.0, scenario: str = "steps", seed: int = 0,
                      params=None, methods=METHODS, out: Path | None = None) -> dict:
    """Run every method; returns ``{method: LoopResult}``.

    With ``out``, each run is written to ``out/METHOD`` as soon as it ends,
    and a method whose folder already holds a complete run is read back
    instead of run again.
    """
    params = params or load_parameters(FITTED)
    results = {}
    for m in methods:
        folder = None if out is None else Path(out) / m
        run = {"method": m, "scenario": scenario, "duration": duration, "seed": seed,
               "params": dataclasses.asdict(params)}
        if folder is not None and same_run(folder, run):
            print(f"skip {m}: {folder} already holds this run, complete (metrics.json); "
                  f"delete the folder to run it again", flush=True)
            results[m] = read_run(folder)
            continue
        if folder is not None and run_complete(folder):
            print(f"rerun {m}: {folder} holds a run with other settings", flush=True)
        results[m] = run_loop(LoopConfig(method=m, scenario=scenario, duration=duration,
                                         seed=seed), params)
        if folder is not None:
            write_run(results[m], folder, title=f"{m}, {scenario}", run=run)
    return results


def metrics_table(results: dict) -> pd.DataFrame:
    """One column per method, one row per metric, the flaps' wear beside the moves."""
    return pd.DataFrame({m: {**{k: r.metrics[k] for k in METRIC_KEYS}, **flap_wear(r.timeseries)}
                         for m, r in results.items()})


def plot_comparison(results: dict, path: Path) -> None:
    """X_f and T_in of every method on shared axes."""
    fig, axes = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    first = next(iter(results.values())).timeseries
    axes[0].step(first["time_s"], first["X_fR"], where="post", color="k", lw=1.0, label="X_fR")
    for m, r in results.items():
        ts = r.timeseries
        axes[0].plot(ts["time_s"], ts["X_f_true"], lw=1.2, label=m)
        axes[1].plot(ts["time_s"], ts["T_in"], lw=1.0, label=m)
    for lim in (160.0, 210.0):
        axes[1].axhline(lim, color="k", ls="--", lw=0.8)
    axes[0].set_ylabel("X_f [%]")
    axes[1].set_ylabel("T_in [°C]")
    axes[1].set_xlabel("t [s]")
    for a in axes:
        a.grid(alpha=0.3)
        a.legend(fontsize=8)
    fig.tight_layout()
    save_figure(fig, path, dpi=100)
    plt.close(fig)


def main(argv=None) -> int:
    """Command-line entry: run, print, save."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="results/closed_loop", help="output folder")
    ap.add_argument("--duration", type=float, default=900.0, help="simulated time, s")
    ap.add_argument("--scenario", choices=("steps", "noise"), default="steps")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--params", default=str(FITTED),
                    help="controller model parameters (default: the fit to a PDE log)")
    args = ap.parse_args(argv)
    out = Path(args.out)
    print(f"closed-loop study: {', '.join(METHODS)}; {args.scenario} scenario, "
          f"{args.duration:g} s each", flush=True)
    results = closed_loop_study(args.duration, args.scenario, args.seed,
                                params=load_parameters(args.params), out=out)
    table = metrics_table(results)
    with replacing(out / "table.csv") as tmp:
        table.to_csv(tmp)
    plot_comparison(results, out / "comparison.png")
    print("\nMetrics (docs/design.md §2; X_f in %, times in s)")
    print(table.to_string(float_format=lambda v: f"{v:10.4g}"))
    print(f"\nwrote {out}/table.csv, comparison.png and {', '.join(METHODS)}/"
          "{timeseries.csv, metrics.json, figure.png}")
    return 0


if __name__ == "__main__":
    raise SystemExit(interrupt.run(main, prog="closed_loop"))
