"""The least-squares problem of the log fit, and its solves.

The estimator is the dryer block of :mod:`mdfpyomo.model.dryer` itself,
collocated over the log's time grid (Radau, 2 points, one 5 s element per
sample; one horizon for the whole log).  The logged flap *positions*
``a_c_pos``, ``a_f_pos`` and the measured disturbances ``q_f``, ``T_amb``,
``W_amb``, ``T_hot`` are fixed inputs (:data:`LOG_INPUTS`), row k holding
over (t_k, t_k+1].  With the fitted rows F (rows 0..n_fit-1, without the
skipped ones, i.e. filled gaps) and the measured outputs y in
{X_f, T_in, T_out, F_in}::

    min_theta,z0  Phi = sum_{k in F} w_k sum_y ((y_k^meas - y(t_k; theta, z0)) / sigma_y)^2
    s.t.          the dryer block (4)-(16) over [t_0, t_{n-1}]
                  X_hist(t) = X_hist0         for t_0 - 25 s <= t < t_0
                  X0(t) = X0_seg[j(t)]        (X0 estimated)

- theta: the estimated parameters (``FitConfig.params``; X0 as one
  constant ``X0_seg[0]``); z0: the unknown initial state, the wall
  temperature T_t(t_0), the cyclone state X_f(t_0) and the delay history
  X_hist0, plus the X0 segment values when X0 is piecewise constant
  (segments j: :func:`mdfpyomo.estimation.fit_config.x0_segment_bounds`).
- w_k = 1, or the bootstrap's block counts (``sample_weights``, mutable
  Params ``m.w[k]``).
- The objective Ipopt sees is Phi / N_obs (O(1) at the optimum whatever the
  log's length); the covariance multiplies N_obs back.
- Rows n_fit..n-1 (the hold-out) stay in the horizon without residuals.

:func:`simulated_model` builds the problem and solves it square at the
initial guess (every theta and z0 fixed, the horizon started at the steady
state of the first inputs), so that the least squares starts from a
consistent trajectory; :func:`solve_model` and :func:`converged` are the
cyipopt solve and its success test used by the fit, the bootstrap's refits
and the parmest experiment alike.
"""

from __future__ import annotations

import bisect
import time as _time

import pandas as pd
import pyomo.environ as pyo
from pyomo.environ import units as u
from pyomo.opt import TerminationCondition

from mdfpyomo import solver
from mdfpyomo.estimation.fit_config import OUTPUTS, FitConfig, x0_segment_bounds
from mdfpyomo.logs import SAMPLE_TIME
from mdfpyomo.model.discretization import sample_index, sample_points, set_piecewise
from mdfpyomo.model.dryer import PARAMETER_VARS
from mdfpyomo.model.initialization import initialize_from_steady_state
from mdfpyomo.model.simulate import build_simulation
from mdfpyomo.parameters import Parameters

#: Log column of each dryer input/disturbance Var.  The *positions* drive the
#: model: the commands only matter through the actuators (f_s).
LOG_INPUTS = {"a_c": "a_c_pos", "a_f": "a_f_pos", "q_f": "q_f", "T_amb": "T_amb",
              "W_amb": "W_amb", "T_hot": "T_hot"}

#: Ipopt options of both solves.  MUMPS' default automatic scaling
#: (mumps_scaling=77 with permuting scaling) ran out of memory and took
#: minutes per factorisation on horizons of 40 min and more (INFO(1) = -9,
#: then restoration failure); scaling 8 (iterative row/column) solves a 2 h
#: simulation in 3 iterations and 1 s.  (``mdfpyomo.solver`` now defaults to
#: mumps_scaling=0, which also works; 8 is what the fit was measured with.)
FIT_SOLVER_OPTIONS = {"tol": 1e-8, "max_iter": 200, "mumps_scaling": 8,
                      "mumps_permuting_scaling": 0}


class FitError(RuntimeError):
    """The fit could not be carried out (Ipopt failed); one-line message."""


def _units(var):
    unit = u.get_units(var)
    return 1.0 if unit is None else unit


