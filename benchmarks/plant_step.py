"""Cost of one 5 s step of the PDE plant (mdfpyomo.plant.Plant.step).

Runs the plant over a PRBS excitation of both flaps with the noise scenario
(random disturbances on every input), sticky flaps and measurement noise,
and prints mean, median and max wall time of a step, with the number of
integrand evaluations of the tube solve.  The issue's aim: under 20 ms.

    .venv/bin/python benchmarks/plant_step.py [--samples N]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from mdfpyomo.excitation import make_inputs
from mdfpyomo.parameters import load_parameters
from mdfpyomo.plant import Plant, load_plant_parameters, scenario_table


def measure(n_samples: int = 720, seed: int = 0) -> dict[str, np.ndarray]:
    """Wall times (s) and integrand evaluations of ``n_samples`` plant steps."""
    op = load_parameters().operating
    p = load_plant_parameters()
    duration = n_samples * 5.0
    inputs = make_inputs(op, duration, "prbs", seed=seed, disturbance_steps=True)
    scen = scenario_table("noise", op, p, seed=seed, duration=duration)
    plant = Plant(p, actuator="sticky", noise=True, seed=seed, op=op)
    plant.initialise(inputs["a_c_cmd"][0], inputs["a_f_cmd"][0])
    times = []
    for k in range(n_samples):
        d = {"q_f": inputs["q_f"][k] + scen["q_f"][k] - op.q_f,
             "T_hot": inputs["T_hot"][k] + scen["T_hot"][k] - op.T_hot,
             "X0": inputs["X0"][k] + scen["X0"][k] - op.X0,
             "T_amb": scen["T_amb"][k], "W_amb": scen["W_amb"][k],
             "d_f": scen["d_f"][k], "dX": scen["dX"][k]}
        t0 = time.perf_counter()
        plant.step(inputs["a_c_cmd"][k], inputs["a_f_cmd"][k], d)
        times.append(time.perf_counter() - t0)
    return {"step_s": np.array(times)}


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=720, help="plant steps (default 720 = 1 h)")
    args = ap.parse_args(argv)
    t = measure(args.samples)["step_s"] * 1000.0
    print(f"plant step (5 s of plant time), {len(t)} steps")
    print("| statistic | ms |")
    print("|---|---|")
    for name, v in (("mean", t.mean()), ("median", np.median(t)), ("max", t.max()),
                    ("95th percentile", np.percentile(t, 95))):
        print(f"| {name} | {v:.2f} |")
    print(f"aim: < 20 ms; real-time factor {5000.0 / t.mean():.0f}x")


if __name__ == "__main__":
    main()
