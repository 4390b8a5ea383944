"""Plant-log CSV schema: the columns every part of mdfpyomo reads and writes.

A plant log is a CSV file sampled every 5 s with these columns, in this
order (extra columns such as ``X0_true`` may follow):

=========  ======  ==================================================
column     units   meaning
=========  ======  ==================================================
time_s     s       sample time
a_c_cmd    %       hot-gas flap, commanded opening
a_f_cmd    %       ambient-air flap, commanded opening
a_c_pos    %       hot-gas flap, actual position
a_f_pos    %       ambient-air flap, actual position
q_f        t/h     wet fibre flow
T_amb      degC    ambient temperature
W_amb      kg/kg   ambient specific humidity
T_hot      degC    hot-gas temperature
T_in       degC    air temperature at the tube inlet
T_out      degC    air temperature at the tube outlet
F_in       kg/s    total air flow into the tube
X_f        %       dry-fibre moisture, wet basis, as measured (delayed)
=========  ======  ==================================================

Inputs and disturbances in a row hold over the sample that *starts* at
``time_s``; outputs are the values measured at ``time_s``.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from mdfpyomo.atomic import replacing

#: The fixed log columns and their units.
LOG_COLUMNS: dict[str, str] = {
    "time_s": "s",
    "a_c_cmd": "%",
    "a_f_cmd": "%",
    "a_c_pos": "%",
    "a_f_pos": "%",
    "q_f": "t/h",
    "T_amb": "degC",
    "W_amb": "kg/kg",
    "T_hot": "degC",
    "T_in": "degC",
    "T_out": "degC",
    "F_in": "kg/s",
    "X_f": "%",
}

#: The position column of each flap's command column.
POSITION_OF = {"a_c_cmd": "a_c_pos", "a_f_cmd": "a_f_pos"}

#: Sampling period of every log, s.
SAMPLE_TIME = 5.0

#: Columns that are inputs or measured disturbances of the model.
INPUT_COLUMNS = ("a_c_pos", "a_f_pos", "q_f", "T_amb", "W_amb", "T_hot")
#: Columns that are measured outputs of the model.
OUTPUT_COLUMNS = ("X_f", "T_in", "F_in", "T_out")


class LogError(ValueError):
    """A plant log that cannot be used; the message is one line naming the
    file, the column and the first bad row."""


def write_log(df: pd.DataFrame, path: str | Path) -> None:
    """Write a plant log with the schema's columns first.

    Numbers are written with 10 significant digits, so that the same data
    give the same file byte for byte.  The file appears whole or not at all
    (:mod:`mdfpyomo.atomic`).

    Raises
    ------
    LogError
        If a schema column is missing.
    """
    missing = [c for c in LOG_COLUMNS if c not in df.columns]
    if missing:
        raise LogError(f"{path}: cannot write a log without column {missing[0]!r}")
    extra = [c for c in df.columns if c not in LOG_COLUMNS]
    out = df[list(LOG_COLUMNS) + extra]
    with replacing(path) as tmp:
        out.to_csv(tmp, index=False, float_format="%.10g", lineterminator="\n")

#: Standard deviation of the measurement noise that ``--noise`` adds to each
#: measured output (units of the log): the order of an industrial
#: thermocouple, Pitot-tube flow meter and NIR moisture sensor.
MEASUREMENT_NOISE_STD: dict[str, float] = {
    "T_in": 0.5,
    "T_out": 0.3,
    "F_in": 0.3,
    "X_f": 0.05,
}


def add_measurement_noise(df: pd.DataFrame, seed: int,
                          std: dict[str, float] = MEASUREMENT_NOISE_STD) -> pd.DataFrame:
    """Return a copy of ``df`` with seeded Gaussian noise on the measured outputs.

    Parameters
    ----------
    df : log-schema DataFrame.
    seed : seed of ``numpy.random.default_rng``; the same seed gives the same noise.
    std : standard deviation per column, in the column's units.
    """
    rng = np.random.default_rng(seed)
    out = df.copy()
    for col, s in std.items():
        out[col] = out[col] + rng.normal(0.0, s, len(out))
    return out


# ---------------------------------------------------------------------------
# Reading and validating a log
# ---------------------------------------------------------------------------

#: Plausible range of each column in its schema units (docs/logs.md).  The
#: ranges hold for an MDF fibre dryer (they are wider than the model's
#: operating window) and are narrow enough to catch a unit mistake:
#: temperatures in degF or K, humidities in g/kg, moistures and flaps as
#: fractions.  A dryer outside them widens a range with ``ranges=`` of
#: :func:`read_log` (``mdfpyomo fit --allow-range COLUMN=LO:HI``).  Extra
#: columns written by the simulators are checked too when present.
PLAUSIBLE_RANGES: dict[str, tuple[float, float]] = {
    "a_c_cmd": (0.0, 100.0),
    "a_f_cmd": (0.0, 100.0),
    "a_c_pos": (0.0, 100.0),
    "a_f_pos": (0.0, 100.0),
    "q_f": (1.0, 150.0),
    "T_amb": (-40.0, 50.0),
    "W_amb": (0.0, 0.06),
    "T_hot": (100.0, 550.0),
    "T_in": (50.0, 300.0),
    "T_out": (20.0, 150.0),
    "F_in": (1.0, 500.0),
    "X_f": (0.5, 40.0),
    "X0_true": (5.0, 80.0),
    "X_true": (0.5, 40.0),
    "X_f_true": (0.5, 40.0),
}

#: Units of the extra columns that have a plausible range.
_EXTRA_UNITS = {"X0_true": "%", "X_true": "%", "X_f_true": "%"}

#: Ordering of temperatures that holds in every row of a dryer log, with a
#: margin of several sensor noise deviations, K: the mixing chamber cannot
#: heat the air above the hot gas, and the air cools while it dries the
#: fibre.  A temperature logged in degF breaks one of them inside the ranges.
TEMPERATURE_ORDER = (("T_in", "T_hot", 5.0), ("T_out", "T_in", 5.0))

#: A flap whose position spans no more than this (%), the stiction band of
#: the plant's flaps, counts as never moving (:func:`unmoved_flaps`).
FLAP_MOVE_BAND = 0.5

_BLANKS = ("", "nan", "na", "n/a", "null", "none")
_TEMPERATURES = ("T_amb", "T_hot", "T_in", "T_out")
_FLAPS = ("a_c_cmd", "a_f_cmd", "a_c_pos", "a_f_pos")


@dataclass(frozen=True)
class LogInfo:
    """What :func:`read_log` found and did.

    Attributes
    ----------
    path : the file read.
    n_samples : rows after gap filling.
    t0 : first time stamp of the file, s (the returned ``time_s`` keeps it).
    filled : samples filled per column (only columns with fills).
    n_filled : number of rows that had at least one filled value.
    filled_outputs : per measured output, the row indices whose value was
        filled; an estimator should not fit these (they were never measured).
    positions_missing : position columns the file lacked (only with
        ``read_log(..., positions="optional")``); they hold a copy of the
        command until :mod:`mdfpyomo.estimation.positions` replaces them.
    """

    path: str
    n_samples: int
    t0: float
    filled: dict
    n_filled: int
    filled_outputs: dict
    positions_missing: tuple = ()

    def as_dict(self) -> dict:
        """JSON-friendly summary (without the row lists)."""
        return {"path": self.path, "n_samples": self.n_samples, "t0": self.t0,
                "filled": dict(self.filled), "n_filled": self.n_filled,
                "positions_missing": list(self.positions_missing)}


def _row(i: int) -> str:
    # Row numbers in messages count data rows from 1; the CSV line is one
    # more because of the header, which is what an editor shows.
    return f"row {i + 1} (line {i + 2})"


def _header(path) -> list[str]:
    """The header's names as written (pandas renames a repeated name ``X.1``)."""
    import csv

    with open(path, newline="", encoding="utf-8", errors="replace") as f:
        first = next(csv.reader(f), [])
    return [c.strip().lstrip("\ufeff") for c in first]


