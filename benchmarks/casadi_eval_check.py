"""CasADi's evaluations of the kept NLPs against PyNumero's, and their cost per call.

For the NMPC's NLP (default ``NMPCConfig``, the Direct link) and the MHE's
(default ``MHEConfig``), at the model's start point and at two points
perturbed by 1 % (random multipliers, sigma = 0.7): the largest difference of
the objective, gradient, constraints, Jacobian and Lagrangian Hessian of
:class:`mdfpyomo.casadi_nlp.CasadiEvaluator` from PyNumero's (AMPL
library), relative to the largest magnitude of PyNumero's, and the CPU time
per call of each (median of 50 calls; ``time.process_time``).

    .venv/bin/python benchmarks/casadi_eval_check.py [--json OUT.json]
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from mdfpyomo.casadi_nlp import agreement
from mdfpyomo.control.nmpc import NMPC
from mdfpyomo.estimation.mhe import MHE
from mdfpyomo.parameters import load_parameters


def _cpu_ms(fn, calls: int = 50) -> float:
    times = []
    for _ in range(calls):
        t = time.process_time()
        fn()
        times.append(time.process_time() - t)
    return 1e3 * float(np.median(times))


def check(kept, seed: int = 0) -> dict:
    """Agreement at three points and the per-call CPU of both evaluators."""
    nlp, ev = kept.nlp, kept._casadi
    rng = np.random.default_rng(seed)
    x0 = kept.read_primals()
    worst = {}
    for k in range(3):
        x = x0 if k == 0 else x0 * (1 + 0.01 * rng.standard_normal(x0.size))
        y = rng.standard_normal(nlp.n_constraints())
        for key, val in agreement(nlp, ev, x, y, 0.7).items():
            worst[key] = max(worst.get(key, 0.0), val)
    xf = x[ev.free_idx]
    nlp.set_primals(x)
    cost = {
        "pynumero_ms": {
            "constraints": _cpu_ms(lambda: (nlp.set_primals(x + 0.0), nlp.evaluate_constraints())),
            "jacobian": _cpu_ms(lambda: (nlp.set_primals(x + 0.0), nlp.evaluate_jacobian())),
            "hessian": _cpu_ms(lambda: (nlp.set_primals(x + 0.0), nlp.evaluate_hessian_lag()))},
        "casadi_ms": {
            "constraints": _cpu_ms(lambda: ev.constraints(xf)),
            "jacobian": _cpu_ms(lambda: ev.jacobian(xf)),
            "hessian": _cpu_ms(lambda: ev.hessian(xf, y, 0.7))}}
    return {"n_primals_pynumero": int(nlp.n_primals()), "n_free_casadi": int(ev.n),
            "jacobian_nnz": [int(nlp.nnz_jacobian()), int(ev.jac_rows.size)],
            "hessian_lower_nnz_casadi": int(ev.hess_rows.size),
            "largest_relative_difference": worst, **cost}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", default=None)
    args = ap.parse_args(argv)
    params = load_parameters()
    out = {}
    for name, make in (("NMPC", lambda: NMPC(params).kept), ("MHE", lambda: MHE(params).kept)):
        kept = make()
        if kept.evaluator != "casadi":
            raise SystemExit(f"{name}: CasADi does not run ({kept.evaluator_note})")
        out[name] = res = check(kept)
        print(f"{name}: {res['n_primals_pynumero']} primals for PyNumero, {res['n_free_casadi']} "
              f"free for CasADi; Jacobian nonzeros {res['jacobian_nnz'][0]} -> "
              f"{res['jacobian_nnz'][1]}")
        print("  largest relative difference: " + ", ".join(
            f"{k} {v:.1e}" for k, v in res["largest_relative_difference"].items()))
        for label in ("pynumero_ms", "casadi_ms"):
            print(f"  {label[:-3]:9s} CPU per call: " + ", ".join(
                f"{k} {v:.3f} ms" for k, v in res[label].items()))
    if args.json:
        with open(args.json, "w") as f:
            json.dump(out, f, indent=2)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
