"""Files of a closed-loop run: ``timeseries.csv``, ``metrics.json``, ``figure.png``."""

from __future__ import annotations

import json
import math
from pathlib import Path

from mdfpyomo.logs import LOG_COLUMNS
from mdfpyomo.loop.metrics import window_offsets
from mdfpyomo.plots import plot_closed_loop

#: Keys of metrics.json, in this order.
METRIC_KEYS = ("ISE", "IAE5", "IAE3", "Te95_s", "cpu_nmpc_mean_s", "cpu_nmpc_max_s",
               "cpu_mhe_mean_s", "moves_a_c", "moves_a_f", "deadline_misses", "solver_failures")


def _json_number(v):
    return None if isinstance(v, float) and math.isnan(v) else v


def write_run(result, out: str | Path, title: str = "") -> Path:
    """Write a LoopResult to folder ``out``; returns the folder."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    ts = result.timeseries
    cols = list(LOG_COLUMNS) + [c for c in ts.columns if c not in LOG_COLUMNS]
    ts[cols].to_csv(out / "timeseries.csv", index=False, float_format="%.10g",
                    lineterminator="\n")
    metrics = {k: _json_number(result.metrics[k]) for k in METRIC_KEYS}
    extra = {k: _json_number(v) for k, v in result.metrics.items() if k not in metrics}
    offsets = window_offsets(ts, result.events)
    doc = {**metrics, "extra": extra,
           "offset_last_30s": offsets.to_dict(orient="records"), "events_s": result.events}
    (out / "metrics.json").write_text(json.dumps(doc, indent=1) + "\n")
    plot_closed_loop(ts, out / "figure.png", title=title, events=result.events)
    return out
