"""Open-loop study of the grey-box dryer (the main job of ``make demo``).

The nominal steady state, then a step in each flap and each disturbance
from it: the model is simulated for ``duration`` s with the step entering
after 60 s, and the steady-state model gives the final change.  Prints a
table, writes ``steady_state.json``, ``step_responses.csv`` and
``step_responses.png`` to ``--out``.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import pandas as pd

from mdfpyomo import interrupt
from mdfpyomo.atomic import replacing, write_text
from mdfpyomo.excitation import make_inputs
from mdfpyomo.model.simulate import INPUT_MAP, simulate_model
from mdfpyomo.model.steady_state import solve_steady_state, steady_values
from mdfpyomo.parameters import load_parameters
from mdfpyomo.plots import plot_step_responses

#: (variable, step size, label) of each step; sizes as in the paper's step test
#: where it gives one (T_hot +15 degC, q_f +3 t/h, X0 +5 points).
STEPS = (("a_c", 5.0, "a_c +5 %"), ("a_f", 5.0, "a_f +5 %"), ("q_f", 3.0, "q_f +3 t/h"),
         ("T_hot", 15.0, "T_hot +15 °C"), ("X0", 5.0, "X0 +5 %"), ("T_amb", 5.0, "T_amb +5 °C"))
OUTPUTS = ("X_f", "T_in", "T_out", "F_in")
STEP_AT = 60.0


def open_loop_study(params=None, duration: float = 1800.0) -> dict:
    """Run the study and return its data.

    Returns
    -------
    dict with ``steady_state`` (name -> value), ``responses`` (label ->
    log DataFrame), ``table`` (DataFrame, one row per step) and ``timings``.
    """
    params = params or load_parameters()
    ss = steady_values(solve_steady_state(params).ss)
    rows, responses, timings = [], {}, {}
    for name, size, label in STEPS:
        inputs = make_inputs(params.operating, duration + 5.0, "none")
        col = INPUT_MAP[name]
        inputs.loc[inputs["time_s"] >= STEP_AT, col] += size
        t0 = time.perf_counter()
        df = simulate_model(inputs, params)
        timings[label] = time.perf_counter() - t0
        responses[label] = df
        final = steady_values(solve_steady_state(
            params, inputs={name: getattr(params.operating, name) + size}).ss)
        row = {"step": label}
        x_f = df["X_f"] - df["X_f"].iloc[0]
        row["dX_f@300s"] = float(x_f[df["time_s"] == STEP_AT + 300.0].iloc[0])
        for out in OUTPUTS:
            row[f"d{out}_ss"] = final[out] - ss[out]
        # share of the final X_f change reached within 300 s of the step
        row["X_f 300s/ss"] = row["dX_f@300s"] / row["dX_f_ss"] if row["dX_f_ss"] else float("nan")
        rows.append(row)
    return {"steady_state": ss, "responses": responses, "table": pd.DataFrame(rows),
            "timings": timings}


def main(argv=None) -> int:
    """Command-line entry: run, print, save."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="results/open_loop", help="output folder")
    ap.add_argument("--duration", type=float, default=1800.0, help="simulated time per step, s")
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    print(f"open-loop study: {len(STEPS)} steps of {args.duration:g} s each ...", flush=True)
    data = open_loop_study(duration=args.duration)
    ss = data["steady_state"]
    print("\nNominal steady state")
    for k in ("a_c", "a_f", "q_f", "T_hot", "X0", "T_in", "T_out", "T_wb", "F_in", "E", "X_f", "T_t"):
        print(f"  {k:6s} {ss[k]:10.3f}")
    print("\nStep responses (changes from the nominal steady state)")
    print(data["table"].to_string(index=False, float_format=lambda v: f"{v:9.4f}"))
    print("\nsimulation wall time per step: "
          + ", ".join(f"{k}: {v:.1f} s" for k, v in data["timings"].items()))
    write_text(out / "steady_state.json",
               json.dumps({k: float(v) for k, v in ss.items()}, indent=1))
    with replacing(out / "step_table.csv") as tmp:
        data["table"].to_csv(tmp, index=False)
    with replacing(out / "step_responses.csv") as tmp:
        pd.concat([df.assign(step=label) for label, df in data["responses"].items()]).to_csv(
            tmp, index=False)
    plot_step_responses(data["responses"], out / "step_responses.png")
    print(f"\nwrote {out}/steady_state.json, step_table.csv, step_responses.csv, step_responses.png")
    return 0


if __name__ == "__main__":
    raise SystemExit(interrupt.run(main, prog="open_loop"))
