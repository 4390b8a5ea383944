"""Least-squares fit of the grey-box dryer model to a whole plant log.

The estimator is the dryer block of :mod:`mdfpyomo.model.dryer` itself,
collocated over the log's time grid (Radau, 2 points, one 5 s element per
sample; one horizon for the whole log).  The logged flap *positions*
``a_c_pos``, ``a_f_pos`` and the measured disturbances ``q_f``, ``T_amb``,
``W_amb``, ``T_hot`` are fixed inputs, row k holding over (t_k, t_k+1].
With the fitted rows F (all rows before the hold-out part, without filled
gaps) and the measured outputs y in {X_f, T_in, T_out, F_in}::

    min_theta,z0  Phi = sum_{k in F} sum_y ((y_k^meas - y(t_k; theta, z0)) / sigma_y)^2
    s.t.          the dryer block (4)-(16) over [t_0, t_{n-1}]

- theta: the unknown parameters, by default K_f, K_T, gamma1 and the
  unmeasured inlet moisture X0 as one constant; ``tau`` and ``U`` may be
  added.  X0 is estimated by default because a wrong X0 biases the others
  (held 4 points off nominal on a model log, it moved K_f, K_T and gamma1
  by 3-5 %, while estimated together they all came within 0.1 %);
  ``FitConfig.x0 = "nominal"`` (``--x0 nominal``) or ``--fix X0=...`` holds
  it instead, and ``FitConfig.x0_segment`` makes it piecewise constant over
  segments ("slowly varying"; the segment values are nuisance unknowns).
- z0: the unknown initial state, always estimated: the wall temperature
  T_t(t_0), the cyclone state X_f(t_0) and the delay history, a constant
  X_hist0 = X(t) for t_0 - 25 s <= t < t_0 (the plant's X before the log).
- sigma_y: the measurement noise levels, by default
  :data:`mdfpyomo.logs.MEASUREMENT_NOISE_STD` (T_in 0.5 degC, T_out 0.3 degC,
  F_in 0.3 kg/s, X_f 0.05 %), i.e. weights 1/sigma_y^2: Phi is the
  negative log-likelihood (times 2) of Gaussian white noise.
- Hold-out: the last ``holdout`` fraction of the rows stays in the horizon
  without residuals; its states follow from theta and z0 alone, so the
  model's trajectory there is an open-loop prediction from the fitted state
  at the end of the fitted part (X0 segments hold their last value).

The flap stiction f_s is not a dryer-block quantity (the actuators sit
outside it, and the block is driven by the *actual* positions), so it is
not part of Phi: with ``f_s`` among the parameters it is estimated
separately from the commanded and actual positions
(:func:`estimate_stiction`).

Initialisation (what keeps long logs fast): K_f and K_T start from their
closed-form estimates out of (13)-(14) and the measured F_in, T_in; the
horizon starts at the steady state of the first inputs, and the model is
then simulated over the whole log at the initial guess (a square solve) so
that Ipopt starts the least squares from a consistent trajectory.

The uncertainty of theta: the reduced Hessian
(:mod:`mdfpyomo.estimation.covariance`, ``intervals="hessian"``), the HAC
sandwich with the residuals' autocorrelation (:mod:`~mdfpyomo.estimation.hac`,
``"hac"``, the default) or the moving-block bootstrap
(:mod:`~mdfpyomo.estimation.bootstrap`, ``"bootstrap"``); the residual
diagnostics and the X0-step test are in :mod:`~mdfpyomo.estimation.diagnostics`.
"""

from __future__ import annotations

import bisect
import dataclasses
import math
import time as _time
from dataclasses import dataclass, field

import numpy as np
import pandas as pd
import pyomo.environ as pyo
import scipy.sparse as sp
from pyomo.environ import units as u
from pyomo.opt import TerminationCondition

from mdfpyomo import properties, solver
from mdfpyomo.logs import MEASUREMENT_NOISE_STD, OUTPUT_COLUMNS, SAMPLE_TIME, LogInfo
from mdfpyomo.model.discretization import sample_index, sample_points, set_piecewise
from mdfpyomo.model.dryer import PARAMETER_VARS, DryerConfig
from mdfpyomo.model.initialization import initialize_from_steady_state
from mdfpyomo.model.simulate import build_simulation
from mdfpyomo.parameters import ParameterError, Parameters, with_overrides

#: Parameters the fit can estimate: the dryer block's parameter Vars, the
#: unmeasured inlet moisture X0 and the flap stiction f_s.
ESTIMABLE = PARAMETER_VARS + ("X0", "f_s")
#: The paper's unknowns (section II-A).
DEFAULT_PARAMS = ("K_f", "K_T", "gamma1")
#: Log column of each dryer input/disturbance Var.  The *positions* drive the
#: model: the commands only matter through the actuators (f_s).
LOG_INPUTS = {"a_c": "a_c_pos", "a_f": "a_f_pos", "q_f": "q_f", "T_amb": "T_amb",
              "W_amb": "W_amb", "T_hot": "T_hot"}
