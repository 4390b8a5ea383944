"""Can the plant reach the step test's set point inside 160 < T_in < 210 degC?

For each case it walks the step test's sequence of steady states: the set
point before and after its +3-point step at nominal disturbances, then after
each disturbance step in turn (T_hot +15 degC, q_f +3 t/h, X0 +dX0, d_f
+12.5 %), each held.  At each it finds, with :meth:`Plant.rest_flaps`, the
flap pair on a_c + a_f = 110 % (the NMPC's flap-sum target) at which the
plant's steady X_f equals the set point, and prints the T_in and T_out
there.  A case fits if every T_in is inside the limits; the margin is the
distance to the nearer limit.

Cases: the X0 step read as 5 points (DESIGN.md section 4 at first) and as
5 % of X0 (2.5 points, the reading now used), on the plant of
data/parameters/plant.toml; then, with the 5-point reading, operating
points with less fibre per kg of air (q_f) and slower drying (eps_p, which
raises the temperatures back), to show that re-centring does not make that
reading fit.  The numbers are in docs/closed-loop.md, "Step sizes".

    python studies/step_feasibility/run.py
"""

from __future__ import annotations

import dataclasses

import pandas as pd

from mdfpyomo.control.nmpc import NMPCConfig
from mdfpyomo.loop.runner import scenario_events
from mdfpyomo.parameters import load_parameters
from mdfpyomo.plant.disturbances import STEP_ORDER, scenario_table
from mdfpyomo.plant.parameters import load_plant_parameters, with_plant_overrides
from mdfpyomo.plant.simulator import DISTURBANCES, Plant

#: The controller's T_in limits and flap-sum target.
_CFG = NMPCConfig()
T_IN_MIN, T_IN_MAX = _CFG.T_in_min, _CFG.T_in_max
FLAP_SUM = _CFG.sum_ref

#: (label, step of X0 in points, operating-point overrides, plant overrides)
CASES = (
    ("X0 +5 points", 5.0, {}, {}),
    ("X0 +5 % (2.5 points)", 2.5, {}, {}),
    ("X0 +5 points, q_f 18 t/h", 5.0, {"q_f": 18.0}, {}),
    ("X0 +5 points, q_f 16 t/h", 5.0, {"q_f": 16.0}, {}),
    ("X0 +5 points, q_f 16.5 t/h, eps_p 0.05", 5.0, {"q_f": 16.5}, {"eps_p": 0.05}),
    ("X0 +5 points, q_f 15 t/h, eps_p 0.042", 5.0, {"q_f": 15.0}, {"eps_p": 0.042}),
)


def walk(dX0: float, op_overrides: dict, plant_overrides: dict) -> pd.DataFrame:
    """The step test's steady states for one case: one row per stage.

    The stages are the rows of the step scenario's table at t = 0 and at
    each step time, so this walks exactly the test the closed loop runs.
    """
    op = dataclasses.replace(load_parameters().operating, **op_overrides)
    pp = with_plant_overrides(load_plant_parameters(), {**plant_overrides, "step_X0": dX0})
    plant = Plant(pp, actuator="perfect", op=op)
    table = scenario_table("steps", op, pp).set_index("time_s")
    times = [0.0] + scenario_events(pp, pp.scenario.t_end)
    rows = []
    for stage, t in zip(("start",) + STEP_ORDER, times):
        row = table.loc[t]
        X_f = float(row["X_fR"])
        dist = {k: float(row[k]) for k in DISTURBANCES}
        try:
            a_c, a_f = plant.rest_flaps(X_f, FLAP_SUM, dist)
        except ValueError:
            rows.append({"stage": stage, "X_f": X_f, "a_c": float("nan"),
                         "T_in": float("nan"), "T_out": float("nan")})
            continue
        _, mix, tube = plant.steady_state(a_c, a_f, dist)
        rows.append({"stage": stage, "X_f": X_f, "a_c": a_c, "T_in": mix.T_in,
                     "T_out": tube.T_out})
    return pd.DataFrame(rows)


def main() -> None:
    summary = []
    for label, dX0, op_over, plant_over in CASES:
        tab = walk(dX0, op_over, plant_over)
        after = tab.iloc[1:]  # the test runs at the stepped set point from 300 s on
        lo, hi = after["T_in"].min(), after["T_in"].max()
        margin = min(lo - T_IN_MIN, T_IN_MAX - hi)
        summary.append({
            "case": label, "T_in start": tab["T_in"].iloc[0], "T_in min": lo, "T_in max": hi,
            "span K": hi - lo, "margin K": margin,
            "T_out range": f"{tab['T_out'].min():.0f}..{tab['T_out'].max():.0f}",
            "fits": bool(margin >= 0.0)})
        print(f"\n{label}")
        print(tab.to_string(index=False, float_format=lambda x: f"{x:.1f}"))
    print("\nsummary (T_in in degC; the limits are 160..210)")
    print(pd.DataFrame(summary).to_string(index=False, float_format=lambda x: f"{x:.1f}"))


if __name__ == "__main__":
    main()
