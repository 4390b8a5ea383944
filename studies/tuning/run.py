"""Closed-loop tuning study: the old default weights against the recommended ones.

Runs the step scenario (MHE + NMPC against the PDE plant, 1800 s) once with
the old defaults (:data:`OLD`: sum_ref 90, w_sum 1e-3) and once with
:data:`RECOMMENDED` (now the defaults of ``NMPCConfig``), and prints
ISE, Te 95 %, the window offsets (max |X_f - X_fR| over the last 30 s of
each 300 s window), the T_in range and the mean NMPC time.  Runs are
sequential (about 40 s each on a 2-core machine).  See README.md here.

    python studies/tuning/run.py [--method perfect|nocomp] [--duration 1800]
"""

from __future__ import annotations

import argparse

from mdfpyomo.control.nmpc import NMPCConfig
from mdfpyomo.estimation.mhe import MHEConfig
from mdfpyomo.loop.metrics import window_offsets
from mdfpyomo.loop.runner import LoopConfig, run_loop
from mdfpyomo.parameters import load_parameters

#: Flap-sum target 110 % held ten times harder than before (w_sum 1e-3 -> 1e-2):
#: the plant's T_in also rises as the flap sum falls at a fixed ratio, which the
#: model (T_in from a_c/a_f only) cannot see; keeping the sum put removes the
#: T_in overshoot past 210 degC and the slow estimator transients it caused.
RECOMMENDED = {"nmpc": {"sum_ref": 110.0, "w_sum": 1e-2}, "mhe": {}}

#: The defaults before this study.
OLD = {"nmpc": {"sum_ref": 90.0, "w_sum": 1e-3}, "mhe": {}}

CASES = (("old defaults", OLD["nmpc"], OLD["mhe"]),
         ("recommended", RECOMMENDED["nmpc"], RECOMMENDED["mhe"]))


def run_case(nmpc_kw: dict, mhe_kw: dict, method: str, duration: float) -> dict:
    """One closed-loop run; returns the numbers of the table."""
    r = run_loop(LoopConfig(method=method, scenario="steps", duration=duration,
                            nmpc=NMPCConfig(**nmpc_kw), mhe=MHEConfig(**mhe_kw),
                            progress=False), load_parameters())
    ts = r.timeseries
    return {"ISE": r.metrics["ISE"], "Te95_s": r.metrics["Te95_s"],
            "offsets": list(window_offsets(ts, r.events)["max_abs_e"]),
            "T_in_min": float(ts["T_in"].min()), "T_in_max": float(ts["T_in"].max()),
            "cpu_nmpc_mean_s": r.metrics["cpu_nmpc_mean_s"],
            "moves": (r.metrics["moves_a_c"], r.metrics["moves_a_f"])}


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--method", default="perfect", choices=("perfect", "nocomp"))
    ap.add_argument("--duration", type=float, default=1800.0)
    args = ap.parse_args(argv)
    rows = []
    for name, nk, mk in CASES:
        print(f"running {name} ({args.method}, {args.duration:g} s) ...", flush=True)
        rows.append((name, nk, mk, run_case(nk, mk, args.method, args.duration)))
    print()
    print(f"{'setting':<14} {'ISE':>7} {'Te95':>6} {'T_in range':>14} {'NMPC s':>7}  "
          f"offsets per window (%)  [target < 0.05]")
    for name, nk, mk, r in rows:
        offs = " ".join(f"{o:.3f}" for o in r["offsets"])
        print(f"{name:<14} {r['ISE']:7.1f} {r['Te95_s']:6.0f} "
              f"{r['T_in_min']:6.1f}..{r['T_in_max']:6.1f} {r['cpu_nmpc_mean_s']:7.3f}  {offs}")
    for name, nk, mk, _ in rows:
        print(f"  {name}: NMPCConfig({nk}) MHEConfig({mk})")


if __name__ == "__main__":
    main()
