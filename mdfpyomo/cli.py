"""The ``mdfpyomo`` command.

Sub-commands
------------
``simulate``  open-loop simulation of the grey-box model (``--plant model``)
              or of the independent PDE plant (``--plant pde``); writes a
              plant-log CSV.
``fit``       least-squares fit of model parameters to a plant log.
``loop``      MHE + NMPC in closed loop against the plant; writes
              timeseries.csv, metrics.json and figure.png.

Studies live in ``studies/`` (``python studies/NAME/run.py``); the library
never imports them.

A user error (bad option value, unknown parameter, bad CSV) prints one line
``mdfpyomo: error: ...`` and exits with code 2, without a traceback.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from mdfpyomo.logs import LogError
from mdfpyomo.parameters import ParameterError


class UsageError(ValueError):
    """A user error with a one-line message."""


def _add_simulate(sub) -> None:
    p = sub.add_parser("simulate", help="simulate open loop and write a plant log")
    p.add_argument("--plant", choices=("model", "pde"), default="model",
                   help="the grey-box model or the independent PDE plant")
    src = p.add_mutually_exclusive_group()
    src.add_argument("--inputs", metavar="FILE.csv",
                     help="inputs table: time_s, a_c_cmd, a_f_cmd[, q_f, T_amb, W_amb, T_hot, X0]")
    src.add_argument("--excitation", choices=("steps", "prbs", "none"), default="steps",
                     help="generated flap excitation (default: steps)")
    p.add_argument("--duration", type=float, default=3600.0, metavar="SECONDS",
                   help="length of a generated excitation, s (default 3600)")
    p.add_argument("--seed", type=int, default=0, help="seed of excitation and noise")
    p.add_argument("--noise", action="store_true", help="add seeded measurement noise")
    p.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                   help="override a parameter (repeatable), e.g. --set K_f=12.5")
    p.add_argument("--params", metavar="FILE.toml", help="parameter file (default: nominal)")
    p.add_argument("--actuator", choices=("perfect", "sticky", "kano"), default="perfect",
                   help="flap actuator of the PDE plant")
    p.add_argument("--scenario", choices=("steps", "noise"), default=None,
                   help="disturbance scenario of the PDE plant")
    p.add_argument("--out", required=True, metavar="LOG.csv", help="output plant log")
    p.set_defaults(func=_run_simulate)


def _split_overrides(assignments: list[str]):
    from mdfpyomo.parameters import parameter_names, parse_assignment

    model_over, other = {}, {}
    for text in assignments:
        if "=" in text and text.partition("=")[0].strip() in parameter_names():
            name, value = parse_assignment(text)
            model_over[name] = value
        else:
            if "=" not in text:
                raise ParameterError(f"--set {text!r}: expected NAME=VALUE")
            name, _, value = text.partition("=")
            other[name.strip()] = value.strip()
    return model_over, other


def _run_simulate(args) -> int:
    from mdfpyomo.excitation import make_inputs, read_inputs
    from mdfpyomo.logs import write_log
    from mdfpyomo.parameters import load_parameters, with_overrides

    model_over, other = _split_overrides(args.set)
    params = load_parameters(args.params)
    if args.duration <= 0:
        raise UsageError(f"--duration must be positive, got {args.duration:g}")
    if args.plant == "model":
        if other:
            name = next(iter(other))
            raise ParameterError(f"--set {name}=...: unknown parameter {name!r} of the model")
        if args.actuator != "perfect" or args.scenario:
            raise UsageError("--actuator and --scenario apply to --plant pde only")
        params = with_overrides(params, model_over)
        inputs = (read_inputs(args.inputs, params.operating) if args.inputs else
                  make_inputs(params.operating, args.duration, args.excitation, args.seed))
        from mdfpyomo.model.simulate import simulate_model

        df = simulate_model(inputs, params, noise=args.noise, seed=args.seed)
    else:
        try:
            from mdfpyomo.plant.cli_support import simulate_pde
        except ImportError:
            raise UsageError("--plant pde: the plant simulator is not installed") from None
        params = with_overrides(params, {k: v for k, v in model_over.items()
                                         if k in ("a_c", "a_f", "q_f", "T_amb", "W_amb",
                                                  "T_hot", "X0", "X_fR")})
        inputs = (read_inputs(args.inputs, params.operating) if args.inputs else
                  make_inputs(params.operating, args.duration, args.excitation, args.seed,
                              disturbance_steps=False))
        plant_over = {**{k: v for k, v in model_over.items()
                         if k not in params.operating.__dataclass_fields__}, **other}
        df = simulate_pde(inputs, plant_over, actuator=args.actuator, scenario=args.scenario,
                          noise=args.noise, seed=args.seed)
    write_log(df, args.out)
    print(f"wrote {args.out}: {len(df)} samples, {df['time_s'].iloc[-1]:g} s")
    return 0


def _add_fit(sub) -> None:
    try:
        from mdfpyomo.estimation.cli import add_parser
    except ImportError:
        return
    add_parser(sub)


def _add_loop(sub) -> None:
    p = sub.add_parser("loop", help="run MHE + NMPC in closed loop against the plant")
    p.add_argument("--method", choices=("perfect", "nocomp"), default="perfect",
                   help="perfect flaps, or sticky flaps without compensation")
    p.add_argument("--scenario", choices=("steps", "noise"), default="steps")
    p.add_argument("--duration", type=float, default=None, metavar="S",
                   help="simulated time, s (default: the scenario's 1800 s)")
    p.add_argument("--seed", type=int, default=0, help="seed of the noise scenario")
    p.add_argument("--params", metavar="FIT.toml", help="controller model parameters")
    p.add_argument("--out", required=True, metavar="DIR", help="output folder")
    p.add_argument("--quiet", action="store_true", help="no progress lines")
    p.set_defaults(func=_run_loop)


def _run_loop(args) -> int:
    from mdfpyomo.loop.outputs import write_run
    from mdfpyomo.loop.runner import LoopConfig, run_loop
    from mdfpyomo.parameters import load_parameters

    if args.duration is not None and args.duration < 10:
        raise UsageError(f"--duration must be at least 10 s, got {args.duration:g}")
    params = load_parameters(args.params)
    cfg = LoopConfig(method=args.method, scenario=args.scenario, duration=args.duration,
                     seed=args.seed, progress=not args.quiet)
    result = run_loop(cfg, params)
    out = write_run(result, args.out, title=f"{args.method}, {args.scenario}")
    m = result.metrics
    print(" ".join(f"{k}={m[k]:.4g}" if isinstance(m[k], float) else f"{k}={m[k]}"
                   for k in ("ISE", "IAE5", "IAE3", "Te95_s", "cpu_nmpc_mean_s",
                             "moves_a_c", "moves_a_f", "solver_failures")))
    print(f"wrote {out}/timeseries.csv, metrics.json, figure.png")
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of the ``mdfpyomo`` command."""
    parser = argparse.ArgumentParser(prog="mdfpyomo", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    _add_simulate(sub)
    _add_fit(sub)
    _add_loop(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point; returns the exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except (UsageError, ParameterError, LogError) as exc:
        print(f"mdfpyomo: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
