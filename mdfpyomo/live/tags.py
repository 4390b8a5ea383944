"""The tag map: the package's names -> the plant's OPC UA node ids (a TOML file).

A file has three tables (data/opcua/tags.toml is the one for ``mdfpyomo
serve``): ``[server]`` with the ``namespace`` URI the ids live in,
``[read]`` with the names read every sample and ``[write]`` with the names
written every sample.  :data:`REQUIRED_READ` and :data:`REQUIRED_WRITE`
must be present; ``X_f_true`` (a simulation's diagnostic) and ``period_s``
(the server's wall seconds per sample) are optional.
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass
from pathlib import Path

from mdfpyomo.parameters import DATA_DIR

#: The tag map of the served plant.
DEFAULT_TAGS = DATA_DIR / "opcua" / "tags.toml"

#: Measured outputs (the MHE's measurements, docs/logs.md).
OUTPUT_TAGS = ("X_f", "T_in", "T_out", "F_in")
#: Inputs over the sample just ended: flap positions and measured disturbances.
INPUT_TAGS = ("a_c_pos", "a_f_pos", "q_f", "T_amb", "W_amb", "T_hot")
#: Every tag the controller reads.
REQUIRED_READ = (("time_s", "sample", "run_id") + OUTPUT_TAGS + INPUT_TAGS
                 + ("X_fR", "mode", "a_c_cmd", "a_f_cmd"))
#: Optional tags read when the map has them.
OPTIONAL_READ = ("X_f_true", "period_s")
#: Every tag the controller writes.
REQUIRED_WRITE = ("a_c_cmd", "a_f_cmd", "heartbeat")


class TagError(ValueError):
    """A tag map that cannot be used; one-line message naming the file and the key."""


@dataclass(frozen=True)
class TagMap:
    """Node ids of the tags (strings such as ``ns=2;s=Dryer.X_f``).

    Attributes
    ----------
    namespace : URI of the namespace the ids live in.
    read : name -> node id, read every sample (the required names and any optional ones).
    write : name -> node id, written every sample.
    path : the file it came from.
    """

    namespace: str
    read: dict
    write: dict
    path: str = ""


def load_tags(path: str | Path | None = None) -> TagMap:
    """Read and check a tag map (default :data:`DEFAULT_TAGS`).

    Raises
    ------
    TagError
        For a missing or unreadable file, a missing table or name, a node id
        that is not a non-empty string, or an unknown name.
    """
    path = Path(path) if path is not None else DEFAULT_TAGS
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise TagError(f"{path}: no such tag map") from None
    except OSError as exc:
        raise TagError(f"{path}: cannot read the tag map ({exc.strerror or exc})") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise TagError(f"{path}: not a TOML file ({exc})") from None
    for table in ("server", "read", "write"):
        if not isinstance(data.get(table), dict):
            raise TagError(f"{path}: missing table [{table}]")
    ns = data["server"].get("namespace")
    if not isinstance(ns, str) or not ns:
        raise TagError(f"{path}: [server] namespace: expected the namespace URI as a string")
    tables = {}
    for table, required, optional in (("read", REQUIRED_READ, OPTIONAL_READ),
                                      ("write", REQUIRED_WRITE, ())):
        entries = data[table]
        for name in required:
            if name not in entries:
                raise TagError(f"{path}: [{table}] {name}: missing (needed: {', '.join(required)})")
        for name, node in entries.items():
            if name not in required + optional:
                raise TagError(f"{path}: [{table}] {name}: unknown name; use "
                               f"{', '.join(required + optional)}")
            if not isinstance(node, str) or not node.strip():
                raise TagError(f"{path}: [{table}] {name}: expected a node id string such "
                               f"as \"ns=2;s=Dryer.{name}\"")
        tables[table] = {k: v.strip() for k, v in entries.items()}
    return TagMap(namespace=ns, read=tables["read"], write=tables["write"], path=str(path))
