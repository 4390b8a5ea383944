"""Per-step time of the NMPC (problem (17)) on the grey-box model as the plant.

The scenario of issue 12, the one the CasADi peer (benchmarks/casadi_peer.py)
runs too: nominal parameters (data/parameters/nominal.toml), the default
``NMPCConfig`` (H = 60, H_c = 10, Radau 2 points on 5 s elements), the
grey-box model itself as the plant (:class:`mdfpyomo.loop.model_plant.ModelPlant`)
with the true states and the true X history given to the controller, the
nominal X0, gamma1, K_f, K_T as its estimates, X_fR +3 points at step 10 and
T_hot +15 degC at step 35 (the controller measures a disturbance one sample
later, as in the closed loop).

Every step's wall time is split into

- Ipopt's own time (``ipopt_internal_s``: factorisations, back-solves, line
  search; the time inside ``solve`` minus the function evaluations);
- the function evaluations Ipopt asked for (objective, constraints and
  their derivatives, through cyipopt and PyNumero);
- the rest, outside Ipopt (start point, bounds, loading the solution).

The first solve (cold, from the steady state) is excluded from the
statistics.

    .venv/bin/python benchmarks/nmpc_model_loop.py [--steps 60] [--json OUT.json]
    .venv/bin/python benchmarks/nmpc_model_loop.py --mhe [--steps 60]

``--mhe`` times mdfpyomo's MHE (N = 24) instead, on the same plant with the
nominal flaps and the T_hot step, fed the true measurements.
"""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import dataclass, field

import numpy as np

from mdfpyomo.loop.model_plant import ModelPlant
from mdfpyomo.parameters import Parameters, load_parameters

#: Steps of the scenario: the set point and hot-gas steps (issue 12).
STEP_X_FR = (10, 3.0)   # at step 10, X_fR + 3 points
STEP_T_HOT = (35, 15.0)  # at step 35, T_hot + 15 degC
MEASURED = ("q_f", "T_amb", "W_amb", "T_hot")


def scenario_inputs(params: Parameters, k: int) -> tuple[float, dict]:
    """Set point (%) and the plant's disturbances over sample ``k``."""
    op = params.operating
    X_fR = op.X_fR + (STEP_X_FR[1] if k >= STEP_X_FR[0] else 0.0)
    dist = {"q_f": op.q_f, "T_amb": op.T_amb, "W_amb": op.W_amb, "X0": op.X0,
            "T_hot": op.T_hot + (STEP_T_HOT[1] if k >= STEP_T_HOT[0] else 0.0)}
    return X_fR, dist


def nominal_estimates(params: Parameters) -> dict:
    """The estimates handed to the controller: the plant's own (nominal) values."""
    p = params.dryer
    return {"X0": params.operating.X0, "gamma1": p.gamma1, "K_f": p.K_f, "K_T": p.K_T}


@dataclass
class ScenarioRun:
    """One controller stepping through the scenario on its own model plant.

    ``controller`` has the interface of :class:`mdfpyomo.control.nmpc.NMPC`:
    ``solve(state, X_history, positions, u_prev, disturbances, estimates,
    X_fR)`` returning an object with ``u`` (dict) and ``stats`` (with
    ``iterations``, ``ipopt_s``, ``eval_s``), and ``history_offsets()``.
    """

    controller: object
    params: Parameters
    k: int = 0
    rows: list = field(default_factory=list)

    def __post_init__(self):
        op = self.params.operating
        self.pos = {"a_c": op.a_c, "a_f": op.a_f}
        self.plant = ModelPlant(self.params, {**self.pos, **scenario_inputs(self.params, 0)[1]})
        self.u_prev = dict(self.pos)
        self.measured = {k: scenario_inputs(self.params, 0)[1][k] for k in MEASURED}
        self.estimates = nominal_estimates(self.params)

    def step(self) -> dict:
        """One sample: the controller's solve (timed), then the plant's 5 s."""
        X_fR, dist = scenario_inputs(self.params, self.k)
        tv = self.plant.true_values()
        ctl = self.controller
        hist = self.plant.X_history(ctl.history_offsets())
        t0 = time.perf_counter()
        r = ctl.solve({"T_t": tv["T_t"], "X_f": tv["X_f"]}, hist, self.pos, self.u_prev,
                      self.measured, self.estimates, X_fR)
        wall = time.perf_counter() - t0
        s = r.stats
        row = {"k": self.k, "wall_s": wall, "ipopt_s": s.ipopt_s, "eval_s": s.eval_s,
               "iterations": s.iterations, "success": bool(r.success),
               "a_c": r.u["a_c"], "a_f": r.u["a_f"]}
        y = self.plant.step(dict(r.u), dist)
        row["X_f"], row["T_in"] = y["X_f"], y["T_in"]
        self.rows.append(row)
        self.pos = dict(r.u)
        self.u_prev = dict(r.u)
        self.measured = {k: dist[k] for k in MEASURED}
        self.k += 1
        return row


