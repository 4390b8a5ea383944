"""An append-only CSV file that a kill at any moment leaves readable.

The header is written when the file is made; each row is one ``write(2)``
of one whole line on a file opened with ``O_APPEND``, followed by
``fsync``.  A process killed (even by SIGKILL) therefore leaves the header
and whole rows only: a write to a regular file is not cut short by a
signal.  Numbers are written with 10 significant digits, NaN and None as
an empty cell, like :func:`mdfpyomo.logs.write_log`.
"""

from __future__ import annotations

import math
import os
from pathlib import Path


def _cell(v) -> str:
    if v is None:
        return ""
    if isinstance(v, bool):
        return str(int(v))
    if isinstance(v, float):
        return "" if math.isnan(v) else f"{v:.10g}"
    text = str(v)
    if any(c in text for c in ',"\n\r'):
        return '"' + text.replace('"', '""') + '"'
    return text


class AppendCsv:
    """A CSV file with fixed columns, appended to row by row.

    Parameters
    ----------
    path : the file; made (with its header) if absent, else appended to
        when its header is the same, else an error.
    columns : the column names.
    sync : fsync after each row (a power cut loses at most the row being written).
    """

    def __init__(self, path: str | Path, columns: list[str], sync: bool = True):
        self.path = Path(path)
        self.columns = list(columns)
        self.sync = sync
        header = ",".join(self.columns) + "\n"
        if self.path.exists() and self.path.stat().st_size > 0:
            with open(self.path, encoding="utf-8") as f:
                first = f.readline()
            if first != header:
                raise ValueError(f"{self.path}: exists with other columns; use another file "
                                 f"or remove it")
            self._fd = os.open(self.path, os.O_WRONLY | os.O_APPEND)
        else:
            self._fd = os.open(self.path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
            self._write(header)
        self.rows = 0

    def _write(self, line: str) -> None:
        data = line.encode("utf-8")
        n = os.write(self._fd, data)
        if n != len(data):  # a full disk: the line is cut, say so instead of going on
            raise OSError(f"{self.path}: short write ({n} of {len(data)} bytes)")
        if self.sync:
            os.fsync(self._fd)

    def append(self, row: dict) -> None:
        """Append one row (missing columns empty)."""
        self._write(",".join(_cell(row.get(c)) for c in self.columns) + "\n")
        self.rows += 1

    def close(self) -> None:
        """Close the file (rows already written stay)."""
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None
