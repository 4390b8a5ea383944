"""Uncertainty of a least-squares fit from the reduced Hessian (docs/estimation.md, docs/design.md §3).

At the optimum of ``min f(x) s.t. c(x) = 0`` split the primal variables
into the degrees of freedom d (estimated parameters theta and the nuisance
unknowns: initial state, X0 segments) and the states s, so that c(s, d) = 0
is square in s.  Moving d moves s by ds = -J_s^-1 J_d dd, so the null-space
basis of the constraint Jacobian is::

    Z = [I; -J_s^-1 J_d]       (rows ordered as d, s)

and the Hessian of the objective restricted to the constraints is the
reduced Hessian of the Lagrangian ``H_r = Z^T (nabla^2 f + sum_i lambda_i
nabla^2 c_i) Z`` (PyNumero: ``nlp.set_obj_factor(1.0)``, duals from Ipopt).

With Phi = sum of squared weighted residuals, Phi/2 is the negative
log-likelihood, so the covariance of all degrees of freedom is::

    C = 2 s^2 H_Phi^-1,    s^2 = Phi* / (N_obs - n_d)

(s^2 is about 1 when the residuals are at the assumed noise levels; scaling
by it, as parmest does, keeps the intervals honest when they are not).
The covariance of theta is the theta block of C, so the uncertainty of the
unknown initial state is accounted for.  Standard errors are its diagonal
square roots, the 95 % intervals theta +- 1.96 std, the correlation
C_ij / (std_i std_j).

Identifiability: the inverse of the theta block (the Hessian with the
nuisance unknowns optimised out) is scaled by the parameter values, so that
its eigenvalues compare relative changes.  A non-positive eigenvalue, a
condition number above :data:`COND_LIMIT`, or a relative standard error
above :data:`REL_STD_LIMIT` is reported by name of the parameter(s)
dominating the weakest direction.

These intervals assume white residuals at the noise levels.  Under model
error (autocorrelated residuals) :func:`with_matrix` replaces them by the
HAC sandwich of :mod:`mdfpyomo.estimation.hac`, built from Z and H_r above,
or by the bootstrap's covariance; the identifiability checks stay these.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np
import pyomo.environ as pyo
import scipy.sparse as sp
import scipy.sparse.linalg as spla

#: Condition number of the scaled reduced Hessian above which the
#: parameters are called not (jointly) identifiable.
COND_LIMIT = 1e8
#: Relative standard error above which a parameter is called not identifiable.
REL_STD_LIMIT = 0.5
#: Two-sided 95 % quantile of the normal distribution (N_obs is large).
Z95 = 1.959963984540054


@dataclass
class Covariance:
    """Uncertainty of the estimates.

    Attributes
    ----------
    names : estimated parameter names (the rows of ``matrix``).
    matrix : covariance of theta, paper units squared.
    std : name -> standard error.
    ci95 : name -> [lower, upper].
    correlation : name -> name -> correlation.
    sigma_scale : s = sqrt(Phi / (N_obs - n_d)).
    eigenvalues : of the value-scaled reduced Hessian of theta.
    warnings : one line per identifiability problem.
    nuisance_std : standard errors of the other degrees of freedom (initial
        state, X0 segments), name -> value.
    method : how ``matrix`` was obtained: ``"hessian"``, ``"hac"`` or ``"bootstrap"``.
    matrix_all : covariance of every degree of freedom (theta first).
    hessian_r : reduced Hessian of Phi (all dofs), for the HAC sandwich.
    basis : null-space basis Z (n_primals, n_d) of the constraint Jacobian:
        the sensitivities of every primal to the dofs.
    perturb : the primals' response to a perturbation of the constraints
        (:func:`reduced_hessian`).
    """

    names: list
    matrix: np.ndarray
    std: dict
    ci95: dict
    correlation: dict
    sigma_scale: float
    eigenvalues: list
    warnings: list
    nuisance_std: dict
    method: str = "hessian"
    matrix_all: np.ndarray | None = None
    hessian_r: np.ndarray | None = None
    basis: np.ndarray | None = field(default=None, repr=False)
    perturb: object = field(default=None, repr=False)


def _full_hessian(nlp) -> sp.csr_matrix:
    # PyNumero's PyomoNLP returns both triangles of the symmetric Hessian
    # (checked on a 2-variable problem), so no mirroring is needed.
    return nlp.evaluate_hessian_lag().tocsr()


def reduced_hessian(nlp, dof_vars, return_basis: bool = False):
    """Z^T (nabla^2 L) Z for the degrees of freedom ``dof_vars`` at the NLP's point.

    Parameters
    ----------
    nlp : PyomoNLP holding the solution's primals and duals (as returned by
        cyipopt with ``return_nlp=True``).
    dof_vars : Pyomo variables that are the degrees of freedom; every other
        primal must be determined by the (square) constraints.

    return_basis : also return Z and a function of the constraint perturbations.

    Returns
    -------
    (n_d, n_d) array, in the objective's own scaling; with ``return_basis``
    the triple (that array, Z of shape (n_primals, n_d), ``perturb``) where
    ``perturb(dc_db)`` maps a (n_constraints, m) perturbation of the
    constraints to the primals' response (n_primals, m) with the dofs held.

    Raises
    ------
    ValueError
        If the remaining constraint Jacobian is not square.
    """
    nlp.set_obj_factor(1.0)
    J = nlp.evaluate_jacobian().tocsc()
    H = _full_hessian(nlp)
    n = nlp.n_primals()
    d = np.asarray(nlp.get_primal_indices(list(dof_vars)))
    s = np.setdiff1d(np.arange(n), d)
    if len(s) != J.shape[0]:
        raise ValueError(f"{len(d)} degrees of freedom leave {len(s)} states for "
                         f"{J.shape[0]} constraints: not a square system")
    Js = J[:, s]
    Jd = J[:, d].toarray()
    lu = spla.splu(Js.tocsc())
    S = -lu.solve(Jd)
    Z = np.zeros((n, len(d)))
    Z[d, np.arange(len(d))] = 1.0
    Z[s, :] = S
    Hr = Z.T @ (H @ Z)
    if not return_basis:
        return Hr

    def perturb(dc_db: np.ndarray) -> np.ndarray:
        # the states' response to perturbing constraints by dc/db, dofs held:
        # J_s ds + dc/db db = 0
        dx = np.zeros((n, dc_db.shape[1]))
        dx[s, :] = -lu.solve(np.asarray(dc_db, dtype=float))
        return dx
    return Hr, Z, perturb


def reduced_hessian_covariance(nlp, dof_vars, dof_names, obj_scale: float, phi: float,
                               n_obs: int, n_theta: int) -> Covariance:
    """Covariance, intervals and identifiability of the first ``n_theta`` dofs.

    Parameters
    ----------
    nlp : solved PyomoNLP (primals and duals of the optimum).
    dof_vars, dof_names : all degrees of freedom; theta first.
    obj_scale : the objective is Phi / obj_scale.
    phi : Phi at the optimum.
    n_obs : number of residuals.
    n_theta : how many of the dofs are reported parameters.
    """
    Hr, Z, perturb = reduced_hessian(nlp, dof_vars, return_basis=True)
    Hr = Hr * obj_scale
    Hr = 0.5 * (Hr + Hr.T)
    n_d = len(dof_vars)
    s2 = phi / max(n_obs - n_d, 1)
    names = list(dof_names[:n_theta])
    values = np.array([pyo.value(v) for v in dof_vars[:n_theta]])
    warnings = []
    # eigen-decomposition instead of inv: a near-singular H_r gives a
    # pseudo-inverse and a warning instead of garbage
    w, V = np.linalg.eigh(Hr)
    wmax = max(abs(w).max(), 1e-300)
    good = w > wmax * 1e-14
    inv = (V[:, good] / w[good]) @ V[:, good].T
    C_all = 2.0 * s2 * inv
    C = C_all[:n_theta, :n_theta]
    std_arr = np.sqrt(np.clip(np.diag(C), 0.0, None))
    if not good.all():
        # a direction with no curvature: its parameters have no finite std
        weak = np.abs(V[:n_theta, ~good]).max(axis=1) > 1e-3
        std_arr = np.where(weak, np.inf, std_arr)

    # identifiability of theta with the nuisance unknowns optimised out
    eig_list = []
    if n_theta:
        H_theta = np.linalg.pinv(C) * 2.0 * s2 if good.all() else None
        scale = np.where(np.abs(values) > 1e-12, np.abs(values), 1.0)
        if H_theta is not None:
            Hs = H_theta * np.outer(scale, scale)
            ws, Vs = np.linalg.eigh(0.5 * (Hs + Hs.T))
            eig_list = [float(x) for x in ws]
            cond = ws[-1] / ws[0] if ws[0] > 0 else np.inf
            if not ws[0] > 0 or cond > COND_LIMIT:
                v = Vs[:, 0]
                order = np.argsort(-np.abs(v))
                main = [names[i] for i in order if abs(v[i]) > 0.3]
                direction = " ".join(f"{v[i]:+.2f} {names[i]}" for i in order if abs(v[i]) > 0.05)
                warnings.append(
                    f"{' and '.join(main)} {'is' if len(main) == 1 else 'are'} not identifiable "
                    f"from this log: reduced Hessian near-singular (condition {cond:.1e}, "
                    f"weakest relative direction {direction})")
        else:
            weak = [names[i] for i in range(n_theta) if not np.isfinite(std_arr[i])]
            warnings.append(f"{' and '.join(weak) or 'a parameter'} not identifiable from this "
                            "log: the reduced Hessian is singular")
        for i, name in enumerate(names):
            rel = std_arr[i] / max(abs(values[i]), 1e-12)
            if np.isfinite(rel) and rel > REL_STD_LIMIT and not any(name in w_ for w_ in warnings):
                warnings.append(f"{name} is not identifiable from this log: standard error "
                                f"{std_arr[i]:.3g} is {100 * rel:.0f} % of its value {values[i]:.4g}")

    std = {n: float(s) for n, s in zip(names, std_arr)}
    ci95 = {n: [float(v - Z95 * s), float(v + Z95 * s)] for n, v, s in zip(names, values, std_arr)}
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = C / np.outer(std_arr, std_arr)
    correlation = {a: {bname: (float(corr[i, j]) if np.isfinite(corr[i, j]) else None)
                       for j, bname in enumerate(names)} for i, a in enumerate(names)}
    for i, a in enumerate(names):
        correlation[a][a] = 1.0
    all_std = np.sqrt(np.clip(np.diag(C_all), 0.0, None))
    nuisance_std = {n: float(all_std[i]) for i, n in enumerate(dof_names) if i >= n_theta}
    return Covariance(names=names, matrix=C, std=std, ci95=ci95, correlation=correlation,
                      sigma_scale=float(np.sqrt(s2)), eigenvalues=eig_list, warnings=warnings,
                      nuisance_std=nuisance_std, matrix_all=C_all, hessian_r=Hr, basis=Z,
                      perturb=perturb)


def with_matrix(cov: Covariance, C_all: np.ndarray, values_all, dof_names, method: str,
                z: float = Z95) -> Covariance:
    """``cov`` with its standard errors, intervals and correlation from another covariance.

    The identifiability warnings and eigenvalues stay those of the reduced
    Hessian (they are about the curvature, not about the noise model).

    Parameters
    ----------
    cov : the reduced-Hessian result.
    C_all : covariance of every degree of freedom, theta first, paper units squared.
    values_all : the estimates of every degree of freedom.
    dof_names : their names.
    method : ``"hac"`` or ``"bootstrap"``.
    z : critical value of the 95 % intervals (value +- z std).
    """
    n_theta = len(cov.names)
    C_all = 0.5 * (C_all + C_all.T)
    all_std = np.sqrt(np.clip(np.diag(C_all), 0.0, None))
    C = C_all[:n_theta, :n_theta]
    std_arr = all_std[:n_theta].copy()
    for i, name in enumerate(cov.names):
        if not np.isfinite(cov.std.get(name, np.inf)):
            std_arr[i] = np.inf       # no curvature: no interval, whatever the method
    values = np.asarray(values_all[:n_theta], dtype=float)
    std = {n: float(s) for n, s in zip(cov.names, std_arr)}
    ci95 = {n: [float(v - z * s), float(v + z * s)] for n, v, s in zip(cov.names, values, std_arr)}
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = C / np.outer(std_arr, std_arr)
    correlation = {a: {b: (float(corr[i, j]) if np.isfinite(corr[i, j]) else None)
                       for j, b in enumerate(cov.names)} for i, a in enumerate(cov.names)}
    for a in cov.names:
        correlation[a][a] = 1.0
    nuisance_std = {n: float(all_std[i]) for i, n in enumerate(dof_names) if i >= n_theta}
    return replace(cov, matrix=C, std=std, ci95=ci95, correlation=correlation,
                   nuisance_std=nuisance_std, method=method, matrix_all=C_all)