OUTPUTS = OUTPUT_COLUMNS

#: Ipopt options of both solves.  MUMPS' default automatic scaling
#: (mumps_scaling=77 with permuting scaling) ran out of memory and took
#: minutes per factorisation on horizons of 40 min and more (INFO(1) = -9,
#: then restoration failure); scaling 8 (iterative row/column) solves a 2 h
#: simulation in 3 iterations and 1 s.  (``mdfpyomo.solver`` now defaults to
#: mumps_scaling=0, which also works; 8 is what the fit was measured with.)
FIT_SOLVER_OPTIONS = {"tol": 1e-8, "max_iter": 200, "mumps_scaling": 8,
                      "mumps_permuting_scaling": 0}


#: Interval methods of ``FitConfig.intervals`` (docs/estimation.md, "Uncertainty").
INTERVAL_METHODS = ("hessian", "hac", "bootstrap")


class FitError(RuntimeError):
    """The fit could not be carried out (Ipopt failed); one-line message."""


@dataclass(frozen=True)
class BootstrapConfig:
    """Moving-block bootstrap of the fit (:mod:`mdfpyomo.estimation.bootstrap`).

    Attributes
    ----------
    n_boot : number of refits (>= 2).
    block_s : block length, s; None: the HAC bandwidth (L + 1 samples).
    seed : seed of the block draws; replicate i uses ``default_rng([seed, i])``.
    workers : dask LocalCluster processes (None: min(n_boot, CPUs)); 0 refits
        in this process.
    scheduler : address of an existing dask scheduler (then ``workers`` is ignored).
    """

    n_boot: int = 50
    block_s: float | None = None
    seed: int = 0
    workers: int | None = None
    scheduler: str | None = None

    def __post_init__(self):
        if not self.n_boot >= 2:
            raise ParameterError(f"--boot must be at least 2, got {self.n_boot}")
        if self.block_s is not None and not self.block_s >= SAMPLE_TIME:
            raise ParameterError(f"--block must be at least one sample, {SAMPLE_TIME:g} s")
        if self.workers is not None and self.workers < 0:
            raise ParameterError("--workers must be >= 0")


@dataclass(frozen=True)
class FitConfig:
    """What to estimate and how.

    Attributes
    ----------
    params : names to estimate, from :data:`ESTIMABLE`.
    holdout : fraction (0 <= holdout < 1) of the log, at its end, kept out of
        the fit and predicted.
    sigma : measurement noise standard deviation per output (log units:
        degC, kg/s, %); the weights are 1/sigma^2.
    x0 : the unmeasured inlet moisture X0: ``"constant"`` (default) estimates
        one constant over the log, ``"nominal"`` holds it at the operating
        point's value (or at a ``fixed`` X0).  ``X0`` in ``params`` means
        ``"constant"`` too.
    x0_segment : with X0 estimated: None for a constant X0, or the
        length of the segments over which X0 is piecewise constant, s.
    x0_segments : X0 piecewise constant over this many equal segments of the
        fitted part (instead of ``x0_segment``).
    x0_breaks : X0 piecewise constant, stepping at these times (s from the
        log's first row) (instead of the two above).
    intervals : how the intervals are computed: ``"hessian"`` (reduced
        Hessian, white noise), ``"hac"`` (sandwich with the residuals'
        autocorrelation) or ``"bootstrap"`` (moving-block bootstrap).
    bootstrap : settings of the bootstrap.
    solver_options : extra Ipopt options (name, value) pairs.
    dryer : dryer block options.
    """

    params: tuple = DEFAULT_PARAMS
    holdout: float = 0.0
    sigma: tuple = tuple(MEASUREMENT_NOISE_STD.items())
    x0: str = "constant"
    x0_segment: float | None = None
    x0_segments: int | None = None
    x0_breaks: tuple = ()
    intervals: str = "hac"
    bootstrap: BootstrapConfig = BootstrapConfig()
    solver_options: tuple = ()
    dryer: DryerConfig = DryerConfig()

    @property
    def x0_piecewise(self) -> bool:
        """Whether X0 is piecewise constant (any of the three segment options)."""
        return (self.x0_segment is not None or self.x0_segments is not None
                or bool(self.x0_breaks))

    def __post_init__(self):
        if len(set(self.params)) != len(self.params):
            raise ParameterError(f"a parameter is named twice in {list(self.params)}")
        for name in self.params:
            if name not in ESTIMABLE:
                raise ParameterError(f"cannot estimate {name!r}; estimable: "
                                     f"{', '.join(ESTIMABLE)}")
        if not 0.0 <= self.holdout < 1.0:
            raise ParameterError(f"--holdout must be a fraction in [0, 1), got {self.holdout:g}")
        sig = dict(self.sigma)
        for o in OUTPUTS:
            if o not in sig or not sig[o] > 0:
                raise ParameterError(f"noise level of {o} must be positive")
        if self.x0 not in ("constant", "nominal"):
            raise ParameterError(f"x0 must be 'constant' or 'nominal', not {self.x0!r}")
        if self.x0_segment is not None and not self.x0_segment >= SAMPLE_TIME:
            raise ParameterError(f"--x0-segment must be at least {SAMPLE_TIME:g} s")
        given = [name for name, v in (("--x0-segment", self.x0_segment),
                                      ("--x0-segments", self.x0_segments),
                                      ("--x0-breaks", self.x0_breaks or None)) if v is not None]
        if len(given) > 1:
            raise ParameterError(f"{given[0]} and {given[1]} both set the X0 segments: give one")
        if self.x0_segments is not None and not self.x0_segments >= 1:
            raise ParameterError(f"--x0-segments must be at least 1, got {self.x0_segments}")
        br = list(self.x0_breaks)
        if any(not b > 0 for b in br) or any(b2 <= b1 for b1, b2 in zip(br, br[1:])):
            raise ParameterError(f"--x0-breaks must be increasing times > 0 s, got "
                                 f"{','.join(f'{b:g}' for b in br)}")
        if self.intervals not in INTERVAL_METHODS:
            raise ParameterError(f"intervals must be one of {', '.join(INTERVAL_METHODS)}, "
                                 f"not {self.intervals!r}")