def _check_columns(raw: pd.DataFrame, path) -> None:
    import difflib

    header = _header(path)
    for i, name in enumerate(header):
        if name and name in header[:i]:
            raise LogError(f"{path}: column {name!r}, header (line 1): the name appears twice "
                           f"(columns {header.index(name) + 1} and {i + 1})")
    present = [str(c) for c in raw.columns]
    for col in LOG_COLUMNS:
        if col in present:
            continue
        unknown = [c for c in present if c not in LOG_COLUMNS]
        close = difflib.get_close_matches(col, unknown, n=1, cutoff=0.6)
        if not close:
            close = [c for c in unknown if c.strip().lower().replace(" ", "_") == col.lower()]
        hint = f" (found {close[0]!r}: rename it to {col!r})" if close else ""
        raise LogError(f"{path}: missing column {col!r}{hint}; "
                       f"a log needs {', '.join(LOG_COLUMNS)}")
    dups = [c for c in present if present.count(c) > 1]
    if dups:
        raise LogError(f"{path}: column {dups[0]!r} appears twice")


def _to_numeric(raw: pd.DataFrame, path) -> pd.DataFrame:
    out = pd.DataFrame(index=raw.index)
    for col in raw.columns:
        text = raw[col]
        values = pd.to_numeric(text.str.strip() if text.dtype == object else text,
                               errors="coerce")
        # blank cells and the usual spellings of "no value" are gaps, not typos
        blank = text.isna() | text.astype(str).str.strip().str.lower().isin(_BLANKS)
        bad = values.isna() & ~blank
        if col in LOG_COLUMNS and bad.any():
            i = int(np.flatnonzero(bad.to_numpy())[0])
            raise LogError(f"{path}: column {col!r}, {_row(i)}: {text.iloc[i]!r} is not a number")
        if col in LOG_COLUMNS:
            inf = np.isinf(values.to_numpy(dtype=float))
            if inf.any():
                i = int(np.flatnonzero(inf)[0])
                raise LogError(f"{path}: column {col!r}, {_row(i)}: {text.iloc[i]!r} is not finite")
        out[col] = values
    return out


