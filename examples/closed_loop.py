"""A 300 s closed loop, MHE + NMPC against the noisy PDE plant, with a method of your choice.

    .venv/bin/python examples/closed_loop.py [METHOD]     # default mpc-windup

Any row of ``mdfpyomo.METHODS`` works (perfect, nocomp, ext-windup,
mpc-windup, db-penalty, mip, tanh-model).  The controller's parameters are
a parameter file; its ``[stiction]`` table holds the band f_s the links
assume, overridden here with ``with_overrides``.
"""

import sys

from mdfpyomo import METHODS, LoopConfig, load_parameters, run_loop, with_overrides
from mdfpyomo.parameters import DATA_DIR

method = sys.argv[1] if len(sys.argv) > 1 else "mpc-windup"
print(f"{method}: {METHODS[method].help}")
params = load_parameters(DATA_DIR / "parameters" / "fitted_pde.toml")
params = with_overrides(params, {"f_s": 0.5})   # the band the NMPC assumes, %

# the noise test's first 300 s (Table II: sensor noise and random T_hot
# and X processes from t = 0; its first step comes at 300 s)
result = run_loop(LoopConfig(method=method, scenario="noise", duration=300.0, seed=0,
                             progress=False), params)
m = result.metrics
print(f"ISE {m['ISE']:.2f} %^2 s, NMPC {m['cpu_nmpc_mean_s']:.3f} s per step, "
      f"flap moves a_c {m['moves_a_c']} / a_f {m['moves_a_f']}, "
      f"solver failures {m['solver_failures']}")
ts = result.timeseries                           # one row per 5 s sample (pandas)
print(ts[["time_s", "X_fR", "X_f", "a_c_cmd", "a_c_pos", "nmpc_wall_s"]].tail(3).to_string())
