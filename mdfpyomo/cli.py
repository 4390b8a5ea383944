"""The ``mdfpyomo`` command: its parser, its sub-commands and its errors.

Sub-commands: ``simulate`` (a plant log from the grey-box model or the PDE
plant), ``fit`` (least-squares fit of the model to a log,
:mod:`mdfpyomo.estimation.cli`), ``loop`` (MHE + NMPC in closed loop, with
a stiction compensation method), ``study`` (the paper's Tables I and II
through dask, :mod:`mdfpyomo.loop.tables`), ``stiction`` (valve stiction and f_s
from OP/PV/SP loop logs, :mod:`mdfpyomo.loopid.cli`) and ``doctor`` (checks the
installation, :mod:`mdfpyomo.doctor`); ``serve``, ``run`` and ``certs`` put
the controller on a live plant over OPC UA (:mod:`mdfpyomo.live.cli`). Other
studies live in ``studies/`` (``python studies/NAME/run.py``); the library
never imports them.

Options shared by the commands mean the same everywhere
(:mod:`mdfpyomo.options`); every path is checked when the command line is
read (:mod:`mdfpyomo.paths`). A user error (bad option value, bad path,
unknown parameter, bad CSV) prints one line ``mdfpyomo: error: ...`` and
exits with code 2, without a traceback; a file that cannot be written
during the run, or a missing solver, is one line with exit code 1. Ctrl-C
or SIGTERM ends a run with one line and exit code 130 / 143
(:mod:`mdfpyomo.interrupt`).
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import io
import sys
from importlib import metadata
from pathlib import Path

from mdfpyomo import interrupt

if __name__ == "__main__":  # python -m mdfpyomo.cli; the command starts in mdfpyomo.entry
    interrupt.install_early()  # before the imports below

from mdfpyomo.loop.methods import BASELINE_HELP, BASELINE_METHODS, METHODS  # noqa: E402
from mdfpyomo.options import add_out, add_quiet, add_seed, number  # noqa: E402
from mdfpyomo.parameters import DEFAULT_CONTROLLER_PARAMS, ParameterError  # noqa: E402
from mdfpyomo.paths import PathError, check_distinct, input_file  # noqa: E402

DESCRIPTION = ("Stiction-aware nonlinear MPC of an MDF fibre dryer (Pyomo.DAE): simulate the "
               "dryer, fit its grey-box model to plant logs, and run MHE + NMPC in closed loop "
               "against an independent plant.")

EPILOG = ("Run `mdfpyomo COMMAND --help` for the options of a command (table in "
          "docs/user-guide.md). A user error is one line `mdfpyomo: error: ...` with exit "
          "code 2.")

#: Files ``loop`` writes into its --out folder.
LOOP_FILES = ("timeseries.csv", "metrics.json", "figure.png")
#: ``loop --method``: the rows of the method table (a light module: a bad
#: command line does not wait for Pyomo).
LOOP_METHODS = tuple(METHODS)


class UsageError(ValueError):
    """A user error with a one-line message."""


class _Parser(argparse.ArgumentParser):
    """An argument parser whose errors are one line ``mdfpyomo: error: ...``."""

    def error(self, message):
        command = self.prog.removeprefix("mdfpyomo").strip()
        where = f"{command}: " if command else ""
        self.exit(2, f"mdfpyomo: error: {where}{message} (see `{self.prog} --help`)\n")


def package_version() -> str:
    """The installed version of the mdfpyomo package."""
    try:
        return metadata.version("mdfpyomo")
    except metadata.PackageNotFoundError:
        return "unknown (not installed; run `bash scripts/setup.sh`)"


def _add_simulate(sub) -> None:
    p = sub.add_parser("simulate", help="simulate open loop and write a plant log")
    p.add_argument("--plant", choices=("model", "pde"), default="model",
                   help="the grey-box model or the independent PDE plant")
    src = p.add_mutually_exclusive_group()
    src.add_argument("--inputs", metavar="FILE.csv", type=input_file("inputs table"),
                     help="inputs table: time_s, a_c_cmd, a_f_cmd[, q_f, T_amb, W_amb, T_hot, X0]")
    src.add_argument("--excitation", choices=("steps", "prbs", "none"), default="steps",
                     help="generated flap excitation (default: steps)")
    p.add_argument("--duration", type=number, default=3600.0, metavar="SECONDS",
                   help="length of a generated excitation, s (default 3600)")
    add_seed(p, "the excitation, the fine moves, the noise and the PDE plant's scenario (the "
                "noise test's processes; the step test's step times for N >= 1)")
    p.add_argument("--disturbance-steps", action="store_true",
                   help="also step q_f, T_hot and X0 at random in a generated excitation")
    p.add_argument("--fine-moves", type=number, default=0.0, metavar="PERCENT",
                   help="add seeded flap moves of up to PERCENT (to show stiction; pde only)")
    p.add_argument("--noise", action="store_true", help="add seeded measurement noise")
    p.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                   help="override a parameter (repeatable): a model parameter with --plant "
                        "model, a plant parameter with --plant pde, the operating point with both")
    p.add_argument("--params", metavar="FILE.toml", type=input_file("parameter file"),
                   help="model parameter file (default: nominal)")
    p.add_argument("--plant-params", metavar="FILE.toml",
                   type=input_file("plant parameter file"),
                   help="plant parameter file (default: data/parameters/plant.toml)")
    p.add_argument("--actuator", choices=("perfect", "sticky", "kano"), default=None,
                   help="flap actuator of the PDE plant (default sticky)")
    p.add_argument("--scenario", choices=("steps", "noise"), default=None,
                   help="disturbance scenario of the PDE plant")
    add_out(p, "LOG.csv", "plant log")
    add_quiet(p)
    p.set_defaults(func=_run_simulate)


def _name_value(text: str) -> tuple[str, str]:
    """One ``--set NAME=VALUE`` text -> (NAME, VALUE), stripped; a one-line error otherwise."""
    name, sep, value = text.partition("=")
    if not sep or not name.strip():
        raise ParameterError(f"--set {text!r}: expected NAME=VALUE")
    return name.strip(), value.strip()


def _split_overrides(assignments: list[str]) -> tuple[dict, dict]:
    """``--set`` texts -> (operating-point and model overrides, other NAME -> text)."""
    from mdfpyomo.parameters import parameter_names, parse_assignment

    known, other = {}, {}
    for text in assignments:
        name, value = _name_value(text)
        if name in parameter_names():
            known.update([parse_assignment(text)])
        else:
            other[name] = value
    return known, other


def _run_simulate(args) -> int:
    check_distinct({"--out": args.out},
                   {"--inputs": args.inputs, "--params": args.params,
                    "--plant-params": args.plant_params})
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
    from mdfpyomo.estimation.cli import add_parser

    add_parser(sub)


def _add_loop(sub) -> None:
    p = sub.add_parser("loop", help="run MHE + NMPC in closed loop against the plant")
    p.add_argument("--method", choices=LOOP_METHODS + BASELINE_METHODS, default="perfect",
                   help="; ".join(f"{name}: {row.help}"
                                  + (f" (--set {', '.join(row.settings)})" if row.settings else "")
                                  for name, row in METHODS.items())
                   + "; " + "; ".join(f"{k}: {v}" for k, v in BASELINE_HELP.items())
                   + " (docs/compensation.md, docs/mip.md, docs/own-process.md; default perfect)")
    p.add_argument("--model", metavar="LOOP.toml", type=input_file("loop model file"),
                   default=None,
                   help="run on this loop's model and plant instead of the dryer: the file "
                        "`mdfpyomo stiction LOG --write-model` writes (docs/own-process.md)")
    _add_compensation_options(p)
    _add_estimator(p)
    p.add_argument("--fit-report", metavar="FIT.json", type=input_file("fit report"),
                   default=None,
                   help="the report of the fit behind --params (`fit --out`): its standard "
                        "errors weight the MHE's parameter priors and bounds (default: "
                        "data/parameters/fitted_pde.fit.json; docs/estimation.md section 4)")
    p.add_argument("--scenario", choices=("steps", "noise", "noise-paper"), default="steps",
                   help="disturbance scenario of the plant (default: steps)")
    p.add_argument("--duration", type=number, default=None, metavar="S",
                   help="simulated time, s (default: the scenario's 1800 s)")
    add_seed(p, "the noise scenario and the sensor noise; of the step test, N >= 1 moves "
                "its step times (0: the paper's test)")
    p.add_argument("--params", metavar="FIT.toml", type=input_file("parameter file"),
                   help="controller model parameters (default: data/parameters/fitted_pde.toml, "
                        "the same as `study`)")
    add_out(p, "DIR", "run folder", folder=True, files=LOOP_FILES)
    add_quiet(p)
    p.add_argument("--fault", action="append", default=[], metavar="KIND:SIGNAL:START_S:DURATION_S",
                   help="sensor fault (repeatable): KIND nan, frozen, spike, drift or dropout; "
                        "SIGNAL X_f, T_in, F_in or T_out (docs/reliability.md)")
    p.add_argument("--spike-size", type=number, default=None, metavar="SIGMAS",
                   help="height of a spike fault, in noise deviations of the signal (default 60)")
    p.add_argument("--drift-rate", type=number, default=None, metavar="SIGMAS_PER_MIN",
                   help="rate of a drift fault, noise deviations per minute (default 4)")
    p.add_argument("--solver", choices=("scip", "mindtpy", "pattern", "gurobi", "highs"),
                   default="scip",
                   help="solver of --method mip (default scip; pattern: the candidate "
                        "incumbents alone, each a fixed-pattern NLP; gurobi, highs: the "
                        "linearised MIQP only, highs as a tangent-plane MILP)")
    p.add_argument("--mip-formulation", choices=("minlp", "miqp"), default=None,
                   help="problem of --method mip: minlp (the collocated dryer) or miqp (the "
                        "dryer linearised about the previous plan, condensed to the flap "
                        "positions; gurobi, scip or highs) (default: miqp for gurobi, scip "
                        "and highs, minlp for mindtpy and pattern)")
    p.add_argument("--miqp-form", choices=("auto", "objective", "epigraph"), default="auto",
                   help="how the MIQP writes its convex cost (default auto: objective for "
                        "gurobi, epigraph for scip; docs/mip.md)")
    p.add_argument("--mip-binary-moves", type=int, default=None, metavar="N",
                   help="highs, scip: model (1)'s binaries on the first N moves of the "
                        "solver's search, the later moves the direct link (default 1; 11: "
                        "every move; docs/mip.md)")
    p.add_argument("--mip-record", "--record-mip", metavar="DIR", default=None,
                   help="write every MIQP to DIR/stepNNNN.json and what the step did with "
                        "it to stepNNNN.outcome.json (for `study mip-gap DIR`)")
    p.add_argument("--mip-time-limit", type=number, default=4.0, metavar="S",
                   help="time limit of one MIP solve, s (default 4)")
    p.add_argument("--mip-transformation", choices=("bigm", "hull"), default="bigm",
                   help="GDP transformation of model (1) (default bigm)")
    p.add_argument("--tanh-tau", type=number, default=20.0, metavar="PER_PERCENT",
                   help="sharpness tau of (3) for --method tanh-model, 1/%% (default 20)")
    p.set_defaults(func=_run_loop)


def _add_estimator(p) -> None:
    p.add_argument("--estimator", choices=("offset-free", "paper"), default="offset-free",
                   help="the MHE: offset-free (default: X0, gamma1, K_f, K_T, the cyclone lag "
                        "tau and a moisture bias before the cyclone) or paper (X0, gamma1, "
                        "K_f, K_T only); docs/closed-loop.md")


def _run_loop(args) -> int:
    # the options are checked before the loop's imports and work
    if args.duration is not None and args.duration < 10:
        raise UsageError(f"--duration must be at least 10 s, got {args.duration:g}")
    if args.model is not None:
        from mdfpyomo.loop.model_cli import run_model

        return run_model(args)
    if args.method in BASELINE_METHODS:
        raise UsageError(f"--method {args.method} runs on a loop model only (--model LOOP.toml)")
    faults, sizes = _faults(args)
    from mdfpyomo.loop.outputs import write_run
    from mdfpyomo.loop.runner import LoopConfig, run_loop
    from mdfpyomo.parameters import load_parameters, with_overrides

    comp, controller = _compensation(args)
    params = with_overrides(load_parameters(args.params or DEFAULT_CONTROLLER_PARAMS), controller)
    _check_tanh(args, params)
    from mdfpyomo.estimation.mhe import MHEConfig
    from mdfpyomo.estimation.priors import read_fit_priors

    mhe = MHEConfig.named(args.estimator)
    if args.fit_report:
        read_fit_priors(args.fit_report)  # a bad report: one line, before the loop starts
        mhe = dataclasses.replace(mhe, fit_report=str(args.fit_report))
    cfg = LoopConfig(method=args.method, scenario=args.scenario, duration=args.duration,
                     seed=args.seed, progress=not args.quiet, faults=faults, fault_sizes=sizes,
                     compensation=comp, mip=_mip_config(args), tanh_tau=args.tanh_tau,
                     mhe=mhe)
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


def _add_compensation_options(p) -> None:
    p.add_argument("--compensation", metavar="FILE.toml", type=input_file("compensation file"),
                   help="settings of the compensators, table [compensation] (default: "
                        "data/parameters/compensation.toml)")
    p.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                   help="override a compensation setting (repeatable): K, tau, reset_tol, mu, "
                        "tau1, tau2, eps, origin (position|command); or f_s, the stiction "
                        "band (%%) the controller assumes (default: the parameter file's "
                        "[stiction] table; the plant's own is in plant.toml)")


#: ``--set`` names that go to the controller's parameters, not to the compensation settings.
CONTROLLER_SETTINGS = ("f_s",)


def _compensation(args):
    """``--compensation`` and ``--set`` -> (CompensationConfig, controller parameter overrides)."""
    from mdfpyomo.parameters import parse_assignment
    from mdfpyomo.stiction.settings import load_compensation

    settings, controller = {}, {}
    for text in args.set:
        name, value = _name_value(text)
        if name in CONTROLLER_SETTINGS:
            controller.update([parse_assignment(text)])
        else:
            settings[name] = value
    return load_compensation(args.compensation, settings), controller


def _mip_config(args):
    """``--solver``, ``--mip-formulation``, ``--mip-time-limit``, ``--mip-transformation``."""
    if not args.mip_time_limit > 0:
        raise UsageError(f"--mip-time-limit must be positive, got {args.mip_time_limit:g}")
    from mdfpyomo.control.mip_nmpc import MIPConfig

    formulation = args.mip_formulation or ("miqp" if args.solver in ("gurobi", "scip", "highs")
                                           else "minlp")
    try:
        return MIPConfig(solver=args.solver, formulation=formulation,
                         time_limit=args.mip_time_limit, miqp_form=args.miqp_form,
                         record=args.mip_record, transformation=args.mip_transformation,
                         binary_moves=args.mip_binary_moves)
    except ValueError as exc:
        raise UsageError(f"--solver {args.solver} --mip-formulation {formulation}: {exc}") from None


def _check_tanh(args, params) -> None:
    """``--tanh-tau`` against the controller's f_s: a one-line error if (3) is too sharp."""
    if not args.tanh_tau > 0:
        raise UsageError(f"--tanh-tau must be positive, got {args.tanh_tau:g}")
    from mdfpyomo.stiction.tanh_model import TanhModelConfig

    try:
        TanhModelConfig(f_s=params.stiction.f_s, tau=args.tanh_tau)
    except ValueError as exc:
        raise UsageError(f"--tanh-tau {args.tanh_tau:g}: {exc}") from None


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


