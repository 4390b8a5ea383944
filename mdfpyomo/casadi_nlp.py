"""The kept NLP's functions and derivatives evaluated by CasADi, from the Pyomo model.

The model stays written once, in Pyomo.DAE; this module only *evaluates* it.
Each active constraint body c_i(x, p) and the objective f(x, p) of a
PyomoNLP are translated once, node by node, from Pyomo's expression trees
into CasADi SX expressions (:class:`_ToCasadi`, a
``pyomo.core.expr.visitor.StreamBasedExpressionVisitor``), with

- x the NLP's free primals (its variables minus the held ones),
- p the held numbers (initial state, disturbances, estimates, set points:
  the Vars :class:`mdfpyomo.kept_nlp.KeptNLP` holds by equal bounds) as
  CasADi *parameters*: they are no derivative columns, and a new number
  is a new input, not a rebuild,
- fixed Vars and Params as the constants the NL file would hold (their
  values at translation time, as PyomoNLP sees them).

From them CasADi's algorithmic differentiation builds, once, five
Functions that Ipopt's callbacks call:

    f(x; p),  grad_x f(x; p),  c(x; p),  J(x; p) = dc/dx (sparse),
    H(x, lambda, sigma; p) = tril( sigma * d2f/dx2 + sum_i lambda_i d2c_i/dx2 )

(Ipopt's Lagrangian Hessian, the lower triangle).  Each is evaluated through
CasADi's buffer interface, straight into preallocated NumPy arrays.

The constraint bounds are the Pyomo ones, ``c_l = lb(con)``, ``c_u = ub(con)``:
the NL file moves constant terms of a body into its bounds, so PyomoNLP's
c(x) and bounds differ from these by the same constant per row; the
multipliers, the Jacobian and the Hessian are the same.

What is not translated (an ExternalFunction, a maximised objective, a free
Var that is not among the NLP's) raises :class:`CasadiTranslationError`;
:class:`mdfpyomo.kept_nlp.KeptNLP` then keeps PyNumero's evaluations
(docs/speed.md).
"""

from __future__ import annotations

import math

import numpy as np
import pyomo.environ as pyo
from pyomo.common.numeric_types import native_numeric_types
from pyomo.core.expr import numeric_expr as ne
from pyomo.core.expr import relational_expr as re_
from pyomo.core.expr.visitor import StreamBasedExpressionVisitor


class CasadiTranslationError(RuntimeError):
    """A Pyomo expression has no CasADi counterpart here (the caller falls back)."""


def casadi_available() -> bool:
    """True if the casadi package imports (the ``ipopt-casadi`` extra)."""
    try:
        import casadi  # noqa: F401
    except ImportError:
        return False
    return True


def _unary_ops(ca) -> dict:
    """Pyomo's unary function names -> CasADi's operation codes."""
    return {"exp": ca.OP_EXP, "log": ca.OP_LOG, "sqrt": ca.OP_SQRT, "sin": ca.OP_SIN,
            "cos": ca.OP_COS, "tan": ca.OP_TAN, "asin": ca.OP_ASIN, "acos": ca.OP_ACOS,
            "atan": ca.OP_ATAN, "sinh": ca.OP_SINH, "cosh": ca.OP_COSH, "tanh": ca.OP_TANH,
            "asinh": ca.OP_ASINH, "acosh": ca.OP_ACOSH, "atanh": ca.OP_ATANH,
            "ceil": ca.OP_CEIL, "floor": ca.OP_FLOOR}