def x0_segment_bounds(cfg: FitConfig, t_fit_end: float) -> list[tuple[float, float]]:
    """The X0 segments (start, end), s from the log's first row, over the fitted part.

    One segment [0, t_fit_end] for a constant X0.

    Raises
    ------
    ParameterError
        If a break of ``x0_breaks`` is not inside the fitted part.
    """
    t_end = max(t_fit_end, SAMPLE_TIME)
    if cfg.x0_breaks:
        late = [b for b in cfg.x0_breaks if b >= t_end]
        if late:
            raise ParameterError(f"--x0-breaks {late[0]:g} s is not inside the fitted part "
                                 f"of the log (0..{t_end:g} s)")
        edges = [0.0, *map(float, cfg.x0_breaks), t_end]
    elif cfg.x0_segments is not None:
        edges = [t_end * k / cfg.x0_segments for k in range(cfg.x0_segments + 1)]
    elif cfg.x0_segment is not None:
        n_seg = max(1, int(math.ceil(t_end / cfg.x0_segment - 1e-9)))
        edges = [min(k * cfg.x0_segment, t_end) for k in range(n_seg + 1)]
    else:
        edges = [0.0, t_end]
    return list(zip(edges[:-1], edges[1:]))


@dataclass(frozen=True)
class FitResult:
    """The outcome of :func:`fit_log`.

    Attributes
    ----------
    values : estimated parameters (name -> value, paper units).
    std, ci95 : standard errors and 95 % intervals of ``values`` (name ->).
    correlation : name -> name -> correlation of the estimates.
    nuisance : estimated initial state and X0 profile (name -> value).
    nuisance_std : their standard errors (name -> value).
    rmse, holdout_rmse : root-mean-square error per output on the fitted and
        the held-out rows (log units).
    n_samples, n_fit : rows of the log, rows fitted.
    objective : Phi at the optimum (dimensionless).
    sigma_scale : sqrt(Phi / (N_obs - n_dof)); about 1 when the residuals
        are at the assumed noise levels.
    iterations : Ipopt iterations of the least squares.
    wall_time_s : wall time of the whole fit, s (with build and covariance).
    timings : build, init, simulate, solve, covariance wall times, s.
    solver_status : Ipopt's termination message.
    warnings : non-identifiability and other warnings, one line each.
    trajectory : DataFrame time_s, part ('fit' / 'holdout'), then
        ``<y>_meas`` and ``<y>_pred`` for each output.
    fixed : parameter values held fixed in the fit (estimable names).
    stiction : f_s estimate per flap (only with ``f_s``).
    log : :class:`LogInfo` summary.
    intervals : the interval method used and what it needed: ``method``,
        ``hac_bandwidth`` (samples), the Hessian and HAC ``std`` of theta
        side by side, the bootstrap's settings and replicates (if run).
    diagnostics : :func:`mdfpyomo.estimation.diagnostics.diagnose` of the
        fitted residuals.
    x0_segments : per X0 segment {start_s, end_s, value, std, ci95} (X0
        piecewise only).
    """

    values: dict
    std: dict
    ci95: dict
    correlation: dict
    nuisance: dict
    nuisance_std: dict
    rmse: dict
    holdout_rmse: dict
    n_samples: int
    n_fit: int
    objective: float
    sigma_scale: float
    iterations: int
    wall_time_s: float
    timings: dict
    solver_status: str
    warnings: tuple
    trajectory: pd.DataFrame = field(repr=False)
    fixed: dict = field(default_factory=dict)
    stiction: dict = field(default_factory=dict)
    log: dict = field(default_factory=dict)
    intervals: dict = field(default_factory=dict)
    diagnostics: dict = field(default_factory=dict)
    x0_segments: list = field(default_factory=list)


