"""The layers: what the controller believes about its flaps never comes from the plant."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "mdfpyomo"


def _imports(path: Path) -> set[str]:
    """Every module a file imports (absolute names, at any depth of the file)."""
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module:
            out.add(node.module)
    return out


@pytest.mark.parametrize("layer, forbidden", [
    ("stiction", "mdfpyomo.plant"),
    ("control", "mdfpyomo.plant"),
    ("estimation", "mdfpyomo.control"),
    ("model", "mdfpyomo.plant"),
])
def test_no_module_of_a_layer_imports_the_forbidden_one(layer, forbidden):
    files = sorted((PACKAGE / layer).rglob("*.py"))
    assert files, f"no modules found under mdfpyomo/{layer}"
    offenders = {str(f.relative_to(PACKAGE)): sorted(m for m in _imports(f)
                                                     if m == forbidden
                                                     or m.startswith(forbidden + "."))
                 for f in files}
    assert {k: v for k, v in offenders.items() if v} == {}


def test_the_check_sees_an_import_inside_a_function(tmp_path):
    f = tmp_path / "m.py"
    f.write_text("def g():\n    from mdfpyomo.plant.actuators import Sticky\n")
    assert "mdfpyomo.plant.actuators" in _imports(f)
