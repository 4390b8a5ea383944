"""The certificate: recorded MIQPs solved to a proven optimum, every real-time answer against it.

A run of ``mdfpyomo loop --method mip --solver S --record-mip DIR`` writes each
step's condensed MIQP (``stepNNNN.json``,
:class:`~mdfpyomo.control.miqp_problem.CondensedMIQP`) and what the step did
with it (``stepNNNN.outcome.json``: each candidate's objective, the solver's
own point's, the applied one's, the source).  Here each recorded problem is
solved offline, the full MIQP (model (1) on every move), to a proven relative
gap <= ``gap`` (1e-4): by Gurobi on the ``objective`` form (138 variables,
inside its bundled licence), or by SCIP on the epigraph form where Gurobi is
missing or does not prove the gap.  For every answer a of the step its gap to
that optimum J*::

    gap(a) = (J(a) - J*) / max(|J*|, 1e-9)

(>= -gap up to the solvers' tolerances: J* is the optimum; a value below says the
certificate is wrong).  Writes ``mip_gap.csv`` (one row per problem) and
``mip_gap.md`` (per folder and answer: problems, median, 90 % and largest gap, and
the problems within 1e-3 of the optimum; per folder how often the applied
plan's first positions u_a(0), what the plant receives, are the optimum's).
"""

from __future__ import annotations

import json
import math
import time
from pathlib import Path

import numpy as np
import pandas as pd

from mdfpyomo.control.mip_candidates import CANDIDATES

#: Answers of a step compared with the optimum: the applied plan, the solver's own
#: point, each candidate.
ANSWERS = ("applied", "solver") + CANDIDATES


def recorded(folder: Path, max_problems: int) -> list[Path]:
    """Up to ``max_problems`` recorded problems of ``folder`` with an outcome, evenly spaced."""
    steps = sorted(p for p in folder.glob("step[0-9][0-9][0-9][0-9].json")
                   if p.with_suffix(".outcome.json").is_file())
    if not steps:
        raise FileNotFoundError(f"{folder}: no stepNNNN.json with a stepNNNN.outcome.json "
                                "(record them with `loop --method mip --record-mip DIR`)")
    if len(steps) <= max_problems:
        return steps
    idx = np.unique(np.linspace(0, len(steps) - 1, max_problems).round().astype(int))
    return [steps[i] for i in idx]


def optimum(path: Path, gap: float, time_limit: float) -> dict:
    """The full MIQP of ``path`` solved to a proven relative ``gap``: Gurobi, else SCIP.

    Returns
    -------
    dict: ``optimum``, ``bound``, ``proven_gap`` ((J - bound) / |J|), ``by``, ``wall_s``.
    """
    from mdfpyomo.control.miqp_matrix import compile_miqp, search_scip
    from mdfpyomo.control.miqp_problem import CondensedMIQP, build_miqp, solve_miqp

    p = CondensedMIQP.from_json(path)
    t = time.perf_counter()
    best = {"optimum": math.nan, "bound": -math.inf, "proven_gap": math.nan, "by": "none",
            "u_a0": {}}
    try:
        q = build_miqp(p, form="objective")
        _, obj, bound, found = solve_miqp(q, "gurobi", time_limit, {"MIPGap": gap}, rel_gap=gap)
        if found:
            best = {"optimum": obj, "bound": bound, "by": "gurobi",
                    "proven_gap": _gap(obj, bound), "u_a0": _first(q)}
    except Exception as exc:  # no gurobipy, or its licence refuses the problem
        best["by"] = f"gurobi failed: {type(exc).__name__}"
    if not best["proven_gap"] <= gap:
        q = build_miqp(p, form="tangent")
        comp = compile_miqp(q)
        out = search_scip(comp, comp.values(), time_limit, gap)
        if out["x"] is not None and not _gap(out["objective"], out["bound"]) > gap:
            comp.load(out["x"])
            best = {"optimum": out["objective"], "bound": out["bound"], "by": "scip",
                    "proven_gap": _gap(out["objective"], out["bound"]), "u_a0": _first(q)}
    best["wall_s"] = time.perf_counter() - t
    return best


def _first(q) -> dict:
    """u_a(0) per flap of a solved MIQP, %."""
    return {i: float(q.stick.u_a[i, 0].value) for i in q.flaps}


def _gap(obj: float, bound: float) -> float:
    if not (math.isfinite(obj) and math.isfinite(bound)):
        return math.nan
    return max(obj - bound, 0.0) / max(abs(obj), 1e-9)


