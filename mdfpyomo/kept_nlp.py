"""One PyNumero NLP kept for the life of a controller, re-solved with new numbers.

Mutable Params are written into the NL file as constants, so changing one
forces a new NL file and a new NLP (docs/design.md section 4).  Here the numbers
that change between solves (initial state, disturbances, set points,
previous inputs, estimated parameters) are *Vars* that the NLP sees as
variables whose lower and upper bounds are equal; Ipopt's default
``fixed_variable_treatment=make_parameter`` takes them out of the problem.
Each solve only writes those bounds, the primal start and the multipliers
of the previous solve (dual warm start), and runs Ipopt on a fresh
``cyipopt.Problem`` (cheap: it only carries the bounds; the callbacks and
the Jacobian and Hessian structures are kept, no NL file or AMPL evaluator
is rebuilt).

Two evaluators, one cyipopt problem.  By default (``evaluator="auto"``) the
NLP's functions and derivatives are CasADi's, translated once from the Pyomo
expressions (:mod:`mdfpyomo.casadi_nlp`): Ipopt then sees only the free
variables, and the held numbers are CasADi parameters, not derivative
columns.  Where casadi is not installed or an expression has no CasADi
counterpart, PyNumero's AMPL library evaluates the PyomoNLP, held numbers
included as fixed primals; :attr:`KeptNLP.evaluator` says which runs and
:attr:`KeptNLP.evaluator_note` why.  The environment variable
``MDFPYOMO_NLP_EVALUATOR`` (``auto``, ``casadi``, ``pynumero``) sets the
default, for measurements.

Timing of every solve is recorded in :class:`SolveStats`: the wall time of
the whole call, the time inside Ipopt (including the function evaluations
it asks for), the iterations, and so the Pyomo-side overhead (reading the
start point from Pyomo and loading the solution back).
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass

import numpy as np
import pyomo.environ as pyo
import cyipopt
from cyipopt import CyIpoptEvaluationError
from pyomo.contrib.pynumero.exceptions import PyNumeroEvaluationError
from pyomo.contrib.pynumero.interfaces.pyomo_nlp import PyomoNLP

from mdfpyomo.solver import ipopt as _check_solver
from mdfpyomo.solver import with_ordering

#: The evaluators :class:`KeptNLP` takes: ``auto`` is CasADi where it can, else PyNumero.
EVALUATORS = ("auto", "casadi", "pynumero")

#: Ipopt status messages counted as success.
_SUCCESS = (0, 1)  # Solve_Succeeded, Solved_To_Acceptable_Level


@dataclass(frozen=True)
class SolveStats:
    """What one solve cost and how it ended."""

    success: bool
    status: int
    message: str
    iterations: int
    wall_s: float
    ipopt_s: float
    objective: float
    eval_s: float = 0.0  # of ipopt_s: the function evaluations Ipopt asked for

    @property
    def ipopt_internal_s(self) -> float:
        """Ipopt's own time (linear algebra, line search), without evaluations, s."""
        return self.ipopt_s - self.eval_s

    @property
    def overhead_s(self) -> float:
        """Wall time spent outside Ipopt, s."""
        return self.wall_s - self.ipopt_s


