"""CasADi's evaluations of a kept NLP against PyNumero's, and KeptNLP on both."""

import numpy as np
import pytest
import pyomo.environ as pyo
from pyomo.contrib.pynumero.interfaces.pyomo_nlp import PyomoNLP

pytest.importorskip("casadi")

from mdfpyomo.casadi_nlp import CasadiEvaluator, CasadiTranslationError, agreement  # noqa: E402
from mdfpyomo.kept_nlp import KeptNLP  # noqa: E402


def _model(sense=pyo.minimize):
    """Every node type the dryer's models use, a held Var p, a fixed Var, a Param."""
    m = pyo.ConcreteModel()
    m.x = pyo.Var([1, 2, 3], initialize={1: 1.5, 2: 0.7, 3: 2.0}, bounds=(0.1, 10.0))
    m.p = pyo.Var(initialize=0.3)
    m.q = pyo.Param(initialize=2.0, mutable=True)
    m.f = pyo.Var(initialize=1.2)
    m.f.fix()
    m.e = pyo.Expression(expr=pyo.exp(-m.p * m.x[1]) + pyo.sqrt(m.x[2]))
    m.c1_eqn = pyo.Constraint(expr=m.e * m.x[3] + pyo.log(m.x[1]) == 2.0 + m.f)
    m.c2_eqn = pyo.Constraint(expr=pyo.inequality(
        -1.0, pyo.atan(m.x[2] / m.x[3]) - m.x[1] ** 1.5 + abs(m.x[2] - m.p) - 3.0, 5.0))
    m.c3_eqn = pyo.Constraint(expr=m.x[1] * m.x[2] + m.q * m.p ** 2 + m.e ** 2 >= 0.5)
    m.c4_eqn = pyo.Constraint(expr=sum(m.x[i] for i in m.x) - 2 * m.p <= 9.0)
    m.obj = pyo.Objective(expr=(m.x[1] - 1) ** 2 + m.e ** 2 + m.x[3] * m.p - m.x[2], sense=sense)
    return m


def test_casadi_derivatives_agree_with_pynumero():
    m = _model()
    nlp = PyomoNLP(m)
    ev = CasadiEvaluator(nlp, nlp.get_primal_indices([m.p]))
    assert ev.n == 3 and ev.m == 4  # p is a parameter, not a column
    x0 = nlp.get_primals().copy()
    rng = np.random.default_rng(1)
    for k in range(3):
        x = x0 * (1 + 0.2 * rng.standard_normal(x0.size)) if k else x0
        x = np.abs(x) + 0.1  # log and sqrt defined
        y = rng.standard_normal(4)
        worst = agreement(nlp, ev, x, y, obj_factor=0.6)
        assert max(worst.values()) < 1e-13, worst
    assert len(ev.hess_rows) == len(set(zip(ev.hess_rows, ev.hess_cols)))
    assert np.all(ev.hess_rows >= ev.hess_cols)


def test_kept_nlp_same_solutions_on_both_evaluators_with_a_new_number():
    results = {}
    for evaluator in ("casadi", "pynumero"):
        m = _model()
        kept = KeptNLP(m, [m.p], options={"tol": 1e-10, "print_level": 0, "sb": "yes"},
                       evaluator=evaluator)
        assert kept.evaluator == evaluator
        runs = []
        for p in (0.3, 0.8):  # a new held number, no rebuild
            m.p.set_value(p)
            st = kept.solve()
            assert st.success, st.message
            assert m.p.value == p  # held
            runs.append((st.objective, [m.x[i].value for i in m.x]))
        results[evaluator] = runs
    for (fa, xa), (fb, xb) in zip(results["casadi"], results["pynumero"]):
        assert fa == pytest.approx(fb, rel=1e-9)
        assert np.allclose(xa, xb, rtol=1e-7)
    assert results["casadi"][0][0] != pytest.approx(results["casadi"][1][0], rel=1e-3)


def test_falls_back_to_pynumero_and_says_why():
    m = _model(sense=pyo.maximize)
    kept = KeptNLP(m, [m.p], evaluator="auto")
    assert kept.evaluator == "pynumero"
    assert "minimised" in kept.evaluator_note
    with pytest.raises(CasadiTranslationError):
        KeptNLP(_model(sense=pyo.maximize), [], evaluator="casadi")
    with pytest.raises(ValueError):
        KeptNLP(_model(), [], evaluator="sympy")


@pytest.mark.slow
def test_the_nmpc_and_mhe_nlps_agree_with_pynumero():
    from mdfpyomo.control.nmpc import NMPC
    from mdfpyomo.estimation.mhe import MHE
    from mdfpyomo.parameters import load_parameters

    params = load_parameters()
    for kept in (NMPC(params).kept, MHE(params).kept):
        assert kept.evaluator == "casadi", kept.evaluator_note
        x0 = kept.read_primals()
        rng = np.random.default_rng(0)
        for x in (x0, x0 * (1 + 0.01 * rng.standard_normal(x0.size))):
            y = rng.standard_normal(kept.nlp.n_constraints())
            worst = agreement(kept.nlp, kept._casadi, x, y, obj_factor=0.7)
            assert max(worst.values()) < 1e-12, worst


def test_a_cold_start_after_warm_ones_is_a_fresh_solve():
    # one cyipopt.Problem serves the solves; a cold one after warm ones must
    # not keep the warm-start options Ipopt holds once set (mu_init 1e-4, say)
    options = {"tol": 1e-10, "print_level": 0, "sb": "yes"}
    m = _model()
    kept = KeptNLP(m, [m.p], options=options, evaluator="casadi")
    assert kept.solve().success
    m.p.set_value(0.8)
    assert kept.solve().success
    start = kept.read_primals()
    start[kept.primal_indices([m.x[1]])] = 3.0  # away from the optimum
    kept.forget_duals()
    again = kept.solve(start)
    m2 = _model()
    fresh = KeptNLP(m2, [m2.p], options=options, evaluator="casadi")
    first = fresh.solve(start)
    assert again.success and first.success
    assert again.iterations == first.iterations
    assert again.objective == pytest.approx(first.objective, rel=1e-12)
