"""Everything a user is pointed to is in this repository.

The project's internal design notes (DESIGN.md) are not shipped; what users
need of them is docs/design.md.  These tests read the package, the studies,
the docs and the README as a user gets them.
"""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
USER_FACING = ["README.md", "Makefile", "mdfpyomo", "studies", "docs", "benchmarks", "scripts"]
SUFFIXES = {".py", ".md", ".toml", ".sh", ""}

#: Files still naming DESIGN.md that are being changed on other branches at
#: the time of writing (issue 12: the model and NMPC modules; the new
#: operating point: closed-loop.md, plant.md, step_feasibility).  Each entry
#: is to be removed when its reference is pointed at docs/design.md.
PENDING: set[str] = set()


def _files():
    for top in USER_FACING:
        p = ROOT / top
        paths = [p] if p.is_file() else sorted(p.rglob("*"))
        for f in paths:
            if f.is_file() and f.suffix in SUFFIXES and "__pycache__" not in f.parts:
                yield f


def test_no_user_facing_file_points_to_design_notes_outside_the_repository():
    offenders = [str(f.relative_to(ROOT)) for f in _files()
                 if "DESIGN.md" in f.read_text(errors="replace")
                 and str(f.relative_to(ROOT)) not in PENDING]
    assert offenders == []


def test_every_docs_page_named_exists():
    named = set()
    for f in _files():
        named |= set(re.findall(r"docs/[\w./-]+\.md", f.read_text(errors="replace")))
        if f.parent.name == "docs":
            named |= {f"docs/{m}" for m in
                      re.findall(r"\]\(([\w-]+\.md)", f.read_text(errors="replace"))}
    missing = sorted(n for n in named if not (ROOT / n).is_file())
    assert missing == []
