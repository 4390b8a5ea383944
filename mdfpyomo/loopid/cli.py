"""The ``mdfpyomo stiction`` sub-command: is a valve sticky, and how large is f_s?

::

    mdfpyomo stiction PATH... [--out DIR] [--workers N | --scheduler ADDRESS]
                      [--write-params FILE.toml] [--write-model LOOP.toml]
                      [--threshold SCORE]
                      [--threshold-integrating SCORE]
                      [--process auto|fopdt|integrating] [--refine gdp|none|smooth] [--quiet]

PATH: loop logs (the historian export or a plain CSV, :mod:`mdfpyomo.loopid.reader`)
or folders of them.  Writes DIR/stiction.csv (``file, kind, score, sticky, f_s,
f_s_lo, f_s_hi``), DIR/stiction.md and DIR/figures/NAME.png.

A file that cannot be used is one line ``mdfpyomo: error: FILE: ...`` on stderr
and a row of kind ``error`` in stiction.csv; the other files still run.  The
exit code is 0 if at least one file was identified, 2 if every file failed (a
batch with some bad files is still a result).  ``--write-params`` writes the f_s
found into a controller parameter file's ``[stiction]`` table, keeping the
file's other values; it needs exactly one identified loop.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from mdfpyomo.options import add_quiet, number
from mdfpyomo.parameters import ParameterError
from mdfpyomo.paths import PathError

#: Files the command writes into its --out folder.
FILES = ("stiction.csv", "stiction.md")


def _workers(text: str) -> int:
    """--workers: a count of processes, 0 or more (0: everything in this process)."""
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
    if n < 0:
        raise argparse.ArgumentTypeError(f"--workers must be 0 or more, got {n}")
    return n


def add_parser(subparsers) -> None:
    """Add the ``stiction`` sub-command to the ``mdfpyomo`` parser."""
    from mdfpyomo.paths import output_dir

    p = subparsers.add_parser(
        "stiction", help="detect valve stiction and estimate f_s from OP/PV/SP loop logs",
        description="Fit each loop's process (FOPDT or integrator + dead time) with and "
                    "without the valve's stiction model (1) from OP to PV; the score compares "
                    "the two fits, f_s comes with a profile-likelihood interval "
                    "(docs/stiction-id.md).")
    p.add_argument("paths", nargs="+", metavar="PATH",
                   help="loop logs (historian export or CSV time_s, OP, PV, SP[, MODE]) or "
                        "folders of them (*.txt, *.csv, *.tsv)")
    p.add_argument("--out", default="stiction", metavar="DIR",
                   type=output_dir("report folder", FILES),
                   help=f"report folder: {', '.join(FILES)}, figures/ (created if missing; "
                        "default ./stiction)")
    where = p.add_mutually_exclusive_group()
    where.add_argument("--workers", type=_workers, default=None, metavar="N",
                       help="processes of the local dask cluster (default: min(files, "
                            "CPUs)); 0 runs everything in this process")
    where.add_argument("--scheduler", metavar="ADDRESS", default=None,
                       help="address of an existing dask scheduler, e.g. tcp://host:8786")
    p.add_argument("--write-model", metavar="LOOP.toml", default=None,
                   help="write the identified loop as a model (process kind and parameters, "
                        "dead time, noise, f_s, operating range, the loop's PI) for "
                        "`mdfpyomo loop --model`; needs one identified loop "
                        "(docs/own-process.md)")
    p.add_argument("--write-params", metavar="FILE.toml", default=None,
                   help="write the f_s found into FILE's [stiction] table (created if "
                        "missing; its other values kept); needs one identified loop")
    p.add_argument("--threshold", type=number, default=None, metavar="SCORE",
                   help="score above which a self-regulating loop is sticky (default 4 "
                        "with --load-check select or veto, 6 with report or off)")
    p.add_argument("--threshold-integrating", type=number, default=None, metavar="SCORE",
                   help="that of an integrating (level) loop (default 4; 10 with report "
                        "or off)")
    p.add_argument("--process", choices=("auto", "fopdt", "integrating"), default="auto",
                   help="process model: auto (L loops integrating, F/P/PD/T FOPDT, else by "
                        "fit; default), fopdt or integrating")
    p.add_argument("--refine", choices=("none", "smooth", "gdp"), default="gdp",
                   help="refine the grid's f_s of a sticky loop in Pyomo: gdp = the "
                        "disjunctions of model (1) over a window (Gurobi, the default), "
                        "smooth = model (2)-(3) with continuation (Ipopt), none = the grid "
                        "alone; docs/stiction-id.md")
    p.add_argument("--load-check", choices=("select", "veto", "report", "off"),
                   default="select",
                   help="the drifting-load model: select = the disturbance model (the "
                        "grid's or the drifting load's) by the BIC of the fits without "
                        "stiction, score and f_s from it (the default); veto = a sticky "
                        "loop's score is the lower of the two; report = both kept, the "
                        "grid's score decides; off = not computed; docs/stiction-id.md")
    add_quiet(p)
    p.set_defaults(func=run)


def run(args) -> int:
    """Run the sub-command; returns the exit code."""
    from mdfpyomo.loopid.batch import expand_paths, run_files
    from mdfpyomo.loopid.identify import IdentConfig
    from mdfpyomo.loopid.report import write_report

    # PathError: the one-line error of mdfpyomo.cli (not its UsageError, which
    # would make mdfpyomo.cli and this module import each other)
    for p in args.paths:
        if not Path(p).exists():
            raise PathError(f"{p}: no such file or folder")
    files = expand_paths(args.paths)
    if not files:
        raise PathError(f"{', '.join(args.paths)}: no loop files (*.txt, *.csv, *.tsv)")
    out = Path(args.out)
    cfg_kw = {"process": args.process, "refine": args.refine, "load_check": args.load_check}
    # the thresholds of the score the --load-check mode gives (IdentConfig.threshold_of)
    by_load = args.load_check in ("select", "veto")
    if args.threshold is not None:
        cfg_kw["threshold_load" if by_load else "threshold"] = args.threshold
    if args.threshold_integrating is not None:
        cfg_kw["threshold_load_integrating" if by_load else "threshold_integrating"] = \
            args.threshold_integrating
    cfg = IdentConfig(**cfg_kw)
    results, summary = run_files(files, cfg, workers=args.workers, scheduler=args.scheduler,
                                 progress=lambda line: print(line, flush=True))
    for r in results:
        if r["error"]:
            print(f"mdfpyomo: error: {r['error']}", file=sys.stderr)
    write_report(results, summary, out, cfg)
    ok = [r for r in results if not r["error"]]
    print(f"wrote {out}/stiction.csv, stiction.md, figures/ ({len(ok)} of {len(results)} "
          f"loops identified; {summary['wall_s']:.1f} s, {summary['where']})")
    if args.write_params and ok:
        write_f_s(args.write_params, ok)
    if args.write_model and ok:
        write_model(args.write_model, ok)
    if not ok:
        return 2
    return 0


def write_model(path: str, ok: list[dict]) -> None:
    """Write the one identified loop as a loop-model TOML (:mod:`mdfpyomo.process.loop_model`)."""
    from mdfpyomo.process.identified import loop_model_from_result
    from mdfpyomo.process.loop_model import write_loop_model

    if len(ok) != 1:
        raise ParameterError(f"--write-model {path}: {len(ok)} loops identified; a loop "
                             "model needs exactly one")
    lm = loop_model_from_result(ok[0])
    write_loop_model(lm, path, header=f"loop model written by `mdfpyomo stiction "
                     f"{ok[0]['path']} --write-model` (docs/own-process.md)")
    print(f"wrote {path}: {lm.kind}, K {lm.K:.4g}, T {lm.T:.4g} s, dead time {lm.delay} "
          f"samples, f_s {lm.f_s:.3g} %, noise {lm.noise:.3g}")


def write_f_s(path: str, ok: list[dict]) -> None:
    """Merge the one identified loop's f_s into the parameter file ``path``."""
    from mdfpyomo.parameters import read_toml, write_parameters_toml

    if len(ok) != 1:
        raise ParameterError(f"--write-params {path}: {len(ok)} loops identified; the "
                             "controller's f_s needs exactly one")
    r = ok[0]
    if not math.isfinite(r["f_s"]):
        raise ParameterError(f"--write-params {path}: no finite f_s for {r['path']}")
    values = {}
    if Path(path).exists():
        data = read_toml(Path(path))
        for table, entries in data.items():
            if not isinstance(entries, dict):
                raise ParameterError(f"{path}: {table!r} is not a table; expected [dryer], "
                                     "[operating], [stiction]")
            values.update(entries)
    values["f_s"] = float(r["f_s"])
    verdict = "sticky" if r["sticky"] else "NOT sticky at the threshold; f_s is the best fit"
    write_parameters_toml(values, path, header=f"f_s from `mdfpyomo stiction {r['path']}` "
                          f"(score {r['score']:.3g}, {verdict}; interval {r['f_s_lo']:.3g} .. "
                          f"{r['f_s_hi']:.3g} %)")
    print(f"wrote f_s = {r['f_s']:.4g} % into {path} [stiction]")