def build_fit_model(df: pd.DataFrame, params: Parameters, cfg: FitConfig, n_fit: int,
                    skip_rows: dict | None = None, sample_weights: bool = False):
    """The least-squares problem over a whole log (the module docstring).

    Parameters
    ----------
    df : validated log (:func:`mdfpyomo.logs.read_log`).
    params : parameter set holding the initial guesses and fixed values.
    cfg : what to estimate.
    n_fit : rows 0..n_fit-1 carry residuals.
    skip_rows : per output, row indices without residuals (filled gaps).
    sample_weights : give each fitted row a mutable weight ``m.w[k]``
        (default 1) on its squared residuals (the bootstrap's block counts).

    Returns
    -------
    ConcreteModel with ``time``, ``dryer``, ``obj`` and the lists
    ``theta_vars`` (estimated parameter Vars, names ``theta_names``) and
    ``nuisance_vars`` (initial state, X0 segments; names ``nuisance_names``).
    """
    n = len(df)
    m = build_simulation(n - 1, params, cfg.dryer)
    m.del_component(m.obj)
    b = m.dryer
    time = m.time
    t0 = time.first()
    for var_name, col in LOG_INPUTS.items():
        set_piecewise(getattr(b, var_name), df[col].to_numpy(), time)
    for t in time:
        b.X0[t].set_value(params.operating.X0)
    for name in PARAMETER_VARS:
        getattr(b, name).set_value(params.get(name))
    m.points = sample_points(time)[:n]
    m.n_fit = n_fit

    # the delay history before t_0: one constant, the plant's X before the log
    m.X_hist0 = pyo.Var(initialize=10.0, bounds=(0.0, 100.0), units=u.percent,
                        doc="X before the log start (delay history), %")
    hist_times = [t for t in time if t < t0 + b.t_d - 1e-6]
    for t in hist_times:
        b.X_hist[t].unfix()
    m.X_hist_eqn = pyo.Constraint(hist_times, rule=lambda m, t: m.dryer.X_hist[t] == m.X_hist0)

    # X0: fixed at every point, a constant, or piecewise constant per segment
    theta_names = [p for p in cfg.params if p in PARAMETER_VARS]
    m.x0_estimated = "X0" in cfg.params
    piecewise = m.x0_estimated and cfg.x0_piecewise
    if m.x0_estimated:
        t_fit_end = (n_fit - 1) * SAMPLE_TIME
        m.x0_segments = x0_segment_bounds(cfg, t_fit_end)
        n_seg = len(m.x0_segments)
        starts = [a for a, _ in m.x0_segments]
        m.X0_seg = pyo.Var(range(n_seg), initialize=params.operating.X0, bounds=(1.0, 95.0),
                           units=u.percent, doc="X0 per segment, % wet basis")

        def seg_of(t):
            # inputs of sample k hold over (t_k, t_k+1]: the segment of sample k
            k = sample_index(time, t)
            return min(bisect.bisect_right(starts, k * SAMPLE_TIME + 1e-9) - 1, n_seg - 1)
        for t in time:
            b.X0[t].unfix()
        m.X0_seg_eqn = pyo.Constraint(list(time), rule=lambda m, t: m.dryer.X0[t] == m.X0_seg[seg_of(t)])
    m.theta_names = theta_names + (["X0"] if m.x0_estimated and not piecewise else [])
    m.theta_vars = [getattr(b, p) for p in theta_names]
    if m.x0_estimated and not piecewise:
        m.theta_vars.append(m.X0_seg[0])
    m.nuisance_names = ["T_t0", "X_f0", "X_hist0"]
    m.nuisance_vars = [b.T_t[t0], b.X_f[t0], m.X_hist0]
    if piecewise:
        m.nuisance_names += [f"X0[{k}]" for k in range(len(m.x0_segments))]
        m.nuisance_vars += [m.X0_seg[k] for k in range(len(m.x0_segments))]

    # residuals: measurements as data, model outputs at the sample points
    sig = dict(cfg.sigma)
    skip = {o: set(skip_rows.get(o, ())) if skip_rows else set() for o in OUTPUTS}
    m.residual_index = [(o, k) for o in OUTPUTS for k in range(n_fit) if k not in skip[o]]
    meas = {o: df[o].to_numpy() for o in OUTPUTS}
    m.n_obs = len(m.residual_index)

    @m.Expression(m.residual_index, doc="weighted residuals (y_meas - y) / sigma")
    def residual(m, o, k):
        var = getattr(m.dryer, o)[m.points[k]]
        return (meas[o][k] - var / _units(var)) / sig[o]

    # Phi / N_obs: O(1) at the optimum whatever the log's length, which keeps
    # Ipopt's tolerances meaningful; the covariance multiplies N_obs back.
    m.output_vars = [getattr(m.dryer, o)[m.points[k]] for o, k in m.residual_index]
    if sample_weights:
        m.w = pyo.Param(range(n_fit), initialize=1.0, mutable=True,
                        doc="bootstrap weight of each fitted row")
        m.obj = pyo.Objective(expr=sum(m.w[i[1]] * m.residual[i] ** 2 for i in m.residual_index)
                              / max(m.n_obs, 1))
    else:
        m.obj = pyo.Objective(expr=sum(m.residual[i] ** 2 for i in m.residual_index)
                              / max(m.n_obs, 1))
    return m


