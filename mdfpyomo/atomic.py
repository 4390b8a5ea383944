"""Output files that appear whole or not at all.

Every file mdfpyomo writes (CSV, JSON, PNG, TOML) is first written to a
temporary name in the same folder, ``.NAME.XXXX.tmp.EXT`` (hidden, same
extension so that writers which go by it, like Matplotlib, still work), and
renamed into place when complete.  A rename inside one folder is atomic on
POSIX and Windows, so a reader, a rerun or an interrupted run never sees
half a file: an interruption removes the temporary file, and only a hard
kill (SIGKILL, power loss) can leave one behind, under its hidden name.

A path that exists and is not a regular file (``/dev/null``, ``/dev/full``,
a named pipe) is written in place: renaming over it would replace the
device with a regular file.  A symbolic link is followed, so the link
stays and its target is replaced.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager, suppress
from pathlib import Path

#: Suffix of temporary files before their extension (see the module docstring).
TMP_MARK = ".tmp"


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


@contextmanager
def replacing(path: str | Path) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; rename it to ``path`` on success.

    The folder is created if missing; a device or pipe is written in place
    (module docstring).  If the body raises (including
    KeyboardInterrupt and :class:`mdfpyomo.interrupt.Interrupted`), the
    temporary file is removed and ``path`` is left as it was.

    Examples
    --------
    >>> with replacing("out/table.csv") as tmp:       # doctest: +SKIP
    ...     df.to_csv(tmp)
    """
    path = Path(path)
    if path.is_symlink():
        path = path.resolve()
    if path.exists() and not path.is_file():
        # a device or pipe: no rename over it (module docstring)
        yield path
        return
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=f"{TMP_MARK}{path.suffix}",
                               dir=path.parent)
    os.close(fd)
    try:
        yield Path(tmp)
        # mkstemp makes the file private (0600); give it a new file's mode
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, path)
    except BaseException:
        with suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


def write_text(path: str | Path, text: str) -> None:
    """Write ``text`` to ``path`` through :func:`replacing`."""
    with replacing(path) as tmp:
        tmp.write_text(text)


def save_figure(fig, path: str | Path, **kw) -> None:
    """``fig.savefig(path, **kw)`` through :func:`replacing`."""
    with replacing(path) as tmp:
        fig.savefig(tmp, **kw)
