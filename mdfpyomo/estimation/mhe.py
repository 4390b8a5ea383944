"""Moving-horizon estimator: states, X0, a moisture bias, gamma1, K_f, K_T and tau from the last N samples.

Over the window [t_k - 5 N, t_k] (N + 1 sample points j = 0..N), with the
logged flap positions and measured disturbances as fixed inputs::

    min  sum_{j=0}^{N} sum_{y in X_f, T_in, F_in, T_out} w_yj ((y_j^meas - y(t_j)) / sigma_y)^2
       + ((T_t(t_0) - T_t^prior) / sigma_T_t)^2 + ((X_f(t_0) - X_f^prior) / sigma_X_f)^2
       + sum_{theta in gamma1, K_f, K_T, tau} ((theta - theta^prior) / sigma_theta)^2
       + sum_{theta} ((theta - theta_c) / (kappa std_fit))^2
       + ((X0_0 - X0^prior) / sigma_X0)^2 + sum_{j=1}^{N-1} ((X0_j - X0_{j-1}) / sigma_dX0)^2
       [+ ((b_0 - b^prior) / sigma_bias0)^2 + sum_{j=1}^{N-1} ((b_j - b_{j-1}) / sigma_dbias)^2]
    s.t. the dryer block (4)-(16) over the window           (mdfpyomo.model)
         theta_lo <= theta <= theta_hi

The last sum and the bounds are the fit's prior (``MHEConfig.fit_report``,
:mod:`mdfpyomo.estimation.priors`): theta_c the controller's value (the
fit's estimate for the shipped parameters), std_fit the fit's (HAC)
standard error, kappa = ``prior_scale``; the bounds theta_c +- z_b kappa
std_fit within [theta_c / r_b, r_b theta_c].  Without it a parameter that
the window cannot tell apart from X_bias walks away (tau to its bound of
1 s on the noise test); with it the walk reverts to the fit.

The bracketed terms are the disturbance model (``MHEConfig.disturbance =
"bias"``): b_j is the dryer block's ``X_bias``, a moisture bias entering
the cyclone, piecewise constant per sample, a random walk.  It is the
integrating disturbance of offset-free MPC (Muske & Badgwell 2002,
Pannocchia & Rawlings 2003): T_out does not see it, so it can carry the
X_f error that X0 cannot (X0 moves T_out through the energy balance and
is pinned by it), and it reacts within the cyclone lag, while gamma1 is
constant over the window.  ``"paper"`` estimates the paper's set (X0,
gamma1, K_f, K_T) alone, X_bias held at 0.

The default also estimates the cyclone lag tau (a random walk of 0.45 s per
execution): the loop is robust only if the controller's lag follows the
plant's (docs/closed-loop.md, "Robustness"); a fit gives tau with an
interval and across logs it spreads by a third.  ``MHEConfig.named("paper")``
is the paper's estimator, for comparison (``loop --estimator paper``).

- X0 (and X_bias) are piecewise constant per sample with a rate penalty (a
  random walk); gamma1, K_f, K_T and tau are constant over the window and
  tied to their previous estimate (a random walk between executions).
- The arrival cost is updated every execution: its priors are the previous
  execution's estimates at the new window start (states and X0) and its
  last parameter estimates.  The weights are fixed (``MHEConfig``).
- The delay history X(t - 25 s) for the first 25 s of the window is taken
  from the previous estimates of X, kept by absolute time.
- w_yj is 1, or 0 for a measurement that :mod:`mdfpyomo.estimation.screening`
  flags (missing, NaN, out of range, a spike, a frozen sensor): a bad
  sample is left out of the fit and the window carries on with the rest.

Why N = 24 (120 s): the window must hold the 25 s delay plus the cyclone
lag (tau = 40 s) so that a move of X shows in X_f inside it, and a few
samples more to average noise; the tube wall (time constant ~700 s) is far
slower than any window that stays cheap, so its state is carried by the
arrival cost, not by the window.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pyomo.environ as pyo
from pyomo.environ import units as u

from mdfpyomo.kept_nlp import KeptNLP, SolveStats, time_indexed_vars, time_shift_map
from mdfpyomo.estimation.priors import DEFAULT_FIT_REPORT, parameter_priors
from mdfpyomo.estimation.screening import ScreenConfig, SensorScreen
from mdfpyomo.logs import MEASUREMENT_NOISE_STD
from mdfpyomo.model.discretization import (discretize, make_horizon, piecewise_constant_eqns,
                                           sample_index, sample_points)
from mdfpyomo.model.dryer import DryerConfig, build_dryer
from mdfpyomo.model.history import TimedValues
from mdfpyomo.model.initialization import apply_values
from mdfpyomo.model.steady_state import solve_steady_state, steady_values
from mdfpyomo.parameters import Parameters

OUTPUTS = ("X_f", "T_in", "F_in", "T_out")
INPUT_NAMES = ("a_c", "a_f", "q_f", "T_amb", "W_amb", "T_hot")
THETA = ("gamma1", "K_f", "K_T")
#: Disturbance models of the MHE (``MHEConfig.disturbance``).
DISTURBANCE_MODELS = ("paper", "bias")
#: Named estimators (``MHEConfig.named``, ``loop --estimator``): the default
#: (the moisture bias and the cyclone lag estimated too, docs/closed-loop.md
#: "Robustness") and the paper's set (X0, gamma1, K_f, K_T), for comparison.
ESTIMATORS = {
    "offset-free": {},
    "paper": {"disturbance": "paper", "sigma_T_t": 0.5, "fit_report": None,
              "sigma_theta": (("gamma1", 0.001), ("K_f", 0.2), ("K_T", 0.003))},
}


@dataclass(frozen=True)
class MHEConfig:
    """Window and weights of the MHE.

    Attributes
    ----------
    N : window length, samples of 5 s.
    sigma_y : measurement standard deviations (log units); by default the
        sensor noise of ``mdfpyomo.logs.MEASUREMENT_NOISE_STD``.
    sigma_T_t, sigma_X_f : arrival-cost deviations of the states, K and %.
    sigma_theta : per-execution random-walk deviations of gamma1, K_f (kg/s), K_T.
    sigma_X0 : arrival-cost deviation of X0 at the window start, %.
    sigma_dX0 : per-sample random-walk deviation of X0 inside the window, %.
    max_cpu_time : Ipopt's limit per execution, s.
    disturbance : ``"paper"`` (X0, gamma1, K_f, K_T) or ``"bias"`` (and the
        moisture bias X_bias entering the cyclone, a random walk).
    sigma_bias0 : arrival-cost deviation of X_bias at the window start, %.
    sigma_dbias : per-sample random-walk deviation of X_bias, %.
    bias_filter_s : time constant of a first-order filter on the X_bias
        estimate handed to the NMPC, s (0: none); unit gain, so the loop
        stays offset-free.
    fit_report : FIT.json of the fit behind the controller's parameters
        (``mdfpyomo fit --out``); its standard errors weight each estimated
        parameter's prior and set its bounds (:mod:`mdfpyomo.estimation.priors`).
        None: no prior, the model's wide bounds (the paper's estimator).
    prior_scale : kappa, the prior's deviation in the fit's standard errors.
    bound_std : z_b, the bounds' distance from the centre in prior deviations.
    bound_ratio : r_b, the bounds stay within [theta_c / r_b, r_b theta_c].
    walk_without_prior : random-walk deviations that replace ``sigma_theta``'s
        for a parameter without the fit's prior (no report, a report that
        does not describe the parameters, or not in it): tau 1.0 s, the walk
        tuned before the priors; with its prior tau walks 0.45 s.

    The parameters estimated are those named in ``sigma_theta``: by default
    gamma1, K_f and K_T (the paper's); ``("tau", s)`` adds the cyclone lag
    with a random-walk deviation of s seconds per execution.
    """

    N: int = 24
    sigma_y: tuple = tuple(MEASUREMENT_NOISE_STD.items())
    sigma_T_t: float = 0.4
    sigma_X_f: float = 0.2
    sigma_theta: tuple = (("gamma1", 0.001), ("K_f", 0.2), ("K_T", 0.003), ("tau", 0.45))
    sigma_X0: float = 0.1
    sigma_dX0: float = 0.2
    max_cpu_time: float = 4.0
    X0_per_sample: bool = True
    screen: ScreenConfig = ScreenConfig()
    disturbance: str = "bias"
    sigma_bias0: float = 0.05
    sigma_dbias: float = 0.05
    bias_filter_s: float = 0.0
    fit_report: str | None = str(DEFAULT_FIT_REPORT)
    prior_scale: float = 2.0
    bound_std: float = 10.0
    bound_ratio: float = 2.0
    walk_without_prior: tuple = (("tau", 1.0),)

    def __post_init__(self):
        if self.disturbance not in DISTURBANCE_MODELS:
            raise ValueError(f"unknown MHE disturbance model {self.disturbance!r}; use "
                             f"{' or '.join(DISTURBANCE_MODELS)}")

    @classmethod
    def named(cls, name: str) -> "MHEConfig":
        """A named estimator (:data:`ESTIMATORS`): ``offset-free`` or ``paper``."""
        if name not in ESTIMATORS:
            raise ValueError(f"unknown estimator {name!r}; use {' or '.join(ESTIMATORS)}")
        return cls(**ESTIMATORS[name])

    @property
    def bias(self) -> bool:
        """Whether X_bias is estimated."""
        return self.disturbance == "bias"


@dataclass(frozen=True)
class MHEResult:
    """One MHE execution: estimates at the window end."""

    state: dict        # T_t (degC), X_f (%)
    estimates: dict    # X0 (%), gamma1, K_f (kg/s), K_T
    stats: SolveStats
    success: bool
    flags: dict = field(default_factory=dict)  # signal -> why it was left out


class MHE:
    """The moving-horizon estimator on one kept NLP.

    Parameters
    ----------
    params : parameter set (the fit's, usually); its values start the estimates.
    cfg : window and weights.
    dryer_cfg : dryer block options.
    """

    def __init__(self, params: Parameters, cfg: MHEConfig = MHEConfig(),
                 dryer_cfg: DryerConfig = DryerConfig()):
        self.params = params
        self.cfg = cfg
        #: the parameters estimated: those with a random-walk deviation
        self.theta = tuple(n for n, _ in cfg.sigma_theta)
        #: name -> (centre, deviation) of each estimated parameter's prior
        #: (those the fit report gives a standard error), and their bounds
        self.priors, self.bounds = self._parameter_priors()
        #: the random-walk deviation of each estimated parameter
        self.walk = {n: (dict(cfg.walk_without_prior).get(n, s) if n not in self.priors else s)
                     for n, s in cfg.sigma_theta}
        self._bias_out = 0.0
        self.dryer_cfg = dryer_cfg
        self.m = self._build()
        d, m = self.m.dryer, self.m
        params_vars = [m.y_meas[o, j] for o in OUTPUTS for j in m.samples]
        params_vars += [m.y_weight[o, j] for o in OUTPUTS for j in m.samples]
        params_vars += [m.prior[n] for n in m.prior_names]
        params_vars += [d.X_hist[t] for t in self._hist_times]
        for name in INPUT_NAMES:
            params_vars += [getattr(d, name)[t] for t in m.time]
        self.kept = KeptNLP(m, params_vars, options={
            "tol": 1e-6, "acceptable_tol": 1e-4, "max_iter": 200, "print_level": 0, "sb": "yes",
            "mu_strategy": "adaptive", "max_cpu_time": cfg.max_cpu_time,
            # gradient-based scaling of the tightly weighted residuals made Ipopt
            # diverge on shifted starts; the model equations are scaled by hand
            "nlp_scaling_method": "none"})
        self._shift = time_shift_map(self.kept, m.time, time_indexed_vars(d, m.time))
        self._idx_meas = {o: self.kept.primal_indices([m.y_meas[o, j] for j in m.samples])
                          for o in OUTPUTS}
        self._idx_weight = {o: self.kept.primal_indices([m.y_weight[o, j] for j in m.samples])
                            for o in OUTPUTS}
        self.screen = SensorScreen(cfg.screen)
        self._weights = None    # (N+1, 4) weights w_yj of the window
        self._estimate = None   # estimated outputs at the window end
        self._idx_inputs = {n: self.kept.primal_indices([getattr(d, n)[t] for t in m.time])
                            for n in INPUT_NAMES}
        self._idx_prior = {n: self.kept.primal_indices([m.prior[n]])[0] for n in m.prior_names}
        self._idx_hist = self.kept.primal_indices([d.X_hist[t] for t in self._hist_times])
        self._sample_of = np.array([sample_index(m.time, t) for t in m.time])
        self._meas = None       # (N+1, 4) measurement window
        self._inputs = None     # (N+1, 6) input window (row j holds over sample j)
        self._X = TimedValues(0.0)  # estimated X (%) by absolute time, for the delay
        self.time = 0.0         # absolute time of the window end
        self._started = False

    def _parameter_priors(self) -> tuple[dict, dict]:
        """Centre and deviation of each estimated parameter's prior, and its bounds."""
        cfg = self.cfg
        # the controller's values are the centres: an override moves the prior too
        return parameter_priors(self.params, self.theta, cfg.fit_report, cfg.prior_scale,
                                cfg.bound_std, cfg.bound_ratio)

    def _build(self):
        cfg = self.cfg
        m = pyo.ConcreteModel(name="mhe")
        make_horizon(m, cfg.N)
        m.dryer = pyo.Block()
        d = build_dryer(m.dryer, m.time, self.params.dryer, self.dryer_cfg)
        discretize(m, m.time)
        t0 = m.time.first()
        self._pts = sample_points(m.time)
        self._hist_times = [t for t in m.time if t < t0 + d.t_d - 1e-6]
        m.samples = pyo.RangeSet(0, cfg.N)
        units = {"X_f": u.percent, "T_in": u.delta_degC, "F_in": u.kg / u.s, "T_out": u.delta_degC}
        m.y_meas = pyo.Var(OUTPUTS, m.samples, initialize=0.0, doc="measurements in the window")
        m.y_weight = pyo.Var(OUTPUTS, m.samples, initialize=1.0,
                             doc="1, or 0 for a measurement left out (screening)")
        m.prior_names = pyo.Set(initialize=("T_t", "X_f", "X0") + self.theta
                                + (("X_bias",) if cfg.bias else ()), ordered=True)
        m.prior = pyo.Var(m.prior_names, initialize=0.0, doc="arrival-cost priors")
        # free: initial states, X0 per sample, the parameters
        d.T_t[t0].unfix()
        d.X_f[t0].unfix()
        for t in m.time:
            d.X0[t].unfix()
        for n in self.theta:
            getattr(d, n).unfix()
            b = self.bounds.get(n)
            if b is not None:
                # inside the model's own bounds (e.g. tau >= 1 s)
                v = getattr(d, n)
                v.setlb(max(b.lower, v.lb if v.lb is not None else -np.inf))
                v.setub(min(b.upper, v.ub if v.ub is not None else np.inf))
        if cfg.bias:
            for t in m.time:
                d.X_bias[t].unfix()
            piecewise_constant_eqns(m, d.X_bias, m.time, "X_bias_piecewise_eqn")
        if cfg.X0_per_sample:
            piecewise_constant_eqns(m, d.X0, m.time, "X0_piecewise_eqn")
        else:
            m.X0_const_eqn = pyo.Constraint([t for t in m.time if t > t0],
                                            rule=lambda m, t: m.dryer.X0[t] == m.dryer.X0[t0])
        sig = dict(cfg.sigma_y)
        sth = self.walk

        def unitless(o, j):
            return (m.y_meas[o, j] - getattr(d, o)[self._pts[j]] / units[o]) / sig[o]
        m.cost_meas = pyo.Expression(expr=sum(m.y_weight[o, j] * unitless(o, j) ** 2
                                              for o in OUTPUTS for j in m.samples))
        ends = [self._pts[j] for j in range(1, cfg.N + 1)]  # X0 of sample j-1 holds up to t_j
        m.cost_arrival = pyo.Expression(expr=(
            ((d.T_t[t0] / u.delta_degC - m.prior["T_t"]) / cfg.sigma_T_t) ** 2
            + ((d.X_f[t0] / u.percent - m.prior["X_f"]) / cfg.sigma_X_f) ** 2
            + ((d.X0[ends[0]] / u.percent - m.prior["X0"]) / cfg.sigma_X0) ** 2
            + sum(((getattr(d, n) / u.get_units(getattr(d, n)) - m.prior[n]) / sth[n]) ** 2
                  for n in self.theta)))
        # the fit's prior: a constant centre, so the walk reverts to the fit
        m.cost_prior = pyo.Expression(expr=sum(
            ((getattr(d, n) / u.get_units(getattr(d, n)) - c) / s) ** 2
            for n, (c, s) in self.priors.items()))
        m.cost_dX0 = pyo.Expression(expr=sum(
            ((d.X0[ends[j]] - d.X0[ends[j - 1]]) / u.percent / cfg.sigma_dX0) ** 2
            for j in range(1, len(ends))) if cfg.X0_per_sample else 0.0)
        m.cost_bias = pyo.Expression(expr=(
            ((d.X_bias[ends[0]] / u.percent - m.prior["X_bias"]) / cfg.sigma_bias0) ** 2
            + sum(((d.X_bias[ends[j]] - d.X_bias[ends[j - 1]]) / u.percent / cfg.sigma_dbias) ** 2
                  for j in range(1, len(ends)))) if cfg.bias else 0.0)
        m.obj = pyo.Objective(expr=m.cost_meas + m.cost_arrival + m.cost_prior + m.cost_dX0
                              + m.cost_bias)
        return m

    # ------------------------------------------------------------------
    def start(self, measurement: dict, inputs: dict) -> None:
        """Fill the window assuming the plant sat at these inputs before the first sample.

        The first :meth:`update` then takes the measurement at time 0.
        """
        p = self.params
        est = {"X0": p.operating.X0, "gamma1": p.dryer.gamma1, "K_f": p.dryer.K_f,
               "K_T": p.dryer.K_T, "tau": p.dryer.tau}
        ss = steady_values(solve_steady_state(p, self.dryer_cfg, inputs={**inputs, "X0": est["X0"]}).ss)
        apply_values(self.m.dryer, ss)
        d = self.m.dryer
        for name in INPUT_NAMES:
            getattr(d, name).set_values({t: inputs[name] for t in self.m.time})
        for t in self.m.time:
            d.X0[t].set_value(est["X0"])
        self._meas = np.tile([measurement[o] for o in OUTPUTS], (self.cfg.N + 1, 1))
        self._weights = np.ones((self.cfg.N + 1, len(OUTPUTS)))
        self._inputs = np.tile([inputs[n] for n in INPUT_NAMES], (self.cfg.N + 1, 1))
        self._X = TimedValues(ss["X"])
        self.time = -5.0
        self._priors = {"T_t": ss["T_t"], "X_f": measurement["X_f"], "X0": est["X0"],
                        **{n: est[n] for n in self.theta},
                        **({"X_bias": 0.0} if self.cfg.bias else {})}
        self._bias_out = 0.0
        self._started = True

    def update(self, measurement: dict, inputs_last: dict) -> MHEResult:
        """One execution with the newest measurement.

        Parameters
        ----------
        measurement : X_f (%), T_in, T_out (degC), F_in (kg/s) measured now;
            a value may be NaN or None (missing): the screen leaves it out.
        inputs_last : the flap positions (a_c, a_f, %) and disturbances (q_f
            t/h, T_amb, W_amb, T_hot) that held over the sample that just ended.

        Returns
        -------
        MHEResult with the state and parameter estimates at the current time
        and the measurements the screen left out (``flags``).
        On failure the previous estimates are returned with ``success`` False.
        """
        if not self._started:
            raise RuntimeError("call start() first")
        N = self.cfg.N
        measurement, weights, flags = self.screen(measurement, inputs_last, self._estimate)
        self._weights = np.vstack([self._weights[1:], [weights[o] for o in OUTPUTS]])
        # slide the window: row N-1 of the inputs is the sample that just ended
        self._meas = np.vstack([self._meas[1:], [measurement[o] for o in OUTPUTS]])
        self._inputs = np.vstack([self._inputs[1:], self._inputs[-1:]])
        self._inputs[N - 1] = [inputs_last[n] for n in INPUT_NAMES]
        self._inputs[N] = self._inputs[N - 1]
        self.time += 5.0
        t_start = self.time - 5.0 * N
        x = self.kept.read_primals()[self._shift]
        for j, o in enumerate(OUTPUTS):
            x[self._idx_meas[o]] = self._meas[:, j]
            x[self._idx_weight[o]] = self._weights[:, j]
        for j, n in enumerate(INPUT_NAMES):
            x[self._idx_inputs[n]] = self._inputs[self._sample_of, j]
        d = self.m.dryer
        x[self._idx_hist] = [self._X.get(t_start + t - d.t_d) for t in self._hist_times]
        for n, v in self._priors.items():
            x[self._idx_prior[n]] = v
        stats = self.kept.solve(x)
        m = self.m
        t1 = m.time.at(3)  # the end of the window's first sample
        t_end = m.time.last()
        if stats.success:
            self._estimate = {o: pyo.value(getattr(d, o)[t_end]) for o in OUTPUTS}
            for t in m.time:
                self._X.set(t_start + t, d.X[t].value)
            # drop what no later window can need
            self._X.forget_before(t_start - 60.0)
            # arrival cost of the next execution: estimates at the next window start
            self._priors = {"T_t": d.T_t[t1].value, "X_f": d.X_f[t1].value,
                            "X0": d.X0[m.time.at(5)].value,
                            **{n: getattr(d, n).value for n in self.theta},
                            **({"X_bias": d.X_bias[m.time.at(5)].value} if self.cfg.bias
                               else {})}
        else:
            self.kept.forget_duals()
        return MHEResult(state={"T_t": d.T_t[t_end].value, "X_f": d.X_f[t_end].value},
                         estimates={"X0": d.X0[t_end].value,
                                    **{n: getattr(d, n).value for n in THETA + ("tau",)},
                                    "X_bias": self._filtered_bias(d.X_bias[t_end].value,
                                                                  stats.success)},
                         stats=stats, success=stats.success, flags=flags)

    def _filtered_bias(self, raw: float, fresh: bool) -> float:
        """X_bias handed to the NMPC: first-order filtered over ``bias_filter_s`` (0: raw)."""
        tc = self.cfg.bias_filter_s
        if fresh:
            a = float(np.exp(-5.0 / tc)) if tc > 0 else 0.0
            self._bias_out = a * self._bias_out + (1.0 - a) * float(raw)
        return self._bias_out

    def X_history(self, offsets: np.ndarray) -> np.ndarray:
        """Estimated X (%) at the given seconds before now (for the NMPC's delay)."""
        return np.array([self._X.get(self.time - o) for o in offsets])