class _Callbacks:
    """The callbacks cyipopt calls, on one PyomoNLP, kept for every solve.

    Unlike pynumero's ``CyIpoptNLP`` (one per solve, each evaluating the
    Jacobian and Hessian once for their structure), the structures are
    taken once here; a new point is handed to the NLP only when it
    differs from the last one (PyomoNLP then caches what it evaluated at
    that point).  Evaluation time and the iteration count are recorded.
    """

    def __init__(self, nlp):
        self.nlp = nlp
        jac = nlp.evaluate_jacobian()
        self._jac_rows, self._jac_cols = jac.row.copy(), jac.col.copy()
        self._jac = jac
        hess = nlp.evaluate_hessian_lag()
        self._hess = hess
        self._lower = hess.row >= hess.col
        self._hess_rows = hess.row[self._lower].copy()
        self._hess_cols = hess.col[self._lower].copy()
        self._x = None
        self._y = None
        self._obj_factor = None
        self.eval_s = 0.0
        self.iterations = 0

    def _eval(self, x, evaluate):
        """``evaluate()`` at point ``x``, timed; an AMPL evaluation error is Ipopt's."""
        t = time.perf_counter()
        try:
            if self._x is None or not np.array_equal(x, self._x):
                self.nlp.set_primals(x)
                self._x = x.copy()
            return evaluate()
        except PyNumeroEvaluationError as exc:
            raise CyIpoptEvaluationError(str(exc)) from exc
        finally:
            self.eval_s += time.perf_counter() - t

    def objective(self, x):
        return self._eval(x, self.nlp.evaluate_objective)

    def gradient(self, x):
        return self._eval(x, self.nlp.evaluate_grad_objective)

    def constraints(self, x):
        return self._eval(x, self.nlp.evaluate_constraints)

    def jacobianstructure(self):
        return self._jac_rows, self._jac_cols

    def jacobian(self, x):
        return self._eval(x, lambda: self.nlp.evaluate_jacobian(out=self._jac).data)

    def hessianstructure(self):
        return self._hess_rows, self._hess_cols

    def hessian(self, x, y, obj_factor):
        def evaluate():
            if self._y is None or not np.array_equal(y, self._y):
                self.nlp.set_duals(y)
                self._y = y.copy()
            if obj_factor != self._obj_factor:
                self.nlp.set_obj_factor(obj_factor)
                self._obj_factor = obj_factor
            return self.nlp.evaluate_hessian_lag(out=self._hess).data[self._lower]
        return self._eval(x, evaluate)

    def intermediate(self, alg_mod, iter_count, *args):
        self.iterations = iter_count
        return True


class _CasadiCallbacks:
    """The callbacks cyipopt calls, on CasADi's Functions of the free variables.

    The same interface as :class:`_Callbacks`; the held numbers are set
    once per solve (:meth:`CasadiEvaluator.set_parameters`).  CasADi's
    evaluations return NaN instead of raising; Ipopt treats a non-finite
    value as an evaluation error and cuts the step back, as it does with
    the AMPL library's errors.
    """

    def __init__(self, evaluator):
        self.ev = evaluator
        self.eval_s = 0.0
        self.iterations = 0

    def _timed(self, fn, *args):
        t = time.perf_counter()
        try:
            return fn(*args)
        finally:
            self.eval_s += time.perf_counter() - t

    def objective(self, x):
        return self._timed(self.ev.objective, x)

    def gradient(self, x):
        return self._timed(self.ev.gradient, x)

    def constraints(self, x):
        return self._timed(self.ev.constraints, x)

    def jacobianstructure(self):
        return self.ev.jac_rows, self.ev.jac_cols

    def jacobian(self, x):
        return self._timed(self.ev.jacobian, x)

    def hessianstructure(self):
        return self.ev.hess_rows, self.ev.hess_cols

    def hessian(self, x, y, obj_factor):
        return self._timed(self.ev.hessian, x, y, obj_factor)

    def intermediate(self, alg_mod, iter_count, *args):
        self.iterations = iter_count
        return True


def _default_evaluator() -> str:
    name = os.environ.get("MDFPYOMO_NLP_EVALUATOR", "auto")
    if name not in EVALUATORS:
        raise ValueError(f"MDFPYOMO_NLP_EVALUATOR={name!r}: use one of {', '.join(EVALUATORS)}")
    return name


