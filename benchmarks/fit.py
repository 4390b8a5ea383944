"""Benchmark of ``mdfpyomo fit``: wall time and Ipopt iterations of fitting a
2 h (1440 samples) and a 4 h (2880 samples) model log.

The logs are made by the dryer block itself (PRBS flaps, parameters away
from nominal: K_f = 50 kg/s, K_T = 1.0, gamma1 = 0.2, seeded measurement
noise) through :func:`mdfpyomo.estimation.fit.predict_log`, and fitted
with the defaults (K_f, K_T, gamma1 and a constant X0, initial state,
HAC intervals, ``FitConfig``'s default).  The issue's target: a 2 h log in under 60 s.

Run: ``.venv/bin/python benchmarks/fit.py [--durations 7200 14400] [--seed 5]``
"""

from __future__ import annotations

import argparse
import time

from mdfpyomo.estimation.fit import FitConfig, fit_log, predict_log
from mdfpyomo.excitation import make_inputs
from mdfpyomo.logs import OUTPUT_COLUMNS, add_measurement_noise
from mdfpyomo.parameters import load_parameters, with_overrides

TRUE = {"K_f": 50.0, "K_T": 1.0, "gamma1": 0.2}


def make_log(duration: float, seed: int):
    """A noisy model log of ``duration`` s (perfect flaps: positions = commands)."""
    params = with_overrides(load_parameters(), TRUE)
    inputs = make_inputs(params.operating, duration, "prbs", seed)
    inputs["a_c_pos"] = inputs["a_c_cmd"]
    inputs["a_f_pos"] = inputs["a_f_cmd"]
    pred = predict_log(inputs, params)
    df = inputs.drop(columns=["X0"])
    for o in OUTPUT_COLUMNS:
        df[o] = pred[f"{o}_pred"].to_numpy()
    return add_measurement_noise(df, seed)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--durations", type=float, nargs="+", default=[7200.0, 14400.0])
    ap.add_argument("--seed", type=int, default=5)
    args = ap.parse_args(argv)
    print(f"{'log':>8} {'samples':>8} {'wall s':>8} {'Ipopt it':>9} {'build':>6} "
          f"{'init+sim':>8} {'solve':>6} {'cov':>5}   max |error| %")
    for duration in args.durations:
        df = make_log(duration, args.seed)
        t0 = time.perf_counter()
        r = fit_log(df, load_parameters(), FitConfig())
        wall = time.perf_counter() - t0
        tm = r.timings
        err = max(abs(r.values[k] - v) / v * 100 for k, v in TRUE.items())
        print(f"{duration / 3600:6.1f} h {r.n_samples:8d} {wall:8.1f} {r.iterations:9d} "
              f"{tm['build_s']:6.1f} {tm['init_s'] + tm['simulate_s']:8.1f} "
              f"{tm['solve_s']:6.1f} {tm['covariance_s']:5.2f}   {err:.3f}", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
