"""The estimator's readability checks on saved closed-loop runs (issue 33).

A run folder (``mdfpyomo loop --out DIR``, or one run of a ``study``)
holds ``timeseries.csv`` with the MHE's estimates of every sample
(``X0_hat``, ``gamma1_hat``, ``K_f_hat``, ``K_T_hat``, ``tau_hat``) and the
plant's true ``X0_true``, and ``metrics.json`` with the scenario's event
times (``events_s``) and the run's spec (``run``: parameter file,
overrides, estimator).  Three checks per run:

1. ``tau``: tau_hat stays within [0.5, 2] x the fitted tau (the fit
   report's estimate) at every sample, to a relative 1e-6 (an estimate on
   the MHE's ratio bound, which is that range, may end 1e-8 outside it);
2. ``bounds``: no estimated parameter sits at one of its MHE bounds for
   more than 10 samples (in total).  The bounds are recomputed as the MHE
   made them (:func:`mdfpyomo.estimation.priors.parameter_priors` with the
   run's controller parameters and the estimator's configuration; without
   a fit report, the dryer block's own bounds, e.g. tau >= 1 s); "at" a
   bound is within 1e-4 of the bounds' span;
3. ``X0``: |X0_hat - X0_true| <= 1 point at the last sample of each window
   (the events split the run into windows: 0..first event, ..., last
   event..end).

Usage::

    python -m mdfpyomo.estimation.estimate_checks RUN_OR_STUDY_DIR... [--csv OUT.csv]

Every folder below the arguments that holds a metrics.json is a run; one
line per run, then how many pass; the exit code is 1 if any run fails.
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from mdfpyomo.estimation.priors import Bounds, parameter_priors, read_fit_priors

#: tau_hat must stay within these multiples of the fitted tau.
TAU_RANGE = (0.5, 2.0)
#: Relative slack of the tau range (Ipopt's relaxed bounds end within ~1e-8 of it).
RANGE_TOL = 1e-6
#: Samples an estimate may sit at a bound.
MAX_AT_BOUND = 10
#: |X0_hat - X0_true| at each window's end, points.
X0_TOLERANCE = 1.0
#: Estimate columns of the time series.
ESTIMATE_COLUMNS = {"gamma1": "gamma1_hat", "K_f": "K_f_hat", "K_T": "K_T_hat",
                    "tau": "tau_hat"}
#: The dryer block's own bounds of the parameters (mdfpyomo.model.dryer).
MODEL_BOUNDS = {"K_f": Bounds(1.0, 500.0), "K_T": Bounds(0.01, 100.0),
                "gamma1": Bounds(0.0, 2.0), "tau": Bounds(1.0, 1000.0)}


@dataclass(frozen=True)
class RunCheck:
    """The three checks of one run (see the module docstring)."""

    run: str
    tau_min: float
    tau_max: float
    tau_ok: bool
    at_bound: dict        # parameter -> samples at a bound
    bounds_ok: bool
    x0_errors: tuple      # X0_hat - X0_true at each window's end, points
    x0_ok: bool

    @property
    def ok(self) -> bool:
        """All three checks pass."""
        return self.tau_ok and self.bounds_ok and self.x0_ok

    def row(self) -> dict:
        """A flat row for a table."""
        return {"run": self.run, "tau_min": self.tau_min, "tau_max": self.tau_max,
                "tau_ok": self.tau_ok,
                **{f"at_bound_{n}": k for n, k in self.at_bound.items()},
                "bounds_ok": self.bounds_ok,
                "x0_worst_end_error": max(self.x0_errors, key=abs) if self.x0_errors else 0.0,
                "x0_end_errors": " ".join(f"{e:+.2f}" for e in self.x0_errors),
                "x0_ok": self.x0_ok, "ok": self.ok}


def _mhe_config(spec: dict):
    """The MHEConfig a run used: its spec's named estimator, else the default."""
    from mdfpyomo.estimation.mhe import MHEConfig

    return MHEConfig.named(spec["estimator"]) if "estimator" in spec else MHEConfig()


def run_bounds(spec: dict, cfg=None) -> dict:
    """The MHE's parameter bounds of a run, from its spec (metrics.json's ``run``).

    Parameters
    ----------
    spec : the run's spec: ``params`` (path; default the shipped fit),
        ``overrides`` and ``estimator`` (optional).
    cfg : the :class:`~mdfpyomo.estimation.mhe.MHEConfig` the run used
        (default: the spec's named estimator, else the default).
    """
    from mdfpyomo.parameters import DEFAULT_CONTROLLER_PARAMS, load_parameters, with_overrides

    cfg = cfg or _mhe_config(spec)
    params = load_parameters(spec.get("params") or DEFAULT_CONTROLLER_PARAMS)
    over = {**spec.get("overrides", {}), **({"f_s": spec["f_s"]} if "f_s" in spec else {})}
    if over:
        params = with_overrides(params, over)
    theta = tuple(n for n, _ in cfg.sigma_theta)
    _, bounds = parameter_priors(params, theta, cfg.fit_report, cfg.prior_scale,
                                 cfg.bound_std, cfg.bound_ratio)
    return {n: bounds.get(n, MODEL_BOUNDS[n]) for n in theta}


