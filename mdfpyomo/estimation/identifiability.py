"""What one MHE window can tell apart: the singular values of its reduced Hessian.

At a solved window of :class:`mdfpyomo.estimation.mhe.MHE` the degrees of
freedom d are the initial states T_t(t_0), X_f(t_0), X0 and X_bias per
sample and the estimated parameters theta; the dryer block's equations
c(s, d) = 0 fix every other variable s, so the null-space basis of their
Jacobian is Z = [I; -J_s^-1 J_d] (:func:`mdfpyomo.estimation.covariance.reduced_hessian`'s
construction).  With r_{yj} = sqrt(w_yj) (y_j^meas - y(t_j)) / sigma_y the
weighted residuals and R = dr/dx their Jacobian, the window's objective has
the Gauss-Newton reduced Hessian::

    H = H_data + H_prior,    H_data = 2 (R Z)^T (R Z),
    H_prior = Z^T nabla^2 (arrival cost + walks + the fit's prior) Z

(the prior terms are quadratic in d alone, so H_prior is exact).  Each
degree of freedom is scaled by its prior deviation (theta by the fit's
standard error, X0 and X_bias by their per-sample walk, the initial states
by their arrival deviation), D H D: an eigenvalue lambda of the scaled
H_data / 2 says the window's data fix that direction to 1/sqrt(lambda) of
its prior deviation.  A direction with lambda < 1 is *weak*: the prior,
not the data, decides it.

For theta the disturbance profiles and initial states are optimised out
(the Schur complement of H over them, with their priors, because without
the walks X_bias alone would absorb every X_f residual), giving the
information the window holds on the parameters once the disturbance model
has taken what it can.  :func:`theta_information` returns it with the
parameters held or freed one at a time, so that "gamma1 cannot be told
apart from X_bias" is a number: the ratio of gamma1's information with
X_bias held to that with X_bias free.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pyomo.environ as pyo
import scipy.sparse.linalg as spla
from pyomo.contrib.pynumero.interfaces.pyomo_nlp import PyomoNLP
from pyomo.core.expr.calculus.derivatives import Modes, differentiate
from pyomo.core.expr.visitor import identify_variables

from mdfpyomo.model.discretization import sample_points


@dataclass(frozen=True)
class WindowHessian:
    """The scaled reduced Hessian of one MHE window.

    Attributes
    ----------
    time_s : the window end, s.
    names : the degrees of freedom, in the order of the matrices:
        ``T_t0``, ``X_f0``, ``X0[j]``, ``X_bias[j]`` (j = 0..N-1), theta.
    scale : each degree of freedom's prior deviation (paper units).
    H_data, H_prior : (n, n) halves of the scaled reduced Hessian (each
        divided by 2, so that H_data + H_prior is the inverse covariance of
        the scaled estimate).
    values : the estimates at the window's solution.
    """

    time_s: float
    names: tuple
    scale: np.ndarray
    H_data: np.ndarray
    H_prior: np.ndarray
    values: np.ndarray

    def index(self, channel: str) -> np.ndarray:
        """Positions of a channel's degrees of freedom (``X0`` gives every X0[j])."""
        return np.array([i for i, n in enumerate(self.names)
                         if n == channel or n.startswith(channel + "[")], dtype=int)

    @property
    def theta(self) -> tuple:
        """The estimated parameters' names."""
        return tuple(n for n in self.names if "[" not in n and n not in ("T_t0", "X_f0"))