def _run_robustness(args, params, comp, controller, methods) -> int:
    """``study robustness``: the family of controller models x methods."""
    from mdfpyomo.loop.robustness import DEFAULT_METHODS, VARIANTS, run_robustness

    unknown = [m for m in (methods or ()) if m not in METHODS]
    if unknown:
        raise UsageError(f"--methods: unknown method {unknown[0]!r}; use {', '.join(METHODS)}")
    if args.seeds not in (None, 1):
        raise UsageError("--seeds: the robustness study runs seed 0 (the paper's step test)")
    bad = [v for v in (args.variants or ()) if v not in VARIANTS]
    if bad:
        raise UsageError(f"--variants: unknown variant {bad[0]!r}; use {', '.join(VARIANTS)}")
    s = run_robustness(args.out, params, comp, methods=methods or DEFAULT_METHODS,
                       duration=args.duration, workers=args.workers, scheduler=args.scheduler,
                       progress=lambda line: print(line, flush=True), controller=controller,
                       variants=tuple(args.variants or VARIANTS))
    print(Path(args.out, "table.md").read_text())
    print(f"wrote {args.out}/table.csv, table.md, figure.png, study.json; wall time "
          f"{s['wall_s']:.0f} s on {s['workers'] or 1} worker(s) ({s['where']})")
    return 0


