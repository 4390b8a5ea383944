"""Coverage of the fit's 95 % intervals on grey-box-model logs with parameter values drawn at random.

Each log is what ``mdfpyomo simulate --plant model --excitation prbs --noise
--seed S --set K_f=... --set K_T=... --set gamma1=... --set tau=...
[--disturbance-steps]`` writes (the same functions: ``make_inputs`` and
``simulate_model``); it is fitted with ``--params K_f K_T gamma1 tau`` and
``--intervals hac`` (the JSON's ``intervals.std_hessian`` holds the Hessian
standard errors of the same fit).  Printed: per log the truth, the estimate,
the two standard errors and whether the truth lies inside each 95 % interval;
then the coverage over all (log, parameter) pairs and the HAC/Hessian
standard-error ratios.

With ``--follow-warnings`` a fit that warns of an unmodelled X0 step is
repeated with ``--x0-breaks`` at the times it names, as the warning
suggests, until it stops warning (at most 4 breaks); X0 is then piecewise
and left out of the coverage.

Run: ``nice .venv/bin/python benchmarks/intervals.py [--logs 8] [--duration 3600]
[--disturbance-steps] [--follow-warnings] [--csv out.csv]``
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import pandas as pd

from mdfpyomo.estimation.covariance import Z95
from mdfpyomo.estimation.fit import FitConfig, fit_log
from mdfpyomo.excitation import make_inputs
from mdfpyomo.model.simulate import simulate_model
from mdfpyomo.parameters import load_parameters, with_overrides

RANGES = {"K_f": (45.0, 75.0), "K_T": (0.8, 1.2), "gamma1": (0.15, 0.25), "tau": (15.0, 45.0)}
PARAMS = ("K_f", "K_T", "gamma1", "tau")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--logs", type=int, default=8)
    ap.add_argument("--duration", type=float, default=3600.0)
    ap.add_argument("--first-seed", type=int, default=40)
    ap.add_argument("--disturbance-steps", action="store_true")
    ap.add_argument("--follow-warnings", action="store_true",
                    help="refit with --x0-breaks at each X0 step the fit warns about (at most 4)")
    ap.add_argument("--csv", default=None)
    args = ap.parse_args(argv)
    rng = np.random.default_rng(2026)
    rows = []
    for i in range(args.logs):
        seed = args.first_seed + i
        true = {k: float(rng.uniform(*RANGES[k])) for k in PARAMS}
        params = with_overrides(load_parameters(), true)
        inputs = make_inputs(params.operating, args.duration, "prbs", seed,
                             disturbance_steps=args.disturbance_steps)
        log = simulate_model(inputs, params, noise=True, seed=seed)
        x0_true = float(np.mean(log["X0_true"])) if "X0_true" in log else params.operating.X0
        df = log.drop(columns=[c for c in ("X0_true", "X_true") if c in log])
        t0 = time.perf_counter()
        breaks = []
        while True:
            r = fit_log(df, load_parameters(),
                        FitConfig(params=PARAMS, intervals="hac", x0_breaks=tuple(sorted(breaks))))
            step = r.diagnostics.get("x0_step")
            if not (args.follow_warnings and step and step["significant"] and len(breaks) < 4
                    and step["time_s"] not in breaks):
                break
            breaks.append(step["time_s"])
        wall = time.perf_counter() - t0
        truth = {**true, "X0": x0_true}
        for name in (*PARAMS, "X0") if not breaks else PARAMS:
            v = r.values[name]
            assert r.intervals["method"] == "hac"
            s_h, s_a = r.intervals["std_hessian"][name], r.intervals["std_hac"][name]
            lo, hi = r.ci95[name]     # the reported HAC interval (fixed-b critical value)
            rows.append({"seed": seed, "param": name, "truth": truth[name], "value": v,
                         "std_hessian": s_h, "std_hac": s_a,
                         "critical_value": r.intervals["hac_critical_value"],
                         "in_hessian": abs(v - truth[name]) <= Z95 * s_h,
                         "in_hac": lo <= truth[name] <= hi,
                         "wall_s": wall, "warnings": len(r.warnings)})
        print(f"seed {seed}: " + ", ".join(
            f"{row['param']} {row['truth']:.4g} -> {row['value']:.4g} "
            f"(hess {row['std_hessian']:.2g}{'' if row['in_hessian'] else ' OUT'}, "
            f"hac {row['std_hac']:.2g}{'' if row['in_hac'] else ' OUT'})"
            for row in rows[-(4 if breaks else 5):]) + f"; {wall:.0f} s, {len(r.warnings)} warnings "
            f"{list(r.warnings)}" + (f"; X0 breaks {sorted(breaks)}" if breaks else ""),
            flush=True)
    tab = pd.DataFrame(rows)
    if args.csv:
        tab.to_csv(args.csv, index=False)
    print(f"\n{args.logs} logs of {args.duration:g} s"
          f"{' with disturbance steps' if args.disturbance_steps else ''}:")
    for name, g in tab.groupby("param", sort=False):
        print(f"{name:7s} coverage hessian {g.in_hessian.mean():.2f}, hac {g.in_hac.mean():.2f}; "
              f"std hac/hessian {np.median(g.std_hac / g.std_hessian):.2f} (median), "
              f"{(g.std_hac / g.std_hessian).min():.2f}..{(g.std_hac / g.std_hessian).max():.2f}")
    core = tab[tab.param.isin(PARAMS)]
    print(f"all of {', '.join(PARAMS)}: coverage hessian {core.in_hessian.mean():.3f} "
          f"({core.in_hessian.sum()}/{len(core)}), hac {core.in_hac.mean():.3f} "
          f"({core.in_hac.sum()}/{len(core)}); fit wall {tab.wall_s.mean():.0f} s each")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
