"""Checks of the files a command reads and writes, made before any work starts.

Every ``mdfpyomo`` command passes its path options through these checks
(as argparse ``type=``: :func:`input_file`, :func:`output_file`,
:func:`output_dir`), so that a folder given for a file, a file given for a
folder, or a place that cannot be written is a one-line error naming the
path when the command line is read, not a traceback at the end of a long run.

An output is checked without being created: the nearest existing folder
above it must be a folder in which a file can be created (tried with a
temporary file, since ``os.access`` says yes to root on any mounted file
system). The writers create missing folders themselves.
"""

from __future__ import annotations

import argparse
import functools
import os
import tempfile
from collections.abc import Callable
from pathlib import Path


class PathError(argparse.ArgumentTypeError, ValueError):
    """A path that cannot be used; the message is one line naming the path."""


def _one_line(check):
    """Turn an OSError met while looking at a path (a folder we may not enter) into PathError."""
    @functools.wraps(check)
    def checked(path, *args, **kwargs):
        try:
            return check(path, *args, **kwargs)
        except OSError as exc:
            raise PathError(f"{path}: {exc.strerror or exc}") from None
    return checked


def _text(path) -> str:
    text = os.fspath(path)
    if not text.strip():
        raise PathError("an empty path was given")
    return text


def _probe_folder(folder: Path, path: str, what: str) -> None:
    """Raise PathError unless a file can be created in existing ``folder``."""
    try:
        fd, probe = tempfile.mkstemp(dir=folder, prefix=".mdfpyomo-write-test-")
    except OSError as exc:
        raise PathError(f"{path}: cannot write the {what} in {folder} ({exc.strerror})") from None
    os.close(fd)
    os.unlink(probe)


def _check_creatable(folder: Path, path: str, what: str) -> None:
    """Raise PathError unless ``folder`` exists or can be created, and is writable."""
    existing = folder
    while not existing.exists() and existing != existing.parent:
        existing = existing.parent
    if not existing.is_dir():
        raise PathError(f"{path}: {existing} is a file, not a folder")
    _probe_folder(existing, path, what)


@_one_line
def check_input_file(path, what: str) -> str:
    """Return ``path`` if it is a readable file.

    Parameters
    ----------
    path : the path given on the command line.
    what : what the file is, for the message ("log file", "parameter file").

    Raises
    ------
    PathError
        Missing, a folder, or not readable.
    """
    text = _text(path)
    p = Path(text)
    if p.is_dir():
        raise PathError(f"{text}: is a folder, not a file (the {what})")
    if not p.exists():
        raise PathError(f"{text}: no such {what}")
    try:
        with open(p, "rb"):
            pass
    except OSError as exc:
        raise PathError(f"{text}: cannot read the {what} ({exc.strerror})") from None
    return text


@_one_line
def check_output_file(path, what: str = "output file") -> str:
    """Return ``path`` if a file can be written there (an existing file is replaced).

    Raises
    ------
    PathError
        An existing folder or a name ending in a separator, a file where a
        folder is needed above it, or a place where nothing can be created.
    """
    text = _text(path)
    p = Path(text)
    if p.is_dir() or text.endswith(("/", os.sep)):
        raise PathError(f"{text}: is a folder; the {what} must be a file name")
    if p.exists():
        try:
            with open(p, "ab"):
                pass
        except OSError as exc:
            raise PathError(f"{text}: cannot write the {what} ({exc.strerror})") from None
    else:
        _check_creatable(p.parent, text, what)
    return text


@_one_line
def check_output_dir(path, what: str = "output folder", files: tuple[str, ...] = ()) -> str:
    """Return ``path`` if it is, or can be created as, a writable folder.

    Parameters
    ----------
    files : names the command writes inside the folder; none may be a folder.

    Raises
    ------
    PathError
        An existing file, a file above it, a folder that cannot be
        written or created, or one of ``files`` that is a folder.
    """
    text = _text(path)
    p = Path(text)
    if p.exists() and not p.is_dir():
        raise PathError(f"{text}: is a file; the {what} must be a folder")
    if p.is_dir():
        _probe_folder(p, text, what)
        for name in files:
            if (p / name).is_dir():
                raise PathError(f"{p / name}: is a folder; the {what} needs to write a file there")
    else:
        _check_creatable(p, text, what)
    return text


def check_distinct(outputs: dict[str, str | None], inputs: dict[str, str | None]) -> None:
    """Raise PathError if an output is another output or one of the inputs.

    Parameters
    ----------
    outputs, inputs : option name -> path (``None``: not given) of one command.
    """
    seen: dict[Path, str] = {Path(p).resolve(): o for o, p in inputs.items() if p is not None}
    for option, path in outputs.items():
        if path is None:
            continue
        key = Path(path).resolve()
        if key in seen:
            raise PathError(f"{path}: given both as {seen[key]} and as {option}; "
                            f"the {option} output would overwrite it")
        seen[key] = option


def input_file(what: str) -> Callable[[str], str]:
    """An argparse ``type=`` for a file read by the command (:func:`check_input_file`)."""
    return lambda path: check_input_file(path, what)


def output_file(what: str = "output file") -> Callable[[str], str]:
    """An argparse ``type=`` for a file written by the command (:func:`check_output_file`)."""
    return lambda path: check_output_file(path, what)


def output_dir(what: str = "output folder", files: tuple[str, ...] = ()) -> Callable[[str], str]:
    """An argparse ``type=`` for a folder written by the command (:func:`check_output_dir`)."""
    return lambda path: check_output_dir(path, what, files)