class _ToCasadi(StreamBasedExpressionVisitor):
    """Pyomo expression -> CasADi SX, leaves from ``symbols`` (id(VarData) -> SX).

    Each node, a named Expression (the dryer's mixing chamber, say, enters
    many constraints) or not, is translated once and shared; parts without variables
    (NPV expressions, Params, fixed Vars) become constants, as in the NL
    file.  The nodes are built with ``SX.binary`` / ``SX.unary`` and
    operation codes: CasADi's Python operators dispatch over every
    overload and cost 7x more per node (70 against 10 us, measured).
    """

    def __init__(self, ca, symbols: dict):
        super().__init__()
        self._ca = ca
        self._symbols = symbols
        # every translated node by id, with the node itself so that its id
        # cannot be reused by a later temporary (a constraint's body may be
        # built on access): one Pyomo object used in many places (the flap
        # link's applied position, say) is walked once
        self._seen: dict = {}
        self._consts: dict = {}
        self._unary_ops = _unary_ops(ca)
        self._binary = ca.SX.binary
        self._unary = ca.SX.unary

    def initializeWalker(self, expr):
        descend, result = self.beforeChild(None, expr, 0)
        if not descend:
            return False, result
        return True, expr

    def _const(self, value):
        c = self._consts.get(value)
        if c is None:
            c = self._consts[value] = self._ca.SX(value)
        return c

    def beforeChild(self, node, child, child_idx):
        if type(child) in native_numeric_types:
            return False, self._const(float(child))
        if not child.is_expression_type():
            if child.is_variable_type():
                return False, self._var(child)
            return False, self._const(float(pyo.value(child)))  # Param, NumericConstant
        hit = self._seen.get(id(child))
        if hit is not None:
            return False, hit[1]
        if not child.is_potentially_variable():
            # no Var below: a constant, as the NL writer writes it
            return False, self._const(float(pyo.value(child)))
        return True, None

    def _var(self, v):
        sym = self._symbols.get(id(v))
        if sym is not None:
            return sym
        if v.fixed:
            return self._const(float(v.value))
        raise CasadiTranslationError(f"Var {v.name} is in the model's expressions but not in "
                                     "the NLP (eliminated by the NL writer's presolve?)")

    def _fold(self, op, data):
        out = data[0]
        for d in data[1:]:
            out = self._binary(op, out, d)
        return out

    def exitNode(self, node, data):
        out = self._node(node, data)
        self._seen[id(node)] = (node, out)
        return out

    def _node(self, node, data):
        ca, binary = self._ca, self._binary
        if node.is_named_expression_type():
            return data[0]
        if isinstance(node, ne.SumExpression):
            return self._fold(ca.OP_ADD, data)
        if isinstance(node, ne.ProductExpression):  # MonomialTermExpression too
            return binary(ca.OP_MUL, data[0], data[1])
        if isinstance(node, ne.DivisionExpression):
            return binary(ca.OP_DIV, data[0], data[1])
        if isinstance(node, ne.PowExpression):
            return binary(ca.OP_POW, data[0], data[1])
        if isinstance(node, ne.NegationExpression):
            return self._unary(ca.OP_NEG, data[0])
        if isinstance(node, ne.AbsExpression):
            return self._unary(ca.OP_FABS, data[0])
        if isinstance(node, ne.UnaryFunctionExpression):
            name = node.getname()
            if name == "log10":
                return binary(ca.OP_DIV, self._unary(ca.OP_LOG, data[0]),
                              self._const(math.log(10.0)))
            op = self._unary_ops.get(name)
            if op is None:
                raise CasadiTranslationError(f"unary function {name!r}")
            return self._unary(op, data[0])
        if isinstance(node, ne.Expr_ifExpression):
            return ca.if_else(data[0], data[1], data[2])
        if isinstance(node, ne.MaxExpression):
            return self._fold(ca.OP_FMAX, data)
        if isinstance(node, ne.MinExpression):
            return self._fold(ca.OP_FMIN, data)
        if isinstance(node, re_.EqualityExpression):
            return binary(ca.OP_EQ, data[0], data[1])
        if isinstance(node, re_.InequalityExpression):
            return binary(ca.OP_LT if node.strict else ca.OP_LE, data[0], data[1])
        if isinstance(node, re_.RangedExpression):
            lo_strict, hi_strict = node.strict
            lo = binary(ca.OP_LT if lo_strict else ca.OP_LE, data[0], data[1])
            hi = binary(ca.OP_LT if hi_strict else ca.OP_LE, data[1], data[2])
            return binary(ca.OP_AND, lo, hi)
        raise CasadiTranslationError(f"expression type {type(node).__name__}")


