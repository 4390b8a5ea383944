"""Step responses of the PDE plant and of the grey-box model at nominal parameters.

Each input or disturbance steps alone at t = 100 s from the operating point
(a_c +1 %, a_f +1 %, T_hot +15 degC, q_f +3 t/h, X0 +5 points; d_f +12.5 %
for the plant only, the model has no d_f), both with perfect flaps and no
noise, and held for 1800 s; the responses are drawn as deviations from each
one's own initial steady state.  It also computes the steady-state gains of
X_f, T_in and F_in per +1 % of each flap at the nominal point, and f_s times
the X_f gain: the X_f error that stiction can leave.  Writes
``docs/figures/plant_vs_model.png``, the plant's nominal profiles along the
tube ``docs/figures/plant_profile.png`` and, under
``studies/plant_vs_model/results/``, ``responses.csv`` (final deviations)
and ``gains.csv``.

    .venv/bin/python studies/plant_vs_model/run.py
"""

from __future__ import annotations

from pathlib import Path

import pandas as pd

from mdfpyomo import interrupt
from mdfpyomo.atomic import replacing, save_figure
from mdfpyomo.excitation import make_inputs
from mdfpyomo.parameters import load_parameters
from mdfpyomo.plant import load_plant_parameters, simulate_log

HERE = Path(__file__).resolve().parent
FIGURE = HERE.parents[1] / "docs" / "figures" / "plant_vs_model.png"
PROFILE = HERE.parents[1] / "docs" / "figures" / "plant_profile.png"

#: Step of each input: (column of the inputs table, size, label).
STEPS = {
    "a_c": ("a_c_cmd", 1.0, "a_c +1 %"),
    "a_f": ("a_f_cmd", 1.0, "a_f +1 %"),
    "T_hot": ("T_hot", 15.0, "T_hot +15 degC"),
    "q_f": ("q_f", 3.0, "q_f +3 t/h"),
    "X0": ("X0", 5.0, "X0 +5 points"),
    "d_f": ("d_f", 0.125, "d_f +12.5 % (plant only)"),
}
OUTPUTS = (("X_f", "X_f [points]"), ("T_in", "T_in [K]"), ("T_out", "T_out [K]"),
           ("F_in", "F_in [kg/s]"))
DURATION, T_STEP = 1900.0, 100.0


def compare() -> dict[str, dict[str, pd.DataFrame]]:
    """Simulate every step on both; returns {input: {"plant": df, "model": df | None}}."""
    from mdfpyomo.model.simulate import simulate_model

    params = load_parameters()
    op = params.operating
    pp = load_plant_parameters()
    out = {}
    for name, (col, size, _) in STEPS.items():
        inputs = make_inputs(op, DURATION, "none")
        after = inputs["time_s"] >= T_STEP
        if name == "d_f":
            inputs["d_f"] = pp.tube.d_f
            inputs.loc[after, "d_f"] = pp.tube.d_f * (1.0 + size)
        else:
            inputs.loc[after, col] = inputs.loc[after, col] + size
        plant = simulate_log(inputs, pp, actuator="perfect", noise=False, op=op)
        model = None if name == "d_f" else simulate_model(inputs, params)
        out[name] = {"plant": plant, "model": model}
    return out


def gains() -> pd.DataFrame:
    """Steady-state gains per +1 % of each flap at the nominal point, plant and model.

    Returns one row per (flap, source) with dX_f (points), dT_in (K), dF_in
    (kg/s) per +1 % and ``stiction_X_f`` = f_s |dX_f| (points), the X_f
    error a flap stuck f_s away from its target leaves.
    """
    from mdfpyomo.model.steady_state import solve_steady_state, steady_values
    from mdfpyomo.plant import Plant

    params = load_parameters()
    op = params.operating
    pp = load_plant_parameters()
    plant = Plant(pp, actuator="perfect", op=op)

    def plant_y(a_c, a_f):
        _, mix, tube = plant.steady_state(a_c, a_f)
        return {"X_f": tube.X_out, "T_in": mix.T_in, "F_in": mix.F_in}

    def model_y(a_c, a_f):
        v = steady_values(solve_steady_state(params, inputs={"a_c": a_c, "a_f": a_f}).ss)
        return {"X_f": v["X"], "T_in": v["T_in"], "F_in": v["F_in"]}

    rows = []
    for source, fn in (("plant", plant_y), ("model", model_y)):
        base = fn(op.a_c, op.a_f)
        for flap, (dc, df) in (("a_c", (1.0, 0.0)), ("a_f", (0.0, 1.0))):
            y = fn(op.a_c + dc, op.a_f + df)
            g = {k: y[k] - base[k] for k in base}
            rows.append({"flap": flap, "source": source, "dX_f": g["X_f"], "dT_in": g["T_in"],
                         "dF_in": g["F_in"],
                         "stiction_X_f": pp.actuators.f_s * abs(g["X_f"])})
    return pd.DataFrame(rows)


