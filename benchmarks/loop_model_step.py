"""The NMPC step on a loop model (``loop --model``): time per execution by link, in one run.

Runs each link of a FOPDT and an integrating loop model (the loops of
tests/test_process_model.py) for 60 closed-loop samples on the loop plant
with a sticky valve, and prints the median and 95th percentile of the NMPC's
wall time per step, Ipopt's iterations, and the MHE's median.  The goal
(docs/own-process.md): under 50 ms per NMPC step on this machine.

    .venv/bin/python benchmarks/loop_model_step.py [--samples N]
"""

from __future__ import annotations

import argparse

import numpy as np

from mdfpyomo.loop.identified_loop import loop_config, loop_scenario
from mdfpyomo.loop.process_loop import run_model_loop
from mdfpyomo.plant.loop_plant import LoopPlant, LoopPlantConfig
from mdfpyomo.process.loop_model import LoopModel, loop_process

LOOPS = {
    "fopdt": LoopModel(name="fic", kind="fopdt", K=1.5, T=60.0, c0=2.0, u_bal=0.0, delay=2,
                       sample_time=10.0, f_s=2.0, noise=0.1, load_sigma=0.05, op_lo=30,
                       op_hi=60, pv_lo=50, pv_hi=90, setpoint=70.0, op_nominal=46.0),
    "integrating": LoopModel(name="lic", kind="integrating", K=0.01, T=0.0, c0=0.0, u_bal=45.0,
                             delay=1, sample_time=10.0, f_s=2.0, noise=0.1, load_sigma=0.05,
                             op_lo=30, op_hi=60, pv_lo=40, pv_hi=60, setpoint=50.0,
                             op_nominal=46.0),
}


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=60)
    args = ap.parse_args(argv)
    print(f"| loop | method | H | NMPC median ms | NMPC p95 ms | iterations median | "
          f"MHE median ms |")
    print("|---|---|---|---|---|---|---|")
    for kind, lm in LOOPS.items():
        setpoints, _ = loop_scenario(lm)
        for method in ("nocomp", "mpc-windup", "db-penalty"):
            cfg = loop_config(lm, method)
            valve0 = lm.valve_for(lm.setpoint)
            plant = LoopPlant(lm, LoopPlantConfig(seed=0), valve0)
            # the set-point step early, so that the valve moves within the samples timed
            sp = [(0.0, setpoints[0][1]), (100.0, setpoints[1][1])]
            res = run_model_loop(loop_process(lm), plant, sp, args.samples * lm.sample_time, cfg)
            ts = res.timeseries
            t = 1000 * ts["nmpc_wall_s"].to_numpy()[1:]
            print(f"| {kind} | {method} | {cfg.nmpc.H} | {np.median(t):.1f} | "
                  f"{np.percentile(t, 95):.1f} | {int(ts['nmpc_iter'].median())} | "
                  f"{1000 * ts['mhe_wall_s'].median():.1f} |", flush=True)


if __name__ == "__main__":
    main()
