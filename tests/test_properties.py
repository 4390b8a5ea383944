"""Psychrometric functions against published values, on floats, arrays and Pyomo."""

import numpy as np
import pyomo.environ as pyo
import pytest

from mdfpyomo import properties as pr


def test_stull_published_value():
    # Stull (2011), abstract: 20 degC and 50 % RH give a wet bulb of 13.7 degC.
    assert pr.wet_bulb_stull(20.0, 50.0) == pytest.approx(13.7, abs=0.05)


def test_saturation_pressure_reference_points():
    # Steam tables: 2339 Pa at 20 degC, 101.42 kPa at 100 degC.
    assert pr.saturation_pressure(20.0) == pytest.approx(2339, rel=1e-3)
    assert pr.saturation_pressure(100.0) == pytest.approx(101418, rel=1e-3)


def test_enthalpy_is_paper_eq6():
    assert pr.enthalpy(100.0, 0.05) == pytest.approx(1.006 * 100 + (2490 + 186) * 0.05)


def test_humidity_round_trip_and_arrays():
    T = np.array([20.0, 50.0, 80.0])
    RH = np.array([50.0, 30.0, 20.0])
    W = pr.specific_humidity(T, RH)
    np.testing.assert_allclose(pr.relative_humidity(T, W), RH, rtol=1e-12)


def test_psychrometric_wet_bulb_is_a_root_and_near_stull_in_range():
    W = pr.specific_humidity(20.0, 50.0)
    T_wb = pr.psychrometric_wet_bulb(20.0, W)
    assert abs(pr.psychrometric_wet_bulb_residual(20.0, W, T_wb)) < 1e-6
    # Stull's fit is within 0.3 K of the exact value inside its range
    assert T_wb == pytest.approx(pr.wet_bulb_stull(20.0, 50.0), abs=0.3)
    # and a saturated air's wet bulb is its own temperature
    W_sat = pr.specific_humidity(60.0, 100.0)
    assert pr.psychrometric_wet_bulb(60.0, W_sat) == pytest.approx(60.0, abs=1e-3)


def test_functions_build_pyomo_expressions_with_the_same_values():
    m = pyo.ConcreteModel()
    m.T = pyo.Var(initialize=75.0)
    m.W = pyo.Var(initialize=0.05)
    RH = pr.relative_humidity(m.T, m.W)
    e = pr.wet_bulb_stull(m.T, RH)
    assert e.is_expression_type()
    assert pyo.value(e) == pytest.approx(pr.wet_bulb_stull(75.0, pr.relative_humidity(75.0, 0.05)))
    assert pyo.value(pr.enthalpy(m.T, m.W)) == pytest.approx(pr.enthalpy(75.0, 0.05))
