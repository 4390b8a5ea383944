"""Pyomo's ``scip_direct`` (pyomo.contrib.solver) with two changes this package needs.

1. **Ranged constraints with a constant in the body.**  Pyomo 6.11 hands
   ``lo <= body <= hi`` to PySCIPOpt 6.3 as ``lo <= (body <= hi)``.
   PySCIPOpt moves the body's constant c into the right-hand side of
   ``body <= hi`` (hi - c) but sets the left-hand side to lo unshifted, so
   SCIP sees lo <= body - c <= hi - c: a different constraint, or an
   infeasible one.  Measured: ``160 <= x + 150 <= 210`` (x in [10, 60])
   is "provenInfeasible" in SCIP (lhs 160 > rhs 60), optimal at x = 10 in
   Gurobi.  Here each ranged constraint becomes two one-sided ones, which
   PySCIPOpt normalises correctly.
2. **A start that gives every variable.**  Pyomo's
   ``warmstart_discrete_vars`` gives SCIP the integer variables only; here
   the continuous ones too (the current Pyomo values), as a partial
   solution that SCIP completes and checks.

SCIP has no arctangent: :func:`atan_as_variables` replaces each atan(x) of a
model by a variable w in (-pi/2, pi/2) with sin(w) = x cos(w), the same set
since cos(w) > 0 there.
"""

from __future__ import annotations

import math

import pyomo.environ as pyo
from pyomo.contrib.solver.solvers.scip.scip_direct import ScipDirect
from pyomo.core.expr.numeric_expr import UnaryFunctionExpression
from pyomo.core.expr.visitor import ExpressionReplacementVisitor


class Scip(ScipDirect):
    """``scip_direct`` with ranged constraints split and a full start (module docstring)."""

    def _add_constraint(self, con):
        if con.equality or not (con.has_lb() and con.has_ub()):
            return super()._add_constraint(con)
        body = self._expr_visitor.walk_expression(con.body)
        lower = self._solver_model.addCons(body >= con.lb)
        upper = self._solver_model.addCons(body <= con.ub)
        self._pyomo_con_to_solver_con_map[con] = (lower, upper)

    def _mipstart(self):
        sol = self._solver_model.createPartialSol()
        for pyomo_var, scip_var in self._pyomo_var_to_solver_var_map.items():
            if pyomo_var.value is not None and not pyomo_var.fixed:
                sol[scip_var] = pyomo_var.value
        self._solver_model.addSol(sol)


class _AtanReplacer(ExpressionReplacementVisitor):
    """Replaces every atan(x) node by the Var that ``new(x)`` returns."""

    def __init__(self, new):
        super().__init__(descend_into_named_expressions=False, remove_named_expressions=False)
        self._new = new

    def exitNode(self, node, data):
        node = super().exitNode(node, data)
        if isinstance(node, UnaryFunctionExpression) and node.getname() == "atan":
            return self._new(node.args[0])
        return node


def atan_as_variables(model) -> int:
    """Replace each atan(x) of ``model``'s active components by w, sin(w) = x cos(w).

    w is bounded to (-pi/2, pi/2) (less 1e-6) and starts at atan(x) of the
    current values.  Returns the number of atan terms replaced.
    """
    model.atan_w = pyo.VarList(bounds=(-0.5 * math.pi + 1e-6, 0.5 * math.pi - 1e-6),
                               doc="w = atan(x), rad")
    model.atan_eqn = pyo.ConstraintList(doc="sin(w) = x cos(w), i.e. tan(w) = x")

    def new(x):
        w = model.atan_w.add()
        try:
            w.set_value(math.atan(pyo.value(x)))
        except (ValueError, TypeError, ZeroDivisionError):
            w.set_value(0.0)
        model.atan_eqn.add(pyo.sin(w) == x * pyo.cos(w))
        return w

    walker = _AtanReplacer(new)
    for e in list(model.component_data_objects(pyo.Expression, descend_into=True)):
        e.set_value(walker.walk_expression(e.expr))
    for c in list(model.component_data_objects(pyo.Constraint, active=True, descend_into=True)):
        if c.parent_component() is not model.atan_eqn:
            c.set_value(walker.walk_expression(c.expr))
    for o in model.component_data_objects(pyo.Objective, active=True, descend_into=True):
        o.set_value(walker.walk_expression(o.expr))
    return len(model.atan_w)
