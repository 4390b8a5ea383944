"""Build, discretisation, initialisation and solve times of the dryer horizon.

Prints one row per horizon length (300 s and 1800 s by default): model
size (variables, constraints after collocation) and the wall time of each
phase, the square simulation solved by cyipopt from the steady state under
the ``steps`` excitation.  Run: ``.venv/bin/python benchmarks/model_build.py``.
"""

from __future__ import annotations

import argparse
import time

import pyomo.environ as pyo

from mdfpyomo import solver
from mdfpyomo.excitation import make_inputs
from mdfpyomo.model.discretization import discretize, make_horizon, set_piecewise
from mdfpyomo.model.dryer import build_dryer
from mdfpyomo.model.initialization import initialize_from_steady_state
from mdfpyomo.model.simulate import INPUT_MAP
from mdfpyomo.parameters import load_parameters


def measure(horizon: float, params) -> dict:
    """Time each phase for one horizon length (s)."""
    n = int(round(horizon / 5.0))
    t0 = time.perf_counter()
    m = pyo.ConcreteModel()
    make_horizon(m, n)
    m.dryer = pyo.Block()
    build_dryer(m.dryer, m.time, params.dryer)
    t1 = time.perf_counter()
    discretize(m, m.time)
    m.obj = pyo.Objective(expr=0.0)
    t2 = time.perf_counter()
    inputs = make_inputs(params.operating, horizon + 5.0, "steps", hold=150.0)
    for var, col in INPUT_MAP.items():
        set_piecewise(getattr(m.dryer, var), inputs[col].to_numpy(), m.time)
    initialize_from_steady_state(m.dryer, params)
    t3 = time.perf_counter()
    res = solver.solve(m)
    t4 = time.perf_counter()
    n_var = sum(1 for v in m.component_data_objects(pyo.Var) if not v.fixed)
    n_con = sum(1 for _ in m.component_data_objects(pyo.Constraint, active=True))
    return {"horizon_s": horizon, "elements": n, "free_vars": n_var, "constraints": n_con,
            "build_s": t1 - t0, "discretize_s": t2 - t1, "init_s": t3 - t2,
            "solve_s": t4 - t3, "status": str(res.solver.termination_condition)}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--horizons", type=float, nargs="+", default=[300.0, 1800.0])
    args = ap.parse_args(argv)
    params = load_parameters()
    rows = [measure(h, params) for h in args.horizons]
    cols = list(rows[0])
    print(" ".join(f"{c:>13s}" for c in cols))
    for r in rows:
        print(" ".join(f"{r[c]:13.3f}" if isinstance(r[c], float) else f"{r[c]!s:>13s}" for c in cols))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
