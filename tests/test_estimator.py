"""Velocity and sigma_dot estimation from samples."""

import math

import pytest

from controller.estimator import FilteredDifference


def test_backward_difference():
    d = FilteredDifference(1e-3)
    assert d.update(0.0) == 0.0  # first sample: at rest
    assert d.update(1e-3) == pytest.approx(1.0)
    assert d.update(3e-3) == pytest.approx(2.0)


def test_low_pass_of_a_ramp_converges_with_its_pole():
    T, tau = 1e-3, 5e-3
    d = FilteredDifference(T, tau)
    a = math.exp(-T / tau)
    values = [d.update(0.5 * k * T) for k in range(200)]
    assert values[1] == pytest.approx((1 - a) * 0.5)
    assert values[2] == pytest.approx(a * (1 - a) * 0.5 + (1 - a) * 0.5)
    assert values[-1] == pytest.approx(0.5, rel=1e-6)


def test_reset():
    d = FilteredDifference(1e-3)
    d.update(0.0)
    d.update(1.0)
    d.reset()
    assert d.update(5.0) == 0.0