def window_hessian(mhe) -> WindowHessian:
    """The scaled reduced Hessian of the MHE's last solved window.

    Parameters
    ----------
    mhe : an :class:`mdfpyomo.estimation.mhe.MHE` whose last :meth:`update`
        succeeded (its Pyomo model holds the solution).
    """
    cfg = mhe.cfg
    m = mhe.m.clone()
    d = m.dryer
    # what the kept NLP holds by bounds is data here: fix it
    for v in mhe.kept.parameters:
        pyo.ComponentUID(v).find_component_on(m).fix()
    t0 = m.time.first()
    pts = sample_points(m.time)
    ends = pts[1:cfg.N + 1]
    dof = [d.T_t[t0], d.X_f[t0]] + [d.X0[t] for t in ends]
    names = ["T_t0", "X_f0"] + [f"X0[{j}]" for j in range(cfg.N)]
    scale = [cfg.sigma_T_t, cfg.sigma_X_f] + [cfg.sigma_dX0] * cfg.N
    if cfg.bias:
        dof += [d.X_bias[t] for t in ends]
        names += [f"X_bias[{j}]" for j in range(cfg.N)]
        scale += [cfg.sigma_dbias] * cfg.N
    sth = mhe.walk
    for n in mhe.theta:
        dof.append(getattr(d, n))
        names.append(n)
        scale.append(mhe.priors[n][1] if n in mhe.priors else sth[n])
    scale = np.asarray(scale, dtype=float)

    # the prior part's Hessian: objective = the prior terms alone, no duals needed
    m.obj.deactivate()
    m.obj_prior = pyo.Objective(expr=m.cost_arrival + m.cost_prior + m.cost_dX0 + m.cost_bias)
    nlp = PyomoNLP(m)
    nlp.set_primals(np.array([v.value for v in nlp.get_pyomo_variables()], dtype=float))
    nlp.set_duals(np.zeros(nlp.n_constraints()))
    nlp.set_obj_factor(1.0)
    H = nlp.evaluate_hessian_lag().tocsr()
    J = nlp.evaluate_jacobian().tocsc()
    n = nlp.n_primals()
    di = np.asarray(nlp.get_primal_indices(dof))
    si = np.setdiff1d(np.arange(n), di)
    if len(si) != J.shape[0]:
        raise ValueError(f"{len(di)} degrees of freedom leave {len(si)} states for "
                         f"{J.shape[0]} constraints: the window is not square in its states")
    S = -spla.splu(J[:, si].tocsc()).solve(J[:, di].toarray())
    Z = np.zeros((n, len(di)))
    Z[di, np.arange(len(di))] = 1.0
    Z[si, :] = S

    # the residuals' Jacobian R (rows: outputs x samples), numerically per expression
    position = {id(v): i for i, v in enumerate(nlp.get_pyomo_variables())}
    sig = dict(cfg.sigma_y)
    rows = []
    for o in ("X_f", "T_in", "F_in", "T_out"):
        comp = getattr(d, o)
        for j, t in enumerate(pts):
            w = pyo.value(m.y_weight[o, j])
            row = np.zeros(n)
            expr = comp[t]
            if w > 0 and expr.is_variable_type():
                row[position[id(expr)]] -= np.sqrt(w) / sig[o]
            elif w > 0:
                free = list(identify_variables(expr, include_fixed=False))
                if free:
                    grads = differentiate(expr, wrt_list=free, mode=Modes.reverse_numeric)
                    for v, g in zip(free, grads):
                        row[position[id(v)]] -= np.sqrt(w) / sig[o] * float(g)
            rows.append(row)
    RZ = np.asarray(rows) @ Z
    D = np.diag(scale)
    H_data = D @ (RZ.T @ RZ) @ D
    H_prior = 0.5 * D @ (Z.T @ (H @ Z)) @ D
    values = np.array([pyo.value(v) for v in dof])
    return WindowHessian(time_s=float(mhe.time), names=tuple(names), scale=scale,
                         H_data=0.5 * (H_data + H_data.T), H_prior=0.5 * (H_prior + H_prior.T),
                         values=values)