class KeptNLP:
    """A Pyomo model compiled once into a PyomoNLP and re-solved many times.

    Parameters
    ----------
    model : the Pyomo model (with one active objective).
    parameters : VarData objects whose values change between solves; they
        are unfixed here and held by equal bounds at every solve.
    options : Ipopt options; :func:`mdfpyomo.solver.with_ordering` adds the
        package's MUMPS ordering (never METIS) and refuses a METIS one, here
        and at every solve (``options`` may be edited between solves).
    evaluator : ``auto`` (CasADi where it can, else PyNumero), ``casadi``
        (raise if it cannot) or ``pynumero``; default from the environment
        variable ``MDFPYOMO_NLP_EVALUATOR``, else ``auto``.

    Attributes
    ----------
    nlp : the PyomoNLP (its variable and constraint order is the primal
        and constraint order everywhere, whichever evaluator runs).
    evaluator : ``casadi`` or ``pynumero``, the one that runs.
    evaluator_note : why PyNumero runs ("" when CasADi does).
    """

    def __init__(self, model, parameters, options: dict | None = None,
                 evaluator: str | None = None):
        _check_solver()
        self.model = model
        self.parameters = list(parameters)
        for v in self.parameters:
            v.unfix()
        self.nlp = PyomoNLP(model)
        self.variables = self.nlp.get_pyomo_variables()
        self._param_idx = np.asarray(self.nlp.get_primal_indices(self.parameters), dtype=int)
        self._lb = self.nlp.primals_lb().copy()
        self._ub = self.nlp.primals_ub().copy()
        self._gl = self.nlp.constraints_lb().copy()
        self._gu = self.nlp.constraints_ub().copy()
        self.options = with_ordering(options)
        self._duals = None  # (mult_g, zl, zu) of the last successful solve
        evaluator = _default_evaluator() if evaluator is None else evaluator
        if evaluator not in EVALUATORS:
            raise ValueError(f"evaluator={evaluator!r}: use one of {', '.join(EVALUATORS)}")
        self.evaluator, self.evaluator_note = "pynumero", ("asked for (the evaluator argument "
                                                            "or MDFPYOMO_NLP_EVALUATOR)")
        self._casadi = None
        if evaluator != "pynumero":
            self._casadi, self.evaluator_note = _try_casadi(self.nlp, self._param_idx,
                                                            strict=evaluator == "casadi")
        if self._casadi is not None:
            self.evaluator = "casadi"
            self._cb = _CasadiCallbacks(self._casadi)
            # Ipopt sees the free variables only; constraint bounds are Pyomo's
            self._free = self._casadi.free_idx
            self._gl, self._gu = self._casadi.c_lb, self._casadi.c_ub
        else:
            self._cb = _Callbacks(self.nlp)
            self._free = None
        self._problem, self._problem_options = None, ()  # see _problem_for

    def _problem_for(self, x0, lb, ub, options: dict):
        """The ``cyipopt.Problem`` of this solve: new, or the last one again.

        With CasADi the bounds Ipopt sees never change (the held numbers are
        parameters), so one Problem serves every solve (a new one cost
        0.07 s of 1.49 s of CPU over the NMPC's 59 warm solves: Ipopt's
        application and its options registered again).  A new one is made
        where the last cannot give the same solve: on PyNumero (the bounds
        hold the new numbers), for a cold start after warm ones (Ipopt keeps
        options once set: the warm-start ones), and when an option set
        before is no longer asked for.
        """
        if self._free is None:
            return cyipopt.Problem(n=len(x0), m=len(self._gl), problem_obj=self._cb, lb=lb,
                                   ub=ub, cl=self._gl, cu=self._gu)
        if self._problem is not None and not set(self._problem_options) <= set(options):
            self._drop_problem()
        if self._problem is None:
            self._problem = cyipopt.Problem(n=len(x0), m=len(self._gl), problem_obj=self._cb,
                                            lb=lb, ub=ub, cl=self._gl, cu=self._gu)
        self._problem_options = tuple(options)
        return self._problem

    def _drop_problem(self) -> None:
        if self._free is not None and self._problem is not None:
            self._problem.close()
        self._problem, self._problem_options = None, ()

    def primal_indices(self, variables) -> np.ndarray:
        """Positions of Pyomo VarData objects in the NLP's primal vector."""
        return np.asarray(self.nlp.get_primal_indices(list(variables)), dtype=int)

    def read_primals(self) -> np.ndarray:
        """The current values of the model's variables, as the NLP orders them (None: 0)."""
        values = [v.value for v in self.variables]
        try:
            return np.array(values, dtype=float)
        except TypeError:  # a Var without a value
            return np.array([0.0 if val is None else val for val in values], dtype=float)

    def forget_duals(self) -> None:
        """Start the next solve without multipliers (after a failure, say)."""
        self._duals = None

    def solve(self, x0: np.ndarray | None = None, load: bool = True) -> SolveStats:
        """Solve with the parameters at their current Pyomo values.

        Parameters
        ----------
        x0 : primal start; the model's current values by default.
        load : write the solution back into the Pyomo variables (only on
            success; on failure the model keeps its start values).
        """
        t_start = time.perf_counter()
        x0 = self.read_primals() if x0 is None else np.asarray(x0, dtype=float)
        p = x0[self._param_idx]
        lb, ub = self._lb.copy(), self._ub.copy()
        lb[self._param_idx] = p
        ub[self._param_idx] = p
        # Ipopt insists on a start inside the bounds it was given
        x_full = np.clip(x0, lb, ub)
        x0 = x_full
        if self._free is not None:  # CasADi: the held numbers are parameters
            self._casadi.set_parameters(x_full[self._casadi.held_idx])
            x0, lb, ub = x_full[self._free], lb[self._free], ub[self._free]
        cb = self._cb
        cb.eval_s, cb.iterations = 0.0, 0
        options = with_ordering(self.options)
        # lists: cyipopt < 1.7 compares the multipliers with [] ("none given")
        lagrange, zl, zu = [], [], []
        if self._duals is not None:
            lagrange, zl, zu = (d.tolist() for d in self._duals)
            options.setdefault("warm_start_init_point", "yes")
            options.setdefault("warm_start_bound_push", 1e-6)
            options.setdefault("warm_start_mult_bound_push", 1e-6)
            options.setdefault("mu_init", 1e-4)
        problem = self._problem_for(x0, lb, ub, options)
        for k, v in options.items():
            problem.add_option(k, v)
        t_ipopt = time.perf_counter()
        try:
            x, info = problem.solve(x0, lagrange=lagrange, zl=zl, zu=zu)
            status, message = int(info["status"]), info["status_msg"]
        except Exception as exc:  # an evaluation error inside Ipopt is a failed solve
            x, info, status, message = x0, None, -100, f"{type(exc).__name__}: {exc}"
            self._drop_problem()  # cyipopt keeps the exception: never re-use it
        ipopt_s = time.perf_counter() - t_ipopt
        if isinstance(message, bytes):
            message = message.decode()
        success = status in _SUCCESS
        objective = float("nan")
        if success:
            self._duals = (info["mult_g"], info["mult_x_L"], info["mult_x_U"])
            objective = float(info["obj_val"])
            if self._free is not None:
                x_full[self._free] = x
                x = x_full
            if load:
                # tolist: Python floats, without a float() per value
                for v, val in zip(self.variables, x.tolist()):
                    v.set_value(val, skip_validation=True)
        else:
            self._duals = None
        if self._free is None:
            problem.close()
        return SolveStats(success=success, status=status, message=str(message),
                          iterations=cb.iterations, wall_s=time.perf_counter() - t_start,
                          ipopt_s=ipopt_s, objective=objective, eval_s=cb.eval_s)


