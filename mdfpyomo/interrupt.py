"""Ctrl-C and SIGTERM end a run with one line and exit code 130 / 143.

:func:`run` installs handlers for SIGINT and SIGTERM that raise
:class:`Interrupted` where the run is (a ``BaseException``, so that no
``except Exception`` that turns a failed solve into a logged failure can
swallow it; cyipopt re-raises it after aborting Ipopt).  Files on the way
are written through :mod:`mdfpyomo.atomic`, so the interruption removes the
one being written and leaves only complete ones.  The exit code is the
shell's 128 + signal number.
"""

from __future__ import annotations

import functools
import os
import signal
import sys
from collections.abc import Callable

#: Signals that end a run.
SIGNALS = (signal.SIGINT, signal.SIGTERM)


class Interrupted(BaseException):
    """A run stopped by a signal; ``signum`` is the signal's number."""

    def __init__(self, signum: int):
        super().__init__(signum)
        self.signum = signum

    @property
    def exit_code(self) -> int:
        """128 + the signal number: 130 for SIGINT, 143 for SIGTERM."""
        return 128 + self.signum

    @property
    def name(self) -> str:
        """SIGINT or SIGTERM."""
        return signal.Signals(self.signum).name


_pending: list[int] = []


def _raise(signum, frame):
    _pending.append(signum)
    raise Interrupted(signum)


def check() -> None:
    """Raise :class:`Interrupted` if a signal arrived and was swallowed since.

    Long loops call it once per step, in case a library caught the
    exception raised by the handler.
    """
    if _pending:
        raise Interrupted(_pending[-1])


def _exit_early(prog, signum, frame):
    print(f"{prog}: interrupted by {signal.Signals(signum).name} while starting; "
          f"nothing was written", file=sys.stderr, flush=True)
    os._exit(128 + signum)


def install_early(prog: str = "mdfpyomo") -> None:
    """Handlers for the start of a command, before :func:`run` takes over.

    While the command imports its libraries (seconds on a busy machine)
    nothing has been written, so a signal ends the process at once with
    the one line and the exit code, instead of a traceback from inside an
    import (SIGINT) or a silent death (SIGTERM).
    """
    for s in SIGNALS:
        signal.signal(s, functools.partial(_exit_early, prog))


def run(func: Callable[[], int], prog: str = "mdfpyomo") -> int:
    """Call ``func()`` with the handlers installed; returns its exit code.

    On SIGINT or SIGTERM prints ``PROG: interrupted by SIGNAL; ...`` (one
    line, stderr) and returns 130 or 143.
    """
    previous = {s: signal.signal(s, _raise) for s in SIGNALS}
    try:
        return func()
    except (Interrupted, KeyboardInterrupt) as exc:
        sig = exc if isinstance(exc, Interrupted) else Interrupted(signal.SIGINT)
        print(f"{prog}: interrupted by {sig.name}; the files written so far are complete, "
              f"the rest were not written", file=sys.stderr, flush=True)
        return sig.exit_code
    finally:
        for s, h in previous.items():
            signal.signal(s, h)
        _pending.clear()
