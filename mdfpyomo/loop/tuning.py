"""``mdfpyomo study tuning``: the Pareto front of ISE against flap wear over the compensators' settings.

For each method (``ext-windup``, ``mpc-windup``: K of (18), (20);
``db-penalty``: mu, tau1, tau2 of (23); each also the NMPC's rate weight
w_u of (17)) the study runs a set of settings, the *points*:

- ``default``: the settings of the compensation file (and ``--set``) with
  the NMPC's own w_u, the point every other is compared with;
- ``p01`` .. ``pNN``: a Latin hypercube of N points over the method's
  space (:data:`SPACES`, ``--space`` narrows or fixes a dimension),
  ``scipy.stats.qmc.LatinHypercube`` seeded with ``[lhs_seed, j]`` (j the
  method's place in :data:`SPACES`), each coordinate mapped linearly (or
  logarithmically, for the scale-free ones) onto its range and rounded to
  3 significant digits.

Every point runs in every *context*: the seeds 0..S-1 of the scenario
(of the step test, the moved step times) x the controller models of
``variants`` (:data:`mdfpyomo.loop.robustness.VARIANTS`), each a closed
loop of ``duration`` s, as independent tasks on the studies' dask runner
(:func:`mdfpyomo.loop.tables.execute_runs`: the same spec gives the same
numbers serially and on dask, and a rerun reads back every finished run).

Per run, with a(k) the flap positions (%), both flaps summed:

    travel    = sum_flaps sum_k |a(k+1) - a(k)|           [%]
    reversals = sum_flaps (moves opposite to the previous move)
    moves     = sum_flaps (samples at which a changed)

Per point, the mean over its contexts (the same contexts for every point,
so the means are paired) of ISE, travel and reversals; a point is on the
front if no other point of its method has a mean ISE, travel and reversals
all no larger and one smaller (:func:`mdfpyomo.loop.pareto.non_dominated`).
The *suggestion* is the front point, among those the compensation file
can set (w_u the NMPC's own), with the least wear index

    wear = (travel / travel_default + reversals / reversals_default) / 2

whose mean ISE over the first variant's contexts (the model the defaults
are for: ``fitted`` unless told) is at most ``ise_tol_pct`` % above the
default's there, and at most ``robust_tol_pct`` % above it on every other
variant.  ``points.csv`` also has each variant's mean ISE, travel and
reversals (``ISE@VARIANT``, ...).

Files in OUT: ``pareto.csv`` (one row per run: settings, seed, model
variant, ISE, travel, reversals, moves, NMPC step time), ``points.csv``
(one row per point: the means, their change against the default, on the
front or not), ``front.csv`` (the points on the front), ``front_METHOD.png``
(ISE against travel and against reversals), ``tuning.md`` and
``study.json``; each run's folder ``runs/METHOD/POINT/VARIANT/seedN``.
"""

from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from mdfpyomo.atomic import replacing, save_figure, write_text
from mdfpyomo.loop.pareto import non_dominated


@dataclass(frozen=True)
class Dim:
    """One dimension of a search space: the range ``lo`` .. ``hi`` (log-scaled if ``log``).

    ``lo == hi`` fixes the setting at that value (it is then not sampled).
    """

    lo: float
    hi: float
    log: bool = False

    def __post_init__(self):
        if not (math.isfinite(self.lo) and math.isfinite(self.hi)) or self.lo > self.hi:
            raise ValueError(f"a range needs lo <= hi, got {self.lo:g}..{self.hi:g}")
        if self.log and self.lo <= 0:
            raise ValueError(f"a log range needs lo > 0, got {self.lo:g}")

    @property
    def fixed(self) -> bool:
        return self.lo == self.hi

    def value(self, u: float) -> float:
        """The setting at the unit coordinate ``u`` in [0, 1), 3 significant digits."""
        if self.log:
            v = math.exp(math.log(self.lo) + u * (math.log(self.hi) - math.log(self.lo)))
        else:
            v = self.lo + u * (self.hi - self.lo)
        return float(f"{v:.3g}")


#: The rate weight of (17) (an NMPC setting, 1/%^2): searched beside each
#: method's own settings, but not a compensation setting (the file cannot set it).
W_U = Dim(0.25, 1.0, log=True)

