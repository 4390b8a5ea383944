"""SCIP on the MINLP: ``scip_direct`` (SCIP's model built every step) against ``scip_persistent``.

Runs a MINLP NMPC (SCIP's model, the best candidate as start) for ``--steps``
executions of the model plant at the nominal point with the set point 1 %
up (the flaps at model (1)'s positions of the moves), twice: the SCIP call through :class:`mdfpyomo.control.scip.Scip`
(``scip_direct``), then through Pyomo's ``scip_persistent`` (the model kept in
SCIP, the held numbers updated) with the same two fixes.  Prints, per way,
the SCIP call's wall time, its status and whether it returned an incumbent
better than the best candidate (or the error that stopped a way).  Run:
``.venv/bin/python studies/mip_vs_smooth/scip_persistent.py --steps 4``.
"""

from __future__ import annotations

import argparse
import time

from pyomo.contrib.solver.solvers.scip.scip_persistent import ScipPersistent

from mdfpyomo.control.mip_config import solve_mip
from mdfpyomo.control.mip_nmpc import MINLPConfig, MIPNMPC
from mdfpyomo.control.scip import Scip
from mdfpyomo.loop.model_plant import ModelPlant
from mdfpyomo.parameters import load_parameters


class PersistentScip(ScipPersistent):
    """``scip_persistent`` with the ranged-constraint split and the full start of :class:`Scip`."""

    _add_constraint = Scip._add_constraint
    _mipstart = Scip._mipstart


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=4)
    args = ap.parse_args(argv)
    P = load_parameters()
    OP = P.operating
    dist = {"q_f": OP.q_f, "T_amb": OP.T_amb, "W_amb": OP.W_amb, "T_hot": OP.T_hot}
    est = {"X0": OP.X0, "gamma1": P.dryer.gamma1, "K_f": P.dryer.K_f, "K_T": P.dryer.K_T}
    rows = []
    for way in ("direct", "persistent"):
        plant = ModelPlant(P, {"a_c": OP.a_c, "a_f": OP.a_f, **dist, "X0": OP.X0})
        pos = {"a_c": OP.a_c, "a_f": OP.a_f}
        plant.step(pos, {**dist, "X0": OP.X0})
        ctl = MIPNMPC(P, mip=MINLPConfig(solver="scip"))
        if way == "persistent":
            opt = PersistentScip()

            def solve_scip(time_limit, start, ctl=ctl, opt=opt):
                return solve_mip(opt, ctl.m, time_limit, {"display/verblevel": 0}, start)
            ctl._solve_scip = solve_scip
        u_prev = dict(pos)
        for k in range(args.steps):
            tv = plant.true_values()
            t0 = time.perf_counter()
            try:
                r = ctl.solve({"T_t": tv["T_t"], "X_f": tv["X_f"]},
                              plant.X_history(ctl.history_offsets()), pos, u_prev, dist, est,
                              OP.X_fR + 1.0)
            except Exception as exc:  # Pyomo 6.11's scip_persistent on this model
                print(f"{way}: step {k} failed: {type(exc).__name__}: "
                      f"{str(exc).split(chr(10))[0]} {' '.join(str(exc).split())[:200]}")
                break
            wall = time.perf_counter() - t0
            rows.append((way, k, r.solver_s, wall, r.status, r.source, r.objective))
            u_prev = r.decision
            pos = dict(r.predicted)  # model (1) of the move: the flaps' new positions
            plant.step(pos, {**dist, "X0": OP.X0})
    print("| way | step | SCIP call [s] | step [s] | status | applied | objective |")
    print("|---|---|---|---|---|---|---|")
    for way, k, s, w, st, src, obj in rows:
        print(f"| {way} | {k} | {s:.2f} | {w:.2f} | {st} | {src} | {obj:.4g} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
