"""Closed loops on an identified loop (``mdfpyomo loop --model loop.toml``): scenario, plant, run.

The scenario: three set-point windows of W samples each, the log's mean set
point r0, then r0 + dr, then r0 - dr, with dr = 10 % of the log's PV range
(smaller where the valve would leave 5..95 %), and W long enough for the
process to settle and then to rest, so that what stiction costs at rest
(its offsets and cycles) weighs against the set-point transients: W =
clamp(ceil(15 (T + theta) / ts), 60, 200) samples for a FOPDT,
clamp(ceil(40 theta / ts) + 60, 60, 200) for an integrator.  The plant (:mod:`mdfpyomo.plant.loop_plant`) starts at
rest at r0; its valve sticks with the identified band (or is perfect for
``perfect``), its load walks with the identified size, its PV carries the
identified noise.

Horizons: H = clamp(d + H_c + ceil(3 T / ts), 20, 60) (an integrator: d +
H_c + 20), H_c = 5; the MHE's window N = max(20, d + 10).
"""

from __future__ import annotations

import json
import math
from dataclasses import replace
from pathlib import Path

import numpy as np

from mdfpyomo.control.pi import PITuning, simc_pi
from mdfpyomo.control.process_nmpc import ProcessNMPCConfig
from mdfpyomo.estimation.process_mhe import ProcessMHEConfig
from mdfpyomo.loop.process_loop import (PI_METHODS, ModelLoopConfig, ModelLoopResult,
                                        run_model_loop)
from mdfpyomo.plant.loop_plant import LoopPlant, LoopPlantConfig
from mdfpyomo.process.loop_model import LoopModel, loop_process

def window_samples(lm: LoopModel) -> int:
    """The length of one set-point window, samples (module docstring)."""
    theta = lm.delay * lm.sample_time
    if lm.kind == "fopdt":
        w = math.ceil(15.0 * (lm.T + theta) / lm.sample_time)
    else:
        w = math.ceil(40.0 * theta / lm.sample_time) + 60
    return int(min(max(w, 60), 200))


def loop_scenario(lm: LoopModel) -> tuple[list, float]:
    """(set points [(t, {"PV": r})], duration s) of the module docstring."""
    r0 = lm.setpoint
    dr = 0.1 * max(lm.pv_hi - lm.pv_lo, 10 * lm.noise)
    if lm.kind == "fopdt":
        # keep the valve inside 5..95 % at every set point
        room = min(abs(lm.K) * (95.0 - lm.valve_for(r0)), abs(lm.K) * (lm.valve_for(r0) - 5.0))
        dr = min(dr, max(0.8 * room, 0.0))
    W = window_samples(lm) * lm.sample_time
    return [(0.0, {"PV": r0}), (W, {"PV": r0 + dr}), (2 * W, {"PV": r0 - dr})], 3 * W


def loop_config(lm: LoopModel, method: str, **kw) -> ModelLoopConfig:
    """The run's options for this loop (module docstring)."""
    H_c = 5
    if lm.kind == "fopdt":
        H = lm.delay + H_c + math.ceil(3.0 * lm.T / lm.sample_time)
    else:
        H = lm.delay + H_c + 20
    H = int(min(max(H, 20, lm.delay + H_c + 5), 60 + lm.delay))
    return ModelLoopConfig(method=method, nmpc=ProcessNMPCConfig(H=H, H_c=H_c),
                           mhe=ProcessMHEConfig(N=max(20, lm.delay + 10)), **kw)


def pi_tuning(lm: LoopModel) -> PITuning:
    """The loop's own PI if its log showed one, else SIMC from the model."""
    if math.isfinite(lm.pi_Kc) and math.isfinite(lm.pi_Ti) and lm.pi_Ti > 0:
        return PITuning(Kc=lm.pi_Kc, Ti=lm.pi_Ti, source=lm.pi_source or "log")
    return simc_pi(lm.kind, lm.K, lm.T, lm.delay * lm.sample_time, lm.sample_time)


def run_identified_loop(lm: LoopModel, method: str, seed: int = 0,
                        duration: float | None = None, progress: bool = False,
                        cfg: ModelLoopConfig | None = None) -> ModelLoopResult:
    """One method on the loop's plant (module docstring)."""
    setpoints, dur = loop_scenario(lm)
    cfg = replace(cfg or loop_config(lm, method), method=method, progress=progress)
    process = loop_process(lm)
    valve0 = min(max(lm.valve_for(lm.setpoint), 5.0), 95.0)
    plant = LoopPlant(lm, LoopPlantConfig(sticky=method != "perfect", seed=seed), valve0)
    pi = pi_tuning(lm) if method in PI_METHODS else None
    res = run_model_loop(process, plant, setpoints, duration or dur, cfg, pi=pi)
    res.metrics["pi"] = {"Kc": pi.Kc, "Ti": pi.Ti, "source": pi.source} if pi else {}
    return res


def write_model_run(res: ModelLoopResult, out: str | Path, title: str = "",
                    run: dict | None = None) -> Path:
    """timeseries.csv, metrics.json (with ``run``) and figure.png of a run into ``out``."""
    from mdfpyomo.atomic import replacing, write_text
    from mdfpyomo.plots import plot_model_loop

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    with replacing(out / "timeseries.csv") as tmp:
        res.timeseries.to_csv(tmp, index=False, float_format="%.10g", lineterminator="\n")
    plot_model_loop(res.timeseries, out / "figure.png", title=title, events=res.events)
    doc = {k: (None if isinstance(v, float) and not math.isfinite(v) else v)
           for k, v in res.metrics.items()}
    doc.update(events_s=res.events, run=run or {})
    write_text(out / "metrics.json", json.dumps(doc, indent=1, default=_json) + "\n")
    return out


def _json(v):
    if isinstance(v, (np.integer,)):
        return int(v)
    if isinstance(v, (np.floating,)):
        return float(v)
    raise TypeError(type(v).__name__)
