"""``mdfpyomo loop --model LOOP.toml`` and ``mdfpyomo study loops LOOP.toml...``: the methods on a
loop that ``mdfpyomo stiction --write-model`` identified (:mod:`mdfpyomo.loop.identified_loop`)."""

from __future__ import annotations

from pathlib import Path

from mdfpyomo.paths import PathError


def run_model(args) -> int:
    """``loop --model``: one method on the loop's plant; writes the run folder."""
    from mdfpyomo.loop.identified_loop import (loop_config, run_identified_loop,
                                               write_model_run)
    from mdfpyomo.loop.process_loop import MODEL_METHODS
    from mdfpyomo.process.loop_model import read_loop_model

    if args.method not in MODEL_METHODS:
        raise PathError(f"--method {args.method} does not run on a loop model; use "
                        f"{', '.join(MODEL_METHODS)}")
    dryer_only = [flag for flag, on in (("--scenario", args.scenario != "steps"),
                                        ("--fault", bool(args.fault)),
                                        ("--params", args.params is not None),
                                        ("--estimator", args.estimator != "offset-free"))
                  if on]
    if dryer_only:
        raise PathError(f"{dryer_only[0]} is the dryer's; with --model the loop's own model "
                        "and plant are used")
    if args.method == "mip" and args.solver != "scip":
        raise PathError(f"--solver {args.solver}: on a loop model the MIP is solved by scip")
    lm = read_loop_model(args.model)
    comp = _compensation_settings(args)
    cfg = loop_config(lm, args.method, compensation=comp, mip_time_limit=args.mip_time_limit)
    res = run_identified_loop(lm, args.method, seed=args.seed, duration=args.duration,
                              progress=not args.quiet, cfg=cfg)
    run = {"model": str(args.model), "method": args.method, "seed": args.seed,
           "duration": args.duration}
    out = write_model_run(res, args.out, title=f"{lm.name}: {args.method}", run=run)
    m = res.metrics
    print(f"ISE={m['ISE']:.4g} max_window_offset={m['max_window_offset_PV']:.3g} "
          f"(noise {m['noise_PV']:.3g}) travel={m['travel_valve']:.4g} "
          f"reversals={m['reversals_valve']} moves={m['moves_valve']} "
          f"cpu_nmpc_median_s={m['cpu_nmpc_median_s']:.3g} solver_failures={m['solver_failures']}")
    print(f"wrote {out}/timeseries.csv, metrics.json, figure.png")
    return 0


def _compensation_settings(args):
    from mdfpyomo.stiction.settings import PROCESS_COMPENSATION_TOML, load_compensation

    settings = {}
    for text in args.set:
        name, _, value = text.partition("=")
        if name.strip() == "f_s":
            raise PathError("--set f_s: with --model the band is the loop file's [valve] f_s")
        settings[name.strip()] = value.strip()
    return load_compensation(args.compensation or PROCESS_COMPENSATION_TOML, settings)


def run_loops_study(args) -> int:
    """``study loops MODEL.toml...``: methods x models x seeds through dask; one table."""
    from mdfpyomo.loop.loop_study import DEFAULT_METHODS, run_loops_study as run
    from mdfpyomo.loop.process_loop import MODEL_METHODS

    if not args.models:
        raise PathError("study loops needs loop model files (mdfpyomo stiction --write-model)")
    for f in args.models:
        if not Path(f).is_file():
            raise PathError(f"{f}: no such loop model file")
    methods = tuple(args.methods) if args.methods else DEFAULT_METHODS
    bad = [m for m in methods if m not in MODEL_METHODS]
    if bad:
        raise PathError(f"--methods: {bad[0]!r} does not run on a loop model; use "
                        f"{', '.join(MODEL_METHODS)}")
    s = run(args.models, args.out, methods=methods, seeds=args.seeds or 1,
            duration=args.duration, workers=args.workers, scheduler=args.scheduler,
            compensation=_compensation_settings(args),
            progress=None if args.quiet else (lambda line: print(line, flush=True)))
    print(Path(args.out, "table.md").read_text())
    print(f"wrote {args.out}/table.csv, table.md, study.json and one folder per run; wall "
          f"time {s['wall_s']:.0f} s on {s['workers'] or 1} worker(s) ({s['where']})")
    return 0