def summary(rows: list[dict], n_variables: int, n_constraints: int) -> dict:
    """The JSON keys of issue 12 from the rows of a run (the first solve excluded)."""
    warm = rows[1:]
    wall = np.array([r["wall_s"] for r in warm])
    ipopt = np.array([r["ipopt_s"] for r in warm])
    ev = np.array([r["eval_s"] for r in warm])
    iters = np.array([r["iterations"] for r in warm])
    return {
        "steps": len(rows), "median_s": float(np.median(wall)),
        "p95_s": float(np.percentile(wall, 95)), "max_s": float(np.max(wall)),
        "iterations_total": int(iters.sum()), "iterations_median": float(np.median(iters)),
        "n_variables": int(n_variables), "n_constraints": int(n_constraints),
        "ipopt_internal_s_total": float((ipopt - ev).sum()),
        "function_evaluations_s_total": float(ev.sum()),
        "outside_ipopt_s_total": float((wall - ipopt).sum()),
        "wall_s_total": float(wall.sum()),
        "failures": int(sum(not r["success"] for r in rows)),
    }


def print_table(name: str, s: dict) -> None:
    """The per-step table of one controller."""
    tot = s["wall_s_total"]
    over = s["function_evaluations_s_total"] + s["outside_ipopt_s_total"]
    print(f"{name}: {s['steps']} steps ({s['steps'] - 1} timed), "
          f"{s['n_variables']} free variables, {s['n_constraints']} constraints, "
          f"{s['failures']} failures")
    print(f"  per step   median {1e3 * s['median_s']:7.1f} ms   p95 {1e3 * s['p95_s']:7.1f} ms"
          f"   max {1e3 * s['max_s']:7.1f} ms")
    print(f"  iterations total {s['iterations_total']}, median {s['iterations_median']:g}; "
          f"{1e3 * tot / max(s['iterations_total'], 1):.1f} ms per iteration")
    for label, key in (("Ipopt's own", "ipopt_internal_s_total"),
                       ("function evaluations", "function_evaluations_s_total"),
                       ("outside Ipopt", "outside_ipopt_s_total")):
        print(f"  {label:22s} {s[key]:7.3f} s  {100 * s[key] / tot:5.1f} %")
    print(f"  evaluations + outside  {over:7.3f} s  {100 * over / tot:5.1f} % of the step time")


def nlp_size(kept) -> tuple[int, int]:
    """Free variables and constraints Ipopt sees in a KeptNLP (parameters excluded)."""
    fixed = kept._lb == kept._ub
    fixed[kept._param_idx] = True
    return int(kept.nlp.n_primals() - fixed.sum()), kept.nlp.n_constraints()


def make_mdfpyomo(params: Parameters):
    """mdfpyomo's NMPC with the default configuration, and its NLP size."""
    from mdfpyomo.control.nmpc import NMPC

    ctl = NMPC(params)
    return ctl, nlp_size(ctl.kept)


def mhe_rows(params: Parameters, steps: int) -> tuple[list[dict], tuple[int, int]]:
    """The MHE of mdfpyomo on the scenario's plant (nominal flaps, T_hot step), timed."""
    from mdfpyomo.estimation.mhe import MHE

    op = params.operating
    pos = {"a_c": op.a_c, "a_f": op.a_f}
    _, dist = scenario_inputs(params, 0)
    plant = ModelPlant(params, {**pos, **dist})
    y = plant.step(pos, dist)
    mhe = MHE(params)
    mhe.start(y, {**pos, **{k: dist[k] for k in MEASURED}})
    rows = []
    for k in range(steps):
        t0 = time.perf_counter()
        r = mhe.update(y, {**pos, **{k2: dist[k2] for k2 in MEASURED}})
        wall = time.perf_counter() - t0
        s = r.stats
        rows.append({"k": k, "wall_s": wall, "ipopt_s": s.ipopt_s, "eval_s": s.eval_s,
                     "iterations": s.iterations, "success": bool(r.success)})
        _, dist = scenario_inputs(params, k)
        y = plant.step(pos, dist)
    return rows, nlp_size(mhe.kept)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=60)
    ap.add_argument("--json", default=None, help="write the summary to this JSON file")
    ap.add_argument("--mhe", action="store_true",
                    help="time mdfpyomo's MHE on the same plant instead of the NMPC")
    args = ap.parse_args(argv)
    params = load_parameters()
    if args.mhe:
        name, (rows, (n_var, n_con)) = "mdfpyomo MHE", mhe_rows(params, args.steps)
    else:
        ctl, (n_var, n_con) = make_mdfpyomo(params)
        run = ScenarioRun(ctl, params)
        for _ in range(args.steps):
            run.step()
        name, rows = "mdfpyomo NMPC", run.rows
    s = summary(rows, n_var, n_con)
    print_table(name, s)
    if args.json:
        with open(args.json, "w") as f:
            json.dump(s, f, indent=2)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