class CasadiEvaluator:
    """f, grad f, c, J and the Lagrangian Hessian of a PyomoNLP, as CasADi Functions.

    Parameters
    ----------
    nlp : the PyomoNLP whose variables and constraints (and their order)
        are translated.
    held_idx : positions in the NLP's primal vector of the held numbers;
        they become CasADi parameters, the rest the free variables x.

    Attributes
    ----------
    free_idx : positions of x in the NLP's primal vector.
    c_lb, c_ub : the constraint bounds (Pyomo's, see the module doc).
    jac_rows, jac_cols, hess_rows, hess_cols : the structures, in the order
        of the evaluated nonzeros (Hessian: lower triangle).
    symbolic : ``{"x", "p", "f", "g"}``, the SX symbols and the translated
        objective and constraints (for ``casadi.nlpsol``, say).
    """

    def __init__(self, nlp, held_idx):
        import casadi as ca

        self._ca = ca
        variables = nlp.get_pyomo_variables()
        n = len(variables)
        held = np.zeros(n, dtype=bool)
        held[np.asarray(held_idx, dtype=int)] = True
        self.held_idx = np.flatnonzero(held)
        self.free_idx = np.flatnonzero(~held)
        x = ca.SX.sym("x", len(self.free_idx))
        p = ca.SX.sym("p", len(self.held_idx))
        symbols = {}
        for k, j in enumerate(self.free_idx):
            symbols[id(variables[j])] = x[k]
        for k, j in enumerate(self.held_idx):
            symbols[id(variables[j])] = p[k]
        walker = _ToCasadi(ca, symbols)

        objective = nlp.get_pyomo_objective()
        if objective.sense != pyo.minimize:
            raise CasadiTranslationError("only a minimised objective is translated")
        f = walker.walk_expression(objective.expr)
        rows, lb, ub = [], [], []
        for con in nlp.get_pyomo_constraints():
            rows.append(walker.walk_expression(con.body))
            lb.append(-math.inf if con.lower is None else float(pyo.value(con.lower)))
            ub.append(math.inf if con.upper is None else float(pyo.value(con.upper)))
        g = ca.vertcat(*rows) if rows else ca.SX(0, 1)
        # Common subexpressions merged before differentiating: the model's
        # substitutions (the flap link's applied position, the held
        # disturbances) repeat equal subtrees; on the NMPC's NLP this took
        # c from 33 307 to 14 050 instructions and the Hessian from 121 060
        # to 42 448 (the CasADi peer's: 20 588 and 60 983)
        f, g = ca.cse(f), ca.cse(g)
        self.symbolic = {"x": x, "p": p, "f": f, "g": g}
        self.c_lb, self.c_ub = np.array(lb), np.array(ub)
        lam = ca.SX.sym("lam", g.shape[0])
        sigma = ca.SX.sym("sigma")

        grad = ca.gradient(f, x)
        jac = ca.jacobian(g, x)
        hess = ca.tril(ca.hessian(sigma * f + ca.dot(lam, g), x)[0])
        self.jac_rows, self.jac_cols = (np.asarray(a, dtype=int) for a in
                                        jac.sparsity().get_triplet())
        self.hess_rows, self.hess_cols = (np.asarray(a, dtype=int) for a in
                                          hess.sparsity().get_triplet())
        self.n, self.m = x.shape[0], g.shape[0]
        # no "cse" option here: it took the Hessian from 42 448 to 39 320
        # instructions but made the five Functions cost 1.8 s of CPU to build (under 0.2 s
        # without)
        opts = {}
        self._f = _Evaluation(ca.Function("f", [x, p], [f], opts), 1)
        self._grad = _Evaluation(ca.Function("grad_f", [x, p], [grad], opts), self.n)
        self._g = _Evaluation(ca.Function("c", [x, p], [g], opts), self.m)
        self._jac = _Evaluation(ca.Function("jac_c", [x, p], [jac], opts), jac.nnz())
        self._hess = _Evaluation(ca.Function("hess_l", [x, p, lam, sigma], [hess], opts),
                                 hess.nnz())
        self._p = np.zeros(len(self.held_idx))
        self._sigma = np.zeros(1)

    def set_parameters(self, p) -> None:
        """The held numbers' values, in the order of ``held_idx``."""
        self._p[:] = p

    def objective(self, x) -> float:
        return float(self._f(x, self._p)[0])

    def gradient(self, x) -> np.ndarray:
        return self._grad(x, self._p)

    def constraints(self, x) -> np.ndarray:
        return self._g(x, self._p)

    def jacobian(self, x) -> np.ndarray:
        return self._jac(x, self._p)

    def hessian(self, x, lam, obj_factor) -> np.ndarray:
        self._sigma[0] = obj_factor
        return self._hess(x, self._p, lam, self._sigma)