def window_ends(times: np.ndarray, events) -> list[float]:
    """The last sample time of each window that the events split ``times`` into, s."""
    cuts = [e for e in sorted(events) if times[0] < e <= times[-1]]
    ends = [float(times[times < e].max()) for e in cuts]
    return ends + [float(times[-1])]


def check_timeseries(ts: pd.DataFrame, events, bounds: dict, tau_fit: float,
                     name: str = "") -> RunCheck:
    """The three checks on one run's time series.

    Parameters
    ----------
    ts : the run's timeseries.csv.
    events : the scenario's event times, s.
    bounds : parameter -> :class:`Bounds` of the MHE (:func:`run_bounds`).
    tau_fit : the fitted cyclone lag, s.
    name : the run's label.
    """
    tau = ts["tau_hat"].to_numpy(float)
    # Ipopt may end a bound's width (bound_relax_factor 1e-8) outside it
    lo, hi = TAU_RANGE[0] * tau_fit * (1 - RANGE_TOL), TAU_RANGE[1] * tau_fit * (1 + RANGE_TOL)
    tau_ok = bool(np.all((tau >= lo) & (tau <= hi)))
    at = {}
    for n, b in bounds.items():
        col = ESTIMATE_COLUMNS.get(n)
        if col not in ts:
            continue
        v = ts[col].to_numpy(float)
        tol = 1e-4 * (b.upper - b.lower)
        at[n] = int(np.sum((v <= b.lower + tol) | (v >= b.upper - tol)))
    times = ts["time_s"].to_numpy(float)
    by_t = ts.set_index("time_s")
    errors = tuple(float(by_t.loc[t, "X0_hat"] - by_t.loc[t, "X0_true"])
                   for t in window_ends(times, events))
    return RunCheck(run=name, tau_min=float(tau.min()), tau_max=float(tau.max()), tau_ok=tau_ok,
                    at_bound=at, bounds_ok=all(k <= MAX_AT_BOUND for k in at.values()),
                    x0_errors=errors, x0_ok=all(abs(e) <= X0_TOLERANCE for e in errors))


def check_run(folder: str | Path, tau_fit: float | None = None, cfg=None) -> RunCheck:
    """The three checks on a run folder (timeseries.csv and metrics.json).

    ``tau_fit`` defaults to the tau of the estimator's fit report.
    """
    from mdfpyomo.estimation.mhe import MHEConfig

    folder = Path(folder)
    doc = json.loads((folder / "metrics.json").read_text())
    spec = doc.get("run") or {}
    cfg = cfg or _mhe_config(spec)
    if tau_fit is None:
        tau_fit = read_fit_priors(cfg.fit_report or MHEConfig().fit_report)["tau"].value
    ts = pd.read_csv(folder / "timeseries.csv")
    return check_timeseries(ts, doc.get("events_s", []), run_bounds(spec, cfg), tau_fit,
                            name=str(folder))


def run_folders(paths) -> list[Path]:
    """Every folder at or below ``paths`` that holds a complete run (metrics.json)."""
    out = []
    for p in map(Path, paths):
        out += sorted({f.parent for f in p.rglob("metrics.json")} if p.is_dir() else [])
    return out


def main(argv=None) -> int:
    """Command line: check every run below the given folders; exit 1 if any fails."""
    ap = argparse.ArgumentParser(prog="python -m mdfpyomo.estimation.estimate_checks",
                                 description=__doc__.split("\n\n")[0])
    ap.add_argument("dirs", nargs="+", help="run or study folders")
    ap.add_argument("--csv", help="write one row per run to this CSV file")
    args = ap.parse_args(argv)
    folders = run_folders(args.dirs)
    if not folders:
        print(f"no run (metrics.json) below {' '.join(args.dirs)}", file=sys.stderr)
        return 2
    checks = [check_run(f) for f in folders]
    df = pd.DataFrame([c.row() for c in checks])
    pd.set_option("display.width", 200)
    print(df.drop(columns=["x0_worst_end_error"]).to_string(index=False))
    print(f"{sum(c.ok for c in checks)} of {len(checks)} runs pass all three checks "
          f"(tau {sum(c.tau_ok for c in checks)}, bounds {sum(c.bounds_ok for c in checks)}, "
          f"X0 {sum(c.x0_ok for c in checks)})")
    if args.csv:
        df.to_csv(args.csv, index=False)
    return 0 if all(c.ok for c in checks) else 1


if __name__ == "__main__":
    raise SystemExit(main())
