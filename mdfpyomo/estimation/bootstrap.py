"""Moving-block bootstrap of the fit, its refits run by dask (docs/estimation.md).

The log's fitted rows k = 0..n-1 are cut into overlapping blocks of b rows
(b = ``block_s`` / 5 s); a replicate draws ceil(n / b) block starts
uniformly from 0..n-b, strings the blocks together, keeps the first n rows
and counts how often each row was drawn, w_k in {0, 1, 2, ...}.  The refit
minimises the weighted least squares::

    Phi*(d) = sum_k w_k sum_y r_{y,k}(d)^2

i.e. the moving-block bootstrap of the objective's terms (Kuensch 1989):
the model keeps running over the whole log with its logged inputs (a
dynamic model cannot be cut and pasted), and only which samples count, and
how often, changes.  Blocks longer than the residuals' correlation keep
that correlation inside each block, which is what makes the spread of the
replicates estimate the sampling spread of the fit under autocorrelated
(model) error.  The covariance of the estimates is the sample covariance of
the converged replicates (ddof 1); the intervals are value +- 1.96 std.

Reproducible by seed: replicate i draws its blocks from
``numpy.random.default_rng([seed, i])`` and starts its refit from the same
point (the fit's estimate and trajectory), so the replicates do not depend
on how they were spread over the workers.

The refits are dask tasks (``dask.distributed``): a LocalCluster of
single-threaded processes by default, or an existing scheduler given its
address, as ``mdfpyomo study`` runs its loops (:mod:`mdfpyomo.loop.tables`);
``workers=0`` refits in this process.  Each worker builds the weighted fit
model once (build, steady state, simulation at the estimate) and keeps it
for every replicate it runs: a refit only changes the weights ``m.w[k]``.
"""

from __future__ import annotations

import math
import time as _time
import uuid
from dataclasses import dataclass

import numpy as np
import pyomo.environ as pyo

from mdfpyomo.estimation.least_squares import (FIT_SOLVER_OPTIONS, FitError, converged,
                                               fix_dofs, simulated_model, solve_model)
from mdfpyomo.logs import SAMPLE_TIME
from mdfpyomo.parallel import run_tasks

#: The worker's built models, by payload token (one per bootstrap run).
_MODELS: dict = {}


def block_weights(n: int, block: int, rng: np.random.Generator) -> np.ndarray:
    """How often each of n rows is drawn by one moving-block resample.

    Parameters
    ----------
    n : rows.
    block : block length, rows (clipped to 1..n).
    rng : the replicate's generator.

    Returns
    -------
    int array of length n summing to n.
    """
    block = int(min(max(block, 1), n))
    n_blocks = int(math.ceil(n / block))
    starts = rng.integers(0, n - block + 1, size=n_blocks)
    rows = (starts[:, None] + np.arange(block)[None, :]).ravel()[:n]
    return np.bincount(rows, minlength=n)


@dataclass
class BootstrapResult:
    """Replicate estimates of a bootstrap.

    Attributes
    ----------
    names : degree-of-freedom names (columns of ``estimates``).
    estimates : (n_boot, n_d) replicate estimates; NaN rows did not converge.
    seed, block_rows : the draw's seed and block length (rows).
    where : how the refits ran; workers : dask workers (0 in-process).
    wall_s : wall time of the refits, s.
    """

    names: list
    estimates: np.ndarray
    seed: int
    block_rows: int
    where: str
    workers: int
    wall_s: float

    @property
    def n_ok(self) -> int:
        """Converged replicates."""
        return int(np.isfinite(self.estimates).all(axis=1).sum())

    def covariance(self, names) -> np.ndarray:
        """Sample covariance (ddof 1) of the converged replicates, in the order of ``names``."""
        cols = [self.names.index(n) for n in names]
        ok = np.isfinite(self.estimates).all(axis=1)
        return np.atleast_2d(np.cov(self.estimates[ok][:, cols], rowvar=False, ddof=1))

    def summary(self) -> dict:
        """JSON-ready settings and outcome (every replicate estimate, NaN as None)."""
        return {"n_boot": int(self.estimates.shape[0]), "n_converged": self.n_ok,
                "seed": self.seed, "block_rows": self.block_rows,
                "block_s": self.block_rows * SAMPLE_TIME, "where": self.where,
                "workers": self.workers, "wall_s": self.wall_s,
                "replicates": {n: [None if not np.isfinite(v) else float(v)
                                   for v in self.estimates[:, j]]
                               for j, n in enumerate(self.names)}}


