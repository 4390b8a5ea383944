"""Closed-loop tuning study: earlier default weights against the current ones.

Runs the step scenario (MHE + NMPC against the PDE plant, 1800 s, the
controller starting from data/parameters/fitted_pde.toml as in
studies/closed_loop) once per entry of :data:`CASES` and prints ISE, Te 95 %,
the window offsets (max |X_f - X_fR| over the last 30 s of each 300 s
window), the T_in range and the mean NMPC time.  Runs are sequential (about
40 s each on a 2-core machine).  See README.md here.

    python studies/tuning/run.py [--method perfect|nocomp] [--duration 1800]
"""

from __future__ import annotations

import argparse

from mdfpyomo import interrupt
from mdfpyomo.control.nmpc import NMPCConfig
from mdfpyomo.estimation.mhe import MHEConfig
from mdfpyomo.loop.metrics import window_offsets
from mdfpyomo.loop.runner import LoopConfig, run_loop
from mdfpyomo.parameters import DATA_DIR, load_parameters

#: The current defaults of NMPCConfig and MHEConfig (third retune, at the
#: re-based point with tau fitted: docs/closed-loop.md "Re-tuning").
RECOMMENDED = {"nmpc": {}, "mhe": {}}

#: The defaults after the first retune (flap-sum target 110 %, w_sum 1e-2).
PREVIOUS = {"nmpc": {"w_u": 0.2, "w_T": 1e-3}, "mhe": {"sigma_X0": 0.3, "sigma_dX0": 0.1}}

#: The first defaults.
FIRST = {"nmpc": {"sum_ref": 90.0, "w_sum": 1e-3, "w_u": 0.2, "w_T": 1e-3},
         "mhe": {"sigma_X0": 0.3, "sigma_dX0": 0.1}}

CASES = (("first", FIRST["nmpc"], FIRST["mhe"]),
         ("previous", PREVIOUS["nmpc"], PREVIOUS["mhe"]),
         ("recommended", RECOMMENDED["nmpc"], RECOMMENDED["mhe"]))

FITTED = DATA_DIR / "parameters" / "fitted_pde.toml"


def run_case(nmpc_kw: dict, mhe_kw: dict, method: str, duration: float) -> dict:
    """One closed-loop run; returns the numbers of the table."""
    r = run_loop(LoopConfig(method=method, scenario="steps", duration=duration,
                            nmpc=NMPCConfig(**nmpc_kw), mhe=MHEConfig(**mhe_kw),
                            progress=False), load_parameters(FITTED))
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
    raise SystemExit(interrupt.run(lambda: main() or 0, prog="tuning"))
