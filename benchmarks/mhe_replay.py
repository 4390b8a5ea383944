"""Replay saved closed-loop runs through an MHE variant and print X0_hat - X0 at each window's end.

A run's ``timeseries.csv`` holds what its MHE read; replaying it through
another estimator or another controller model costs one MHE per sample
(about 10-25 s of CPU per 1800 s run, against ~30-50 s for the closed loop)
and, with the run's own settings, reproduces its estimates to the digit.
The closed loop is not re-run: the flaps stay those the run's controller
moved, so a replay answers "what would this estimator read on the same
data", not "what would the loop do".

For each run: X0_hat - X0_true at the last sample of each window (the
scenario's events split the run, as ``mdfpyomo.estimation.estimate_checks``
does), the range of tau_hat and gamma1_hat, and the CPU time.

Run::

    .venv/bin/python benchmarks/mhe_replay.py RUN_DIR... [--params FILE.toml] [--fit-report FIT.json]
        [--set FIELD=VALUE ...]

``--params`` is the controller's parameter file to replay with (default:
the shipped fitted_pde.toml); ``--set`` overrides a float field of
``MHEConfig`` (e.g. ``sigma_dX0=0.5``).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
from pathlib import Path

import numpy as np
import pandas as pd

from mdfpyomo.estimation.estimate_checks import X0_TOLERANCE, window_ends
from mdfpyomo.estimation.identifiability import replay
from mdfpyomo.estimation.mhe import MHEConfig
from mdfpyomo.parameters import DEFAULT_CONTROLLER_PARAMS, load_parameters


def config_field(text: str) -> tuple[str, float]:
    """``FIELD=VALUE`` of ``--set``: a float field of MHEConfig."""
    name, _, value = text.partition("=")
    floats = {f.name for f in dataclasses.fields(MHEConfig) if f.type in ("float", float)}
    if name not in floats:
        raise SystemExit(f"--set {text!r}: not a float field of MHEConfig ({', '.join(sorted(floats))})")
    return name, float(value)


def replay_run(folder: Path, params, cfg: MHEConfig) -> dict:
    """X0 errors at the window ends of one run replayed through ``cfg``."""
    ts = pd.read_csv(folder / "timeseries.csv")
    events = json.loads((folder / "metrics.json").read_text()).get("events_s", [])
    cpu = time.process_time()
    rows = [{"time_s": t, **{n: r.estimates.get(n, np.nan) for n in ("X0", "tau", "gamma1")}}
            for t, _, r in replay(ts, params, cfg)]
    cpu = time.process_time() - cpu
    est = pd.DataFrame(rows).set_index("time_s")
    truth = ts.set_index("time_s")["X0_true"]
    ends = window_ends(ts["time_s"].to_numpy(float), events)
    errors = [float(est.loc[t, "X0"] - truth.loc[t]) for t in ends]
    return {"run": str(folder), "x0_errors": errors,
            "x0_ok": all(abs(e) <= X0_TOLERANCE for e in errors),
            "tau": (float(est.tau.min()), float(est.tau.max())),
            "gamma1": (float(est.gamma1.min()), float(est.gamma1.max())), "cpu_s": cpu}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", nargs="+", help="run folders (timeseries.csv, metrics.json)")
    ap.add_argument("--params", default=str(DEFAULT_CONTROLLER_PARAMS),
                    help="the controller's parameter file to replay with")
    ap.add_argument("--fit-report", help="the MHE's fit report (default: MHEConfig's)")
    ap.add_argument("--set", action="append", default=[], metavar="FIELD=VALUE",
                    help="override a float field of MHEConfig (repeatable)")
    args = ap.parse_args(argv)
    fields = dict(config_field(s) for s in args.set)
    if args.fit_report:
        fields["fit_report"] = args.fit_report
    cfg = dataclasses.replace(MHEConfig(), **fields)
    params = load_parameters(args.params)
    print(f"| run | X0_hat - X0 at the window ends | all within {X0_TOLERANCE:g} | tau_hat s "
          "| gamma1_hat | CPU s |")
    print("|---|---|---|---|---|---|")
    for folder in map(Path, args.runs):
        r = replay_run(folder, params, cfg)
        print(f"| {r['run']} | {' '.join(f'{e:+.2f}' for e in r['x0_errors'])} | {r['x0_ok']} "
              f"| {r['tau'][0]:.1f}..{r['tau'][1]:.1f} | {r['gamma1'][0]:.4f}..{r['gamma1'][1]:.4f} "
              f"| {r['cpu_s']:.1f} |", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
