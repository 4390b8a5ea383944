"""The stiction report: stiction.csv, stiction.md, one figure per loop, ROC and AUC.

AUC (area under the ROC curve) is the Mann-Whitney probability that a sticky
loop scores above a non-sticky one, ties counting 1/2.  A loop that could not be
identified (no score) ranks below every scored loop: a detector that says
nothing about a loop has not detected it.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd

#: Columns of stiction.csv, in this order.
COLUMNS = ("file", "kind", "score", "sticky", "f_s", "f_s_lo", "f_s_hi")


def auc(score, label) -> float:
    """Area under the ROC curve of ``score`` for the 0/1 ``label`` (NaN scores lowest)."""
    s = np.nan_to_num(np.asarray(score, dtype=float), nan=-np.inf)
    y = np.asarray(label).astype(bool)
    pos, neg = s[y], s[~y]
    if not len(pos) or not len(neg):
        return math.nan
    gt = (pos[:, None] > neg[None, :]).sum()
    eq = (pos[:, None] == neg[None, :]).sum()
    return float((gt + 0.5 * eq) / (len(pos) * len(neg)))


def roc_points(score, label) -> tuple[np.ndarray, np.ndarray]:
    """(false-positive rate, true-positive rate) over all thresholds."""
    s = np.nan_to_num(np.asarray(score, dtype=float), nan=-np.inf)
    y = np.asarray(label).astype(bool)
    th = np.concatenate([[np.inf], np.unique(s)[::-1]])
    fpr = [(s[~y] >= t).mean() if t != np.inf else 0.0 for t in th]
    tpr = [(s[y] >= t).mean() if t != np.inf else 0.0 for t in th]
    return np.array(fpr), np.array(tpr)


def confusion(predicted, label) -> str:
    """The confusion table as Markdown (rows: label; columns: the detector)."""
    p = pd.Series(predicted).map(lambda v: "error" if v is None or (isinstance(v, float)
                                                                   and math.isnan(v))
                                 else ("sticky" if bool(v) else "not sticky"))
    y = pd.Series(np.asarray(label)).map({1: "sticky", 0: "not sticky", True: "sticky",
                                          False: "not sticky"})
    t = pd.crosstab(y.rename("label"), p.rename("detected"))
    cols = [c for c in ("sticky", "not sticky", "error") if c in t.columns]
    lines = ["| label \\ detected | " + " | ".join(cols) + " |",
             "|---|" + "---|" * len(cols)]
    for lab in ("sticky", "not sticky"):
        if lab in t.index:
            lines.append(f"| {lab} | " + " | ".join(str(int(t.loc[lab, c])) for c in cols) + " |")
    return "\n".join(lines)


def plot_roc(df: pd.DataFrame, path: Path) -> None:
    """ROC of ``score`` and of ``stick1_index`` against ``sticky``, with both AUCs."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(4.5, 4.5))
    for col, name in (("score", "score (this package)"), ("stick1_index", "stick1_index")):
        f, t = roc_points(df[col], df.sticky)
        ax.step(f, t, where="post", label=f"{name}: AUC {auc(df[col], df.sticky):.3f}")
    ax.plot([0, 1], [0, 1], "k:", lw=0.8)
    ax.set_xlabel("false-positive rate")
    ax.set_ylabel("true-positive rate")
    ax.set_title(f"{len(df)} development loops")
    ax.legend(loc="lower right", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def _fmt(v, digits: int = 4) -> str:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return ""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return "inf" if math.isinf(v) else f"{v:.{digits}g}"
    return str(v)


def write_report(results: list[dict], summary: dict, out: Path, cfg) -> None:
    """Write OUT/stiction.csv, OUT/stiction.md and OUT/figures/NAME.png (one per loop).

    stiction.csv has exactly :data:`COLUMNS`; a file that could not be used has
    its name, kind ``error`` and empty values (the error is in stiction.md and
    on stderr).  ``cfg`` (an :class:`~mdfpyomo.loopid.identify.IdentConfig`) gives
    the thresholds that stiction.md states.
    """
    from mdfpyomo.atomic import write_text
    from mdfpyomo.loopid.batch import display_names

    out = Path(out)
    (out / "figures").mkdir(parents=True, exist_ok=True)
    names = display_names([r["path"] for r in results])
    lines = [",".join(COLUMNS)]
    md = ["# Stiction from loop data", "",
          f"Detection threshold: score > {cfg.threshold_of('fopdt'):g} (self-regulating), "
          f"> {cfg.threshold_of('integrating'):g} (integrating; load check "
          f"{cfg.load_check}; docs/stiction-id.md). f_s in % of "
          "the OP span, interval: profile likelihood, 95 %, widened on a sticky loop by the "
          "residuals' persistence. Valve: model (1), or He's (S, J) where its BIC is lower "
          "(f_s is then He's static band).", "",
          "| file | tag | loop kind | process | score | sticky | f_s % | f_s interval % "
          "| valve | method | time s | notes |", "|---" * 12 + "|"]
    for name, r in zip(names, results):
        if r["error"]:
            lines.append(f"{_csv(name)},error,,,,,")
            md.append(f"| {name} | | | | | | | | | | {r['wall_s']:.1f} | error: "
                      f"{r['error'].replace('|', '/')} |")
            continue
        lines.append(",".join([_csv(name), r["process"], _fmt(r["score"], 6),
                               _fmt(r["sticky"]), _fmt(r["f_s"], 6), _fmt(r["f_s_lo"], 6),
                               _fmt(r["f_s_hi"], 6)]))
        notes = "; ".join(r["notes"]).replace("|", "/")
        if r["n_manual"]:
            notes = (f"{r['n_manual']} of {r['n_total']} samples in manual mode; identified "
                     f"on rows {r['segment'][0]}..{r['segment'][1] - 1}. " + notes)
        md.append(f"| {name} | {r['tag']} | {r['loop_kind']} | {r['process']} | "
                  f"{_fmt(r['score'], 3)} | {_fmt(r['sticky'])} | {_fmt(r['f_s'], 3)} | "
                  f"{_fmt(r['f_s_lo'], 3)} .. {_fmt(r['f_s_hi'], 3)} | {_valve(r)} | "
                  f"{r['method']} | "
                  f"{r['wall_s']:.1f} | {notes} |")
        plot_loop(r, name, out / "figures" / f"{Path(name).stem}.png")
    ok = [r["wall_s"] for r in results if not r["error"]]
    md += ["", f"{summary['files']} files, {summary['failed']} failed; wall time "
               f"{summary['wall_s']:.1f} s on {summary['workers'] or 1} worker(s) "
               f"({summary['where']}); per loop median "
               f"{float(np.median(ok)) if ok else float('nan'):.1f} s, max "
               f"{max(ok) if ok else float('nan'):.1f} s.", ""]
    write_text(out / "stiction.csv", "\n".join(lines) + "\n")
    write_text(out / "stiction.md", "\n".join(md))


def _valve(r: dict) -> str:
    """The valve model column of stiction.md."""
    if r.get("valve_model") == "he":
        return (f"He: S {_fmt(r['S'], 3)}, J {_fmt(r['J'], 3)} (model (1) "
                f"{_fmt(r['f_s_model1'], 3)})")
    return "model (1)"


def _csv(text: str) -> str:
    return f'"{text}"' if any(c in text for c in ',"\n') else text


def plot_loop(r: dict, name: str, path: Path) -> None:
    """PV measured against simulated; OP and the identified position; the PV-OP phase plot."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    s = {k: np.asarray(v, dtype=float) for k, v in r["series"].items()}
    t = s["time_s"] / 60.0
    fig = plt.figure(figsize=(11, 6))
    gs = fig.add_gridspec(2, 3)
    a1 = fig.add_subplot(gs[0, :2])
    a1.plot(t, s["pv"], color="0.6", lw=0.7, label="PV measured")
    if np.isfinite(s["sp"]).any():
        a1.plot(t, s["sp"], "k--", lw=0.8, label="SP")
    a1.plot(t, s["pv_sim"], "C3", lw=1.0, label=f"PV simulated, f_s = {r['f_s']:.3g} %")
    a1.plot(t, s["pv_lin"], "C0", lw=0.8, alpha=0.8, label="PV simulated, no stiction")
    a1.set_ylabel("PV")
    a1.legend(fontsize=7, loc="best")
    a1.set_title(f"{name}: {r['process']}, score {_fmt(r['score'], 3)}, "
                 f"{'sticky' if r['sticky'] else 'not sticky'}", fontsize=9)
    a2 = fig.add_subplot(gs[1, :2], sharex=a1)
    a2.plot(t, s["op"], "C1", lw=0.8, label="OP")
    a2.plot(t, s["x_sim"], "C2", lw=1.0, label="valve position, " +
            ("He's model" if r.get("valve_model") == "he" else "model (1)"))
    a2.set_xlabel("time, min")
    a2.set_ylabel("OP, %")
    a2.legend(fontsize=7)
    a3 = fig.add_subplot(gs[:, 2])
    a3.plot(s["op"], s["pv"], color="0.6", lw=0.5, label="measured")
    a3.plot(s["op"], s["pv_sim"], "C3", lw=0.8, label="simulated (stick-slip)")
    a3.set_xlabel("OP, %")
    a3.set_ylabel("PV")
    a3.set_title("PV-OP phase plot", fontsize=9)
    a3.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