class _Evaluation:
    """One CasADi Function called through its buffer: inputs and output as NumPy arrays.

    ``Function.buffer()`` binds memory to the Function's inputs and output
    and evaluates without CasADi's DM conversions; the output array is a
    fresh copy each call (cyipopt keeps no reference, but callers might).
    """

    def __init__(self, fn, size: int):
        self.fn = fn
        self._buf, self._trigger = fn.buffer()
        self._out = np.zeros(size)
        self._buf.set_res(0, memoryview(self._out))
        self._args = [None] * fn.n_in()

    def __call__(self, *args) -> np.ndarray:
        for i, a in enumerate(args):
            a = np.ascontiguousarray(a, dtype=float)
            self._args[i] = a  # the buffer holds a pointer: keep the array alive
            self._buf.set_arg(i, memoryview(a))
        self._trigger()
        return self._out.copy()


def agreement(nlp, evaluator: CasadiEvaluator, x: np.ndarray, y: np.ndarray,
              obj_factor: float = 1.0) -> dict:
    """Largest differences of CasADi's evaluations from PyNumero's at one point.

    Parameters
    ----------
    nlp : the PyomoNLP ``evaluator`` was built from (its state is changed:
        primals, duals, objective factor).
    x : full primal vector (held numbers included), in the NLP's order.
    y : constraint multipliers, in the NLP's order.
    obj_factor : sigma of the Lagrangian Hessian.

    Returns
    -------
    ``{"objective", "gradient", "constraints", "jacobian", "hessian"}``: the
    largest absolute difference over the entries divided by the largest
    magnitude of PyNumero's (constraints: c - c_l, which removes the
    constant the NL file moves into the bounds; rows without a lower bound
    c - c_u).
    """
    import scipy.sparse as sp

    x = np.asarray(x, dtype=float)
    free = evaluator.free_idx
    nlp.set_primals(x)
    nlp.set_duals(y)
    nlp.set_obj_factor(obj_factor)
    evaluator.set_parameters(x[evaluator.held_idx])
    xf = x[free]

    def rel(a, b):
        a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
        scale = max(float(np.max(np.abs(a))) if a.size else 0.0, 1e-300)
        return float(np.max(np.abs(a - b))) / scale if a.size else 0.0

    c_pn = nlp.evaluate_constraints()
    lo_pn, up_pn = nlp.constraints_lb(), nlp.constraints_ub()
    has_lo = np.isfinite(lo_pn)
    shifted_pn = np.where(has_lo, c_pn - lo_pn, c_pn - up_pn)
    c_ca = evaluator.constraints(xf)
    shifted_ca = np.where(has_lo, c_ca - evaluator.c_lb, c_ca - evaluator.c_ub)
    jac_pn = nlp.evaluate_jacobian().tocsc()[:, free]
    jac_ca = sp.csc_matrix((evaluator.jacobian(xf), (evaluator.jac_rows, evaluator.jac_cols)),
                           shape=(evaluator.m, evaluator.n))
    hess_pn = sp.tril(nlp.evaluate_hessian_lag().tocsc()[free][:, free])
    hess_ca = sp.csc_matrix((evaluator.hessian(xf, y, obj_factor),
                             (evaluator.hess_rows, evaluator.hess_cols)),
                            shape=(evaluator.n, evaluator.n))

    def rel_sparse(a, b):
        scale = max(float(abs(a).max()) if a.nnz else 0.0, 1e-300)
        diff = (a - b).tocoo()
        return float(np.max(np.abs(diff.data))) / scale if diff.nnz else 0.0

    return {"objective": rel([nlp.evaluate_objective()], [evaluator.objective(xf)]),
            "gradient": rel(nlp.evaluate_grad_objective()[free], evaluator.gradient(xf)),
            "constraints": rel(shifted_pn, shifted_ca),
            "jacobian": rel_sparse(jac_pn, jac_ca),
            "hessian": rel_sparse(hess_pn, hess_ca)}