def _nan_runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """(start, stop) index pairs of the runs of True in ``mask``."""
    edges = np.diff(np.concatenate([[0], mask.astype(int), [0]]))
    return list(zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)))


def _check_time(df: pd.DataFrame, path, fill_gaps: float | None) -> pd.DataFrame:
    t = df["time_s"].to_numpy(dtype=float)
    if np.isnan(t).any():
        i = int(np.flatnonzero(np.isnan(t))[0])
        raise LogError(f"{path}: column 'time_s', {_row(i)}: time is missing")
    dt = np.diff(t)
    if (dt == 0).any():
        i = int(np.flatnonzero(dt == 0)[0]) + 1
        raise LogError(f"{path}: column 'time_s', {_row(i)}: duplicated time {t[i]:g} s")
    if (dt < 0).any():
        i = int(np.flatnonzero(dt < 0)[0]) + 1
        raise LogError(f"{path}: column 'time_s', {_row(i)}: time decreases "
                       f"({t[i - 1]:g} s -> {t[i]:g} s)")
    steps = dt / SAMPLE_TIME
    whole = np.abs(steps - np.round(steps)) < 1e-3
    if not whole.all():
        i = int(np.flatnonzero(~whole)[0]) + 1
        raise LogError(f"{path}: column 'time_s', {_row(i)}: uneven sampling, step "
                       f"{dt[i - 1]:g} s (every log is sampled every {SAMPLE_TIME:g} s)")
    missing = np.round(steps).astype(int) - 1
    if (missing > 0).any():
        i = int(np.flatnonzero(missing > 0)[0]) + 1
        gap = dt[i - 1] - SAMPLE_TIME
        if fill_gaps is None or gap > fill_gaps + 1e-9:
            hint = ("; --fill-gaps SECONDS bridges gaps up to SECONDS" if fill_gaps is None
                    else f", longer than --fill-gaps {fill_gaps:g}")
            raise LogError(f"{path}: column 'time_s', {_row(i)}: uneven sampling, "
                           f"{gap:g} s of samples missing before {t[i]:g} s{hint}")
        # insert the missing rows as all-NaN; they are filled below like blanks
        full = t[0] + SAMPLE_TIME * np.arange(int(round((t[-1] - t[0]) / SAMPLE_TIME)) + 1)
        df = df.set_index(np.round((t - t[0]) / SAMPLE_TIME).astype(int))
        df = df.reindex(range(len(full)))
        df["time_s"] = full
        df = df.reset_index(drop=True)
    return df


def _fill(df: pd.DataFrame, path, fill_gaps: float | None):
    filled, filled_rows = {}, {}
    any_filled = np.zeros(len(df), dtype=bool)
    for col in LOG_COLUMNS:
        if col == "time_s":
            continue
        v = df[col].to_numpy(dtype=float)
        nan = np.isnan(v)
        if not nan.any():
            continue
        runs = _nan_runs(nan)
        if nan.all():
            raise LogError(f"{path}: column {col!r}, {_row(0)}: the column holds no values")
        for a, b in runs:
            span = (b - a) * SAMPLE_TIME
            if fill_gaps is None or span > fill_gaps + 1e-9:
                what = (f"{b - a} missing value{'s' if b - a > 1 else ''} ({span:g} s)")
                hint = ("; --fill-gaps SECONDS bridges gaps up to SECONDS" if fill_gaps is None
                        else f", longer than --fill-gaps {fill_gaps:g}")
                raise LogError(f"{path}: column {col!r}, {_row(a)}: {what}{hint}")
        s = pd.Series(v)
        if col in OUTPUT_COLUMNS:
            # outputs: linear interpolation only so that plots stay continuous;
            # the rows are reported in filled_outputs and left out of a fit
            s = s.interpolate(limit_direction="both")
            filled_rows[col] = np.flatnonzero(nan).tolist()
        else:
            # inputs hold over their sample: the last known value held on
            # (zero-order hold), the first known one backwards at the start
            s = s.ffill().bfill()
        df[col] = s.to_numpy()
        filled[col] = int(nan.sum())
        any_filled |= nan
    return df, filled, int(any_filled.sum()), filled_rows