#: Each method's search space: setting -> range.  K below 0.6 leaves a dead
#: zone f_s (1 - K) > 0.2 % (docs/compensation.md, "The gain K"); mu spans
#: 1/4 to 10 times the paper's 0.02, tau1 and tau2 a factor ~3 around its
#: 2000 and 100; w_u a factor 2 around the NMPC's 0.5.
SPACES = {
    "ext-windup": {"K": Dim(0.6, 1.0), "w_u": W_U},
    "mpc-windup": {"K": Dim(0.6, 1.0), "w_u": W_U},
    "db-penalty": {"mu": Dim(0.005, 0.2, log=True), "tau1": Dim(600.0, 6000.0, log=True),
                   "tau2": Dim(30.0, 300.0, log=True), "w_u": W_U},
}
#: Settings of NMPCConfig, not of the compensation file.
NMPC_SETTINGS = ("w_u",)
#: Defaults of the study: methods, points per method, seeds, model variants, s.
DEFAULT_METHODS = ("mpc-windup", "db-penalty")
DEFAULT_POINTS = 8
DEFAULT_SEEDS = 2
DEFAULT_VARIANTS = ("fitted", "tau x1.5")
DEFAULT_DURATION = 900.0
#: The objectives of the front, all minimised.
OBJECTIVES = ("ISE", "travel", "reversals")
#: Columns of pareto.csv after the settings.
RUN_COLUMNS = ("seed", "variant", "ISE", "travel", "reversals", "moves", "travel_a_c",
               "travel_a_f", "reversals_a_c", "reversals_a_f", "moves_a_c", "moves_a_f",
               "cpu_nmpc_mean_s", "solver_failures", "deadline_misses")
SETTING_COLUMNS = ("K", "mu", "tau1", "tau2", "w_u")


def parse_space(texts) -> dict:
    """``--space`` texts ``NAME=LO:HI[:log]`` or ``NAME=VALUE`` -> {name: Dim}.

    Raises ValueError naming the text for a bad one.
    """
    out = {}
    for text in texts or ():
        name, sep, rest = text.partition("=")
        parts = rest.split(":")
        try:
            if not sep or not name or len(parts) > 3 or (len(parts) == 3 and parts[2] != "log"):
                raise ValueError
            lo = float(parts[0])
            hi = float(parts[1]) if len(parts) > 1 else lo
            dim = Dim(lo, hi, log=len(parts) == 3)
        except ValueError as exc:
            why = f": {exc}" if str(exc) else ""
            raise ValueError(f"--space {text}: expected NAME=LO:HI, NAME=LO:HI:log or "
                             f"NAME=VALUE{why}") from None
        out[name.strip()] = dim
    return out


def method_space(method: str, space: dict | None = None) -> dict:
    """:data:`SPACES` of ``method`` with the dimensions of ``space`` that it has replaced."""
    if method not in SPACES:
        raise ValueError(f"no tuning space for method {method!r}; use {', '.join(SPACES)}")
    return {**SPACES[method], **{k: v for k, v in (space or {}).items() if k in SPACES[method]}}


def lhs_points(method: str, n: int, lhs_seed: int = 0, space: dict | None = None) -> list[dict]:
    """``n`` settings of ``method`` from a seeded Latin hypercube over its space.

    Returns
    -------
    list of {setting: value}; fixed dimensions hold their value.
    """
    from scipy.stats import qmc

    dims = method_space(method, space)
    free = [k for k, d in dims.items() if not d.fixed]
    rng = np.random.default_rng([int(lhs_seed), list(SPACES).index(method)])
    if free and n > 0:
        try:
            sampler = qmc.LatinHypercube(d=len(free), rng=rng)
        except TypeError:  # scipy < 1.15 calls it seed
            sampler = qmc.LatinHypercube(d=len(free), seed=rng)
        unit = sampler.random(n)
    else:
        unit = np.zeros((n, 0))
    return [{k: (dims[k].lo if dims[k].fixed else dims[k].value(unit[i, free.index(k)]))
             for k in dims} for i in range(n)]


def default_point(method: str, compensation, nmpc=None) -> dict:
    """The settings of ``method`` in ``compensation`` (and the NMPC's w_u): the study's anchor."""
    from mdfpyomo.control.nmpc_config import NMPCConfig

    nmpc = nmpc or NMPCConfig()
    flat = {**dataclasses.asdict(compensation.windup), **dataclasses.asdict(compensation.deadband)}
    return {k: float(getattr(nmpc, k)) if k in NMPC_SETTINGS else float(flat[k])
            for k in SPACES[method]}


