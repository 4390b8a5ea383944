"""MIP against the smooth methods on the step test: ``mdfpyomo study mip``.

The runs (perfect, mpc-windup, db-penalty, tanh-model, and the MIP NMPC
with each solver: mip-pattern, mip-scip, mip-mindtpy on the MINLP,
miqp-gurobi and miqp-scip on the linearised MIQP) go through the same
dask runner as Tables I and II (:mod:`mdfpyomo.loop.tables`, variants in
:data:`~mdfpyomo.loop.tables.MIP_VARIANTS`); this script only passes its
arguments on.  A variant too slow for the whole 1800 s runs a stated
shorter version (tanh-model 600 s, mip-mindtpy 360 s); the table's "ISE
over the first N s" compares every run over the shortest window.  Report:
docs/mip.md.

Usage::

    .venv/bin/python studies/mip_vs_smooth/run.py --out results/mip [--workers 2] \\
        [--methods perfect miqp-gurobi ...] [--duration S]

The earlier noise runs in ``noise300/`` came from the sequential runner
this script replaced (``git show 4877737:studies/mip_vs_smooth/run.py``).
"""

from __future__ import annotations

import sys

from mdfpyomo.cli import main

if __name__ == "__main__":
    raise SystemExit(main(["study", "mip", *sys.argv[1:]]))
