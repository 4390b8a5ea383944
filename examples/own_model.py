"""Your own process: a jacketed CSTR whose coolant valve sticks, under the package's NMPC and MHE.

An exothermic reaction A -> B in a stirred tank (the classic example of
Seborg et al., in seconds); the coolant valve position v (%) sets the
jacket's heat transfer, UA = UA_max v / 100, and it sticks by f_s = 1 %::

    dC_A/dt = q/V (C_Af - C_A) - k0 exp(-E_R / T) C_A
    dT/dt   = q/V (T_f + dT_f - T) + (-dH) / (rho C_p) k0 exp(-E_R / T) C_A
              - UA_max v / 100 / (V rho C_p) (T - T_c)

The reactor temperature T is controlled and measured; the feed
temperature's offset dT_f is an unmeasured disturbance the MHE estimates.
The user writes the block and names the roles (about 50 lines below); the
package derives the steady-state target, the NMPC of problem (17), its
links (MPCWindup, DeadbandPenalty) and the MHE, and simulates the plant.

Run: ``.venv/bin/python examples/own_model.py [--duration S] [--out DIR]``.
"""

from __future__ import annotations

import argparse

import pyomo.environ as pyo
from pyomo.dae import DerivativeVar

from mdfpyomo.process.interface import (ControlledOutput, Disturbance, ManipulatedInput,
                                        MeasuredOutput, Parameter, ProcessModel)


def build_cstr(b, time):
    """The CSTR block on ``time`` (s): what a user writes."""
    b.v = pyo.Var(time, initialize=50.0, doc="coolant valve position, %")
    b.dT_f = pyo.Var(time, initialize=0.0, doc="feed temperature offset, K")
    b.C_A = pyo.Var(time, initialize=0.5, bounds=(0, 2), doc="concentration of A, mol/L")
    b.T = pyo.Var(time, initialize=350.0, bounds=(250, 500), doc="reactor temperature, K")
    b.dC_A = DerivativeVar(b.C_A, wrt=time)
    b.dT = DerivativeVar(b.T, wrt=time)
    b.k0 = pyo.Var(initialize=7.2e10 / 60, doc="rate constant, 1/s")
    b.UA_max = pyo.Var(initialize=1.0e5 / 60, doc="heat transfer at a fully open valve, J/(s K)")
    q, V, C_Af, T_f, E_R = 100.0 / 60, 100.0, 1.0, 350.0, 8750.0
    dH, rho_cp, T_c = -5.0e4, 239.0, 300.0

    def rate(b, t):
        return b.k0 * pyo.exp(-E_R / b.T[t]) * b.C_A[t]

    def C_A_ode(b, t):
        if t == time.first():
            return pyo.Constraint.Skip
        return b.dC_A[t] == q / V * (C_Af - b.C_A[t]) - rate(b, t)

    def T_ode(b, t):
        if t == time.first():
            return pyo.Constraint.Skip
        return b.dT[t] == (q / V * (T_f + b.dT_f[t] - b.T[t]) - dH / rho_cp * rate(b, t)
                           - b.UA_max * b.v[t] / 100 / (V * rho_cp) * (b.T[t] - T_c))
    b.C_A_eqn = pyo.Constraint(time, rule=C_A_ode)
    b.T_eqn = pyo.Constraint(time, rule=T_ode)


CSTR = ProcessModel(
    name="cstr", build=build_cstr, sample_time=10.0,
    # below ~47 % the reactor ignites (a jump to ~440 K): the valve is kept above 52 %
    inputs=(ManipulatedInput("v", lb=52.0, ub=95.0, du_max=10.0, nominal=60.0, sticky=True,
                             f_s=1.0, w_u=0.5, actuator="coolant valve"),),
    controlled=(ControlledOutput("T", setpoint=319.1, weight=1.0, w_sp=200.0),),
    measured=(MeasuredOutput("T", noise=0.05),),
    disturbances=(Disturbance("dT_f", 0.0, measured=False, sigma_step=0.05, sigma_prior=1.0),),
    parameters=(Parameter("k0", 7.2e10 / 60), Parameter("UA_max", 1.0e5 / 60)),
    initial_states={"C_A": 0.92, "T": 319.0})


def run(method: str, duration: float = 1500.0, seed: int = 0):
    """``method`` (nocomp, mpc-windup, db-penalty, perfect) on the simulated CSTR.

    The set point steps by +0.3 K at 100 s (a valve move of about 0.75 %,
    smaller than the band f_s = 1 %, is then enough: the stuck valve's case),
    and the feed warms by 1 K at 800 s.
    """
    from mdfpyomo.control.process_nmpc import ProcessNMPCConfig
    from mdfpyomo.estimation.process_mhe import ProcessMHEConfig
    from mdfpyomo.loop.process_loop import ModelLoopConfig, run_model_loop
    from mdfpyomo.process.plant import SimulatedPlant
    from mdfpyomo.process.steady_state import solve_steady

    # the plant at rest at the set point: the valve that holds T there
    rest = solve_steady(CSTR, inputs={"v": 60.0})
    v0 = 60.0 + (CSTR.controlled[0].setpoint - rest["T"]) / _dT_dv()
    plant = SimulatedPlant(CSTR, {"v": v0}, sticky=method != "perfect", seed=seed,
                           steps=((800.0, "dT_f", 1.0),))
    cfg = ModelLoopConfig(method=method, nmpc=ProcessNMPCConfig(H=30, H_c=5),
                          mhe=ProcessMHEConfig(N=15))
    r0 = CSTR.controlled[0].setpoint
    setpoints = [(0.0, {"T": r0}), (100.0, {"T": r0 + 0.3})]
    return run_model_loop(CSTR, plant, setpoints, duration, cfg)


def _dT_dv() -> float:
    """dT/dv at rest (K per %), by a finite difference of the steady state."""
    from mdfpyomo.process.steady_state import solve_steady

    a, b = solve_steady(CSTR, inputs={"v": 60.0}), solve_steady(CSTR, inputs={"v": 61.0})
    return b["T"] - a["T"]


def main(argv=None) -> None:
    """Run nocomp, mpc-windup and db-penalty; print a table; save one figure per method."""
    from pathlib import Path

    from mdfpyomo.plots import plot_model_loop

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=1500.0, help="simulated time, s")
    ap.add_argument("--out", default="results/own_model", help="folder for the figures")
    ap.add_argument("--methods", nargs="+", default=["perfect", "nocomp", "mpc-windup",
                                                     "db-penalty"], help="methods to run")
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    print(f"{'method':12s} {'ISE K^2 s':>10s} {'offset K':>9s} {'moves':>6s} {'travel %':>9s} "
          f"{'reversals':>9s} {'NMPC ms':>8s}")
    for method in args.methods:
        res = run(method, args.duration)
        m, ts = res.metrics, res.timeseries
        # the mean error over the last 200 s: what stays of the set-point step
        last = ts["time_s"] >= ts["time_s"].iloc[-1] - 200.0
        offset = (ts["T_true"][last] - ts["T_SP"][last]).mean()
        print(f"{method:12s} {m['ISE']:10.3g} {offset:9.3f} {m['moves_v']:6d} "
              f"{m['travel_v']:9.3g} {m['reversals_v']:9d} {1000 * m['cpu_nmpc_median_s']:8.1f}")
        plot_model_loop(ts, out / f"{method}.png", title=f"CSTR, {method}", events=res.events)
    print(f"figures in {out}/")


if __name__ == "__main__":
    main()
