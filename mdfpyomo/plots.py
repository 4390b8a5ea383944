"""Figures shared by the command line and the studies (matplotlib, Agg)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402  (after the backend is chosen)

#: Axis label of each log quantity.
LABELS = {"X_f": "X_f [%]", "T_in": "T_in [°C]", "T_out": "T_out [°C]", "F_in": "F_in [kg/s]"}


def plot_step_responses(responses: dict, path: str | Path,
                        outputs=("X_f", "T_in", "T_out", "F_in")) -> None:
    """One column per step input, one row per output: deviation from the start.

    Parameters
    ----------
    responses : mapping ``label -> DataFrame`` in the log schema.
    path : PNG file to write.
    outputs : log columns to plot.
    """
    n = len(responses)
    fig, axes = plt.subplots(len(outputs), n, figsize=(2.6 * n, 2.0 * len(outputs)),
                             sharex=True, squeeze=False)
    for j, (label, df) in enumerate(responses.items()):
        t = df["time_s"].to_numpy() / 60.0
        for i, out in enumerate(outputs):
            ax = axes[i, j]
            ax.plot(t, df[out] - df[out].iloc[0], lw=1.2)
            ax.axhline(0.0, color="0.7", lw=0.6)
            ax.grid(alpha=0.3)
            if i == 0:
                ax.set_title(label, fontsize=9)
            if j == 0:
                ax.set_ylabel("Δ" + LABELS.get(out, out), fontsize=8)
            if i == len(outputs) - 1:
                ax.set_xlabel("t [min]", fontsize=8)
            ax.tick_params(labelsize=7)
    fig.tight_layout()
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
