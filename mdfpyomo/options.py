"""The options the commands share, with one meaning everywhere.

``--seed N``
    seed of every random draw the command makes (a non-negative integer,
    default 0); the same seed gives the same random draws.
``--quiet``
    print nothing but errors (no progress, no tables, no "wrote" lines).
``--out``
    where the command's result goes: a file for ``simulate`` and ``fit``, a
    folder for ``loop``. It is checked before the work starts
    (:mod:`mdfpyomo.paths`); missing folders are created; an existing file
    is replaced.

Numbers given on the command line must be finite: ``nan`` or ``inf`` is an
error when the line is read.
"""

from __future__ import annotations

import argparse
import math

from mdfpyomo.paths import output_dir, output_file


def seed(text: str) -> int:
    """An argparse ``type=``: a non-negative integer seed."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"the seed must be >= 0, got {value}")
    return value


def number(text: str) -> float:
    """An argparse ``type=``: a finite number."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"{text!r} is not a finite number")
    return value


def add_seed(parser, draws: str) -> None:
    """Add ``--seed``; ``draws`` says what is random in this command."""
    parser.add_argument("--seed", type=seed, default=0, metavar="N",
                        help=f"seed of {draws} (integer >= 0, default 0)")


def add_quiet(parser) -> None:
    """Add ``--quiet``."""
    parser.add_argument("--quiet", action="store_true", help="print nothing but errors")


def add_out(parser, metavar: str, what: str, folder: bool = False,
            files: tuple[str, ...] = ()) -> None:
    """Add the required ``--out``: a file, or with ``folder`` a folder holding ``files``."""
    kind = output_dir(what, files) if folder else output_file(what)
    holds = f": {', '.join(files)}" if files else ""
    created = "created if missing" if folder else "missing folders are created"
    parser.add_argument("--out", required=True, metavar=metavar, type=kind,
                        help=f"{what}{holds} ({created}; checked before the work starts)")
