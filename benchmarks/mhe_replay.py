"""Replay saved closed-loop runs through an MHE variant and print X0_hat - X0 at each window's end.

A run's ``timeseries.csv`` holds what its MHE read; replaying it through
another estimator or another controller model costs one MHE per sample
(about 10-25 s of CPU per 1800 s run, against ~30-50 s for the closed loop)
and, with the run's own settings, reproduces a step-test run's estimates
(X0_hat within 2e-8 over 1800 s of Table I's mpc-windup seed 0). On the noise
tests it does not quite: the replay starts the MHE at the first row's
disturbances, the loop at the plant's own start, and the difference stays in
the arrival cost (up to 0.11 point of X0_hat over Table II-paper's perfect
seed 0; its samples at tau's bound were the run's, 11).
The closed loop is not re-run: the flaps stay those the run's controller
moved, so a replay answers "what would this estimator read on the same
data", not "what would the loop do".

For each run, the judged estimator checks of
``mdfpyomo.estimation.estimate_checks`` on the replayed estimates: X0_hat - X0_true
at the last sample of each window (the scenario's events split the run), the
range of tau_hat and the samples at one of the replayed MHE's bounds; then the
range of gamma1_hat and the CPU time.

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

import pandas as pd

from mdfpyomo.estimation.estimate_checks import ESTIMATE_COLUMNS, X0_TOLERANCE, check_timeseries
from mdfpyomo.estimation.identifiability import replay
from mdfpyomo.estimation.mhe import MHEConfig
from mdfpyomo.estimation.priors import read_fit_priors
from mdfpyomo.parameters import DEFAULT_CONTROLLER_PARAMS, load_parameters


def config_field(text: str) -> tuple[str, float]:
    """``FIELD=VALUE`` of ``--set``: a float field of MHEConfig."""
    name, _, value = text.partition("=")
    floats = {f.name for f in dataclasses.fields(MHEConfig) if f.type in ("float", float)}
    if name not in floats:
        raise SystemExit(f"--set {text!r}: not a float field of MHEConfig ({', '.join(sorted(floats))})")
    return name, float(value)


def replay_run(folder: Path, params, cfg: MHEConfig) -> tuple:
    """The estimator checks of one run replayed through ``cfg``: (RunCheck, gamma1 range, CPU s).

    The replayed estimates go through the judged checks themselves
    (``estimate_checks.check_timeseries``), with the bounds of the replayed MHE and
    the tau of its fit report.
    """
    ts = pd.read_csv(folder / "timeseries.csv")
    events = json.loads((folder / "metrics.json").read_text()).get("events_s", [])
    cpu = time.process_time()
    rows = []
    for t, mhe, r in replay(ts, params, cfg):
        rows.append({"time_s": t, **{ESTIMATE_COLUMNS.get(n, f"{n}_hat"): v
                                     for n, v in r.estimates.items()}})
    cpu = time.process_time() - cpu
    est = pd.DataFrame(rows)
    est["X0_true"] = ts["X0_true"].to_numpy()
    tau_fit = (read_fit_priors(cfg.fit_report)["tau"].value if cfg.fit_report
               else params.dryer.tau)
    check = check_timeseries(est, events, mhe.bounds, tau_fit, name=str(folder))
    return check, (float(est.gamma1_hat.min()), float(est.gamma1_hat.max())), cpu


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
          "| samples at a bound | gamma1_hat | CPU s |")
    print("|---|---|---|---|---|---|---|")
    for folder in map(Path, args.runs):
        c, g, cpu = replay_run(folder, params, cfg)
        at = ", ".join(f"{n} {k}" for n, k in c.at_bound.items() if k) or "none"
        print(f"| {c.run} | {' '.join(f'{e:+.2f}' for e in c.x0_errors)} | {c.x0_ok} "
              f"| {c.tau_min:.1f}..{c.tau_max:.1f} | {at} | {g[0]:.4f}..{g[1]:.4f} "
              f"| {cpu:.1f} |", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
