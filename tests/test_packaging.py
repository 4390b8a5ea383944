"""The package installs with an ordinary ``pip install .``.

A pip older than 24 resolves a requirement to a pre-release only when its
specifier names one.  cyipopt-wheels has only a pre-release (1.7.0.dev0), so
``cyipopt-wheels>=1.5`` failed with "No matching distribution found" on a
stock pip 23.2.  Checked here without a network: every dependency's installed
version must satisfy its specifier under the default pre-release rule, the
rule of those pips.
"""

from __future__ import annotations

import tomllib
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path

from packaging.requirements import Requirement

ROOT = Path(__file__).resolve().parents[1]


def _old_pip_accepts(req: Requirement, have: str) -> bool:
    # pip < 24: a pre-release only if the specifier itself names one
    # (SpecifierSet.prereleases is True then, None otherwise)
    return req.specifier.contains(have, prereleases=bool(req.specifier.prereleases))


def test_installed_dependencies_satisfy_their_specifiers_without_prereleases():
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    unmet = []
    for text in project["dependencies"]:
        req = Requirement(text)
        try:
            have = version(req.name)
        except PackageNotFoundError:
            # scripts/setup.sh replaces cyipopt-wheels by the cyipopt sdist
            # built against casadi's Ipopt (both install the cyipopt module)
            if req.name != "cyipopt-wheels":
                raise
            version("cyipopt")
            continue
        if not _old_pip_accepts(req, have):
            unmet.append(f"{text} (installed {have})")
    assert unmet == []


def test_the_old_specifier_would_reject_the_only_release():
    # what the test above guards against, on the real release number
    assert not _old_pip_accepts(Requirement("cyipopt-wheels>=1.5"), "1.7.0.dev0")
    assert _old_pip_accepts(Requirement("cyipopt-wheels>=1.7.0.dev0"), "1.7.0.dev0")
