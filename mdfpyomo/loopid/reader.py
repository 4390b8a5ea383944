"""Read a control loop's log: the plant historian's text export or a plain CSV.

Two formats, told apart by the first line:

historian export (``PROCESSDATA`` first)
    tab-separated, CRLF or LF line ends, UTF-8; five metadata lines
    (``PROCESSDATA<TAB>TAG Data<TAB>time format``; ``n_cols<TAB>Ts_s<TAB>start<TAB>n``;
    ``tagname<TAB>TAG.MV<TAB>TAG.PV<TAB>TAG.SV<TAB>TAG.MODE ...``; ``desc ...``; one
    line of the exporter's settings), then rows
    ``timestamp, OP (.MV), PV, SP (.SV), MODE, flags...``.  Time is the row
    number times Ts of line 2: the stamps themselves jitter (a second repeated
    or skipped) while the rows are the historian's fixed samples.
plain CSV
    a header with ``time_s, OP, PV, SP`` and optionally ``MODE`` (any order,
    extra columns ignored).

MODE: the historian's numeric mode, 0 manual, 1 automatic, 2 cascade (all
development files hold 1 throughout); the words ``MAN``, ``AUT``/``AUTO``,
``CAS`` are read too.  Samples in manual mode are *excluded*: the loop is
identified on its longest run of consecutive automatic/cascade samples
(:attr:`LoopLog.segment`).  Why the longest run and not all automatic samples
joined: the identification simulates the process forward, and a gap would
join two unrelated states.

The loop's kind (``F`` flow, ``L`` level, ``P`` pressure, ``PD`` differential
pressure, ...) is read from the tag's ISA letters (``2111LIC31102B`` -> ``L``),
``?`` when the tag is unknown (a plain CSV).

Every error is one line naming the file, and the row and column when there
are ones (:class:`LoopError`, a :class:`mdfpyomo.logs.LogError`).
"""

from __future__ import annotations

import csv
import io
import math
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from mdfpyomo.logs import LogError

#: MODE values read as manual; all others are automatic or cascade.
MANUAL_MODES = ("0", "MAN", "MANUAL")
_AUTO_WORDS = ("1", "2", "AUT", "AUTO", "CAS", "CASCADE")
#: Shortest automatic segment that is identified, samples.
MIN_SAMPLES = 50


class LoopError(LogError):
    """A loop log that cannot be used; one line naming the file (row, column)."""


@dataclass(frozen=True)
class LoopLog:
    """One loop's log, the automatic segment that is identified.

    Attributes
    ----------
    path : the file.
    tag : the loop's tag (the file's stem for a plain CSV).
    kind : the loop kind from the tag's letters (``F``, ``L``, ``P``, ``PD``,
        ``T``, ...), ``?`` if unknown.
    time_s : sample times, s (from the segment's start).
    op : controller output OP, % (as logged).
    pv : process variable, engineering units.
    sp : set point, engineering units.
    n_total : samples in the file.
    n_manual : samples in manual mode.
    segment : (first, last + 1) row of the identified segment in the data.
    """

    path: str
    tag: str
    kind: str
    time_s: np.ndarray
    op: np.ndarray
    pv: np.ndarray
    sp: np.ndarray
    n_total: int
    n_manual: int
    segment: tuple[int, int]

    @property
    def ts(self) -> float:
        """Sampling period, s (the median step)."""
        return float(np.median(np.diff(self.time_s)))


def loop_kind(tag: str) -> str:
    """The kind letters of an ISA tag: ``2111LIC31102B`` -> ``L``, ``2411PDIC10321`` -> ``PD``.

    The first run of letters that ends in ``IC``/``C`` (controller) or is
    followed by digits, stripped of its function letters (I, C, R, T as
    in *indicating controller*); ``?`` when nothing matches.
    """
    name = tag.split("_")[-1] if "_" in tag else tag
    m = re.search(r"([A-Z]{1,3})I?C(?=\d)", name.upper())
    if not m:
        return "?"
    letters = m.group(1)
    # the measured-variable letter plus an optional modifier (D differential)
    if letters.endswith("I") and len(letters) > 1:
        letters = letters[:-1]
    return letters if letters in ("F", "L", "P", "PD", "T", "A", "FD", "LD", "TD") else letters[:2]


