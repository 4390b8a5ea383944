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
"""

from __future__ import annotations

from pyomo.contrib.solver.solvers.scip.scip_direct import ScipDirect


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
