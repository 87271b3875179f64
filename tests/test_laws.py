"""The AFSMC law eq. (22) with eqs. (18)-(19), and the SMC baseline eq. (12)."""

import math
import subprocess
import sys

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from controller import make_law
from controller.afsmc import Afsmc
from controller.params import ControllerParams, SwitchingParams
from controller.smc import Smc, nominal_terms

G_LOWER = 1.0 / (2.70 + 2.24)


def test_first_step_by_hand():
    law = Afsmc(ControllerParams())
    u = law.step(0.0, 0.2, 0.0, 0.0, 0.0)
    # velocities 0 (first sample) -> sigma = lambda_u phi = -2, sigma_dot = 0
    # xi: sigma fully N, sigma_dot half B2 / half B3 -> xi[2] = xi[3] = 0.5
    # w = (-theta_f.xi + 0) / theta_g.xi = 0 / 100 = 0
    # u = w - mu/g_ sigma - K sign(sigma) = 0 + 250 * 4.94 * 2 + 100
    assert law.last.sigma == pytest.approx(-2.0)
    assert u == pytest.approx(250.0 / G_LOWER * 2.0 + 100.0)
    assert law.xi[2] == pytest.approx(0.5) and law.xi[3] == pytest.approx(0.5)
    # eq. (18): theta_f += T gamma_f sigma xi; theta_g += T gamma_g sigma xi w (w = 0)
    assert law.theta_f[2] == pytest.approx(1e-3 * 5000 * -2 * 0.5)
    assert law.theta_f[0] == 0.0
    assert law.theta_g == [100.0] * 12


def test_second_step_by_hand():
    law = Afsmc(ControllerParams())
    law.step(0.0, 0.2, 0.0, 0.0, 0.0)
    theta_f = list(law.theta_f)
    u = law.step(1e-3, 0.199, 0.0, 0.0, 0.0)
    x_dot, phi_dot = 1.0, -1.0  # backward differences
    sigma = x_dot + 0.5 * phi_dot + 40 * 1e-3 - 10 * 0.199
    qr_ddot = -40 * x_dot + 10 * phi_dot
    a = math.exp(-1e-3 / 0.005)
    sigma_dot = (1 - a) * (sigma - -2.0) / 1e-3
    assert sigma_dot > 20  # beyond the range: right shoulder of sigma_dot, N of sigma
    assert law.last.sigma_dot == pytest.approx(sigma_dot)
    assert law.xi[5] == pytest.approx(1.0)
    w = (-theta_f[5] + qr_ddot) / 100.0  # eq. (19)
    assert law.last.w_n == pytest.approx(w)
    assert u == pytest.approx(w - 250.0 / G_LOWER * sigma + 100.0)  # eq. (22)
    assert law.theta_g[5] == pytest.approx(100.0 + 1e-3 * 1000 * sigma * w)


def test_boundary_layer_switching():
    p = ControllerParams(switching=SwitchingParams(kind="sat", boundary_layer=4.0))
    law = Afsmc(p)
    u = law.step(0.0, 0.2, 0.0, 0.0, 0.0)
    assert u == pytest.approx(250.0 / G_LOWER * 2.0 + 100.0 * 0.5)


def test_nominal_terms_match_a_matrix_solve():
    M, m, l, g0, phi, phi_dot = 2.7, 2.24, 0.795, 9.8065, 0.3, -0.7
    h_a, h_u, D_a, D_u = nominal_terms(M, m, l, g0, phi, phi_dot)
    A = np.array([[M + m, m * l * math.cos(phi)], [m * l * math.cos(phi), m * l * l]])
    h = np.array([-m * l * math.sin(phi) * phi_dot ** 2, m * g0 * l * math.sin(phi)])
    for u in (0.0, 1.0):
        acc = np.linalg.solve(A, np.array([u, 0.0]) - h)
        assert acc[0] == pytest.approx(h_a + D_a * u)
        assert acc[1] == pytest.approx(h_u + D_u * u)


