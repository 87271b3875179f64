"""Fuzzy system eqs. (5)-(6): hand-computed memberships and properties of the regressor."""

import math

import pytest
from hypothesis import given, strategies as st

from controller.fuzzy import N_RULES, FuzzyRegressor, defuzzify
from controller.params import FuzzyParams

finite = st.floats(min_value=-1e12, max_value=1e12, allow_nan=False, allow_infinity=False)
shapes = st.sampled_from(["triangular", "gaussian"])


def test_sigma_sets_are_a_linear_partition():
    f = FuzzyRegressor(FuzzyParams(sigma_range=1.0))
    assert f.sigma_memberships(-2.0) == (1.0, 0.0)
    assert f.sigma_memberships(0.0) == (0.5, 0.5)
    n, p = f.sigma_memberships(0.5)
    assert (n, p) == pytest.approx((0.25, 0.75))
    assert f.sigma_memberships(3.0) == (0.0, 1.0)


def test_sigma_dot_triangles_by_hand():
    # range 20 -> centres -20, -12, -4, 4, 12, 20 (spacing 8)
    f = FuzzyRegressor(FuzzyParams(sigma_dot_range_per_s=20.0))
    assert f.centres == pytest.approx([-20, -12, -4, 4, 12, 20])
    assert f.sigma_dot_memberships(-100.0) == [1, 0, 0, 0, 0, 0]  # left shoulder
    assert f.sigma_dot_memberships(100.0) == [0, 0, 0, 0, 0, 1]  # right shoulder
    assert f.sigma_dot_memberships(0.0) == pytest.approx([0, 0, 0.5, 0.5, 0, 0])
    assert f.sigma_dot_memberships(-10.0) == pytest.approx([0, 0.75, 0.25, 0, 0, 0])


def test_regressor_by_hand():
    f = FuzzyRegressor(FuzzyParams(sigma_range=1.0, sigma_dot_range_per_s=20.0))
    xi = f(0.5, -10.0)  # sigma: N 0.25, P 0.75; sigma_dot: B1 0.75, B2 0.25
    expected = [0.0] * 12
    expected[1], expected[2] = 0.25 * 0.75, 0.25 * 0.25  # rules 6*0 + j
    expected[7], expected[8] = 0.75 * 0.75, 0.75 * 0.25  # rules 6*1 + j
    assert xi == pytest.approx(expected)
    theta = list(range(12))
    assert defuzzify(theta, xi) == pytest.approx(sum(t * x for t, x in zip(theta, expected)))


def test_gaussian_shoulders():
    f = FuzzyRegressor(FuzzyParams(shape="gaussian", sigma_dot_range_per_s=20.0))
    mu = f.sigma_dot_memberships(-20.0)
    assert mu[0] == 1.0 and mu[1] == pytest.approx(math.exp(-0.5))
    assert f.sigma_dot_memberships(1e12) == [0, 0, 0, 0, 0, 1.0]


@given(sigma=finite, sigma_dot=finite, shape=shapes)
def test_regressor_finite_and_sums_to_one(sigma, sigma_dot, shape):
    xi = FuzzyRegressor(FuzzyParams(shape=shape))(sigma, sigma_dot)
    assert len(xi) == N_RULES
    assert all(math.isfinite(v) and 0.0 <= v <= 1.0 for v in xi)
    assert math.fsum(xi) == pytest.approx(1.0, abs=1e-12)


@pytest.mark.parametrize("sigma", [1e12, -1e12])
@pytest.mark.parametrize("sigma_dot", [1e12, -1e12])
def test_regressor_at_extremes(sigma, sigma_dot):
    for shape in ("triangular", "gaussian"):
        xi = FuzzyRegressor(FuzzyParams(shape=shape))(sigma, sigma_dot)
        assert math.fsum(xi) == pytest.approx(1.0)
        assert max(xi) == pytest.approx(1.0)  # exactly one rule fires fully
