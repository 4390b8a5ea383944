"""``python -m mdfpyomo.plant``: open-loop simulation of the PDE plant to a log CSV.

The same options as ``mdfpyomo simulate --plant pde``, plus
``--disturbance-steps`` (random steps of q_f, T_hot and X0 in a generated
excitation, :func:`mdfpyomo.excitation.make_inputs`), ``--fine-moves``
(small seeded command moves, :func:`mdfpyomo.plant.cli_support.add_fine_moves`)
and ``--plant-params``.
``--set NAME=VALUE`` takes plant parameters (plant.toml) and operating-point
names (nominal.toml [operating], which shape a generated inputs table).
A user error prints one line and exits with code 2.
"""

from __future__ import annotations

import argparse
import sys

from mdfpyomo.logs import LogError, write_log
from mdfpyomo.parameters import (OperatingPoint, ParameterError, load_parameters,
                                 with_overrides)
from mdfpyomo.plant.actuators import ACTUATORS
from mdfpyomo.plant.cli_support import add_fine_moves
from mdfpyomo.plant.disturbances import SCENARIOS
from mdfpyomo.plant.parameters import (PlantParameterError, load_plant_parameters,
                                       plant_parameter_names, with_plant_overrides)
from mdfpyomo.plant.simulator import simulate_log


def build_parser() -> argparse.ArgumentParser:
    """The argument parser."""
    p = argparse.ArgumentParser(prog="python -m mdfpyomo.plant",
                                description="simulate the PDE plant open loop; write a plant log")
    src = p.add_mutually_exclusive_group()
    src.add_argument("--inputs", metavar="FILE.csv",
                     help="inputs table: time_s, a_c_cmd, a_f_cmd[, q_f, T_amb, W_amb, T_hot, X0, d_f]")
    src.add_argument("--excitation", choices=("steps", "prbs", "none"), default="steps",
                     help="generated flap excitation (default: steps)")
    p.add_argument("--duration", type=float, default=3600.0, metavar="SECONDS",
                   help="length of a generated excitation, s (default 3600)")
    p.add_argument("--seed", type=int, default=0, help="seed of excitation and noise")
    p.add_argument("--disturbance-steps", action="store_true",
                   help="generated excitation: random steps of q_f, T_hot, X0 too")
    p.add_argument("--fine-moves", type=float, default=0.0, metavar="PERCENT",
                   help="add seeded command offsets within +-PERCENT (shows stiction)")
    p.add_argument("--noise", action="store_true", help="add seeded measurement noise")
    p.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                   help="override a plant or operating-point parameter (repeatable)")
    p.add_argument("--params", metavar="FILE.toml",
                   help="model parameter file whose [operating] is used (default: nominal)")
    p.add_argument("--plant-params", metavar="FILE.toml",
                   help="plant parameter file (default: data/parameters/plant.toml)")
    p.add_argument("--actuator", choices=ACTUATORS, default="sticky",
                   help="flap actuator (default: sticky)")
    p.add_argument("--scenario", choices=SCENARIOS, default=None,
                   help="disturbance scenario added to the inputs")
    p.add_argument("--out", required=True, metavar="LOG.csv", help="output plant log")
    return p


def _split(assignments: list[str]) -> tuple[dict, dict]:
    op_names = set(OperatingPoint.__dataclass_fields__)
    plant_names = set(plant_parameter_names())
    op_over, plant_over = {}, {}
    for text in assignments:
        if "=" not in text:
            raise PlantParameterError(f"--set {text!r}: expected NAME=VALUE")
        name, _, value = text.partition("=")
        name = name.strip()
        if name in op_names:
            op_over[name] = value.strip()
        elif name in plant_names:
            plant_over[name] = value.strip()
        else:
            raise PlantParameterError(
                f"--set {text!r}: unknown parameter {name!r} of the plant; known: "
                f"{', '.join(sorted(op_names))}, {', '.join(plant_parameter_names())}")
    return op_over, plant_over


def run(argv: list[str] | None = None) -> int:
    """Parse ``argv`` and simulate; returns the exit code."""
    from mdfpyomo.excitation import make_inputs, read_inputs

    args = build_parser().parse_args(argv)
    try:
        op_over, plant_over = _split(args.set)
        if args.duration <= 0:
            raise PlantParameterError(f"--duration must be positive, got {args.duration:g}")
        op = with_overrides(load_parameters(args.params), op_over).operating
        plant = with_plant_overrides(load_plant_parameters(args.plant_params), plant_over)
        if args.inputs:
            inputs = read_inputs(args.inputs, op)
        else:
            inputs = make_inputs(op, args.duration, args.excitation, args.seed,
                                 disturbance_steps=args.disturbance_steps)
        if args.fine_moves:
            inputs = add_fine_moves(inputs, args.fine_moves, args.seed)
        df = simulate_log(inputs, plant, actuator=args.actuator, noise=args.noise,
                          seed=args.seed, scenario=args.scenario, op=op)
        write_log(df, args.out)
    except (ParameterError, LogError, ValueError) as exc:
        print(f"python -m mdfpyomo.plant: error: {exc}", file=sys.stderr)
        return 2
    print(f"wrote {args.out}: {len(df)} samples, {df['time_s'].iloc[-1]:g} s; "
          f"max closure error water {df.attrs['max_water_error']:.1e}, "
          f"energy {df.attrs['max_energy_error']:.1e}")
    return 0


if __name__ == "__main__":
    sys.exit(run())