def _try_casadi(nlp, param_idx, strict: bool):
    """(CasadiEvaluator, "") or, where CasADi cannot evaluate this NLP, (None, why)."""
    from mdfpyomo.casadi_nlp import CasadiEvaluator, CasadiTranslationError, casadi_available

    if not casadi_available():
        why = "casadi is not installed (the ipopt-casadi extra, scripts/setup.sh)"
        if strict:
            raise ImportError(why)
        return None, why
    try:
        return CasadiEvaluator(nlp, param_idx), ""
    except CasadiTranslationError as exc:
        if strict:
            raise
        return None, f"CasADi cannot take this model: {exc}"


def time_shift_map(kept: KeptNLP, time, components, dt: float = 5.0) -> np.ndarray:
    """Index map that moves a primal vector one sample ahead in time.

    ``x[shift]`` gives every variable of ``components`` (Vars indexed by the
    ContinuousSet ``time``) at point t the value it had at t + ``dt``; the
    points of the last sample keep the values of the horizon end.  All
    other variables map to themselves.
    """
    times = list(time)
    ahead = {}
    for t in times:
        k = time.find_nearest_index(t + dt, tolerance=1e-6)
        ahead[t] = times[k - 1] if k is not None else times[-1]
    position = {id(v): j for j, v in enumerate(kept.variables)}
    shift = np.arange(len(kept.variables))
    for var in components:
        for t in times:
            if t in var.index_set():
                j, j2 = position.get(id(var[t])), position.get(id(var[ahead[t]]))
                if j is not None and j2 is not None:
                    shift[j] = j2
    return shift


def time_indexed_vars(block, time) -> list:
    """The Vars of ``block`` (not its sub-blocks) indexed by ``time``."""
    return [v for v in block.component_objects(pyo.Var, descend_into=False)
            if v.is_indexed() and v.index_set() is time]
