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
import dataclasses
import sys

from mdfpyomo import interrupt

if __name__ == "__main__":  # python -m mdfpyomo.cli; the command starts in mdfpyomo.entry
    interrupt.install_early()  # before the heavy imports below

from mdfpyomo.logs import LogError  # noqa: E402
from mdfpyomo.parameters import ParameterError  # noqa: E402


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
    p.add_argument("--disturbance-steps", action="store_true",
                   help="also step q_f, T_hot and X0 at random in a generated excitation")
    p.add_argument("--fine-moves", type=float, default=0.0, metavar="PERCENT",
                   help="add seeded flap moves of up to PERCENT (to show stiction; pde only)")
    p.add_argument("--noise", action="store_true", help="add seeded measurement noise")
    p.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                   help="override a parameter (repeatable): a model parameter with --plant "
                        "model, a plant parameter with --plant pde, the operating point with both")
    p.add_argument("--params", metavar="FILE.toml", help="model parameter file (default: nominal)")
    p.add_argument("--plant-params", metavar="FILE.toml",
                   help="plant parameter file (default: data/parameters/plant.toml)")
    p.add_argument("--actuator", choices=("perfect", "sticky", "kano"), default=None,
                   help="flap actuator of the PDE plant (default sticky)")
    p.add_argument("--scenario", choices=("steps", "noise"), default=None,
                   help="disturbance scenario of the PDE plant")
    p.add_argument("--out", required=True, metavar="LOG.csv", help="output plant log")
    p.set_defaults(func=_run_simulate)


def _split_overrides(assignments: list[str]) -> tuple[dict, dict]:
    """``--set`` texts -> (operating-point and model overrides, other NAME -> text)."""
    from mdfpyomo.parameters import parameter_names, parse_assignment

    known, other = {}, {}
    for text in assignments:
        name, sep, value = text.partition("=")
        if not sep:
            raise ParameterError(f"--set {text!r}: expected NAME=VALUE")
        if name.strip() in parameter_names():
            known.update([parse_assignment(text)])
        else:
            other[name.strip()] = value.strip()
    return known, other


def _run_simulate(args) -> int:
    from mdfpyomo.excitation import make_inputs, read_inputs
    from mdfpyomo.logs import write_log
    from mdfpyomo.parameters import OperatingPoint, load_parameters, with_overrides

    known, other = _split_overrides(args.set)
    if args.duration <= 0:
        raise UsageError(f"--duration must be positive, got {args.duration:g}")
    operating_names = set(OperatingPoint.__dataclass_fields__)
    if args.plant == "model":
        if other:
            name = next(iter(other))
            raise ParameterError(f"--set {name}=...: unknown parameter {name!r} of the model")
        for flag, given in (("--actuator", args.actuator), ("--scenario", args.scenario),
                            ("--plant-params", args.plant_params),
                            ("--fine-moves", args.fine_moves)):
            if given:
                raise UsageError(f"{flag} applies to --plant pde only")
        params = with_overrides(load_parameters(args.params), known)
    else:
        # the plant shares only the operating point with the model; any other
        # name is the plant's own (some, like C_pf, exist in both files)
        params = with_overrides(load_parameters(args.params),
                                {k: v for k, v in known.items() if k in operating_names})
        plant_over = {**{k: v for k, v in known.items() if k not in operating_names}, **other}
    inputs = (read_inputs(args.inputs, params.operating) if args.inputs else
              make_inputs(params.operating, args.duration, args.excitation, args.seed,
                          disturbance_steps=args.disturbance_steps))
    if args.plant == "model":
        from mdfpyomo.model.simulate import simulate_model

        df = simulate_model(inputs, params, noise=args.noise, seed=args.seed)
    else:
        from mdfpyomo.plant.cli_support import add_fine_moves, simulate_pde

        if args.fine_moves:
            inputs = add_fine_moves(inputs, args.fine_moves, args.seed)
        df = simulate_pde(inputs, plant_over, actuator=args.actuator or "sticky",
                          scenario=args.scenario, noise=args.noise, seed=args.seed,
                          op=params.operating, plant_params=args.plant_params)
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
    p.add_argument("--fault", action="append", default=[], metavar="KIND:SIGNAL:START_S:DURATION_S",
                   help="sensor fault (repeatable): KIND nan, frozen, spike, drift or dropout; "
                        "SIGNAL X_f, T_in, F_in or T_out (docs/reliability.md)")
    p.add_argument("--spike-size", type=float, default=None, metavar="SIGMAS",
                   help="height of a spike fault, in noise deviations of the signal (default 60)")
    p.add_argument("--drift-rate", type=float, default=None, metavar="SIGMAS_PER_MIN",
                   help="rate of a drift fault, noise deviations per minute (default 4)")
    p.set_defaults(func=_run_loop)


def _run_loop(args) -> int:
    from mdfpyomo.loop.outputs import write_run
    from mdfpyomo.loop.runner import LoopConfig, run_loop
    from mdfpyomo.parameters import load_parameters

    if args.duration is not None and args.duration < 10:
        raise UsageError(f"--duration must be at least 10 s, got {args.duration:g}")
    params = load_parameters(args.params)
    faults, sizes = _faults(args)
    cfg = LoopConfig(method=args.method, scenario=args.scenario, duration=args.duration,
                     seed=args.seed, progress=not args.quiet, faults=faults, fault_sizes=sizes)
    result = run_loop(cfg, params)
    out = write_run(result, args.out, title=f"{args.method}, {args.scenario}")
    m = result.metrics
    print(" ".join(f"{k}={m[k]:.4g}" if isinstance(m[k], float) else f"{k}={m[k]}"
                   for k in ("ISE", "IAE5", "IAE3", "Te95_s", "cpu_nmpc_mean_s",
                             "moves_a_c", "moves_a_f", "solver_failures")))
    if faults:
        fs = m["faults"]
        print("faults " + " ".join(f"{k}={fs['detected'][k]}/{n}" for k, n in
                                   fs["injected"].items() if n) + " (detected/injected)")
    print(f"wrote {out}/timeseries.csv, metrics.json, figure.png")
    return 0


def _faults(args):
    """``--fault``, ``--spike-size``, ``--drift-rate`` -> (faults, FaultSizes)."""
    from mdfpyomo.loop.faults import FaultError, FaultSizes, parse_fault

    try:
        faults = tuple(parse_fault(text) for text in args.fault)
    except FaultError as exc:
        raise UsageError(str(exc)) from None
    sizes = FaultSizes()
    for flag, value, name in (("--spike-size", args.spike_size, "spike_sigmas"),
                              ("--drift-rate", args.drift_rate, "drift_sigmas_per_min")):
        if value is not None:
            if not value > 0:
                raise UsageError(f"{flag} must be positive, got {value:g}")
            sizes = dataclasses.replace(sizes, **{name: value})
    return faults, sizes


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
        # Ctrl-C / SIGTERM: one line, exit 130 / 143 (mdfpyomo.interrupt)
        return interrupt.run(lambda: args.func(args))
    except (UsageError, ParameterError, LogError) as exc:
        print(f"mdfpyomo: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
