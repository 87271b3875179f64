"""Reference trajectories: end points and derivatives consistent with the positions."""

import numpy as np
import pytest

from controller.reference import Quintic, Sine, Trapezoid, Waypoints


def _check_derivatives(ref, t0, t1):
    t = np.linspace(t0, t1, 20001)
    pos, vel, acc = np.array([ref(ti) for ti in t]).T
    dt = t[1] - t[0]
    assert np.allclose(np.gradient(pos, dt)[2:-2], vel[2:-2], atol=2e-3)
    assert np.allclose(np.gradient(vel, dt)[2:-2], acc[2:-2], atol=5e-2)


@pytest.mark.parametrize("ref", [Quintic(0.0, 1.0, 0.5, 4.0), Sine(0.2, 0.5, 0.3, 0.1),
                                 Waypoints(((0.0, 0.0), (2.0, 1.0), (3.0, 1.0), (5.0, -0.5)))])
def test_derivatives_are_consistent(ref):
    _check_derivatives(ref, 0.0, 6.0)


def test_quintic_rest_to_rest():
    q = Quintic(0.0, 1.0, 1.0, 4.0)
    assert q(0.0) == (0.0, 0.0, 0.0)
    assert q(3.0) == pytest.approx((0.5, 30 * 0.25 * 0.25 / 4, 0.0))
    assert q(5.0) == (1.0, 0.0, 0.0)


def test_trapezoid_respects_limits_and_arrives():
    tr = Trapezoid(0.0, 1.0, 0.0, 0.4, 0.5)
    t = np.linspace(0, 10, 100001)
    pos, vel, acc = np.array([tr(ti) for ti in t]).T
    assert vel.max() == pytest.approx(0.4)
    assert np.abs(acc).max() == pytest.approx(0.5)
    assert pos[-1] == pytest.approx(1.0)
    assert np.allclose(np.gradient(pos, t[1] - t[0])[1:-1], vel[1:-1], atol=1e-3)
    short = Trapezoid(0.0, -0.1, 0.0, 1.0, 0.5)  # triangular, backwards
    assert short(100.0)[0] == pytest.approx(-0.1)
    assert min(short(t_)[1] for t_ in np.linspace(0, 2, 2001)) > -1.0


def test_waypoints_reject_bad_times():
    with pytest.raises(ValueError, match="increase"):
        Waypoints(((0.0, 0.0), (0.0, 1.0)))