def with_settings(compensation, point: dict):
    """``compensation`` with the point's compensation settings (not w_u) replaced."""
    from mdfpyomo.stiction.settings import CompensationConfig, check_setting

    w, d = compensation.windup, compensation.deadband
    for name, v in point.items():
        if name in NMPC_SETTINGS:
            continue
        v = check_setting(name, v, f"tuning point {name}={v:g}")
        if name in {f.name for f in dataclasses.fields(w)}:
            w = dataclasses.replace(w, **{name: v})
        else:
            d = dataclasses.replace(d, **{name: v})
    return CompensationConfig(windup=w, deadband=d)


def tuning_points(methods, n_points: int, compensation, lhs_seed: int = 0,
                  space: dict | None = None) -> list[tuple[str, str, dict]]:
    """(method, point name, settings) of the study: each method's default, then its LHS."""
    out = []
    for m in methods:
        out.append((m, "default", default_point(m, compensation)))
        for i, p in enumerate(lhs_points(m, n_points, lhs_seed, space), start=1):
            out.append((m, f"p{i:02d}", p))
    return out


def tuning_specs(methods, n_points: int, params: str | Path, compensation, seeds: int,
                 variants, duration: float | None, scenario: str = "steps",
                 lhs_seed: int = 0, space: dict | None = None,
                 controller: dict | None = None) -> list[dict]:
    """One spec (:func:`mdfpyomo.loop.tables.run_one`'s form) per point, variant and seed."""
    from mdfpyomo.loop.robustness import slug, variant_model

    models = {v: variant_model(params, v) for v in variants}
    specs = []
    for m, name, point in tuning_points(methods, n_points, compensation, lhs_seed, space):
        comp = dataclasses.asdict(with_settings(compensation, point))
        nmpc = {k: v for k, v in point.items() if k in NMPC_SETTINGS}
        for v in variants:
            for s in range(seeds):
                specs.append({"method": f"{m}/{name}/{slug(v)}", "loop_method": m,
                              "point": name, "settings": point, "variant": v,
                              "scenario": scenario, "seed": s, "duration": duration,
                              "compensation": comp, "nmpc": nmpc, **models[v],
                              **(controller or {})})
    return specs


def run_folder(out: Path, spec: dict) -> Path:
    """``OUT/runs/METHOD/POINT/VARIANT/seedN``."""
    from mdfpyomo.loop.robustness import slug

    return (out / "runs" / spec["loop_method"] / spec["point"] / slug(spec["variant"])
            / f"seed{spec['seed']}")


def run_tuning(out: str | Path, params: str | Path, compensation, methods=DEFAULT_METHODS,
               n_points: int = DEFAULT_POINTS, seeds: int = DEFAULT_SEEDS,
               variants=DEFAULT_VARIANTS, duration: float | None = DEFAULT_DURATION,
               scenario: str = "steps", lhs_seed: int = 0, space: dict | None = None,
               workers: int | None = None, scheduler: str | None = None, progress=print,
               controller: dict | None = None, ise_tol_pct: float = 1.0,
               robust_tol_pct: float = 5.0) -> dict:
    """Run the study, write its files (module docstring); returns the summary (study.json).

    Parameters
    ----------
    out : output folder.
    params : the controller's parameter TOML (the variants are around it).
    compensation : CompensationConfig: the default point and the settings not searched.
    methods : methods of :data:`SPACES`.
    n_points : Latin-hypercube points per method (besides the default).
    seeds : seeds 0..seeds-1 of the scenario.
    variants : names of :data:`mdfpyomo.loop.robustness.VARIANTS`.
    duration : simulated time per run, s (None: the scenario's 1800 s).
    scenario : ``steps``, ``noise`` or ``noise-paper``.
    lhs_seed : the seed of the Latin hypercube.
    space : {setting: Dim} replacing dimensions of :data:`SPACES`.
    workers, scheduler, progress : as :func:`mdfpyomo.loop.tables.run_table`.
    controller : extra spec keys of every run (``f_s``, ``estimator``).
    ise_tol_pct : the suggestion's allowance on the first variant's mean ISE over the
        default's, %.
    robust_tol_pct : its allowance on every other variant's, %.
    """
    from mdfpyomo.loop.tables import execute_runs

    out = Path(out)
    for m in methods:
        method_space(m, space)  # a ValueError naming the methods that have a space
    specs = tuning_specs(methods, n_points, params, compensation, seeds, variants, duration,
                         scenario, lhs_seed, space, controller)
    results, summary = execute_runs("tuning", specs, lambda s: run_folder(out, s), workers,
                                    scheduler, progress)
    runs = pareto_frame(specs, results)
    points = points_frame(runs, ise_tol_pct, robust_tol_pct)
    summary.update({"table": "tuning", "methods": list(methods), "points": n_points,
                    "seeds": seeds, "variants": list(variants), "duration_s": duration,
                    "scenario": scenario, "lhs_seed": lhs_seed, "params": str(params),
                    "ise_tol_pct": ise_tol_pct, "robust_tol_pct": robust_tol_pct,
                    "space": {m: {k: dataclasses.asdict(d) for k, d in
                                  method_space(m, space).items()} for m in methods}})
    write_tuning(runs, points, summary, out)
    return summary