# ---------------------------------------------------------------------------
# closed-form starting values
# ---------------------------------------------------------------------------

def flow_factor(a_c, a_f):
    """F_in / K_f of (13): 1 - exp(-7.1 (a_c + a_f) / 100), for positions in % (-)."""
    return 1.0 - np.exp(-7.1 * (np.asarray(a_c) + np.asarray(a_f)) / 100.0)


def mixing_ratio(df: pd.DataFrame) -> np.ndarray:
    """F_hot / F_amb of each row from the mixing chamber's energy balance (4)-(6) (-).

    r(k) = (H(T_in) - H(T_amb)) / (H(T_hot) - H(T_in)), the disturbances of row
    k and T_in of row k + 1 (the output at t_k+1 of the inputs of row k): one
    value per row but the last; NaN or inf where T_in is not between T_amb and
    T_hot.  (14) says r = K_T sqrt(a_c / a_f).
    """
    W = df["W_amb"].to_numpy(dtype=float)[:-1]
    H_amb = properties.enthalpy(df["T_amb"].to_numpy(dtype=float)[:-1], W)
    H_hot = properties.enthalpy(df["T_hot"].to_numpy(dtype=float)[:-1], W)
    H_in = properties.enthalpy(df["T_in"].to_numpy(dtype=float)[1:], W)
    with np.errstate(divide="ignore", invalid="ignore"):
        return (H_in - H_amb) / (H_hot - H_in)


def initial_guess(df: pd.DataFrame, params: Parameters) -> dict[str, float]:
    """Closed-form estimates of K_f and K_T from the mixing-chamber laws.

    (13) gives K_f = F_in / (1 - exp(-7.1 (a_c + a_f)/100)); (4)-(5) give the
    hot/ambient ratio r = (H(T_in) - H(T_amb)) / (H(T_hot) - H(T_in))
    (:func:`mixing_ratio`) and (14) K_T = r / sqrt(a_c / a_f).  Each is the
    median over the rows, the output at t_k using the inputs of row k-1.
    Falls back to the values in ``params`` where the data give nothing finite.

    Returns
    -------
    dict with ``K_f`` (kg/s) and ``K_T`` (-).
    """
    ac = df["a_c_pos"].to_numpy()[:-1]
    af = df["a_f_pos"].to_numpy()[:-1]
    F_in = df["F_in"].to_numpy()[1:]
    r = mixing_ratio(df)
    with np.errstate(divide="ignore", invalid="ignore"):
        K_f = F_in / flow_factor(ac, af)
        K_T = r / np.sqrt(ac / af)
    out = {}
    for name, v, lo, hi in (("K_f", K_f, 1.0, 500.0), ("K_T", K_T, 0.01, 100.0)):
        v = v[np.isfinite(v) & (v > lo) & (v < hi)]
        out[name] = float(np.median(v)) if len(v) else params.get(name)
    return out


# ---------------------------------------------------------------------------
# f_s from commanded and actual positions
# ---------------------------------------------------------------------------

def estimate_stiction(df: pd.DataFrame, tol: float = 1e-6) -> dict:
    """Bracket the stiction band f_s of model (1) from commands and positions.

    With d_k = |a_cmd,k - a_pos,k-1|, model (1) moves the flap (a_pos,k =
    a_cmd,k) iff d_k > f_s.  Every sample that stayed put with d_k > 0 is a
    lower bound on f_s, every sample that moved an upper bound.

    Parameters
    ----------
    df : log with ``a_c_cmd``, ``a_c_pos``, ``a_f_cmd``, ``a_f_pos`` (%).
    tol : position change below this counts as "stayed", %.

    Returns
    -------
    dict flap -> {"value", "lower", "upper", "n_stuck", "n_moved"}, % opening;
    "value" is the middle of [lower, upper], None if no sample stuck (then
    stiction is not visible in the log; "lower" is 0).
    """
    out = {}
    for flap in ("a_c", "a_f"):
        cmd = df[f"{flap}_cmd"].to_numpy()[1:]
        pos_prev = df[f"{flap}_pos"].to_numpy()[:-1]
        pos = df[f"{flap}_pos"].to_numpy()[1:]
        d = np.abs(cmd - pos_prev)
        moved = np.abs(pos - pos_prev) > tol
        stuck = ~moved & (d > tol)
        lower = float(d[stuck].max()) if stuck.any() else 0.0
        upper = float(d[moved].min()) if moved.any() else math.inf
        value = 0.5 * (lower + upper) if stuck.any() and math.isfinite(upper) else None
        out[flap] = {"value": value, "lower": lower, "upper": upper,
                     "n_stuck": int(stuck.sum()), "n_moved": int(moved.sum())}
    return out