def _run_tuning(args, params, comp, controller, methods) -> int:
    """``study tuning``: the Pareto front of ISE against wear (mdfpyomo.loop.tuning)."""
    from mdfpyomo.loop import tuning
    from mdfpyomo.loop.robustness import VARIANTS

    bad = [m for m in (methods or ()) if m not in tuning.SPACES]
    bad_v = [v for v in (args.variants or ()) if v not in VARIANTS]
    if bad or bad_v:
        raise UsageError(f"--methods: no tuning space for {bad[0]!r}; use "
                         f"{', '.join(tuning.SPACES)}" if bad else
                         f"--variants: unknown variant {bad_v[0]!r}; use {', '.join(VARIANTS)}")
    if args.points is not None and args.points < 0:
        raise UsageError(f"--points must be 0 or more, got {args.points}")
    try:
        space = tuning.parse_space(args.space)
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    unknown = sorted(set(space) - {k for d in tuning.SPACES.values() for k in d})
    if unknown:
        raise UsageError(f"--space: unknown setting {unknown[0]!r}; use K, mu, tau1, tau2, w_u")
    s = tuning.run_tuning(
        args.out, params, comp, methods=methods or tuning.DEFAULT_METHODS,
        n_points=tuning.DEFAULT_POINTS if args.points is None else args.points,
        seeds=args.seeds or tuning.DEFAULT_SEEDS,
        variants=tuple(args.variants or tuning.DEFAULT_VARIANTS),
        duration=args.duration or tuning.DEFAULT_DURATION, scenario=args.scenario,
        lhs_seed=args.lhs_seed, space=space,
        workers=args.workers, scheduler=args.scheduler,
        progress=lambda line: print(line, flush=True), controller=controller)
    print(Path(args.out, "tuning.md").read_text())
    print(f"wrote {args.out}/pareto.csv, points.csv, front.csv, front_METHOD.png, tuning.md, "
          f"study.json; wall time {s['wall_s']:.0f} s on {s['workers'] or 1} worker(s) "
          f"({s['where']})")
    return 0


