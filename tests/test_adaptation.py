"""Projection eq. (7) and the adaptive laws eq. (18)."""

from hypothesis import given, strategies as st

from controller.adaptation import adapt, project, projected_step

reals = st.floats(min_value=-1e9, max_value=1e9, allow_nan=False)


def test_projection_cases_of_eq7():
    assert project(-200.0, -5.0, -200.0, 200.0) == 0.0  # at lower bound, pushing down
    assert project(200.0, 5.0, -200.0, 200.0) == 0.0  # at upper bound, pushing up
    assert project(-200.0, 5.0, -200.0, 200.0) == 5.0  # at lower bound, moving inwards
    assert project(200.0, -5.0, -200.0, 200.0) == -5.0
    assert project(0.0, -7.0, -200.0, 200.0) == -7.0  # inside: unchanged


def test_projected_step_by_hand():
    out = projected_step([0.0, 199.0, -199.0], [1000.0, 5000.0, -5000.0], 1e-3, -200.0, 200.0)
    assert out == [1.0, 200.0, -200.0]


def test_adapt_by_hand_eq18():
    # theta_f' = gamma_f sigma xi with gamma_f = 5000, sigma = -2, T = 1 ms
    assert adapt([0.0, 0.0], 5000 * -2.0, [0.25, 0.75], 1e-3, -200, 200) == [-2.5, -7.5]
    # clipped at the bound of eq. (7)
    assert adapt([-199.0, 0.0], 5000 * -2.0, [0.25, 0.75], 1e-3, -200, 200) == [-200.0, -7.5]


@given(theta=st.lists(st.floats(-200, 200), min_size=12, max_size=12),
       rates=st.lists(reals, min_size=12, max_size=12),
       dt=st.floats(1e-6, 1.0))
def test_projected_step_never_leaves_bounds(theta, rates, dt):
    out = projected_step(theta, rates, dt, -200.0, 200.0)
    assert all(-200.0 <= v <= 200.0 for v in out)


@given(theta=st.lists(st.floats(-200, 200), min_size=12, max_size=12),
       xi=st.lists(st.floats(0, 1), min_size=12, max_size=12),
       gain=reals)
def test_fused_adapt_equals_rates_then_projected_step(theta, xi, gain):
    assert adapt(theta, gain, xi, 1e-3, -200.0, 200.0) == projected_step(
        theta, [gain * x for x in xi], 1e-3, -200.0, 200.0)