def theta_information(wh: WindowHessian, with_prior: bool = True, hold=()) -> np.ndarray:
    """The window's information on theta with the other degrees of freedom optimised out.

    Parameters
    ----------
    wh : a :func:`window_hessian`.
    with_prior : include theta's own prior (the fit's) in the result; the
        nuisance unknowns (initial states, X0 and X_bias profiles) always
        keep theirs.
    hold : channels held at their estimate (not optimised out), e.g.
        ``("X_bias",)`` or ``("gamma1",)``.

    Returns
    -------
    (n_theta, n_theta) scaled information matrix; rows in ``wh.theta``
    order, a held parameter's row and column zero.
    """
    th = np.array([wh.names.index(n) for n in wh.theta])
    held = np.concatenate([wh.index(c) for c in hold]) if hold else np.array([], dtype=int)
    nuis = np.setdiff1d(np.setdiff1d(np.arange(len(wh.names)), th), held)
    H = wh.H_data.copy()
    Hp = wh.H_prior.copy()
    if not with_prior:
        Hp[np.ix_(th, th)] = 0.0
    A = H + Hp
    keep = np.array([i for i in th if i not in set(held)])
    info = np.zeros((len(th), len(th)))
    if len(keep) == 0:
        return info
    Ak = A[np.ix_(keep, keep)]
    if len(nuis):
        Akn = A[np.ix_(keep, nuis)]
        Ann = A[np.ix_(nuis, nuis)]
        Ak = Ak - Akn @ np.linalg.solve(Ann, Akn.T)
    pos = [list(th).index(i) for i in keep]
    info[np.ix_(pos, pos)] = 0.5 * (Ak + Ak.T)
    return info