def _add_study(sub) -> None:
    p = sub.add_parser("study", help="the paper's Table I (step test) or Table II (noise test), "
                                     "MIP against the smooth methods (mip), or the loop over "
                                     "controller models around a fit (robustness)",
                       description="Run every method of a table as independent closed loops "
                                   "through dask.distributed and write table.csv, table.md "
                                   "(beside the paper's values), figure.png and one folder "
                                   "per run (docs/compensation.md).")
    p.add_argument("table",
                   choices=("table1", "table2", "table2-paper", "mip", "mip-noise", "robustness",
                            "loops", "mip-gap", "tuning"),
                   help="table1: step test, 5 methods; table2: noise test, 4 methods x seeds; "
                        "table2-paper: the same with only the paper's noise processes "
                        "(sensors, T_hot, X before the cyclones); "
                        "mip: step test, the smooth methods, tanh-model and the MIP NMPC with "
                        "each solver (docs/mip.md); mip-noise: the same on the noise test "
                        "(default 5 seeds); robustness: the step test with controller "
                        "models around --params (tau x0.5..x2, K_f, gamma1, K_T off, jointly, "
                        "and the nominal file) x methods (docs/closed-loop.md); loops: the "
                        "methods on identified loops, LOOP.toml files after the name "
                        "(docs/own-process.md); mip-gap: the recorded MIQPs of folders "
                        "written by `loop --method mip --record-mip DIR`, solved to a proven "
                        "optimum, every answer's gap to it (docs/mip.md); tuning: the Pareto "
                        "front of ISE against flap travel and reversals over the compensation "
                        "settings, seeds and controller models (docs/compensation.md)")
    p.add_argument("models", nargs="*", metavar="LOOP.toml",
                   help="loops only: loop model files (`mdfpyomo stiction --write-model`); "
                        "mip-gap: the recorded folders")
    p.add_argument("--max-problems", type=int, default=40, metavar="N",
                   help="mip-gap only: problems per folder, evenly spaced (default 40)")
    p.add_argument("--gap-time-limit", type=number, default=300.0, metavar="S",
                   help="mip-gap only: time limit of one offline solve, s (default 300)")
    p.add_argument("--methods", nargs="+", default=None, metavar="METHOD",
                   help="run only these of the table's methods (default all; robustness: "
                        "perfect nocomp mpc-windup, and any --method of `loop`)")
    p.add_argument("--points", type=int, default=None, metavar="N",
                   help="tuning only: Latin-hypercube points per method besides the default "
                        "(default 8)")
    p.add_argument("--scenario", choices=("steps", "noise", "noise-paper"), default="steps",
                   help="tuning only: the test every point runs (default steps; the others "
                        "are Table II's)")
    p.add_argument("--lhs-seed", type=int, default=0, metavar="N",
                   help="tuning only: the Latin hypercube's seed (default 0)")
    p.add_argument("--space", action="append", default=[], metavar="NAME=LO:HI[:log]",
                   help="tuning only: replace a dimension of a method's space (K, mu, tau1, "
                        "tau2, w_u), or fix it with NAME=VALUE (repeatable)")
    p.add_argument("--variants", nargs="+", default=None, metavar="VARIANT",
                   help="robustness and tuning only (tuning default: fitted 'tau x1.5'): these controller models (default all: fitted, "
                        "'tau x0.5', 'tau x0.75', 'tau x1.5', 'tau x2', 'K_f -5%%', 'K_f +5%%', "
                        "'gamma1 -10%%', 'gamma1 +10%%', 'K_T -5%%', 'K_T +5%%', joint-slow, "
                        "joint-fast, nominal)")
    p.add_argument("--seeds", type=int, default=None, metavar="N",
                   help="seeds 0..N-1: of table2 and mip-noise the noise (default 5); of "
                        "table1 and mip the step times, seed 0 the paper's test and N >= 1 "
                        "moved step times (default 1: the paper's test alone)")
    p.add_argument("--duration", type=number, default=None, metavar="S",
                   help="simulated time per run, s (default: the scenario's 1800 s)")
    p.add_argument("--workers", type=int, default=None, metavar="N",
                   help="processes of the local dask cluster (default: min(runs, CPUs)); "
                        "0 runs everything in this process")
    p.add_argument("--scheduler", metavar="ADDRESS", default=None,
                   help="address of an existing dask scheduler, e.g. tcp://host:8786 "
                        "(instead of a local cluster)")
    p.add_argument("--params", metavar="FIT.toml", type=input_file("parameter file"),
                   help="controller model parameters (default: data/parameters/fitted_pde.toml)")
    _add_compensation_options(p)
    _add_estimator(p)
    add_out(p, "DIR", "study folder", folder=True,
            files=("table.csv", "table.md", "figure.png", "gap.png", "study.json"))
    add_quiet(p)
    p.set_defaults(func=_run_study)