def certify(folders: list[Path], max_problems: int = 40, gap: float = 1e-4,
            time_limit: float = 300.0, progress=print) -> pd.DataFrame:
    """One row per recorded problem: the optimum, each answer's objective and its gap."""
    rows = []
    for folder in folders:
        for path in recorded(folder, max_problems):
            out = json.loads(path.with_suffix(".outcome.json").read_text())
            opt = optimum(path, gap, time_limit)
            first = opt.pop("u_a0")
            applied = out.get("u_a0") or {}
            row = {"first_move_diff": (max(abs(applied[i] - first[i]) for i in first)
                                       if applied and first else math.nan),
                   "folder": str(folder), "problem": path.stem, "rt_solver": out["solver"],
                   "binary_moves": out.get("binary_moves"), "source": out["source"],
                   "rt_status": out["status"], "rt_proven": out.get("proven", False), **opt}
            answers = {"applied": out["objective"], "solver": out.get("solver_objective"),
                       **{n: out["candidates"].get(n) for n in CANDIDATES}}
            for name, obj in answers.items():
                obj = math.nan if obj is None else float(obj)
                row[f"{name}_objective"] = obj
                row[f"{name}_gap"] = ((obj - opt["optimum"]) / max(abs(opt["optimum"]), 1e-9)
                                      if math.isfinite(obj) else math.nan)
            rows.append(row)
            progress(f"{path}: optimum {opt['optimum']:.6g} ({opt['by']}, proven gap "
                     f"{opt['proven_gap']:.1e}, {opt['wall_s']:.1f} s), applied gap "
                     f"{row['applied_gap']:.2e} ({out['source']}), first positions "
                     f"{row['first_move_diff']:.2g} % from the optimum's")
    return pd.DataFrame(rows)


def summary(df: pd.DataFrame, within: float = 1e-3, gap: float = 1e-4) -> str:
    """The Markdown table of :func:`certify`'s rows: per folder and answer, over the
    problems whose optimum is proven to ``gap``."""
    lines = ["| folder | solver | answer | problems | median gap | 90 % gap | largest gap | "
             f"within {within:g} |", "|---|---|---|---|---|---|---|---|"]
    for folder, g in df.groupby("folder", sort=False):
        ok = g[g["proven_gap"] <= gap * (1 + 1e-9)]
        for name in ANSWERS:
            v = ok[f"{name}_gap"].to_numpy(dtype=float)
            v = v[np.isfinite(v)]
            if not v.size:
                continue
            lines.append(f"| {Path(folder).name} | {g['rt_solver'].iloc[0]} | {name} | {v.size} | "
                         f"{np.median(v):.2e} | {np.quantile(v, 0.9):.2e} | {v.max():.2e} | "
                         f"{int((v <= within).sum())} |")
    lines.append("")
    lines.append("| folder | problems | applied u_a(0) = the optimum's (within 0.01 %) | "
                 "largest difference [%] |")
    lines.append("|---|---|---|---|")
    for folder, g in df.groupby("folder", sort=False):
        d = g["first_move_diff"].to_numpy(dtype=float)
        d = d[np.isfinite(d)]
        if d.size:
            lines.append(f"| {Path(folder).name} | {d.size} | {int((d <= 0.01).sum())} | "
                         f"{d.max():.3g} |")
    proven = df["proven_gap"].to_numpy(dtype=float)
    lines.append("")
    lines.append(f"{len(df)} problems; optimum proven to a gap <= "
                 f"{np.nanmax(proven):.1e} in all ({(df['by'] == 'gurobi').sum()} by Gurobi, "
                 f"{(df['by'] == 'scip').sum()} by SCIP)" if np.all(np.isfinite(proven)) else
                 f"{len(df)} problems; {int(np.isfinite(proven).sum())} with a proven optimum")
    return "\n".join(lines) + "\n"


def run_mip_gap(folders: list[Path], out: Path, max_problems: int = 40, gap: float = 1e-4,
                time_limit: float = 300.0, progress=print) -> pd.DataFrame:
    """:func:`certify` the folders and write ``out/mip_gap.csv`` and ``out/mip_gap.md``."""
    df = certify(folders, max_problems, gap, time_limit, progress)
    out.mkdir(parents=True, exist_ok=True)
    df.to_csv(out / "mip_gap.csv", index=False)
    (out / "mip_gap.md").write_text(summary(df, gap=gap))
    return df
