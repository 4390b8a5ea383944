"""The ``mdfpyomo`` command's entry point.

It installs the start-up signal handlers (:func:`mdfpyomo.interrupt.install_early`)
before importing :mod:`mdfpyomo.cli`, whose imports (Pyomo, pandas, SciPy)
take seconds, then runs :func:`mdfpyomo.cli.main`.
"""

from __future__ import annotations

from mdfpyomo import interrupt


def main() -> int:
    """Run the ``mdfpyomo`` command; returns its exit code."""
    interrupt.install_early()
    from mdfpyomo.cli import main as cli_main

    return cli_main()