def _run_study(args) -> int:
    if args.duration is not None and args.duration < 10:
        raise UsageError(f"--duration must be at least 10 s, got {args.duration:g}")
    if args.seeds is not None and args.seeds < 1:
        raise UsageError(f"--seeds must be at least 1, got {args.seeds}")
    if args.workers is not None and args.workers < 0:
        raise UsageError(f"--workers must be 0 or more, got {args.workers}")
    if args.table == "mip-gap":
        return _run_mip_gap(args)
    if args.table == "loops":
        from mdfpyomo.loop.model_cli import run_loops_study

        return run_loops_study(args)
    if args.models:
        raise UsageError(f"{args.models[0]}: loop model files go with `study loops` only")
    comp, controller = _compensation(args)
    if args.estimator != "offset-free":
        controller["estimator"] = args.estimator
    from mdfpyomo.loop.tables import run_table

    params = args.params or DEFAULT_CONTROLLER_PARAMS
    from mdfpyomo.loop.tables import check_methods

    methods = tuple(args.methods) if args.methods else None
    if args.table == "robustness":
        return _run_robustness(args, params, comp, controller, methods)
    if args.table == "tuning":
        return _run_tuning(args, params, comp, controller, methods)
    if args.variants or args.space or args.points is not None or args.scenario != "steps":
        raise UsageError("--variants, --space, --points and --scenario apply to the robustness "
                         "or tuning study only")
    try:
        check_methods(args.table, methods)
    except ValueError as exc:
        raise UsageError(f"--methods: {exc}") from None
    s = run_table(args.table, args.out, params, comp, seeds=args.seeds, duration=args.duration,
                  workers=args.workers, scheduler=args.scheduler, methods=methods,
                  progress=lambda line: print(line, flush=True), controller=controller)
    print(Path(args.out, "table.md").read_text())
    gap = ", gap.png" if Path(args.out, "gap.png").exists() and s["seeds"] > 1 else ""
    print(f"wrote {args.out}/table.csv, table.md, figure.png{gap}, study.json; wall time "
          f"{s['wall_s']:.0f} s on {s['workers'] or 1} worker(s) ({s['where']})")
    return 0


