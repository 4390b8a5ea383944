"""Many loops through dask: one task per file, the report written by the caller.

A task reads and identifies one file (:func:`run_file`) and returns a plain dict
(the row of stiction.csv, the error if the file could not be used, and the
series the figure needs), so that a remote scheduler's workers need no access
to the output folder.  ``workers = 0`` runs the files in this process; by
default a ``dask.distributed`` LocalCluster of min(files, CPUs) single-threaded
processes, or an existing scheduler given its address (as
:func:`mdfpyomo.loop.tables.run_table`).
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict
from pathlib import Path

import numpy as np

from mdfpyomo.loopid.identify import IdentConfig, identify
from mdfpyomo.loopid.reader import LoopError, read_loop
from mdfpyomo.parallel import run_tasks

#: Loop files a folder argument contributes (not recursive).
SUFFIXES = (".txt", ".csv", ".tsv")


def expand_paths(paths) -> list[Path]:
    """Files and folders -> files: a folder gives its *.txt, *.csv, *.tsv, sorted."""
    files = []
    for p in map(Path, paths):
        if p.is_dir():
            files += sorted(f for f in p.iterdir() if f.is_file() and f.suffix.lower() in SUFFIXES)
        else:
            files.append(p)
    return files


def run_file(path: str, cfg: IdentConfig) -> dict:
    """Read and identify one file; a bad file is ``{"error": one line}``, never an exception."""
    t = time.perf_counter()
    try:
        log = read_loop(path)
        r = identify(log, cfg)
    except LoopError as exc:
        return {"path": str(path), "error": str(exc), "wall_s": time.perf_counter() - t}
    except (ArithmeticError, ValueError, np.linalg.LinAlgError) as exc:
        # data the fit cannot handle must not end the batch: one line, like a bad file
        return {"path": str(path), "error": f"{path}: identification failed "
                f"({type(exc).__name__}: {str(exc)[:100]})", "wall_s": time.perf_counter() - t}
    return {"path": str(path), "error": "", "tag": log.tag, "loop_kind": log.kind,
            "process": r.process, "score": r.score, "sticky": bool(r.sticky), "f_s": r.f_s,
            "f_s_lo": r.f_s_lo, "f_s_hi": r.f_s_hi, "method": r.method, "notes": r.notes,
            "valve_model": r.valve_model, "S": r.S, "J": r.J, "f_s_model1": r.f_s_model1,
            "load": r.load, "osc_amp": r.osc_amp, "osc_period": r.osc_period,
            "noise_model": r.noise_model, "score_load": r.score_load,
            "n_manual": log.n_manual, "n_total": log.n_total, "segment": log.segment,
            "params": {k: v for k, v in r.params.items() if k != "theta"},
            "series": {"time_s": log.time_s.tolist(), "op": log.op.tolist(),
                       "pv": log.pv.tolist(), "sp": log.sp.tolist(),
                       "pv_sim": r.pv_sim.tolist(), "x_sim": r.x_sim.tolist(),
                       "pv_lin": r.pv_lin.tolist()},
            "wall_s": time.perf_counter() - t}


def _run_file(task):
    """:func:`run_file` of one ``(path, cfg)`` task."""
    return run_file(*task)


def run_files(files, cfg: IdentConfig, workers: int | None = None,
              scheduler: str | None = None, progress=print) -> tuple[list[dict], dict]:
    """Identify every file; returns (results in the files' order, summary).

    Parameters
    ----------
    files : loop files.
    cfg : the identification's options.
    workers : LocalCluster processes (default min(files, CPUs)); 0: in this process.
    scheduler : address of an existing dask scheduler (``workers`` is then ignored).
    progress : called with one line per finished file.
    """
    files = [str(f) for f in files]
    t0 = time.perf_counter()
    results: dict[str, dict] = {}

    def finished(res: dict) -> None:
        results[res["path"]] = res
        what = (f"error: {res['error']}" if res["error"] else
                f"{res['process']}, score {res['score']:.3g}, f_s {res['f_s']:.3g} %")
        progress(f"[{len(results)}/{len(files)}] {res['path']}: {what} "
                 f"({res['wall_s']:.1f} s)")

    n_workers, where = run_tasks(_run_file, [(f, cfg) for f in files], finished,
                                 workers if len(files) > 1 else 0, scheduler,
                                 single_thread_blas=True)
    wall = time.perf_counter() - t0
    summary = {"files": len(files), "failed": sum(bool(r["error"]) for r in results.values()),
               "wall_s": wall, "workers": n_workers, "where": where, "config": asdict(cfg)}
    return [results[f] for f in files], summary


def display_names(paths: list[str]) -> list[str]:
    """The ``file`` column: the file's name, or its path where two names collide."""
    names = [Path(p).name for p in paths]
    return [n if names.count(n) == 1 else p for n, p in zip(names, paths)]


def finite(v) -> bool:
    return isinstance(v, (int, float)) and math.isfinite(v)
