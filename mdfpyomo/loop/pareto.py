"""Non-dominated sets: which settings no other setting beats on every objective.

With objectives f_1 .. f_m, all to be minimised, point a dominates point b if

    f_j(a) <= f_j(b) for every j   and   f_j(a) < f_j(b) for some j,

and the Pareto front is the set of points that no other point dominates.
Points with a NaN objective are never on the front (a failed or missing
run is not a trade-off).  Equal points do not dominate each other: both
stay on the front.
"""

from __future__ import annotations

import numpy as np
import pandas as pd


def non_dominated(values) -> np.ndarray:
    """Boolean mask of the rows of ``values`` (n x m, minimised) that no other row dominates.

    Parameters
    ----------
    values : array-like of shape (n, m), the objectives of n points.

    Returns
    -------
    ndarray of bool, shape (n,).
    """
    v = np.asarray(values, dtype=float)
    if v.ndim != 2:
        raise ValueError(f"objectives must be a table of points x objectives, got shape {v.shape}")
    finite = np.isfinite(v).all(axis=1)
    keep = finite.copy()
    for i in np.flatnonzero(finite):
        others = v[finite]
        dominated = np.all(others <= v[i], axis=1) & np.any(others < v[i], axis=1)
        keep[i] = not dominated.any()
    return keep


def front(table: pd.DataFrame, objectives: tuple) -> pd.DataFrame:
    """The rows of ``table`` on the Pareto front of the columns ``objectives`` (all minimised),
    sorted by the first objective."""
    mask = non_dominated(table[list(objectives)].to_numpy(dtype=float))
    return table[mask].sort_values(list(objectives))