def final_deviations(data) -> pd.DataFrame:
    """Deviation of each output at the end from its initial value, plant and model."""
    rows = []
    for name, runs in data.items():
        for who, df in runs.items():
            if df is None:
                continue
            row = {"input": name, "source": who}
            for y, _ in OUTPUTS:
                row[y] = float(df[y].iloc[-1] - df[y].iloc[0])
            rows.append(row)
    return pd.DataFrame(rows)


def plot(data, path: Path = FIGURE) -> None:
    """Grid of responses: one column per input, one row per output."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(len(OUTPUTS), len(STEPS), figsize=(17, 9), sharex=True)
    for j, (name, runs) in enumerate(data.items()):
        for i, (y, label) in enumerate(OUTPUTS):
            ax = axes[i, j]
            for who, style in (("plant", "-"), ("model", "--")):
                df = runs[who]
                if df is None:
                    continue
                ax.plot(df["time_s"], df[y] - df[y].iloc[0], style,
                        label="PDE plant" if who == "plant" else "grey-box model")
            ax.axhline(0.0, color="0.8", lw=0.5)
            if i == 0:
                ax.set_title(STEPS[name][2], fontsize=10)
            if j == 0:
                ax.set_ylabel(label)
            if i == len(OUTPUTS) - 1:
                ax.set_xlabel("t [s]")
    axes[0, 0].legend(fontsize=8)
    fig.suptitle("Step responses at t = 100 s from the operating point: deviations from "
                 "the initial steady state")
    fig.tight_layout()
    save_figure(fig, path, dpi=110)
    plt.close(fig)


def plot_profile(path: Path = PROFILE) -> None:
    """Air, wet-bulb and fibre temperatures and fibre moisture along l, nominal steady state."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from mdfpyomo.plant import Plant

    plant = Plant(load_plant_parameters(), actuator="perfect")
    op = plant.op
    T_t, m, _ = plant.steady_state(op.a_c, op.a_f)
    _, inlet = plant._inlet(op.a_c, op.a_f, plant._disturbances(None))
    _, sol = plant.tube.solve(inlet, T_t, dense=True)
    tp = plant.params.tube
    l = np.linspace(0.0, tp.L, 401)
    m_w, H_a, x, H_p, _, T_wb = sol.sol(l)
    r = m_w / inlet.F_da
    T_a = (H_a / inlet.F_da - 2490.0 * r) / (1.006 + 1.86 * r)
    T_p = H_p / (inlet.q_d * (tp.C_pf + tp.C_pw * x))
    centres = (np.arange(len(T_t)) + 0.5) * tp.L / len(T_t)
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4))
    ax1.plot(l, T_a, label="air T_a")
    ax1.plot(l, T_p, label="fibre T_p")
    ax1.plot(l, T_wb, label="wet bulb T_wb")
    ax1.plot(centres, T_t, "s", label="wall segments T_t")
    ax1.set_xlabel("l [m]")
    ax1.set_ylabel("degC")
    ax1.legend()
    ax2.plot(l, 100.0 * x / (1.0 + x))
    ax2.set_xlabel("l [m]")
    ax2.set_ylabel("X [% wet basis]")
    fig.suptitle("PDE plant, nominal steady state along the tube")
    fig.tight_layout()
    save_figure(fig, path, dpi=110)
    plt.close(fig)


def main() -> int:
    plot_profile()
    data = compare()
    table = final_deviations(data)
    (HERE / "results").mkdir(exist_ok=True)
    with replacing(HERE / "results" / "responses.csv") as tmp:
        table.to_csv(tmp, index=False, float_format="%.4g")
    plot(data)
    print(table.to_string(index=False, float_format=lambda v: f"{v:+.3f}"))
    g = gains()
    g.to_csv(HERE / "results" / "gains.csv", index=False, float_format="%.4g")
    print("\nsteady-state gains per +1 % of flap at the nominal point "
          "(stiction_X_f = f_s |dX_f|):")
    print(g.to_string(index=False, float_format=lambda v: f"{v:+.3f}"))
    print(f"wrote {FIGURE}")
    return 0


if __name__ == "__main__":
    raise SystemExit(interrupt.run(main, prog="plant_vs_model"))