def fix_dofs(m, fixed: bool) -> None:
    """Fix (``fixed=True``) or free every degree of freedom of a fit model.

    Parameters
    ----------
    m : model of :func:`build_fit_model`; its ``theta_vars`` and
        ``nuisance_vars`` (theta and z0 of the module docstring) are changed.
    fixed : True fixes them at their current values (a square simulation),
        False frees them (the least squares).
    """
    for v in m.theta_vars + m.nuisance_vars:
        if fixed:
            v.fix()
        else:
            v.unfix()


def solve_model(m, options: dict, want_nlp: bool = False):
    """Solve a fit model with cyipopt (:func:`mdfpyomo.solver.ipopt`), loading the solution.

    Parameters
    ----------
    m : model of :func:`build_fit_model` (square or least squares).
    options : Ipopt options (:data:`FIT_SOLVER_OPTIONS` and the user's).
    want_nlp : also return the PyomoNLP at the solution (for the covariance).

    Returns
    -------
    (results, nlp or None, iterations): Pyomo's results, the NLP if asked for,
    Ipopt's iteration count.
    """
    iters = [0]

    def count(nlp, alg_mod, iter_count, *rest):
        iters[0] = iter_count
        return True

    opt = solver.ipopt(options)
    results = opt.solve(m, load_solutions=True, return_nlp=want_nlp, intermediate_callback=count)
    nlp = None
    if want_nlp:
        results, nlp = results
    return results, nlp, iters[0]


def converged(results) -> bool:
    """Whether Ipopt's results of :func:`solve_model` are a (locally) optimal solution."""
    return results.solver.termination_condition in (TerminationCondition.optimal,
                                                    TerminationCondition.locallyOptimal)


def simulated_model(df: pd.DataFrame, params: Parameters, cfg: FitConfig, n_fit: int,
                    skip: dict | None, options: dict, sample_weights: bool = False):
    """Build the fit model and simulate it at ``params`` (every dof fixed).

    Parameters
    ----------
    df, params, cfg, n_fit, sample_weights : as for :func:`build_fit_model`.
    skip : per output, rows without residuals (``skip_rows`` there).
    options : Ipopt options of the square solve.

    Returns
    -------
    (model, timings): the model at the simulated trajectory, its dofs left
    fixed; timings ``build_s``, ``init_s``, ``simulate_s`` (wall times, s).

    Raises
    ------
    FitError
        If Ipopt fails on the simulation.
    """
    t0 = _time.perf_counter()
    m = build_fit_model(df, params, cfg, n_fit, skip, sample_weights)
    t_built = _time.perf_counter()
    ss = initialize_from_steady_state(m.dryer, params, cfg.dryer, fix_initial=True)
    m.X_hist0.set_value(ss["X"])
    t_init = _time.perf_counter()
    fix_dofs(m, True)
    results, _, _ = solve_model(m, options)
    if not converged(results):
        raise FitError(f"simulating the model at the initial guess failed "
                       f"({results.solver.message}); check the log's inputs and --fix values")
    return m, {"build_s": t_built - t0, "init_s": t_init - t_built,
               "simulate_s": _time.perf_counter() - t_init}


__all__ = ["FIT_SOLVER_OPTIONS", "LOG_INPUTS", "FitError", "build_fit_model", "converged",
           "fix_dofs", "simulated_model", "solve_model"]
