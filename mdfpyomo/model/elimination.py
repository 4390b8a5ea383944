"""Substitution of variables that an equality defines explicitly, v = e(x).

Given pairs (v, e, c) where the active equality ``c`` reads v = e, every
active Constraint and Objective and every named Expression of a model that
contains ``v`` gets ``e`` in its place, and ``c`` is deactivated: ``v`` and
``c`` leave the NLP, whose solution is unchanged (the same equations, one
variable and one equation fewer each).  Named Expressions are edited in
place, not inlined, so that the NL file still shares them.

``v`` stays in the Pyomo model with a stale value; :func:`update_values`
sets it from ``e`` after a solve.

Used for the collocation equations of the derivatives
(:func:`mdfpyomo.model.discretization.discretize`) and for the flap positions
of the NMPC (:mod:`mdfpyomo.control.nmpc`).
"""

from __future__ import annotations

import pyomo.environ as pyo
from pyomo.common.collections import ComponentSet
from pyomo.core.expr.visitor import ExpressionReplacementVisitor, identify_variables


def substitute(model, definitions) -> None:
    """Replace every ``v`` by ``e`` in ``model`` and deactivate the equalities.

    Parameters
    ----------
    model : block to edit (with its sub-blocks).
    definitions : iterable of ``(v, e, c)``: a VarData, its defining
        expression (which must not contain another substituted ``v``) and the
        ConstraintData ``v == e`` (or None if there is none to deactivate).
    """
    definitions = list(definitions)
    smap = {id(v): e for v, e, _ in definitions}
    for _, _, c in definitions:
        if c is not None:
            c.deactivate()

    # one visitor for every expression: what replace_expressions does per call, but
    # its set-up (an inspect of the callbacks' signatures) cost half of an NMPC's build
    visitor = ExpressionReplacementVisitor(substitute=smap, descend_into_named_expressions=False,
                                           remove_named_expressions=False)
    new = visitor.walk_expression

    for e in model.component_data_objects(pyo.Expression, descend_into=True):
        e.set_value(new(e.expr))
    for c in model.component_data_objects(pyo.Constraint, active=True, descend_into=True):
        c.set_value(new(c.expr))
    for o in model.component_data_objects(pyo.Objective, active=True, descend_into=True):
        o.set_value(new(o.expr))


def update_values(definitions) -> None:
    """Set each substituted ``v`` to the value of its expression ``e``."""
    for v, e, _ in definitions:
        v.set_value(pyo.value(e), skip_validation=True)


def used_vars(model) -> ComponentSet:
    """The Vars, fixed ones too, that an active constraint or objective of ``model``
    reads: those that a PyomoNLP of it holds once they are unfixed."""
    out = ComponentSet()
    for c in model.component_data_objects((pyo.Constraint, pyo.Objective), active=True,
                                          descend_into=True):
        out.update(identify_variables(c.expr, include_fixed=True))
    return out