def pareto_frame(specs: list[dict], results: dict) -> pd.DataFrame:
    """One row per run: method, point, its settings, context and measures (pareto.csv)."""
    from mdfpyomo.loop.tables import row_value

    rows = []
    for s in specs:
        r = results[(s["method"], s["seed"])]
        m = {k: row_value(r, k) for k in ("ISE", "travel_a_c", "travel_a_f", "reversals_a_c",
                                           "reversals_a_f", "moves_a_c", "moves_a_f",
                                           "cpu_nmpc_mean_s", "solver_failures",
                                           "deadline_misses")}
        rows.append({"method": s["loop_method"], "point": s["point"],
                     **{k: s["settings"].get(k, np.nan) for k in SETTING_COLUMNS},
                     "seed": s["seed"], "variant": s["variant"], "ISE": m["ISE"],
                     "travel": m["travel_a_c"] + m["travel_a_f"],
                     "reversals": m["reversals_a_c"] + m["reversals_a_f"],
                     "moves": m["moves_a_c"] + m["moves_a_f"],
                     **{k: m[k] for k in RUN_COLUMNS if k in m}})
    return pd.DataFrame(rows, columns=["method", "point", *SETTING_COLUMNS, *RUN_COLUMNS])


def points_frame(runs: pd.DataFrame, ise_tol_pct: float = 1.0,
                 robust_tol_pct: float = 5.0) -> pd.DataFrame:
    """Per method and point: the means over its contexts, the change against the default
    (%), ``on_front`` and ``suggested`` (module docstring)."""
    from mdfpyomo.control.nmpc_config import NMPCConfig

    measures = ["ISE", "travel", "reversals", "moves", "cpu_nmpc_mean_s", "solver_failures"]
    out = []
    for m, g in runs.groupby("method", sort=False):
        p = g.groupby("point", sort=False).agg(
            **{k: (k, "first") for k in SETTING_COLUMNS}, runs=("ISE", "size"),
            **{k: (k, "mean") for k in measures}).reset_index()
        p.insert(0, "method", m)
        d = p[p["point"] == "default"]
        for k in OBJECTIVES:
            ref = float(d[k].iloc[0]) if len(d) else np.nan
            p[f"{k}_vs_default_pct"] = 100.0 * (p[k] / ref - 1.0) if ref else np.nan
        p["on_front"] = non_dominated(p[list(OBJECTIVES)].to_numpy(dtype=float))
        variants = list(dict.fromkeys(g["variant"]))
        within = pd.Series(True, index=p.index)
        for j, v in enumerate(variants):
            gv = g[g["variant"] == v].groupby("point", sort=False)[list(OBJECTIVES)].mean()
            for k in OBJECTIVES:
                p[f"{k}@{v}"] = p["point"].map(gv[k])
            ref = p.loc[p["point"] == "default", f"ISE@{v}"]
            change = 100.0 * (p[f"ISE@{v}"] / float(ref.iloc[0]) - 1.0) if len(ref) else np.nan
            within &= change <= (ise_tol_pct if j == 0 else robust_tol_pct)
        settable = np.isclose(p["w_u"].astype(float), NMPCConfig().w_u)
        index = (p["travel_vs_default_pct"] + p["reversals_vs_default_pct"]) / 2.0
        ok = p["on_front"] & settable & within & np.isfinite(index)
        p["wear_vs_default_pct"] = index
        p["suggested"] = False
        if ok.any():
            p.loc[index[ok].idxmin(), "suggested"] = True
        out.append(p)
    return pd.concat(out, ignore_index=True) if out else pd.DataFrame()


def write_tuning(runs: pd.DataFrame, points: pd.DataFrame, summary: dict, out: Path) -> None:
    """pareto.csv, points.csv, front.csv, front_METHOD.png, tuning.md and study.json."""
    out.mkdir(parents=True, exist_ok=True)
    for name, df in (("pareto.csv", runs), ("points.csv", points),
                     ("front.csv", points[points["on_front"]])):
        with replacing(out / name) as tmp:
            df.to_csv(tmp, index=False, float_format="%.6g", lineterminator="\n")
    for m, g in points.groupby("method", sort=False):
        plot_front(runs[runs["method"] == m], g, out / f"front_{m}.png")
    write_text(out / "tuning.md", markdown(points, summary))
    write_text(out / "study.json", json.dumps(summary, indent=1) + "\n")


