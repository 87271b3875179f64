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


def test_a_skipped_sample_is_spanned_not_differentiated_as_a_jump():
    T, tau = 1e-3, 5e-3
    ramp = FilteredDifference(T, tau)  # a ramp of 0.5 m/s, settled
    for k in range(200):
        ramp.update(0.5 * k * T)
    settled = ramp.value
    ramp.skip(2)  # samples 200 and 201 lost
    assert ramp.update(0.5 * 202 * T) == pytest.approx(settled, rel=1e-9)  # no spike
    assert ramp.update(0.5 * 203 * T) == pytest.approx(0.5, rel=1e-6)
    d, a = FilteredDifference(T, tau), math.exp(-T / tau)
    d.update(0.0)
    d.update(1e-3)
    d.skip()
    assert d.update(4e-3) == pytest.approx(a ** 2 * (1 - a) + (1 - a ** 2) * 1.5)
    plain = FilteredDifference(T)
    plain.skip()  # before the first sample: nothing to span
    plain.update(0.0)
    plain.skip(3)
    assert plain.update(4e-3) == pytest.approx(1.0)
