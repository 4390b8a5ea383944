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
    give the same file byte for byte.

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
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    out.to_csv(path, index=False, float_format="%.10g", lineterminator="\n")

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
