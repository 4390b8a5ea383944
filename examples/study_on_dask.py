"""A study on dask: two methods of Table I as independent closed loops, then their table.

    .venv/bin/python examples/study_on_dask.py [OUT]      # default results/example_study

``run_table`` starts a LocalCluster (``workers`` processes) or joins an
existing scheduler (``scheduler="tcp://host:8786"``), skips runs whose
folders already hold the same run, and writes table.csv, table.md,
figure.png and one folder per run.  Short runs here (60 s each); the
paper's table is ``duration=None`` (1800 s).
"""

import sys
from pathlib import Path

from mdfpyomo import load_compensation, run_table
from mdfpyomo.parameters import DATA_DIR


def main() -> None:
    out = Path(sys.argv[1] if len(sys.argv) > 1 else "results/example_study")
    summary = run_table("table1", out, DATA_DIR / "parameters" / "fitted_pde.toml",
                        load_compensation(), methods=("perfect", "nocomp"), duration=60.0,
                        workers=2, progress=print)
    print((out / "table.md").read_text())
    print(f"{summary['runs']} runs in {summary['wall_s']:.0f} s ({summary['where']})")


if __name__ == "__main__":  # dask's worker processes import this file again
    main()
