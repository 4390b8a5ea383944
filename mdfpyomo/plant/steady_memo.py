"""A memo of the plant's steady states that outlives the process, as JSON files.

:meth:`mdfpyomo.plant.simulator.Plant.steady_state` is a fixed point of the
wall temperatures around a tube integrated at rtol 1e-9: about 2 s a call,
and every closed loop finds its resting flaps (:meth:`Plant.rest_flaps`)
with a dozen of them.  The process-wide memo of the simulator makes them
free within one process; this one makes them free across processes: every
``mdfpyomo loop``, a study's dask workers, the live plant server.

An entry is the result of one call for one key, the key being everything
the result is a function of: the plant's parameters, the operating point,
the positions, the disturbances, the tolerances, the tube's wet-bulb start
guess, and the source code of the plant's modules (so that a changed model
never reads an old result).  A file holds the wall temperatures, the
mixing and tube results and the guess the call leaves, as JSON numbers,
which Python writes and reads back to the last bit: a hit gives the same
numbers as the computation, so every later number of a run is the same
whether or not the memo had the entry.

The folder is ``$MDFPYOMO_CACHE`` if set (``off`` turns the memo off),
else ``$XDG_CACHE_HOME/mdfpyomo/steady`` or ``~/.cache/mdfpyomo/steady``.
A file that cannot be read or written is ignored: the memo only ever saves
time.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
from pathlib import Path

import numpy as np

from mdfpyomo.atomic import replacing

#: Environment variable naming the memo's folder (``off``: no memo).
ENV = "MDFPYOMO_CACHE"

#: The modules whose code the steady state depends on.
_SOURCES = ("cyclone", "mixing", "parameters", "simulator", "tube", "wall")

_code_digest: str | None = None


def folder() -> Path | None:
    """The memo's folder, or None when ``$MDFPYOMO_CACHE`` is ``off``."""
    env = os.environ.get(ENV)
    if env:
        return None if env.lower() == "off" else Path(env)
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "mdfpyomo" / "steady"


def _code() -> str:
    """A digest of the plant's source and of the properties it calls."""
    global _code_digest
    if _code_digest is None:
        here = Path(__file__).resolve().parent
        h = hashlib.sha256()
        for path in [here / f"{name}.py" for name in _SOURCES] + [here.parent / "properties.py"]:
            h.update(path.read_bytes())
        _code_digest = h.hexdigest()
    return _code_digest


def _path(key: tuple) -> Path | None:
    where = folder()
    if where is None:
        return None
    digest = hashlib.sha256((_code() + repr(key)).encode()).hexdigest()
    return where / f"{digest}.json"


def _plain(obj) -> dict:
    return {f.name: (getattr(obj, f.name).tolist() if isinstance(getattr(obj, f.name), np.ndarray)
                     else getattr(obj, f.name)) for f in dataclasses.fields(obj)}


def load(key: tuple, mix_type, tube_type):
    """The entry of ``key``: ``((T_t, MixResult, TubeResult), guess)``, or None."""
    path = _path(key)
    if path is None or not path.is_file():
        return None
    try:
        doc = json.loads(path.read_text())
        if doc["key"] != repr(key):  # a digest collision or a foreign file
            return None
        tube = dict(doc["tube"])
        tube["Q_seg"] = np.array(tube["Q_seg"], dtype=float)
        result = (np.array(doc["T_t"], dtype=float), mix_type(**doc["mix"]), tube_type(**tube))
        return result, float(doc["guess_wb"])
    except (OSError, ValueError, KeyError, TypeError):
        return None


def save(key: tuple, result: tuple, guess_wb: float) -> None:
    """Write the entry of ``key`` (silently not, when the folder is not writable)."""
    path = _path(key)
    if path is None:
        return
    T_t, m, res = result
    doc = {"key": repr(key), "T_t": np.asarray(T_t).tolist(), "mix": _plain(m),
           "tube": _plain(res), "guess_wb": float(guess_wb)}
    try:
        with replacing(path) as tmp:
            tmp.write_text(json.dumps(doc))
    except OSError:
        pass
