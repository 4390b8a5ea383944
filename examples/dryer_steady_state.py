"""Build the grey-box dryer block (4)-(16) in your own Pyomo model and solve its steady state.

    .venv/bin/python examples/dryer_steady_state.py

The block builder adds its Vars and constraints to a block you give it, on
a time set you give it (here one point: a steady state).  Inputs and
disturbances are fixed Vars; change a number and solve again.
"""

import pyomo.environ as pyo

from mdfpyomo import build_steady_state, load_parameters
from mdfpyomo.solver import solve

params = load_parameters()            # data/parameters/nominal.toml

m = pyo.ConcreteModel()
m.dryer = pyo.Block()
build_steady_state(m.dryer, params)   # the dryer block on a one-point time set
m.obj = pyo.Objective(expr=0.0)       # a square system: any objective
solve(m)
b, t = m.dryer, 0.0
print(f"nominal flaps a_c = {b.a_c[t].value:.1f} %, a_f = {b.a_f[t].value:.1f} %: "
      f"T_in = {pyo.value(b.T_in[t]):.1f} degC, F_in = {pyo.value(b.F_in[t]):.1f} kg/s, "
      f"X_f = {pyo.value(b.X_f[t]):.2f} %")

b.a_c[t].fix(b.a_c[t].value + 1.0)    # one more % of the hot-gas flap
solve(m)
print(f"a_c + 1 %: T_in = {pyo.value(b.T_in[t]):.1f} degC, X_f = {pyo.value(b.X_f[t]):.2f} %")