def _unit_hint(col: str, v: np.ndarray) -> str:
    lo, hi = PLAUSIBLE_RANGES[col]
    vmin, vmax = float(np.min(v)), float(np.max(v))
    if col in _TEMPERATURES:
        f = (v - 32.0) / 1.8
        if lo <= f.min() and f.max() <= hi and vmax > hi:
            return "; the values look like degF, the log needs degC"
        k = v - 273.15
        if lo <= k.min() and k.max() <= hi:
            return "; the values look like kelvin, the log needs degC"
    if col == "X_f" and vmax <= 1.0:
        return "; the values look like fractions, the log needs % (wet basis)"
    if col in _FLAPS and vmax <= 1.0 + 1e-12 and vmin >= 0.0:
        return "; the values look like fractions, the log needs % opening"
    if col == "W_amb" and vmin >= 0.0 and vmax <= 100.0:
        return "; the values look like g/kg or %, the log needs kg/kg"
    return ""


def _check_ranges(df: pd.DataFrame, path, ranges: dict) -> None:
    for col, (lo, hi) in ranges.items():
        if col not in df.columns:
            continue
        v = df[col].to_numpy(dtype=float)
        if np.isnan(v).all():
            continue
        bad = (v < lo) | (v > hi)
        # Fractions pass a 0..100 range check, so flaps and X_f also fail
        # when the whole column is <= 1 (no MDF dryer runs with every
        # flap under 1 % or fibre drier than 1 %).
        fraction = ((col in _FLAPS and np.nanmax(v) <= 1.0 and lo < 1.0)
                    or (col == "X_f" and np.nanmax(v) <= 1.0 and lo < 1.0))
        if bad.any() or fraction:
            i = int(np.flatnonzero(bad)[0]) if bad.any() else int(np.nanargmax(v))
            unit = LOG_COLUMNS.get(col) or _EXTRA_UNITS.get(col, "")
            hint = _unit_hint(col, v) if col in PLAUSIBLE_RANGES else ""
            raise LogError(f"{path}: column {col!r}, {_row(i)}: {v[i]:g} {unit} is outside "
                           f"the plausible range {lo:g}..{hi:g} {unit}{hint}; "
                           f"--allow-range {col}=LO:HI widens it")


def _check_order(df: pd.DataFrame, path) -> None:
    for low, high, margin in TEMPERATURE_ORDER:
        v, w = df[low].to_numpy(dtype=float), df[high].to_numpy(dtype=float)
        bad = v > w + margin
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise LogError(f"{path}: column {low!r}, {_row(i)}: {v[i]:g} degC is above "
                           f"{high} = {w[i]:g} degC, impossible in a dryer (is one of them "
                           f"in degF, or are the columns swapped? the log needs degC)")


def parse_range(text: str) -> tuple[str, tuple[float, float]]:
    """``"COLUMN=LO:HI"`` -> ``(COLUMN, (LO, HI))`` in the column's units.

    Raises
    ------
    LogError
        If the text is not of that form, names no column with a range, or LO >= HI.
    """
    name, eq, span = text.partition("=")
    name = name.strip()
    lo_text, colon, hi_text = span.partition(":")
    if not eq or not colon or name not in PLAUSIBLE_RANGES:
        raise LogError(f"--allow-range {text!r}: expected COLUMN=LO:HI with COLUMN one of "
                       f"{', '.join(PLAUSIBLE_RANGES)}")
    try:
        lo, hi = float(lo_text), float(hi_text)
    except ValueError:
        raise LogError(f"--allow-range {text!r}: LO and HI must be numbers") from None
    if not (np.isfinite(lo) and np.isfinite(hi) and lo < hi):
        raise LogError(f"--allow-range {text!r}: LO must be finite and below HI")
    return name, (lo, hi)


