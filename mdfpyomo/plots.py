"""Figures shared by the command line and the studies (matplotlib, Agg)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402  (after the backend is chosen)

from mdfpyomo.atomic import save_figure  # noqa: E402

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
    save_figure(fig, path, dpi=110)
    plt.close(fig)


def plot_closed_loop(ts, path: str | Path, title: str = "", events=()) -> None:
    """X_f with set point and bands, T_in with limits, flaps, and the MHE estimates.

    Parameters
    ----------
    ts : the closed-loop runner's time series.
    path : PNG file to write.
    title : figure title.
    events : scenario event times, s (drawn as dotted lines).
    """
    t = ts["time_s"].to_numpy()
    fig, axes = plt.subplots(5, 1, figsize=(9, 11), sharex=True)
    ax = axes[0]
    ax.fill_between(t, ts["X_fR"] * 0.95, ts["X_fR"] * 1.05, color="0.9", label="±5 %")
    ax.fill_between(t, ts["X_fR"] * 0.97, ts["X_fR"] * 1.03, color="0.8", label="±3 %")
    ax.plot(t, ts["X_f"], color="C0", lw=0.6, alpha=0.5, label="X_f measured")
    ax.plot(t, ts["X_f_true"], color="C0", lw=1.3, label="X_f true")
    ax.step(t, ts["X_fR"], where="post", color="k", lw=1.0, label="X_fR")
    ax.set_ylabel("X_f [%]")
    ax.legend(fontsize=7, ncol=5, loc="upper left")
    ax = axes[1]
    ax.plot(t, ts["T_in"], color="C3", lw=1.0, label="T_in")
    for lim in (160.0, 210.0):
        ax.axhline(lim, color="k", ls="--", lw=0.8)
    ax.set_ylabel("T_in [°C]")
    for ax, flap, color in ((axes[2], "a_c", "C1"), (axes[3], "a_f", "C2")):
        ax.step(t, ts[f"{flap}_cmd"], where="post", color=color, lw=0.7, alpha=0.6,
                label=f"{flap} commanded")
        ax.step(t, ts[f"{flap}_pos"], where="post", color=color, lw=1.4, label=f"{flap} actual")
        ax.set_ylabel(f"{flap} [%]")
        ax.legend(fontsize=7, loc="upper left")
    ax = axes[4]
    ax.plot(t, ts["X0_true"], color="k", lw=1.0, label="X0 true")
    ax.plot(t, ts["X0_hat"], color="C4", lw=1.2, label="X0 MHE")
    ax.set_ylabel("X0 [%]")
    ax2 = ax.twinx()
    for name, color in (("gamma1_hat", "C5"), ("K_f_hat", "C6"), ("K_T_hat", "C7")):
        v = ts[name].to_numpy()
        ax2.plot(t, v / v[0], color=color, lw=0.9, ls="--", label=f"{name} / initial")
    ax2.set_ylabel("relative estimate")
    lines = ax.get_legend_handles_labels()
    lines2 = ax2.get_legend_handles_labels()
    ax.legend(lines[0] + lines2[0], lines[1] + lines2[1], fontsize=7, ncol=3, loc="upper left")
    ax.set_xlabel("t [s]")
    _finish(fig, axes, path, title, events)


def plot_model_loop(ts, path: str | Path, title: str = "", events=()) -> None:
    """A process model's closed loop: each controlled output with its set point, each
    input's command and position (the stick-slip shows as steps of the position)."""
    t = ts["time_s"].to_numpy()
    outs = [c[:-3] for c in ts.columns if c.endswith("_SP")]
    ins = [c[:-4] for c in ts.columns if c.endswith("_pos")]
    fig, axes = plt.subplots(len(outs) + len(ins), 1, figsize=(9, 2.6 * (len(outs) + len(ins))),
                             sharex=True, squeeze=False)
    axes = axes[:, 0]
    for ax, o in zip(axes, outs):
        if o in ts:
            ax.plot(t, ts[o], color="C0", lw=0.6, alpha=0.5, label=f"{o} measured")
        ax.plot(t, ts[f"{o}_true"], color="C0", lw=1.3, label=f"{o} true")
        ax.step(t, ts[f"{o}_SP"], where="post", color="k", lw=1.0, label="set point")
        ax.set_ylabel(o)
        ax.legend(fontsize=7, ncol=3, loc="upper left")
    for ax, i in zip(axes[len(outs):], ins):
        ax.step(t, ts[f"{i}_cmd"], where="post", color="C1", lw=0.7, alpha=0.7,
                label=f"{i} command")
        ax.step(t, ts[f"{i}_pos"], where="post", color="C3", lw=1.3, label=f"{i} position")
        ax.set_ylabel(i)
        ax.legend(fontsize=7, ncol=2, loc="upper left")
    axes[-1].set_xlabel("t [s]")
    _finish(fig, axes, path, title, events)


def _finish(fig, axes, path, title: str, events) -> None:
    """Grid, the scenario's events as dotted lines, the title; write the PNG and close."""
    for a in axes:
        a.grid(alpha=0.3)
        for ev in events:
            a.axvline(ev, color="0.5", ls=":", lw=0.8)
    if title:
        axes[0].set_title(title)
    fig.tight_layout()
    save_figure(fig, path, dpi=100)
    plt.close(fig)