# ---------------------------------------------------------------------------
# the estimation problem
# ---------------------------------------------------------------------------

def _units(var):
    unit = u.get_units(var)
    return 1.0 if unit is None else unit


def build_fit_model(df: pd.DataFrame, params: Parameters, cfg: FitConfig, n_fit: int,
                    skip_rows: dict | None = None, sample_weights: bool = False):
    """The least-squares problem over a whole log (see the module docstring).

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


def _fix_dofs(m, fixed: bool):
    for v in m.theta_vars + m.nuisance_vars:
        if fixed:
            v.fix()
        else:
            v.unfix()


def _solve(m, options: dict, want_nlp: bool = False):
    """Solve with cyipopt; returns (results, nlp or None, iterations)."""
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


def _ok(results) -> bool:
    return results.solver.termination_condition in (TerminationCondition.optimal,
                                                    TerminationCondition.locallyOptimal)


def _simulated_model(df, params, cfg, n_fit, skip, options, sample_weights=False):
    """Build the fit model and simulate it at ``params`` (every dof fixed).

    Returns (model, timings) with the build, init and simulate wall times.
    """
    t0 = _time.perf_counter()
    m = build_fit_model(df, params, cfg, n_fit, skip, sample_weights)
    t_built = _time.perf_counter()
    ss = initialize_from_steady_state(m.dryer, params, cfg.dryer, fix_initial=True)
    m.X_hist0.set_value(ss["X"])
    t_init = _time.perf_counter()
    _fix_dofs(m, True)
    results, _, _ = _solve(m, options)
    if not _ok(results):
        raise FitError(f"simulating the model at the initial guess failed "
                       f"({results.solver.message}); check the log's inputs and --fix values")
    return m, {"build_s": t_built - t0, "init_s": t_init - t_built,
               "simulate_s": _time.perf_counter() - t_init}


def predict_log(df: pd.DataFrame, params: Parameters, cfg: FitConfig = FitConfig()) -> pd.DataFrame:
    """Simulate the dryer block over a log's inputs, from the steady state of its first row.

    The same model and input convention as the fit (positions drive it, X0
    at ``params.operating.X0``): use it to check fitted parameters on
    another log, or to make a model log of any length.

    Parameters
    ----------
    df : log (or inputs with the log's input columns and ``time_s``); output
        columns, if present, are copied as the measurements.
    params : parameter set.
    cfg : block options (``dryer``, ``solver_options``).

    Returns
    -------
    DataFrame as :attr:`FitResult.trajectory` (all rows "fit"); ``<y>_meas``
    is NaN where ``df`` has no such column.
    """
    df = df.copy()
    for o in OUTPUTS:
        if o not in df:
            df[o] = np.nan
    options = {**FIT_SOLVER_OPTIONS, **dict(cfg.solver_options)}
    cfg = FitConfig(params=(), dryer=cfg.dryer, solver_options=cfg.solver_options)
    no_residuals = {o: range(len(df)) for o in OUTPUTS}
    m, _ = _simulated_model(df, params, cfg, len(df), no_residuals, options)
    return trajectory(m, df)


def fit_log(df: pd.DataFrame, params: Parameters, cfg: FitConfig = FitConfig(),
            info: LogInfo | None = None, fixed: dict | None = None) -> FitResult:
    """Fit the model parameters to a plant log.

    Parameters
    ----------
    df : validated log (:func:`mdfpyomo.logs.read_log`); ``X0_true`` and
        other truth columns are never read.
    params : parameter set: the constants of the model, the nominal X0 and
        the initial guesses of the estimated parameters.
    cfg : what to estimate and how.
    info : what :func:`read_log` filled (filled outputs are not fitted).
    fixed : values to hold instead of ``params`` (``--fix``), name -> value.

    Returns
    -------
    FitResult

    Raises
    ------
    ParameterError
        For a bad configuration (a parameter both fixed and estimated).
    FitError
        If Ipopt fails on the simulation at the initial guess or on the fit.
    """
    from mdfpyomo.estimation import diagnostics
    from mdfpyomo.estimation.covariance import Z95, reduced_hessian_covariance, with_matrix
    from mdfpyomo.estimation.hac import fixed_b_critical, sandwich

    t_start = _time.perf_counter()
    fixed = dict(fixed or {})
    both = [p for p in cfg.params if p in fixed]
    if both:
        raise ParameterError(f"{both[0]!r} is both estimated (--params) and fixed (--fix)")
    params = with_overrides(params, fixed)
    # X0 is unmeasured: estimated (as the MHE does online) unless held
    if cfg.x0 == "constant" and "X0" not in fixed and "X0" not in cfg.params:
        cfg = dataclasses.replace(cfg, params=tuple(cfg.params) + ("X0",))
    if cfg.x0_piecewise and "X0" not in cfg.params:
        raise ParameterError("X0 segments need X0 estimated (not held by --fix X0 or --x0 nominal)")
    n = len(df)
    n_hold = int(round(cfg.holdout * n))
    n_fit = n - n_hold
    if n_fit < 12:
        raise ParameterError(f"--holdout {cfg.holdout:g} leaves only {n_fit} samples to fit")

    positions = None
    if info is not None and info.positions_missing:
        from mdfpyomo.estimation.positions import fill_positions, identify_positions

        try:
            positions = identify_positions(df, n_fit, info.filled_outputs)
        except ValueError as exc:
            raise FitError(f"the log has no {' or '.join(info.positions_missing)} and they "
                           f"cannot be identified: {exc}") from None
        df = fill_positions(df, positions, info.positions_missing)
    guess = initial_guess(df.iloc[:n_fit], params)
    start = {p: guess[p] for p in ("K_f", "K_T") if p in cfg.params and p not in fixed}
    params0 = with_overrides(params, start)
    skip = info.filled_outputs if info is not None else None
    options = {**FIT_SOLVER_OPTIONS, **dict(cfg.solver_options)}
    m, timings = _simulated_model(df, params0, cfg, n_fit, skip, options)
    t_sim = _time.perf_counter()
    # 2) the least squares
    _fix_dofs(m, False)
    results, nlp, iterations = _solve(m, options, want_nlp=True)
    status = results.solver.message
    status = status.decode() if isinstance(status, bytes) else str(status)
    if not _ok(results):
        raise FitError(f"the fit did not converge: Ipopt stopped with "
                       f"{results.solver.termination_condition} ({status})")
    t_solved = _time.perf_counter()

    phi = pyo.value(m.obj) * m.n_obs
    dof_vars = m.theta_vars + m.nuisance_vars
    dof_names = m.theta_names + m.nuisance_names
    cov = reduced_hessian_covariance(nlp, dof_vars, dof_names, obj_scale=m.n_obs,
                                     phi=phi, n_obs=m.n_obs, n_theta=len(m.theta_vars))
    dof_values = np.array([float(pyo.value(v)) for v in dof_vars])
    intervals = {"method": cfg.intervals, "std_hessian": dict(cov.std)}
    step_test = None
    if cfg.intervals != "hessian":
        # the Hessian intervals stay as fast as they were: no scores for them
        D, r, sample = output_jacobian(m, nlp, dict(cfg.sigma))
        J = D @ cov.basis
        scores = per_sample(J * r[:, None], sample, m.n_fit)
        C_hac, bandwidth = sandwich(0.5 * cov.hessian_r, scores, n_dof=len(dof_vars))
        if m.x0_estimated:
            k_grid = diagnostics.break_grid(m.n_fit)
            Jb = D @ x0_step_directions(m, nlp, cov.perturb, k_grid * SAMPLE_TIME)
            step_test = diagnostics.break_test(J, Jb, r, sample, m.n_fit, 0.5 * cov.hessian_r,
                                               bandwidth, k_grid * SAMPLE_TIME)
        z_hac = fixed_b_critical(bandwidth / m.n_fit)
        cov_hac = with_matrix(cov, C_hac, dof_values, dof_names, "hac", z=z_hac)
        intervals.update({"hac_bandwidth": bandwidth, "hac_bandwidth_s": bandwidth * SAMPLE_TIME,
                          "hac_critical_value": z_hac, "std_hac": dict(cov_hac.std)})
        if cfg.intervals == "hac":
            cov = cov_hac
    t_cov = _time.perf_counter()
    if cfg.intervals == "bootstrap":
        from mdfpyomo.estimation.bootstrap import run_bootstrap

        bcfg = cfg.bootstrap
        block = bcfg.block_s if bcfg.block_s is not None else (bandwidth + 1) * SAMPLE_TIME
        boot = run_bootstrap(df, params0, cfg, n_fit, skip, dict(zip(dof_names, dof_values)),
                             block_s=block)
        intervals["bootstrap"] = boot.summary()
        intervals["std_bootstrap"] = {}
        if boot.n_ok >= 2:
            cov = with_matrix(cov, boot.covariance(dof_names), dof_values, dof_names, "bootstrap")
            intervals["std_bootstrap"] = dict(cov.std)
        else:
            raise FitError(f"the bootstrap needs at least 2 converged refits, "
                           f"{boot.n_ok} of {bcfg.n_boot} converged")
    t_boot = _time.perf_counter()

    values = {name: float(pyo.value(v)) for name, v in zip(m.theta_names, m.theta_vars)}
    nuisance = {name: float(pyo.value(v)) for name, v in zip(m.nuisance_names, m.nuisance_vars)}
    z = intervals.get("hac_critical_value", Z95) if cov.method == "hac" else Z95
    x0_segments = []
    if m.x0_estimated and cfg.x0_piecewise:
        nuisance["X0_segments_s"] = [list(s) for s in m.x0_segments]
        for k, (a, b_) in enumerate(m.x0_segments):
            v, sd = nuisance[f"X0[{k}]"], cov.nuisance_std[f"X0[{k}]"]
            x0_segments.append({"start_s": a, "end_s": b_, "value": v, "std": sd,
                                "ci95": [v - z * sd, v + z * sd]})

    traj = trajectory(m, df)
    rmse, hold = {}, {}
    for o in OUTPUTS:
        err = traj[f"{o}_meas"] - traj[f"{o}_pred"]
        keep = np.ones(n, dtype=bool)
        if skip and o in skip:
            keep[list(skip[o])] = False
        fit_rows = keep & (traj["part"] == "fit").to_numpy()
        hold_rows = keep & (traj["part"] == "holdout").to_numpy()
        rmse[o] = float(np.sqrt(np.mean(err[fit_rows] ** 2)))
        if hold_rows.any():
            hold[o] = float(np.sqrt(np.mean(err[hold_rows] ** 2)))

    res = {}
    for o in OUTPUTS:
        keep = (traj["part"] == "fit").to_numpy().copy()
        if skip and o in skip:
            keep[list(skip[o])] = False
        res[o] = (traj[f"{o}_meas"] - traj[f"{o}_pred"]).to_numpy()[keep]
    diag = diagnostics.diagnose(res, dict(cfg.sigma))
    diag["x0_step"] = step_test

    stiction = {}
    warnings = list(cov.warnings)
    warnings += diagnostics.warnings(diag, cfg.intervals, bool(m.x0_estimated and cfg.x0_piecewise))
    for name, var in zip(m.theta_names, m.theta_vars):
        lb, ub = var.bounds
        for bound, side in ((lb, "lower"), (ub, "upper")):
            if bound is not None and abs(var.value - bound) <= 1e-6 * max(1.0, abs(bound)):
                warnings.append(f"{name} ended at its {side} bound {bound:g}: the log does not "
                                "determine it (fix it with --fix)")
    if positions is not None:
        stiction = {"identified": positions.as_dict()}
        missing = " and ".join(info.positions_missing)
        if positions.sticky:
            lo, hi = positions.interval
            values["f_s"] = positions.f_s
            cov.std["f_s"] = None
            cov.ci95["f_s"] = [lo, hi]
            warnings.append(f"the log has no {missing}: they were identified from the commands "
                            f"by model (1) with f_s = {positions.f_s:.3g} % (score "
                            f"{positions.score:.3g}; 95 % profile interval widened to the "
                            f"slip pattern's bracket: {lo:.3g} .. {hi:.3g} %)")
            b_lo, b_hi = positions.bracket
            if b_hi > 2 * max(b_lo, 1e-9):
                warnings.append(f"the flaps' moves bracket f_s only to {b_lo:.3g} .. "
                                f"{b_hi:.3g} %: no command change fell between "
                                "(small command moves would pin it down)")
        else:
            # a log that shows no stiction leaves the parameter file's f_s alone
            warnings.append(f"the log has no {missing}: no stiction found (score "
                            f"{positions.score:.3g}, not above {positions.threshold:g}), the "
                            "positions were taken as the commands")
    elif "f_s" in cfg.params:
        stiction = estimate_stiction(df.iloc[:n_fit])
        seen = [s for s in stiction.values() if s["value"] is not None]
        if seen:
            # one f_s for both flaps (the paper's 0.5 %): the intersection of
            # the per-flap brackets; if they do not overlap the flaps differ
            lo = max(s["lower"] for s in seen)
            hi = min(s["upper"] for s in seen)
            if lo <= hi:
                values["f_s"] = 0.5 * (lo + hi)
            else:
                values["f_s"] = float(np.mean([s["value"] for s in seen]))
                lo, hi = min(s["lower"] for s in seen), max(s["upper"] for s in seen)
                warnings.append("the two flaps have different stiction bands: see 'stiction'")
            cov.std["f_s"] = None
            cov.ci95["f_s"] = [lo, hi]
        else:
            warnings.append("f_s is not identifiable from this log: no flap ever stuck "
                            "(every command change exceeded the stiction band)")
    wall = _time.perf_counter() - t_start
    return FitResult(
        values=values, std=cov.std, ci95=cov.ci95, correlation=cov.correlation,
        nuisance=nuisance, nuisance_std=cov.nuisance_std, rmse=rmse, holdout_rmse=hold, n_samples=n, n_fit=n_fit,
        objective=float(phi), sigma_scale=cov.sigma_scale, iterations=int(iterations),
        wall_time_s=wall,
        timings={**timings, "solve_s": t_solved - t_sim, "covariance_s": t_cov - t_solved,
                 **({"bootstrap_s": t_boot - t_cov} if cfg.intervals == "bootstrap" else {})},
        solver_status=status, warnings=tuple(warnings), trajectory=traj,
        fixed={k: params.get(k) for k in ESTIMABLE
               if k != "f_s" and k not in cfg.params},
        stiction=stiction, log=info.as_dict() if info is not None else {},
        intervals=intervals, diagnostics=diag, x0_segments=x0_segments)


def output_jacobian(m, nlp, sigma: dict):
    """Sensitivities of the weighted residuals to the primals, and the residuals.

    Parameters
    ----------
    m : the solved fit model; nlp : its PyomoNLP; sigma : noise level per output.

    Returns
    -------
    (D, r, rows): D sparse (N_obs, n_primals) with d r_i / d x_j, r the
    weighted residuals, rows the sample index k of each residual.
    """
    # the outputs are Vars (X_f, T_out) or Expressions of Vars (F_in, T_in):
    # d y / d x by reverse AD of each output
    from pyomo.common.collections import ComponentMap
    from pyomo.core.expr.calculus.diff_with_pyomo import reverse_ad

    col = ComponentMap((v, j) for j, v in enumerate(nlp.get_pyomo_variables()))
    rows, cols, vals = [], [], []
    for i, ((o, _), y) in enumerate(zip(m.residual_index, m.output_vars)):
        partials = ((y, 1.0),) if y.is_variable_type() else reverse_ad(y.expr).items()
        for v, dv in partials:
            j = col.get(v) if getattr(v, "is_variable_type", lambda: False)() else None
            if j is not None and dv != 0:
                rows.append(i)
                cols.append(j)
                # r = (y_meas - y) / sigma
                vals.append(-float(dv) / sigma[o])
    D = sp.csr_matrix((vals, (rows, cols)), shape=(len(m.output_vars), nlp.n_primals()))
    r = np.array([pyo.value(m.residual[i]) for i in m.residual_index])
    sample = np.array([k for _, k in m.residual_index])
    return D, r, sample


def per_sample(values: np.ndarray, sample: np.ndarray, n: int) -> np.ndarray:
    """Sum the rows of ``values`` (N_obs, p) by sample: (n, p)."""
    g = np.zeros((n, values.shape[1]))
    np.add.at(g, sample, values)
    return g


def x0_step_directions(m, nlp, perturb, times: np.ndarray) -> np.ndarray:
    """The primals' response to a unit X0 step at each of ``times`` (s), the dofs held.

    The step raises X0[t] for t >= T over the X0 profile of the fit
    (constant or piecewise), by perturbing the constraints X0[t] = X0_seg.

    Returns
    -------
    (n_primals, len(times)) array.
    """
    tpts = list(m.time)
    cons = [m.X0_seg_eqn[t] for t in tpts]
    ci = np.asarray(nlp.get_constraint_indices(cons))
    xi = np.asarray(nlp.get_primal_indices([m.dryer.X0[t] for t in tpts]))
    J = nlp.evaluate_jacobian().tocsr()
    coef = np.asarray(J[ci, xi]).ravel()
    tk = np.array([sample_index(m.time, t) * SAMPLE_TIME for t in tpts])
    dc = np.zeros((nlp.n_constraints(), len(times)))
    for j, T in enumerate(times):
        sel = tk >= T - 1e-9
        # c + p delta = 0 moves X0[t] by delta when p = -dc/dX0[t]
        dc[ci[sel], j] = -coef[sel]
    return perturb(dc)


def trajectory(m, df: pd.DataFrame) -> pd.DataFrame:
    """Measured and model outputs at the sample points of a solved fit model."""
    b = m.dryer
    out = pd.DataFrame({"time_s": df["time_s"].to_numpy(),
                        "part": np.where(np.arange(len(df)) < m.n_fit, "fit", "holdout")})
    for o in OUTPUTS:
        out[f"{o}_meas"] = df[o].to_numpy()
        out[f"{o}_pred"] = [pyo.value(getattr(b, o)[t]) for t in m.points]
    return out
