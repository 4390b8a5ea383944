"""The ``mdfpyomo fit`` sub-command: least-squares fit of a plant log.

::

    mdfpyomo fit LOG.csv [--params K_f K_T gamma1 ...] [--holdout FRACTION]
                 [--fix NAME=VALUE ...] [--fill-gaps SECONDS] [--x0 constant|nominal]
                 [--x0-segment SECONDS | --x0-segments N | --x0-breaks T1,T2,...]
                 [--intervals hessian|hac|bootstrap] [--boot N] [--block SECONDS]
                 [--seed N] [--workers N] [--scheduler ADDRESS]
                 [--sigma OUTPUT=STD ...] [--base-params FILE.toml]
                 [--allow-range COLUMN=LO:HI ...] [--allow-unidentifiable]
                 --out FIT.json [--plot FIT.png] [--out-params FILE.toml] [--quiet]

A bad log or option is a one-line ``mdfpyomo: error: ...`` with exit code 2
(``LogError`` / ``ParameterError``, turned into that by ``mdfpyomo.cli``);
a fit that Ipopt cannot solve is a one-line error with exit code 1. Every
path is checked when the command line is read (:mod:`mdfpyomo.paths`).
Only the bootstrap draws at random: ``--seed`` seeds its blocks.

A log whose flaps never move (``mdfpyomo.logs.unmoved_flaps``) cannot tell
K_f, K_T and gamma1 apart from X0 and from each other: only their combined
effect on the output levels shows.  Fitting any of them from such a log is
a one-line ``mdfpyomo: warning: ...`` and exit code 2, unless
``--allow-unidentifiable`` is given (then the warning is printed and the fit
runs).
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from mdfpyomo.options import add_out, add_quiet, add_seed, number
from mdfpyomo.parameters import ParameterError
from mdfpyomo.paths import check_distinct, input_file, output_file


#: The ``--params`` help. It names ``fit.DEFAULT_PARAMS`` and ``fit.ESTIMABLE``
#: as text because importing them loads the model (seconds) for every command
#: line, even a bad one; tests/test_cli.py checks that the two agree.
PARAMS_HELP = ("parameters to estimate (default: K_f K_T gamma1; "
               "estimable: K_f, K_T, gamma1, tau, U, T_fin, X0, f_s)")


def add_parser(subparsers) -> None:
    """Add the ``fit`` sub-command to the ``mdfpyomo`` parser."""
    p = subparsers.add_parser(
        "fit", help="fit model parameters to a plant log (least squares, confidence intervals)",
        description="Least-squares fit of the grey-box model to a plant log: the logged flap "
                    "positions and disturbances drive the model, X_f, T_in, T_out and F_in are "
                    "fitted with weights 1/sigma^2.")
    p.add_argument("log", metavar="LOG.csv", type=input_file("log file"),
                   help="plant log (docs/logs.md schema)")
    p.add_argument("--params", nargs="+", default=None, metavar="NAME", help=PARAMS_HELP)
    p.add_argument("--holdout", type=number, default=0.0, metavar="FRACTION",
                   help="keep the last FRACTION of the log out of the fit and predict it")
    p.add_argument("--fix", action="append", default=[], metavar="NAME=VALUE",
                   help="hold a parameter at VALUE (repeatable), e.g. --fix X0=48")
    p.add_argument("--fill-gaps", type=number, default=None, metavar="SECONDS",
                   help="bridge gaps of at most SECONDS in the log (default: a gap is an error)")
    p.add_argument("--x0", choices=("constant", "nominal"), default="constant",
                   help="the unmeasured inlet moisture X0: estimate one constant (default) or "
                        "hold it at the operating point's value (or --fix X0=VALUE)")
    p.add_argument("--x0-segment", type=number, default=None, metavar="SECONDS",
                   help="estimate X0 piecewise constant over segments of SECONDS "
                        "(slowly varying; default: one constant)")
    p.add_argument("--x0-segments", type=int, default=None, metavar="N",
                   help="estimate X0 piecewise constant over N equal segments of the fitted part")
    p.add_argument("--x0-breaks", type=_breaks, default=None, metavar="T1,T2,...",
                   help="estimate X0 piecewise constant, stepping at these times (s from the "
                        "log's first row)")
    p.add_argument("--intervals", choices=INTERVALS, default=DEFAULT_INTERVALS,
                   help="confidence intervals: hac (default; sandwich covariance with the "
                        "residuals' autocorrelation, Bartlett kernel, Andrews bandwidth), "
                        "bootstrap (moving-block, refits on dask) or hessian (reduced Hessian, "
                        "assumes white noise)")
    p.add_argument("--boot", type=int, default=50, metavar="N",
                   help="bootstrap refits (with --intervals bootstrap; default 50)")
    p.add_argument("--block", type=number, default=None, metavar="SECONDS",
                   help="bootstrap block length, s (default: the HAC bandwidth)")
    add_seed(p, "the bootstrap's block draws")
    p.add_argument("--workers", type=int, default=None, metavar="N",
                   help="bootstrap: dask LocalCluster processes (default min(N, CPUs); 0 refits "
                        "in this process)")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="bootstrap: address of an existing dask scheduler (e.g. "
                        "tcp://host:8786) instead of a LocalCluster")
    p.add_argument("--sigma", action="append", default=[], metavar="OUTPUT=STD",
                   help="noise standard deviation of an output, log units (repeatable; "
                        "defaults: T_in 0.5, T_out 0.3, F_in 0.3, X_f 0.05)")
    p.add_argument("--base-params", metavar="FILE.toml", default=None,
                   type=input_file("parameter file"),
                   help="parameter file with the model constants and initial guesses "
                        "(default: nominal)")
    p.add_argument("--allow-range", action="append", default=[], metavar="COLUMN=LO:HI",
                   help="widen the plausible range of a log column, in its units "
                        "(repeatable; ranges in docs/logs.md)")
    p.add_argument("--allow-unidentifiable", action="store_true",
                   help="fit K_f, K_T, gamma1 even from a log whose flaps never move "
                        "(warns instead of stopping)")
    add_out(p, "FIT.json", "fit report")
    p.add_argument("--plot", metavar="FIT.png", default=None, type=output_file("figure"),
                   help="figure of measured vs predicted outputs")
    p.add_argument("--out-params", metavar="FILE.toml", default=None,
                   type=output_file("parameter file"),
                   help="write the fitted parameters as a TOML the model loads")
    add_quiet(p)
    p.set_defaults(func=run)


def _parse_sigma(items: list[str]) -> dict[str, float]:
    from mdfpyomo.logs import MEASUREMENT_NOISE_STD

    sigma = dict(MEASUREMENT_NOISE_STD)
    for text in items:
        name, eq, value = text.partition("=")
        name = name.strip()
        if not eq or name not in sigma:
            raise ParameterError(f"--sigma {text!r}: expected OUTPUT=STD with OUTPUT one of "
                                 f"{', '.join(sigma)}")
        try:
            v = float(value)
        except ValueError:
            raise ParameterError(f"--sigma {text!r}: {value!r} is not a number") from None
        if not 0 < v < math.inf:
            raise ParameterError(f"--sigma {text!r}: the standard deviation must be a positive "
                                 "finite number")
        sigma[name] = v
    return sigma


#: ``--intervals`` choices and default; as text for the reason of PARAMS_HELP
#: (tests/test_cli.py checks them against fit.INTERVAL_METHODS and FitConfig).
INTERVALS = ("hessian", "hac", "bootstrap")
DEFAULT_INTERVALS = "hac"


def _breaks(text: str) -> tuple:
    """``--x0-breaks`` T1,T2,...: increasing times, s."""
    try:
        values = tuple(float(x) for x in text.split(",") if x.strip())
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: expected comma-separated times in s, "
                                         "e.g. 1200,7200") from None
    if not values or not all(math.isfinite(v) for v in values):
        raise argparse.ArgumentTypeError(f"{text!r}: expected finite times in s, e.g. 1200,7200")
    return values


#: Parameters that only flap moves separate (module docstring).
FLAP_PARAMS = ("K_f", "K_T", "gamma1")


def identifiability_warning(df, path, params, fixed) -> str | None:
    """One line saying why K_f, K_T, gamma1 are not identifiable, or None.

    Parameters
    ----------
    df : the log read by :func:`mdfpyomo.logs.read_log`.
    path : its file, for the message.
    params : names to estimate; fixed : names held by ``--fix``.
    """
    from mdfpyomo.logs import FLAP_MOVE_BAND, unmoved_flaps

    still = unmoved_flaps(df)
    hit = [n for n in FLAP_PARAMS if n in params and n not in fixed]
    if len(still) < 2 or not hit:
        return None
    return (f"{path}: columns 'a_c_pos' and 'a_f_pos' never move (by more than "
            f"{FLAP_MOVE_BAND:g} %), so {', '.join(hit)} are not identifiable from this log "
            f"(it shows only their joint effect on the output levels); fit fewer parameters "
            f"(--params X0), hold them (--fix NAME=VALUE), or pass --allow-unidentifiable")


def run(args) -> int:
    """Run ``mdfpyomo fit``; returns the exit code."""
    check_distinct({"--out": args.out, "--plot": args.plot, "--out-params": args.out_params},
                   {"LOG.csv": args.log, "--base-params": args.base_params})
    from mdfpyomo.estimation import report
    from mdfpyomo.estimation.fit import (DEFAULT_PARAMS, BootstrapConfig, FitConfig, FitError,
                                         fit_log)
    from mdfpyomo.logs import parse_range, read_log
    from mdfpyomo.parameters import load_parameters, parse_assignment

    fixed = dict(parse_assignment(text, "--fix") for text in args.fix)
    cfg = FitConfig(params=tuple(args.params or DEFAULT_PARAMS), holdout=args.holdout,
                    sigma=tuple(_parse_sigma(args.sigma).items()),
                    x0=args.x0, x0_segment=args.x0_segment, x0_segments=args.x0_segments,
                    x0_breaks=args.x0_breaks or (), intervals=args.intervals,
                    bootstrap=BootstrapConfig(n_boot=args.boot, block_s=args.block,
                                              seed=args.seed, workers=args.workers,
                                              scheduler=args.scheduler))
    if cfg.x0_piecewise and args.x0 == "nominal":
        raise ParameterError("X0 segments estimate X0: they cannot go with --x0 nominal")
    params = load_parameters(args.base_params)
    ranges = dict(parse_range(text) for text in args.allow_range)
    df, info = read_log(args.log, fill_gaps=args.fill_gaps, ranges=ranges,
                        positions="optional")
    warning = identifiability_warning(df, args.log, cfg.params, fixed)
    if warning:
        print(f"mdfpyomo: warning: {warning}", file=sys.stderr)
        if not args.allow_unidentifiable:
            return 2
    if info.n_filled:
        cols = ", ".join(f"{c} {n}" for c, n in info.filled.items())
        print(f"{args.log}: filled {info.n_filled} samples ({cols})")
    try:
        result = fit_log(df, params, cfg, info, fixed=fixed)
    except FitError as exc:
        print(f"mdfpyomo: error: {args.log}: {exc}", file=sys.stderr)
        return 1
    report.write_json(result, cfg, args.out)
    print(report.table(result))
    print(f"wrote {args.out}")
    if args.plot:
        report.plot(result, args.plot, title=str(args.log))
        print(f"wrote {args.plot}")
    if args.out_params:
        Path(args.out_params).parent.mkdir(parents=True, exist_ok=True)
        report.write_params_toml(result, args.out_params, source=str(args.log), held=fixed)
        print(f"wrote {args.out_params}")
    return 0
