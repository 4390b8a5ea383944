"""Sensor faults: injection, the MHE's screen, and the closed loop carrying on."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mdfpyomo.estimation.screening import SensorScreen
from mdfpyomo.logs import MEASUREMENT_NOISE_STD
from mdfpyomo.loop.faults import (FAULT_KINDS, Fault, FaultError, FaultInjector, FaultSizes,
                                  parse_fault)
from mdfpyomo.loop.runner import LoopConfig, run_loop
from mdfpyomo.parameters import load_parameters

P = load_parameters()
BASE = {"X_f": 10.0, "T_in": 185.0, "F_in": 50.0, "T_out": 75.0}


def _series(n=12, step=0.01):
    """A live, moving plant: every signal changes a little every sample."""
    return [{s: v + step * k for s, v in BASE.items()} for k in range(n)]


def _inputs(k):
    return {"a_c": 55.0 + 0.01 * k, "a_f": 35.0, "q_f": 20.0, "T_amb": 20.0,
            "W_amb": 0.008, "T_hot": 330.0}


def test_parse_fault_and_one_line_errors():
    assert parse_fault("spike:X_f:700:5") == Fault("spike", "X_f", 700.0, 5.0)
    for bad, says in (("spike:X_f:700", "KIND:SIGNAL"), ("melt:X_f:1:5", "unknown kind"),
                      ("nan:q_f:1:5", "unknown signal"), ("nan:X_f:a:5", "numbers"),
                      ("nan:X_f:-5:5", ">= 0"), ("nan:X_f:0:2", "one sample")):
        with pytest.raises(FaultError, match=says) as exc:
            parse_fault(bad)
        assert "\n" not in str(exc.value)


@pytest.mark.parametrize("kind", FAULT_KINDS)
def test_injector_kind(kind):
    f = Fault(kind, "T_in", 20.0, 15.0)             # samples at 20, 25, 30 s
    inj = FaultInjector([f], FaultSizes(spike_sigmas=60, drift_sigmas_per_min=6))
    got = [inj(5.0 * k, y) for k, y in enumerate(_series(9))]
    faulted = [k for k, (_, which) in enumerate(got) if which]
    assert faulted == [4, 5, 6] if kind != "spike" else faulted == [4]
    vals = [v["T_in"] for v, _ in got]
    sig = MEASUREMENT_NOISE_STD["T_in"]
    true = [y["T_in"] for y in _series(9)]
    if kind == "nan":
        assert all(math.isnan(vals[k]) for k in (4, 5, 6))
    elif kind == "dropout":
        assert all(vals[k] is None for k in (4, 5, 6))
    elif kind == "frozen":
        assert vals[4] == vals[5] == vals[6] == true[3]
    elif kind == "spike":
        assert vals[4] == pytest.approx(true[4] + 60 * sig) and vals[5] == true[5]
    elif kind == "drift":
        assert vals[6] - true[6] == pytest.approx(6 * sig / 60 * 10.0)
    # untouched outside the window and on the other signals
    assert vals[3] == true[3] and vals[7] == true[7]
    assert all(v["X_f"] == y["X_f"] for (v, _), y in zip(got, _series(9)))


def test_screen_flags_a_frozen_sensor_by_run_length():
    screen = SensorScreen()
    inj = FaultInjector([Fault("frozen", "T_in", 20.0, 15.0), Fault("frozen", "X_f", 5.0, 45.0)])
    got = []
    for k, y in enumerate(_series(12)):
        read, _ = inj(5.0 * k, y)
        got.append(screen(read, _inputs(k), y)[2])
    # T_in: from its 3rd identical sample (the first repeats the last good one)
    assert [g.get("T_in", "") for g in got[3:8]] == ["", "", "frozen", "frozen", ""]
    # X_f: from its 7th (its 25 s delay keeps a live X_f still for 5 samples)
    assert [g.get("X_f", "") for g in got[:11]] == [""] * 6 + ["frozen"] * 4 + [""]


@pytest.mark.parametrize("kind,expect", [("nan", "nan"), ("dropout", "dropout"),
                                         ("spike", "spike"), ("frozen", "frozen"),
                                         ("range", "range")])
def test_screen_flags(kind, expect):
    screen = SensorScreen()
    inj = FaultInjector([Fault(kind if kind != "range" else "drift", "X_f", 20.0, 15.0)],
                        FaultSizes(drift_sigmas_per_min=60 * 60 * 10))  # 50 % in 10 s
    flagged = {}
    for k, y in enumerate(_series(10)):
        read, _ = inj(5.0 * k, y)
        values, weights, flags = screen(read, _inputs(k), y)  # estimate: the truth
        assert all(math.isfinite(v) for v in values.values())
        assert set(flags) == {s for s, w in weights.items() if w == 0.0}
        flagged[k] = flags.get("X_f", "")
    if kind == "frozen":   # X_f: from the 7th identical sample (its 25 s delay)
        assert [flagged[k] for k in range(3, 8)] == ["", "", "", "", ""]
    elif kind == "spike":
        assert [flagged[k] for k in range(3, 7)] == ["", "spike", "", ""]
    elif kind == "range":
        assert "range" in [flagged[k] for k in (5, 6)]
    else:
        assert [flagged[k] for k in range(3, 8)] == ["", expect, expect, expect, ""]


def test_screen_accepts_a_level_change_and_a_still_plant():
    screen = SensorScreen()
    y = dict(BASE)
    est = dict(BASE)
    reasons = []
    for k in range(8):
        if k == 3:
            y = {**y, "T_in": y["T_in"] + 40.0}       # a real jump (a big flap move)
        values, _, flags = screen(y, _inputs(0), est)  # inputs constant
        reasons.append(flags)
        if not flags:
            est = dict(values)                        # the MHE follows what it uses
    # the jump is a spike for one sample, then confirmed as a level change;
    # exactly repeated values with constant inputs are not a frozen sensor
    assert reasons == [{}, {}, {}, {"T_in": "spike"}, {}, {}, {}, {}]


FAULTS = (Fault("nan", "X_f", 40.0, 20.0), Fault("dropout", "F_in", 80.0, 15.0),
          Fault("spike", "T_in", 120.0, 5.0), Fault("frozen", "T_out", 140.0, 30.0),
          Fault("drift", "X_f", 180.0, 40.0))


@pytest.fixture(scope="module")
def faulted_run():
    cfg = LoopConfig(method="perfect", duration=300.0, progress=False, faults=FAULTS)
    return run_loop(cfg, P)


@pytest.mark.parametrize("i", range(len(FAULTS)))
def test_closed_loop_fault_kind(faulted_run, i):
    ts, fs = faulted_run.timeseries, faulted_run.metrics["faults"]
    f = FAULTS[i]
    rows = ts[f"fault_{f.signal}"] == i
    assert rows.sum() == (1 if f.kind == "spike" else int(f.duration // 5))
    assert fs["injected"][f.kind] == 1
    if f.kind in ("nan", "dropout"):
        assert ts.loc[rows, f.signal].isna().all()
    flags = ts.loc[rows, f"flag_{f.signal}"].astype(str)
    if f.kind != "drift":
        # detected: every NaN / missing sample, the spike, a frozen run
        # from its 3rd sample on
        assert fs["detected"][f.kind] == 1
        want = {"nan": rows.sum(), "dropout": rows.sum(), "spike": 1,
                "frozen": rows.sum() - 1}[f.kind]
        assert (flags == f.kind).sum() >= want, flags.tolist()
    # the loop carried on through every fault
    assert ts["mhe_ok"].all() and ts["nmpc_ok"].all()


def test_closed_loop_returns_to_offset_free_control(faulted_run):
    ts = faulted_run.timeseries
    last = ts[ts["time_s"] >= 270.0]
    assert np.max(np.abs(last["X_f_true"] - last["X_fR"])) < 0.1
    assert faulted_run.metrics["faults"]["false_flags"]["X_f"] <= 2