def _run_mip_gap(args) -> int:
    """``study mip-gap DIR...``: the certificate of docs/mip.md."""
    if not args.models:
        raise UsageError("mip-gap needs folders recorded by `loop --method mip --record-mip DIR`")
    if args.max_problems < 1:
        raise UsageError(f"--max-problems must be at least 1, got {args.max_problems}")
    from mdfpyomo.control.mip_gap import run_mip_gap

    try:
        run_mip_gap([Path(d) for d in args.models], Path(args.out), args.max_problems,
                    time_limit=args.gap_time_limit, progress=lambda line: print(line, flush=True))
    except FileNotFoundError as exc:
        raise UsageError(str(exc)) from None
    print(Path(args.out, "mip_gap.md").read_text())
    print(f"wrote {args.out}/mip_gap.csv, mip_gap.md")
    return 0


def _add_stiction(sub) -> None:
    from mdfpyomo.loopid.cli import add_parser

    add_parser(sub)


def _add_doctor(sub) -> None:
    from mdfpyomo.doctor import add_parser

    add_parser(sub)


def _add_live(sub) -> None:
    from mdfpyomo.live.cli import add_parsers

    add_parsers(sub)  # serve, run, certs (docs/deployment.md)


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of the ``mdfpyomo`` command."""
    parser = _Parser(prog="mdfpyomo", description=DESCRIPTION, epilog=EPILOG)
    parser.add_argument("--version", action="version",
                        version=f"mdfpyomo {package_version()}")
    sub = parser.add_subparsers(dest="command", required=True, title="commands",
                                metavar="COMMAND")
    _add_simulate(sub)
    _add_fit(sub)
    _add_loop(sub)
    _add_study(sub)
    _add_stiction(sub)
    _add_doctor(sub)
    _add_live(sub)
    return parser


def _error_exit(exc: Exception, args) -> int:
    """Print one line for an error the user can act on and return the exit code.

    Anything else is raised again, with its traceback: it is a bug.
    """
    # imported here: a bad command line does not wait for pandas and Pyomo
    from mdfpyomo.logs import LogError
    from mdfpyomo.solver import SolverUnavailable

    if isinstance(exc, (UsageError, ParameterError, LogError, PathError)):
        print(f"mdfpyomo: error: {exc}", file=sys.stderr)
        return 2
    if isinstance(exc, SolverUnavailable):
        print(f"mdfpyomo: error: {exc} (`mdfpyomo doctor` checks the set-up)", file=sys.stderr)
        return 1
    if isinstance(exc, OSError):
        # an output that could not be written after all (disk full, folder removed);
        # a failed write often does not say which file it was
        outputs = [getattr(args, k, None) for k in ("out", "plot", "out_params")]
        where = exc.filename or ", ".join(o for o in outputs if o)
        print(f"mdfpyomo: error: {where}: cannot write ({exc.strerror or exc})",
              file=sys.stderr)
        return 1
    raise exc


def main(argv: list[str] | None = None) -> int:
    """Entry point; returns the exit code."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:
        # --help, --version or a one-line usage error (_Parser.error): the
        # code is returned like any other, so main() is callable in-process
        return int(exc.code or 0)
    # Ctrl-C / SIGTERM anywhere in the run, error reporting included: one
    # line, exit 130 / 143 (mdfpyomo.interrupt); Interrupted is a
    # BaseException, so _run_command's ``except Exception`` does not see it
    return interrupt.run(lambda: _run_command(args))


def _run_command(args) -> int:
    """Run the chosen command; a user error is one line (:func:`_error_exit`)."""
    quiet = getattr(args, "quiet", False)
    try:
        with contextlib.redirect_stdout(io.StringIO()) if quiet else contextlib.nullcontext():
            return args.func(args)
    except Exception as exc:
        return _error_exit(exc, args)


if __name__ == "__main__":
    sys.exit(main())
