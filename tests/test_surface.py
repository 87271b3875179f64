"""Sliding function eqs. (8)-(9) and the switching term."""

import pytest

from controller.params import SurfaceParams, SwitchingParams
from controller.surface import sliding_terms
from controller.switching import switching_term


def test_sigma_at_start_is_lambda_u_phi0():
    # docs/paper.md: sigma(0) = lambda_u * phi0 with lambda_u = -10, phi0 = 0.2: sigma = -2
    sigma, qr_ddot = sliding_terms(SurfaceParams(), 0.0, 0.2, 0.0, 0.0, 0.0, 0.0, 0.0)
    assert sigma == pytest.approx(-2.0)
    assert qr_ddot == 0.0


def test_sigma_and_qr_ddot_by_hand():
    p = SurfaceParams(alpha_a=1.0, alpha_u=0.5, lambda_a_per_s=40.0, lambda_u_per_s=-10.0)
    x, phi, xd_, phid_, x_d, x_d_dot, x_d_ddot = 0.3, 0.05, 0.2, -0.4, 0.25, 0.1, 0.5
    sigma, qr_ddot = sliding_terms(p, x, phi, xd_, phid_, x_d, x_d_dot, x_d_ddot)
    # eq. (8): a_a (x' - x_d') + a_u phi' + l_a (x - x_d) + l_u phi
    assert sigma == pytest.approx(1.0 * (0.2 - 0.1) + 0.5 * -0.4 + 40 * 0.05 + -10 * 0.05)
    assert qr_ddot == pytest.approx(1.0 * 0.5 - 40 * (0.2 - 0.1) + 10 * -0.4)


def test_switching_terms():
    sign, sat = SwitchingParams(kind="sign"), SwitchingParams(kind="sat", boundary_layer=0.1)
    assert switching_term(sign, 100.0, 1e-9) == 100.0
    assert switching_term(sign, 100.0, -3.0) == -100.0
    assert switching_term(sign, 100.0, 0.0) == 0.0
    assert switching_term(sat, 100.0, 0.05) == pytest.approx(50.0)
    assert switching_term(sat, 100.0, -7.0) == -100.0