def _worker_model(payload: dict):
    """The payload's weighted fit model at the estimate, built once per process."""
    key = payload["token"]
    if key in _MODELS:
        return _MODELS[key]
    _MODELS.clear()   # one bootstrap at a time: drop models of earlier runs
    m, _ = simulated_model(payload["df"], payload["params"], payload["cfg"], payload["n_fit"],
                           payload["skip"], payload["options"], sample_weights=True)
    est = payload["estimate"]
    for name, v in zip(m.theta_names + m.nuisance_names, m.theta_vars + m.nuisance_vars):
        v.set_value(est[name])
    # the trajectory at the estimate: every replicate starts from it
    fix_dofs(m, True)
    results, _, _ = solve_model(m, payload["options"])
    if not converged(results):
        raise FitError("the bootstrap could not simulate the model at the fit's estimate")
    fix_dofs(m, False)
    start = [(v, v.value) for v in m.component_data_objects(pyo.Var, descend_into=True)]
    _MODELS[key] = (m, start)
    return _MODELS[key]


def refit(payload: dict, i: int) -> tuple[int, list]:
    """Replicate i: draw its block weights, refit from the estimate; (i, estimates or NaNs)."""
    m, start = _worker_model(payload)
    for v, val in start:
        v.set_value(val, skip_validation=True)
    w = block_weights(payload["n_fit"], payload["block_rows"],
                      np.random.default_rng([payload["seed"], i]))
    for k in range(payload["n_fit"]):
        m.w[k] = float(w[k])
    try:
        results, _, _ = solve_model(m, payload["options"])
        ok = converged(results)
    except Exception:  # noqa: BLE001 - a failed refit is a NaN replicate, counted in the report
        ok = False
    dofs = dict(zip(m.theta_names + m.nuisance_names, m.theta_vars + m.nuisance_vars))
    return i, [float(pyo.value(dofs[name])) if ok else math.nan for name in payload["estimate"]]


def run_bootstrap(df, params, cfg, n_fit: int, skip, estimate: dict, block_s: float,
                  progress=None) -> BootstrapResult:
    """Refit ``cfg.bootstrap.n_boot`` moving-block resamples of a log.

    Parameters
    ----------
    df : the log; params : the parameter set the fit started from.
    cfg : the FitConfig (``cfg.bootstrap`` holds n_boot, seed, workers, scheduler).
    n_fit : fitted rows; skip : per output, rows without residuals.
    estimate : dof name -> the fit's estimate (the refits' start).
    block_s : block length, s.
    progress : called with one line per finished refit (default: nothing).

    Returns
    -------
    BootstrapResult
    """
    bcfg = cfg.bootstrap
    block_rows = int(max(1, min(round(block_s / SAMPLE_TIME), n_fit)))
    payload = {"token": uuid.uuid4().hex, "df": df, "params": params, "cfg": cfg,
               "n_fit": n_fit, "skip": skip, "estimate": estimate, "seed": int(bcfg.seed),
               "block_rows": block_rows,
               "options": {**FIT_SOLVER_OPTIONS, **dict(cfg.solver_options)}}
    names = list(estimate)
    est = np.full((bcfg.n_boot, len(names)), math.nan)
    wall0 = _time.perf_counter()

    def finished(result) -> None:
        i, row = result
        est[i] = row
        if progress:
            progress(f"bootstrap refit {i} done")

    try:
        n_workers, where = run_tasks(refit, list(range(bcfg.n_boot)), finished, bcfg.workers,
                                     bcfg.scheduler, shared=payload)
    finally:
        _MODELS.pop(payload["token"], None)
    return BootstrapResult(names=names, estimates=est, seed=int(bcfg.seed),
                           block_rows=block_rows, where=where, workers=n_workers,
                           wall_s=_time.perf_counter() - wall0)