def test_smc_first_step_by_hand():
    law = Smc(ControllerParams(kind="smc"))
    u = law.step(0.0, 0.2, 0.0, 0.0, 0.0)
    h_a, h_u, D_a, D_u = nominal_terms(2.70, 2.24, 0.795, 9.8065, 0.2, 0.0)
    F, G = h_a + 0.5 * h_u, D_a + 0.5 * D_u
    assert G > 0
    assert u == pytest.approx((-F - 250.0 * -2.0 + 0.0) / G + 100.0)


def test_make_law_picks_the_kind():
    assert isinstance(make_law(ControllerParams(kind="afsmc")), Afsmc)
    assert isinstance(make_law(ControllerParams(kind="smc")), Smc)


sample = st.tuples(
    st.floats(-1e12, 1e12), st.floats(-1e12, 1e12),  # x, phi
    st.floats(-1e6, 1e6), st.floats(-1e6, 1e6), st.floats(-1e6, 1e6),  # reference
)


@settings(max_examples=150, deadline=None)
@given(samples=st.lists(sample, min_size=1, max_size=40),
       switching=st.sampled_from(["sign", "sat"]),
       shape=st.sampled_from(["triangular", "gaussian"]))
def test_afsmc_keeps_theta_in_bounds_and_command_finite(samples, switching, shape):
    from controller.params import FuzzyParams

    p = ControllerParams(switching=SwitchingParams(kind=switching),
                         fuzzy=FuzzyParams(shape=shape))
    law = Afsmc(p)
    a = p.adaptation
    for s in samples:
        u = law.step(*s)
        assert math.isfinite(u)
        assert all(a.theta_f_min <= t <= a.theta_f_max for t in law.theta_f)
        assert all(a.theta_g_min <= t <= a.theta_g_max for t in law.theta_g)


@settings(max_examples=100, deadline=None)
@given(samples=st.lists(sample, min_size=1, max_size=20))
def test_smc_command_finite(samples):
    law = Smc(ControllerParams(kind="smc"))
    for s in samples:
        assert math.isfinite(law.step(*s))


def test_controller_package_imports_no_io_library():
    code = (
        "import sys, controller, controller.afsmc, controller.smc, controller.reference, "
        "controller.fuzzy, controller.estimator, controller.adaptation\n"
        "bad = [m for m in ('can', 'fmpy', 'rerun', 'cantools', 'yaml') if m in sys.modules]\n"
        "print(','.join(bad))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == ""


def test_a_step_overwrites_last_instead_of_allocating():
    for law in (Afsmc(ControllerParams()), Smc(ControllerParams(kind="smc"))):
        last = law.last
        law.step(0.0, 0.2, 0.0, 0.0, 0.0)
        sigma = last.sigma
        law.step(1e-3, 0.199, 0.0, 0.0, 0.0)
        assert law.last is last and last.sigma != sigma


@settings(max_examples=200, deadline=None)
@given(taus=st.tuples(st.sampled_from([0.0, 0.002]), st.sampled_from([0.0, 0.005])),
       surface=st.tuples(st.floats(0.1, 2.0), st.floats(-1.0, 1.0), st.floats(1.0, 50.0),
                         st.floats(-20.0, 20.0)),
       samples=st.lists(sample, min_size=1, max_size=30))
def test_written_out_estimate_equals_filters_and_sliding_terms_bit_for_bit(taus, surface,
                                                                           samples):
    from controller.params import EstimatorParams, SurfaceParams

    p = ControllerParams(kind="smc", estimator=EstimatorParams(*taus),
                         surface=SurfaceParams(*surface))
    fast, ref = Smc(p), Smc(p)
    for s in samples:
        a, b = fast._estimate(*s), ref._estimate_reference(*s)
        assert [v.hex() for v in (a.x_dot, a.phi_dot, a.sigma, a.sigma_dot, a.qr_ddot)] == \
            [v.hex() for v in (b.x_dot, b.phi_dot, b.sigma, b.sigma_dot, b.qr_ddot)]