def singular_values(matrix: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Singular values (descending) and right singular vectors (columns) of a symmetric matrix."""
    _, s, vt = np.linalg.svd(matrix)
    return s, vt.T


def channel_weights(vector: np.ndarray, names) -> dict:
    """A unit direction's weight on each channel: sqrt of its squared components per channel.

    ``X0[0..N-1]`` is the channel ``X0``; a parameter is its own channel.
    (A direction of a repeated, e.g. zero, singular value is any unit vector
    of that subspace; its channel weights are what can be read from it.)
    """
    out = {}
    for v, n in zip(vector, names):
        c = n.split("[")[0]
        out[c] = out.get(c, 0.0) + float(v) ** 2
    return {c: float(np.sqrt(w)) for c, w in out.items()}


def describe_channels(vector: np.ndarray, names, limit: float = 0.15) -> str:
    """``X_bias 0.95, tau 0.30``: the channels a direction lies in, by weight."""
    w = sorted(channel_weights(vector, names).items(), key=lambda kv: -kv[1])
    return ", ".join(f"{c} {x:.2f}" for c, x in w if x >= limit)


def describe_direction(vector: np.ndarray, names, limit: float = 0.2) -> str:
    """``+0.71 gamma1 -0.70 X_bias``: the components of a direction above ``limit``."""
    order = np.argsort(-np.abs(vector))
    sign = 1.0 if vector[order[0]] >= 0 else -1.0
    return " ".join(f"{sign * vector[i]:+.2f} {names[i]}" for i in order if abs(vector[i]) >= limit)


def replay(timeseries, params, cfg):
    """Run the MHE over a closed-loop run's saved readings, one execution per sample.

    Parameters
    ----------
    timeseries : a run's ``timeseries.csv`` as a DataFrame (the log's
        columns: the outputs as read at t_k, the positions and measured
        disturbances that held over the sample from t_k).
    params : the controller's parameters the run used (or a variant's).
    cfg : the :class:`~mdfpyomo.estimation.mhe.MHEConfig` to replay.

    Yields
    ------
    (time_s, mhe, result) after each execution: the sample time (s), the
    :class:`~mdfpyomo.estimation.mhe.MHE` at that window and its
    :class:`~mdfpyomo.estimation.mhe.MHEResult`.
    """
    from mdfpyomo.estimation.mhe import MHE, OUTPUTS

    ts = timeseries.reset_index(drop=True)
    inputs = ("a_c_pos", "a_f_pos", "q_f", "T_amb", "W_amb", "T_hot")

    def row_inputs(k):
        r = ts.iloc[k]
        return {"a_c": float(r["a_c_pos"]), "a_f": float(r["a_f_pos"]),
                **{n: float(r[n]) for n in inputs[2:]}}

    def row_outputs(k):
        return {o: float(ts.iloc[k][o]) for o in OUTPUTS}

    mhe = MHE(params, cfg)
    mhe.start(row_outputs(0), row_inputs(0))
    for k in range(len(ts)):
        # the readings at t_k close the sample that the inputs of t_(k-1) drove
        r = mhe.update(row_outputs(k), row_inputs(max(k - 1, 0)))
        yield 5.0 * k, mhe, r


def replay_windows(timeseries, params, cfg, times) -> list[WindowHessian]:
    """Run the MHE over a closed-loop run's saved readings and analyse the windows ending at ``times``.

    Parameters
    ----------
    timeseries, params, cfg : as :func:`replay`.
    times : window ends, s (sample times of the run).

    Returns
    -------
    One :class:`WindowHessian` per time (a window whose solve failed is
    skipped).
    """
    wanted = sorted(float(t) for t in times)
    out = []
    if not wanted:
        return out
    for t, mhe, r in replay(timeseries, params, cfg):
        if t > wanted[-1] + 1e-9:
            break
        if any(abs(t - w) < 1e-6 for w in wanted) and r.success:
            out.append(window_hessian(mhe))
    return out


def window_report(wh: WindowHessian) -> str:
    """A window's singular values, weak directions and per-parameter information, as text."""
    th = list(wh.theta)
    lines = [f"window ending at t = {wh.time_s:.0f} s ({len(wh.names)} degrees of freedom)"]
    s, V = singular_values(wh.H_data)
    weak = int(np.sum(s < 1.0))
    lines.append(f"  data part, all dofs: largest {s[0]:.3g}, {weak} of {len(s)} below 1 "
                 "(the prior decides them)")
    for i in range(1, 5):
        lines.append(f"    weak {s[-i]:9.3g}: {describe_channels(V[:, -i], wh.names)}")
    full = theta_information(wh, with_prior=False)
    s2, V2 = singular_values(full)
    lines.append("  theta, disturbances and initial states optimised out (data only):")
    lines.append("    singular values " + " ".join(f"{x:.3g}" for x in s2))
    for i in range(len(th)):
        lines.append(f"    {s2[i]:9.3g}: {describe_direction(V2[:, i], th, 0.15)}")
    lines.append(f"  {'parameter':<9} {'alone':>9} {'joint':>9} {'X_bias held':>11} "
                 f"{'X0 held':>9}   (information / prior information)")
    joint = {n: 1.0 / max(np.linalg.pinv(full)[i, i], 1e-300) for i, n in enumerate(th)}
    held_b = theta_information(wh, with_prior=False, hold=("X_bias",)) \
        if any(n.startswith("X_bias") for n in wh.names) else full
    held_x = theta_information(wh, with_prior=False, hold=("X0",))
    for i, n in enumerate(th):
        lines.append(f"  {n:<9} {full[i, i]:9.3g} {joint[n]:9.3g} {held_b[i, i]:11.3g} "
                     f"{held_x[i, i]:9.3g}")
    return "\n".join(lines)


def main(argv=None) -> int:
    """Command line: replay a run's readings through the default MHE and report windows."""
    import argparse

    import pandas as pd

    from mdfpyomo.estimation.mhe import MHEConfig
    from mdfpyomo.parameters import DEFAULT_CONTROLLER_PARAMS, load_parameters

    ap = argparse.ArgumentParser(prog="python -m mdfpyomo.estimation.identifiability",
                                 description="the singular values of the MHE's reduced Hessian "
                                             "over windows of a saved closed-loop run")
    ap.add_argument("run", help="run folder (timeseries.csv)")
    ap.add_argument("--times", required=True, help="window ends, s, comma-separated")
    ap.add_argument("--params", default=str(DEFAULT_CONTROLLER_PARAMS),
                    help="the controller's parameter file the run used")
    args = ap.parse_args(argv)
    from pathlib import Path

    ts = pd.read_csv(Path(args.run) / "timeseries.csv")
    times = [float(t) for t in args.times.split(",")]
    for wh in replay_windows(ts, load_parameters(args.params), MHEConfig(), times):
        print(window_report(wh))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
