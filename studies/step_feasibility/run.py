"""Can the plant rest at each window's set point inside 160 < T_in < 210 degC?

For the step test and the noise test it walks the sequence of steady states
the test asks for: the set point before and after its +3-point step at
nominal disturbances, then after each disturbance step in turn (T_hot
+15 degC, q_f +3 t/h, X0 +5 points, d_f +12.5 %), each held.  At each it
finds, with :meth:`Plant.rest_flaps`, the flap pair at which the plant's
steady X_f equals the set point, chosen along that curve as the NMPC's
regulariser chooses (nearest to ``T_in_ref`` and ``sum_ref``: what the
controller aims for), and prints the flaps, F_in and T_in there.  For contrast it also prints the T_in the plant would need at
the nominal flap sum (the air flow held, T_in doing all the work), which is
what the old flap-sum regulariser asked for.

A window passes if that resting point has both flaps inside 5..100 % and
T_in inside the limits by at least 5 K.
The numbers are in docs/closed-loop.md, "Step sizes and feasibility".

    .venv/bin/python studies/step_feasibility/run.py
"""

from __future__ import annotations

import dataclasses

import pandas as pd
from scipy.optimize import brentq

from mdfpyomo.control.nmpc import NMPCConfig
from mdfpyomo.loop.runner import scenario_events
from mdfpyomo.parameters import load_parameters
from mdfpyomo.plant.disturbances import STEP_ORDER, scenario_table
from mdfpyomo.plant.parameters import load_plant_parameters
from mdfpyomo.plant.simulator import DISTURBANCES, Plant

_CFG = NMPCConfig()
T_IN_MIN, T_IN_MAX, T_IN_REF = _CFG.T_in_min, _CFG.T_in_max, _CFG.T_in_ref
U_MIN, U_MAX = _CFG.u_min, _CFG.u_max


def _T_in_at_sum(plant: Plant, X_f: float, flap_sum: float, dist: dict) -> float:
    """T_in (degC) at which the plant rests at ``X_f`` with a_c + a_f = ``flap_sum``."""
    def excess(a_c):
        return plant.steady_state(a_c, flap_sum - a_c, dist)[2].X_out + dist["dX"] - X_f
    try:
        a_c = brentq(excess, 0.25 * flap_sum, 0.75 * flap_sum, xtol=1e-4)
    except ValueError:
        return float("nan")
    return plant.steady_state(a_c, flap_sum - a_c, dist)[1].T_in


def walk(scenario: str) -> pd.DataFrame:
    """The test's steady states: one row per window (stage)."""
    op = load_parameters().operating
    pp = load_plant_parameters()
    plant = Plant(pp, actuator="perfect", op=op)
    table = scenario_table(scenario, op, pp, seed=0).set_index("time_s")
    times = [0.0] + scenario_events(pp, pp.scenario.t_end)
    rows = []
    for stage, t in zip(("start",) + STEP_ORDER, times):
        row = table.loc[t]
        X_f = float(row["X_fR"])
        # the noise test's random processes are left out: its steady states
        # are those of its step disturbances
        dist = {k: float(row[k]) for k in DISTURBANCES}
        if scenario == "noise":
            dist["dX"] = 0.0
        out = {"window from s": t, "stage": stage, "X_fR": X_f}
        try:
            target = dataclasses.replace(_CFG.rest_target(X_f), T_in_ref=T_IN_REF)
            a_c, a_f = plant.rest_flaps(target, dist)
            _, mix, tube = plant.steady_state(a_c, a_f, dist)
            out.update({"a_c": a_c, "a_f": a_f, "F_in": mix.F_in, "T_in": mix.T_in,
                        "T_out": tube.T_out})
        except ValueError:
            out.update({"a_c": float("nan"), "a_f": float("nan"), "F_in": float("nan"),
                        "T_in": float("nan"), "T_out": float("nan")})
        out["T_in at nominal sum"] = _T_in_at_sum(plant, X_f, op.a_c + op.a_f, dist)
        rows.append(out)
    return pd.DataFrame(rows)


def main() -> None:
    for scenario in ("steps", "noise"):
        tab = walk(scenario)
        flaps_ok = bool((tab[["a_c", "a_f"]].ge(U_MIN) & tab[["a_c", "a_f"]].le(U_MAX)).all().all())
        margin = float(min((tab["T_in"] - T_IN_MIN).min(), (T_IN_MAX - tab["T_in"]).min()))
        print(f"\n{scenario} test: resting points at X_fR (regulariser targets T_in "
              f"{T_IN_REF:g} degC, flap sum {_CFG.sum_ref:g} %)")
        print(tab.to_string(index=False, float_format=lambda x: f"{x:.1f}"))
        print(f"flaps inside {U_MIN:g}..{U_MAX:g} %: {flaps_ok}; T_in margin to "
              f"{T_IN_MIN:g}..{T_IN_MAX:g} degC: {margin:.1f} K; "
              f"passes (margin >= 5 K): {flaps_ok and margin >= 5.0}")


if __name__ == "__main__":
    main()
