"""Files of a closed-loop run: ``timeseries.csv``, ``figure.png``, ``metrics.json``.

Each file is written whole or not at all (:mod:`mdfpyomo.atomic`), and
``metrics.json`` last: a folder with ``metrics.json`` holds a complete run
(:func:`run_complete`), which is how a study rerun knows what to skip.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

from mdfpyomo.atomic import replacing, write_text
from mdfpyomo.logs import LOG_COLUMNS
from mdfpyomo.loop.metrics import WEAR_KEYS, flap_wear, window_offsets
from mdfpyomo.plots import plot_closed_loop

#: Keys of metrics.json, in this order.
METRIC_KEYS = ("ISE", "IAE5", "IAE3", "Te95_s", "cpu_nmpc_mean_s", "cpu_nmpc_max_s",
               "cpu_mhe_mean_s", "moves_a_c", "moves_a_f", "deadline_misses", "solver_failures")
#: The wear measures beside them (travel, reversals per flap); a metrics.json
#: written before they existed gets them from its timeseries.csv (:func:`read_run`).
WEAR_METRIC_KEYS = tuple(WEAR_KEYS)


def _json_number(v):
    return None if isinstance(v, float) and math.isnan(v) else v


def write_run(result, out: str | Path, title: str = "", run: dict | None = None) -> Path:
    """Write a LoopResult to folder ``out``; returns the folder.

    ``run`` (JSON-friendly: method, scenario, duration, ...) is stored as
    metrics.json's ``run``, so that a rerun can tell whether the folder holds
    the same run (:func:`same_run`).
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    ts = result.timeseries
    cols = list(LOG_COLUMNS) + [c for c in ts.columns if c not in LOG_COLUMNS]
    with replacing(out / "timeseries.csv") as tmp:
        ts[cols].to_csv(tmp, index=False, float_format="%.10g", lineterminator="\n")
    plot_closed_loop(ts, out / "figure.png", title=title, events=result.events)
    metrics = {k: _json_number(result.metrics[k]) for k in METRIC_KEYS}
    metrics.update({k: _json_number(v) for k, v in flap_wear(ts).items()})
    extra = {k: _json_number(v) for k, v in result.metrics.items()
             if k not in metrics and k != "faults"}
    offsets = window_offsets(ts, result.events)
    doc = {**metrics, "extra": extra,
           "offset_last_30s": offsets.to_dict(orient="records"), "events_s": result.events,
           "faults": result.metrics.get("faults", {}), "run": run or {}}
    write_text(out / COMPLETE_MARKER, json.dumps(doc, indent=1) + "\n")
    return out


#: The file written last by :func:`write_run`.
COMPLETE_MARKER = "metrics.json"


def run_complete(out: str | Path) -> bool:
    """True if folder ``out`` holds a complete run (its metrics.json exists)."""
    return (Path(out) / COMPLETE_MARKER).is_file()


def same_run(out: str | Path, run: dict) -> bool:
    """True if folder ``out`` holds a complete run stored with this ``run``."""
    if not run_complete(out):
        return False
    # compared as JSON reads it back (tuples become lists)
    stored = json.loads((Path(out) / COMPLETE_MARKER).read_text()).get("run")
    return stored == json.loads(json.dumps(run))


def read_run(out: str | Path):
    """The LoopResult of a complete run written by :func:`write_run` to ``out``.

    The metrics are those of metrics.json (its ``extra`` merged in; NaN where
    the file has null); the wear measures of a file written before they
    existed are computed from its time series.
    """
    import pandas as pd

    from mdfpyomo.loop.runner import LoopResult

    out = Path(out)
    doc = json.loads((out / COMPLETE_MARKER).read_text())
    metrics = {k: (math.nan if v is None else v)
               for k, v in {**{k: doc[k] for k in METRIC_KEYS}, **doc["extra"]}.items()}
    metrics["faults"] = doc.get("faults", {})
    ts = pd.read_csv(out / "timeseries.csv")
    if any(k not in doc for k in WEAR_METRIC_KEYS):
        metrics.update(flap_wear(ts))
    else:
        metrics.update({k: (math.nan if doc[k] is None else doc[k]) for k in WEAR_METRIC_KEYS})
    return LoopResult(timeseries=ts, metrics=metrics, events=list(doc["events_s"]))