def read_loop(path: str | Path) -> LoopLog:
    """Read a loop log in either format (module docstring).

    Raises
    ------
    LoopError
        A file in neither format, a missing or non-numeric column, a PV
        that is empty, a loop entirely in manual mode, too short an
        automatic segment, or a constant OP.
    """
    path = Path(path)
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise LoopError(f"{path}: cannot read ({exc.strerror or exc})") from None
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError:
        text = raw.decode("latin-1")
    lines = text.splitlines()
    if not lines or not any(s.strip() for s in lines):
        raise LoopError(f"{path}: empty file")
    if lines[0].startswith("PROCESSDATA"):
        tag, cols, rows, first_row = _historian(path, lines)
    else:
        tag, cols, rows, first_row = _plain(path, text)
    return _segment(path, tag, cols, rows, first_row)


def _historian(path: Path, lines: list[str]):
    if len(lines) < 6:
        raise LoopError(f"{path}: historian export with {len(lines)} lines; expected five "
                        "metadata lines and then data")
    head = lines[0].split("\t")
    tag = head[1].removesuffix(" Data").strip() if len(head) > 1 else path.stem
    names = lines[2].split("\t")
    if names[0].strip().lower() != "tagname":
        raise LoopError(f"{path}: line 3: expected 'tagname' and the column tags, got "
                        f"{lines[2][:40]!r}")
    suffix = [n.strip().rsplit(".", 1)[-1].upper() for n in names[1:]]
    want = {"OP": "MV", "PV": "PV", "SP": "SV", "MODE": "MODE"}
    index = {}
    for name, suf in want.items():
        if suf in suffix:
            index[name] = 1 + suffix.index(suf)
        elif name in ("OP", "PV"):
            raise LoopError(f"{path}: line 3: no {name} column (*.{suf}) among "
                            f"{', '.join(n.strip() for n in names[1:6])}")
    try:
        ts = float(lines[1].split("\t")[1])
    except (IndexError, ValueError):
        raise LoopError(f"{path}: line 2: expected n_cols<TAB>Ts_s<TAB>start<TAB>n, got "
                        f"{lines[1][:40]!r}") from None
    rows = []
    for i, line in enumerate(lines[5:], start=6):
        if not line.strip():
            continue
        f = line.split("\t")
        try:
            _timestamp(f[0])
        except ValueError:
            raise LoopError(f"{path}: row {i}, column timestamp: {f[0][:30]!r} is not a "
                            "time yyyy-MM-dd HH:mm:ss") from None
        # the export's stamps jitter by +-10 s (repeated or skipped seconds) while the
        # rows are the historian's fixed 10 s samples: time is row x Ts of line 2
        rows.append([len(rows) * ts] + [f[index[n]] if n in index and index[n] < len(f) else ""
                                for n in ("OP", "PV", "SP", "MODE")])
    if not rows:
        raise LoopError(f"{path}: historian export without data rows")
    return tag, ("time_s", "OP", "PV", "SP", "MODE"), rows, 6


def _timestamp(text: str) -> float:
    from datetime import datetime

    # naive times as read, without the local zone: no DST jump inside a log
    return (datetime.strptime(text.strip(), "%Y-%m-%d %H:%M:%S")
            - datetime(1970, 1, 1)).total_seconds()