def unmoved_flaps(df: pd.DataFrame, band: float = FLAP_MOVE_BAND) -> list[str]:
    """Position columns of the flaps that never move by more than ``band`` (%)."""
    return [c for c in ("a_c_pos", "a_f_pos")
            if float(df[c].max() - df[c].min()) <= band]


def read_log(path: str | Path, fill_gaps: float | None = None,
             min_samples: int = 12,
             ranges: dict[str, tuple[float, float]] | None = None,
             positions: str = "required") -> tuple[pd.DataFrame, LogInfo]:
    """Read and validate a plant log.

    Parameters
    ----------
    path : CSV file with the schema's columns (any order; extra columns kept).
    fill_gaps : if given, bridge gaps of at most this many seconds, s:
        missing rows (a time step that is a whole multiple of 5 s) and blank
        values.  Inputs are held at their last value (they are piecewise
        constant), outputs are interpolated and listed in
        ``LogInfo.filled_outputs`` so that a fit leaves them out.  Without
        it any gap is an error.
    min_samples : fewest rows a usable log has.
    ranges : plausible ranges that replace those of
        :data:`PLAUSIBLE_RANGES` for the columns named (schema units).
    positions : ``required`` (a missing ``a_c_pos`` / ``a_f_pos`` is an
        error) or ``optional``: a missing one is filled with a copy of its
        command and named in ``LogInfo.positions_missing`` (``mdfpyomo fit``
        then identifies the positions, :mod:`mdfpyomo.estimation.positions`).

    Returns
    -------
    (DataFrame, LogInfo): the log with float columns on an even 5 s grid
    (time stamps as in the file), and what was found and filled.

    Raises
    ------
    LogError
        With a one-line message naming the file, the column and the first bad
        row, for: a missing file, a missing or misnamed column, a
        column name that appears twice, a non-numeric or infinite value,
        missing values (unless bridged), duplicated or decreasing time,
        uneven sampling, a value outside :data:`PLAUSIBLE_RANGES` (with a
        hint when the column looks like fractions, degF, kelvin or g/kg), a
        row breaking :data:`TEMPERATURE_ORDER`, and a log that is too short.
    """
    path = Path(path)
    if fill_gaps is not None and not (fill_gaps >= 0 and np.isfinite(fill_gaps)):
        raise LogError(f"{path}: --fill-gaps must be a non-negative number of seconds, "
                       f"got {fill_gaps!r}")
    try:
        raw = pd.read_csv(path, dtype=str, keep_default_na=False, skipinitialspace=True)
    except FileNotFoundError:
        raise LogError(f"{path}: no such log file") from None
    except IsADirectoryError:
        raise LogError(f"{path}: is a folder, not a log file") from None
    except OSError as exc:
        raise LogError(f"{path}: cannot read the log ({exc.strerror or exc})") from None
    except (pd.errors.EmptyDataError, pd.errors.ParserError, UnicodeDecodeError) as exc:
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else "empty file"
        raise LogError(f"{path}: not a readable CSV file ({first})") from None
    raw.columns = [str(c).strip() for c in raw.columns]
    if positions not in ("required", "optional"):
        raise ValueError(f"positions must be 'required' or 'optional', got {positions!r}")
    missing = ()
    if positions == "optional":
        missing = tuple(p for c, p in POSITION_OF.items()
                        if p not in raw.columns and c in raw.columns)
        for cmd, pos in POSITION_OF.items():
            if pos in missing:
                raw[pos] = raw[cmd]
    _check_columns(raw, path)
    df = _to_numeric(raw, path)
    if len(df) < 1:
        raise LogError(f"{path}: column 'time_s': the log has no rows")
    df = _check_time(df, path, fill_gaps)
    df, filled, n_filled, filled_rows = _fill(df, path, fill_gaps)
    if len(df) < min_samples:
        raise LogError(f"{path}: column 'time_s': only {len(df)} samples; a fit needs at "
                       f"least {min_samples} ({min_samples * SAMPLE_TIME:g} s)")
    _check_ranges(df, path, {**PLAUSIBLE_RANGES, **(ranges or {})})
    _check_order(df, path)
    cols = list(LOG_COLUMNS) + [c for c in df.columns if c not in LOG_COLUMNS]
    info = LogInfo(path=str(path), n_samples=len(df), t0=float(df["time_s"].iloc[0]),
                   filled=filled, n_filled=n_filled, filled_outputs=filled_rows,
                   positions_missing=missing)
    return df[cols].astype(float).reset_index(drop=True), info
