"""Open-loop input sequences: flap commands and disturbances per 5 s sample.

An *inputs table* is a DataFrame (or CSV file) with one row per sample and
the columns of :data:`INPUTS_COLUMNS`; each row holds over the sample that
starts at ``time_s``.  Both simulators (``--plant model`` and ``--plant
pde``) take the same table, so the two can be compared on the same inputs.

Excitations
-----------
``steps``
    each flap in turn steps to +-``amplitude`` around its nominal opening
    and back (a_c up, a_c down, a_f up, a_f down), each level held
    ``hold`` s; then the pattern repeats.
``prbs``
    a seeded pseudo-random binary sequence per flap: the level switches
    between nominal +- ``amplitude`` after hold times drawn uniformly in
    [``hold_min``, ``hold_max``] s, independently for the two flaps.

Disturbances stay at the operating point unless ``disturbance_steps`` is
on: then q_f, T_hot and X0 take seeded random steps (hold 600-1800 s,
+-3 t/h, +-15 degC, +-3 points), so that a fit sees them move too.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from mdfpyomo.logs import SAMPLE_TIME, LogError
from mdfpyomo.parameters import OperatingPoint

#: Columns of an inputs table, with units.
INPUTS_COLUMNS: dict[str, str] = {
    "time_s": "s",
    "a_c_cmd": "%",
    "a_f_cmd": "%",
    "q_f": "t/h",
    "T_amb": "degC",
    "W_amb": "kg/kg",
    "T_hot": "degC",
    "X0": "%",
}


def _grid(duration: float) -> np.ndarray:
    n = int(round(duration / SAMPLE_TIME))
    if n < 1:
        raise ValueError(f"duration {duration} s is shorter than one sample")
    return np.arange(n) * SAMPLE_TIME


def _random_levels(rng, n, lo_hold, hi_hold, draw):
    out = np.empty(n)
    i = 0
    while i < n:
        hold = int(round(rng.uniform(lo_hold, hi_hold) / SAMPLE_TIME))
        out[i:i + max(hold, 1)] = draw()
        i += max(hold, 1)
    return out


def make_inputs(op: OperatingPoint, duration: float, excitation: str = "steps",
                seed: int = 0, amplitude: float = 5.0, hold: float = 600.0,
                hold_min: float = 60.0, hold_max: float = 400.0,
                disturbance_steps: bool = False) -> pd.DataFrame:
    """Build an inputs table.

    Parameters
    ----------
    op : operating point giving the nominal flaps and disturbances.
    duration : length, s (a whole number of 5 s samples).
    excitation : ``"steps"``, ``"prbs"`` or ``"none"`` (constant inputs).
    seed : seed of the random parts.
    amplitude : flap excursion around nominal, % opening.
    hold : hold time of each level for ``steps``, s.
    hold_min, hold_max : range of hold times for ``prbs``, s.
    disturbance_steps : also step q_f, T_hot and X0 at random.

    Returns
    -------
    DataFrame with the columns of :data:`INPUTS_COLUMNS`.
    """
    t = _grid(duration)
    n = len(t)
    rng = np.random.default_rng(seed)
    a_c = np.full(n, op.a_c)
    a_f = np.full(n, op.a_f)
    if excitation == "steps":
        k = (t // hold).astype(int) % 4
        a_c = op.a_c + amplitude * np.select([k == 0, k == 1], [1.0, -1.0], 0.0)
        a_f = op.a_f + amplitude * np.select([k == 2, k == 3], [1.0, -1.0], 0.0)
    elif excitation == "prbs":
        a_c = op.a_c + amplitude * _random_levels(
            rng, n, hold_min, hold_max, lambda: rng.choice([-1.0, 1.0]))
        a_f = op.a_f + amplitude * _random_levels(
            rng, n, hold_min, hold_max, lambda: rng.choice([-1.0, 1.0]))
    elif excitation != "none":
        raise ValueError(f"unknown excitation {excitation!r}; use steps, prbs or none")
    df = pd.DataFrame({
        "time_s": t, "a_c_cmd": a_c, "a_f_cmd": a_f,
        "q_f": np.full(n, op.q_f), "T_amb": np.full(n, op.T_amb),
        "W_amb": np.full(n, op.W_amb), "T_hot": np.full(n, op.T_hot),
        "X0": np.full(n, op.X0),
    })
    if disturbance_steps:
        for col, size in (("q_f", 3.0), ("T_hot", 15.0), ("X0", 3.0)):
            nominal = getattr(op, col)
            df[col] = nominal + size * _random_levels(
                rng, n, 600.0, 1800.0, lambda: rng.uniform(-1.0, 1.0))
    return df


def read_inputs(path: str | Path, op: OperatingPoint) -> pd.DataFrame:
    """Read an inputs table from CSV.

    Columns other than ``time_s``, ``a_c_cmd`` and ``a_f_cmd`` are optional:
    a missing disturbance is held at the operating point.

    Raises
    ------
    LogError
        One line naming the file, column and row of the first problem.
    """
    try:
        df = pd.read_csv(path)
    except FileNotFoundError:
        raise LogError(f"{path}: no such file") from None
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as exc:
        raise LogError(f"{path}: not a readable CSV file ({str(exc).splitlines()[0]})") from None
    for col in ("time_s", "a_c_cmd", "a_f_cmd"):
        if col not in df.columns:
            raise LogError(f"{path}: missing column {col!r}")
    for col in INPUTS_COLUMNS:
        if col not in df.columns:
            df[col] = getattr(op, col)
        values = pd.to_numeric(df[col], errors="coerce")
        bad = np.flatnonzero(values.isna().to_numpy())
        if len(bad):
            # +2: one header line, and rows counted from 1
            raise LogError(f"{path}: row {bad[0] + 2}, column {col!r}: "
                           f"{df[col].iloc[bad[0]]!r} is not a number")
        df[col] = values.astype(float)
    dt = np.diff(df["time_s"].to_numpy())
    bad = np.flatnonzero(np.abs(dt - SAMPLE_TIME) > 1e-6)
    if len(bad):
        raise LogError(f"{path}: row {bad[0] + 3}, column 'time_s': samples must be "
                       f"{SAMPLE_TIME:g} s apart")
    return df[list(INPUTS_COLUMNS)].reset_index(drop=True)