def _plain(path: Path, text: str):
    try:
        dialect = csv.Sniffer().sniff(text[:2000], delimiters=",;\t")
        delim = dialect.delimiter
    except csv.Error:
        delim = ","
    reader = csv.reader(io.StringIO(text), delimiter=delim)
    header = [h.strip() for h in next(reader)]
    upper = [h.upper() for h in header]
    if not {"OP", "PV"} & set(upper) or "TIME_S" not in upper:
        raise LoopError(f"{path}: neither a historian export (first line PROCESSDATA) nor "
                        f"a CSV with columns time_s, OP, PV, SP[, MODE]; header "
                        f"{', '.join(header[:6])[:60]!r}")
    for need in ("OP", "PV"):
        if need not in upper:
            raise LoopError(f"{path}: no {need} column (columns time_s, OP, PV, SP[, MODE])")
    idx = {n: upper.index(n.upper()) for n in ("time_s", "OP", "PV", "SP", "MODE")
           if n.upper() in upper}
    rows = []
    for i, f in enumerate(reader, start=2):
        if not any(x.strip() for x in f):
            continue
        row = [f[idx[n]] if n in idx and idx[n] < len(f) else ""
               for n in ("time_s", "OP", "PV", "SP", "MODE")]
        try:
            row[0] = float(row[0])
        except ValueError:
            raise LoopError(f"{path}: row {i}, column time_s: {row[0]!r} is not a number") \
                from None
        rows.append(row)
    if not rows:
        raise LoopError(f"{path}: CSV without data rows")
    return path.stem, ("time_s", "OP", "PV", "SP", "MODE"), rows, 2


def _number(path, text: str, row: int, col: str) -> float:
    s = text.strip()
    if s == "" or s.lower() == "nan":
        return math.nan
    try:
        return float(s)
    except ValueError:
        raise LoopError(f"{path}: row {row}, column {col}: {s[:30]!r} is not a number") \
            from None


def _segment(path: Path, tag: str, cols, rows, first_row: int) -> LoopLog:
    n = len(rows)
    t = np.array([r[0] for r in rows], dtype=float)
    op = np.array([_number(path, r[1], first_row + i, "OP") for i, r in enumerate(rows)])
    pv = np.array([_number(path, r[2], first_row + i, "PV") for i, r in enumerate(rows)])
    sp = np.array([_number(path, r[3], first_row + i, "SP") if r[3].strip() else math.nan
                   for i, r in enumerate(rows)])
    modes = [r[4].strip().upper() for r in rows]
    for i, mo in enumerate(modes):
        if mo and mo not in MANUAL_MODES and mo not in _AUTO_WORDS:
            try:
                float(mo)
            except ValueError:
                raise LoopError(f"{path}: row {first_row + i}, column MODE: {mo[:20]!r}; use "
                                "0/MAN, 1/AUT or 2/CAS") from None
    if np.isnan(pv).all():
        raise LoopError(f"{path}: column PV is empty (missing PV)")
    if np.any(np.diff(t) <= 0):
        i = int(np.argmax(np.diff(t) <= 0)) + 1
        raise LoopError(f"{path}: row {first_row + i}, column time_s: time does not increase")
    auto = np.array([mo not in MANUAL_MODES for mo in modes]) & np.isfinite(op) \
        & np.isfinite(pv)
    n_manual = sum(mo in MANUAL_MODES for mo in modes)
    if n_manual == n:
        raise LoopError(f"{path}: all {n} samples are in manual mode (MODE); nothing to "
                        "identify in closed loop")
    start, stop = _longest_run(auto)
    if stop - start < MIN_SAMPLES:
        raise LoopError(f"{path}: the longest automatic segment with finite OP and PV has "
                        f"{stop - start} samples (rows {first_row + start}..); need "
                        f"{MIN_SAMPLES}")
    seg = slice(start, stop)
    if np.ptp(op[seg]) < 1e-9:
        raise LoopError(f"{path}: column OP is constant ({op[start]:g}) in the automatic "
                        f"segment; a loop whose valve is never commanded shows no stiction")
    spv = sp[seg]
    if np.isnan(spv).all():
        spv = np.full(stop - start, np.nan)
    return LoopLog(path=str(path), tag=tag, kind=loop_kind(tag), time_s=t[seg] - t[start],
                   op=op[seg], pv=pv[seg], sp=spv, n_total=n, n_manual=n_manual,
                   segment=(start, stop))


def _longest_run(mask: np.ndarray) -> tuple[int, int]:
    best, cur = (0, 0), None
    for i, ok in enumerate(mask):
        if ok and cur is None:
            cur = i
        if (not ok or i == len(mask) - 1) and cur is not None:
            end = i + 1 if ok else i
            if end - cur > best[1] - best[0]:
                best = (cur, end)
            cur = None
    return best