def markdown(points: pd.DataFrame, summary: dict) -> str:
    """tuning.md: per method the points (front first), the default and the suggestion."""
    dur = summary["duration_s"]
    lines = ["# Tuning: ISE against flap wear", "",
             f"Scenario {summary['scenario']}, {'1800' if dur is None else f'{dur:g}'} s per "
             f"run, seeds 0..{summary['seeds'] - 1}, controller models "
             f"{', '.join(summary['variants'])}; {summary['points']} Latin-hypercube points per "
             f"method (seed {summary['lhs_seed']}) and the default. Means over the "
             f"{summary['seeds'] * len(summary['variants'])} contexts of each point; travel "
             "and reversals of both flaps summed; change against the default in %.", ""]
    for m, g in points.groupby("method", sort=False):
        names = [k for k in SETTING_COLUMNS if g[k].notna().any()]
        lines += [f"## {m}", "", "| point | " + " | ".join(names) + " | ISE | travel [%] | "
                  "reversals | moves | ISE vs default | travel vs default | reversals vs "
                  "default | front |", "|" + "---|" * (len(names) + 9)]
        g = g.sort_values(["on_front", "ISE"], ascending=[False, True])
        for r in g.itertuples():
            mark = ("yes" if r.on_front else "") + (" (suggested)" if r.suggested else "")
            lines.append(f"| {r.point} | " + " | ".join(f"{getattr(r, k):g}" for k in names)
                         + f" | {r.ISE:.1f} | {r.travel:.2f} | {r.reversals:.1f} | "
                         f"{r.moves:.1f} | {r.ISE_vs_default_pct:+.1f} % | "
                         f"{r.travel_vs_default_pct:+.0f} % | {r.reversals_vs_default_pct:+.0f} % "
                         f"| {mark} |")
        pick = g[g["suggested"]]
        lines.append("")
        if len(pick):
            r = pick.iloc[0]
            lines.append(f"Suggested (the least wear on the front within "
                         f"{summary['ise_tol_pct']:g} % of the default's ISE on "
                         f"{summary['variants'][0]} and {summary['robust_tol_pct']:g} % on "
                         f"the other models, w_u the NMPC's): "
                         f"{r['point']}, " + ", ".join(f"{k} = {r[k]:g}" for k in names) + ".")
        else:
            lines.append("No front point with the NMPC's w_u keeps the default's ISE "
                         f"within {summary['ise_tol_pct']:g} % on {summary['variants'][0]} "
                         f"and {summary['robust_tol_pct']:g} % on the other models.")
        lines.append("")
    lines += [f"{summary['runs']} runs ({summary['ran']} run now), wall time "
              f"{summary['wall_s']:.0f} s on {summary['workers'] or 1} worker(s): "
              f"{summary['where']}.", ""]
    return "\n".join(lines)


def plot_front(runs: pd.DataFrame, points: pd.DataFrame, path: Path) -> None:
    """ISE against travel and against reversals: every run (dots), each point's mean
    (circles), the front (filled), the default (square) and the suggestion (star)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 4), sharey=True)
    for ax, x in zip(axes, ("travel", "reversals")):
        ax.plot(runs[x], runs["ISE"], ".", color="0.75", ms=4, label="runs")
        rest = points[~points["on_front"]]
        ax.plot(rest[x], rest["ISE"], "o", mfc="none", mec="C0", label="point means")
        f = points[points["on_front"]].sort_values(x)
        ax.plot(f[x], f["ISE"], "o-", color="C3", label="front (ISE, travel, reversals)")
        for r in points.itertuples():
            ax.annotate(r.point, (getattr(r, x), r.ISE), fontsize=7, xytext=(3, 3),
                        textcoords="offset points")
        d = points[points["point"] == "default"]
        ax.plot(d[x], d["ISE"], "ks", mfc="none", ms=10, label="default")
        s = points[points["suggested"]]
        ax.plot(s[x], s["ISE"], "*", color="gold", mec="k", ms=14, label="suggested")
        ax.set_xlabel("travel, both flaps [%]" if x == "travel" else "reversals, both flaps")
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("ISE [%²·s]")
    axes[0].legend(fontsize=7)
    fig.suptitle(f"{points['method'].iloc[0]}: ISE against flap wear", fontsize=10)
    fig.tight_layout()
    save_figure(fig, path, dpi=100)
    plt.close(fig)
