"""Cross-log table of fit intervals: each log's 95 % intervals, Hessian (before) and the chosen method (after).

Reads FIT.json files written by ``mdfpyomo fit ... --intervals hac`` (or
bootstrap), whose ``intervals.std_hessian`` holds the Hessian standard
errors of the same fit, and prints a Markdown table per parameter, whether
every pair of logs' intervals overlaps, and the inverse-variance pooled
estimate with its standard error and Cochran's Q (the heterogeneity of the
logs' estimates; Q ~ chi^2 with k - 1 degrees of freedom when they agree),
and the DerSimonian-Laird random-effects estimate, whose standard error
includes the between-log spread.

Run: ``.venv/bin/python benchmarks/crosslog.py FIT1.json FIT2.json ... [--params K_f K_T gamma1 tau]``
"""

from __future__ import annotations

import argparse
import itertools
import json
from pathlib import Path

import numpy as np

Z95 = 1.959963984540054


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("fits", nargs="+")
    ap.add_argument("--params", nargs="+", default=["K_f", "K_T", "gamma1", "tau"])
    args = ap.parse_args(argv)
    reps = {Path(f).name.split(".")[0]: json.loads(Path(f).read_text()) for f in args.fits}
    method = next(iter(reps.values()))["intervals"]["method"]
    print(f"| parameter | log | value | Hessian 95 % | {method} 95 % | {method} / Hessian std |")
    print("|---|---|---|---|---|---|")
    summary = []
    for name in args.params:
        rows = []
        for log, rep in reps.items():
            p = rep["parameters"][name]
            s_h = rep["intervals"]["std_hessian"][name]
            ci_h = [p["value"] - Z95 * s_h, p["value"] + Z95 * s_h]
            rows.append((log, p["value"], ci_h, p["ci95"], p["std"], s_h))
            print(f"| {name} | {log} | {p['value']:.4g} | [{ci_h[0]:.4g}, {ci_h[1]:.4g}] | "
                  f"[{p['ci95'][0]:.4g}, {p['ci95'][1]:.4g}] | {p['std'] / s_h:.1f} |")
        for label, k, s_k in (("Hessian", 2, 5), (method, 3, 4)):
            pairs = list(itertools.combinations(rows, 2))
            disjoint = [f"{a[0]}-{b[0]}" for a, b in pairs
                        if a[k][1] < b[k][0] or b[k][1] < a[k][0]]
            v = np.array([r[1] for r in rows])
            s = np.array([r[s_k] for r in rows])
            w = 1 / s ** 2
            pooled = float((w * v).sum() / w.sum())
            se = float(1 / np.sqrt(w.sum()))
            q = float((w * (v - pooled) ** 2).sum())
            # DerSimonian-Laird: the between-log variance the logs' spread implies
            tau2 = max(0.0, (q - (len(v) - 1)) / (w.sum() - (w ** 2).sum() / w.sum()))
            w_re = 1 / (s ** 2 + tau2)
            re = float((w_re * v).sum() / w_re.sum())
            se_re = float(1 / np.sqrt(w_re.sum()))
            summary.append(f"{name} {label}: {len(pairs) - len(disjoint)}/{len(pairs)} pairs "
                           f"overlap{' (disjoint: ' + ', '.join(disjoint) + ')' if disjoint else ''}; "
                           f"pooled {pooled:.4g} +- {se:.2g} (SE), Cochran Q {q:.1f} "
                           f"on {len(rows) - 1} dof; random-effects {re:.4g} +- {se_re:.2g}")
    print()
    for line in summary:
        print(line)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
