"""The AFSMC law eq. (22) with eqs. (18)-(19), and the SMC baseline eq. (12)."""

import math
import subprocess
import sys

import numpy as np
import pytest
from hypothesis import example, given, settings, strategies as st

from controller import make_law
from controller.afsmc import Afsmc
from controller.params import (AdaptationParams, ControllerParams, EstimatorParams, FuzzyParams,
                               SurfaceParams, SwitchingParams)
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
    p = ControllerParams(kind="smc", estimator=EstimatorParams(*taus),
                         surface=SurfaceParams(*surface))
    fast, ref = Smc(p), Smc(p)
    for s in samples:
        a, b = fast._estimate(*s), ref._estimate_reference(*s)
        assert [v.hex() for v in (a.x_dot, a.phi_dot, a.sigma, a.sigma_dot, a.qr_ddot)] == \
            [v.hex() for v in (b.x_dot, b.phi_dot, b.sigma, b.sigma_dot, b.qr_ddot)]


# --- the fused step equals the reference step -------------------------------------------

FIELDS = ("x_dot", "phi_dot", "sigma", "sigma_dot", "qr_ddot", "switching_n", "w_n", "force_n")


def bits(law) -> tuple:
    """Everything a step leaves behind, as exact bit patterns (so 0.0 != -0.0).

    Except the sign of a centroid that is zero: with a bound or theta0 of -0.0, the reference
    turns the -0.0 centroid of a rule that does not fire into 0.0 (-0.0 + 0.0), the fused step
    leaves it alone. No output sees that sign: every sum of theta * xi starts at 0.0.
    """
    return (tuple(getattr(law.last, f).hex() for f in FIELDS),
            tuple((v + 0.0).hex() for v in law.theta_f),
            tuple((v + 0.0).hex() for v in law.theta_g), tuple(v.hex() for v in law.xi))


@st.composite
def afsmc_params(draw):
    def band(lo_min, lo_max, width_max):
        lo = draw(st.floats(lo_min, lo_max))
        hi = lo + draw(st.floats(1e-3, width_max))
        return lo, hi, draw(st.floats(lo, hi))

    f_lo, f_hi, f0 = band(-300.0, 0.0, 600.0)
    g_lo, g_hi, g0 = band(1.0, 100.0, 200.0)
    return ControllerParams(
        period_s=draw(st.sampled_from([1e-3, 5e-4, 2e-3])),
        mu_per_s=draw(st.floats(1.0, 500.0)),
        switching_gain_n=draw(st.floats(0.0, 200.0)),
        fuzzy=FuzzyParams(sigma_range=draw(st.floats(0.01, 5.0)),
                          sigma_dot_range_per_s=draw(st.floats(0.1, 50.0))),
        adaptation=AdaptationParams(gamma_f=draw(st.floats(1.0, 1e4)),
                                    gamma_g=draw(st.floats(1.0, 1e4)),
                                    theta_f_min=f_lo, theta_f_max=f_hi, theta_f0=f0,
                                    theta_g_min=g_lo, theta_g_max=g_hi, theta_g0=g0),
        switching=SwitchingParams(kind=draw(st.sampled_from(["sign", "sat"])),
                                  boundary_layer=draw(st.floats(1e-3, 1.0))),
        estimator=EstimatorParams(velocity_tau_s=draw(st.sampled_from([0.0, 0.002])),
                                  sigma_dot_tau_s=draw(st.sampled_from([0.0, 0.005, 0.05]))),
    )


# A run's samples: each moves by its velocity times the period plus a jolt. Small jolts keep
# sigma_dot inside the triangles and theta inside its bounds; large ones (rarer) drive
# sigma_dot onto the shoulders, sigma beyond its range and theta onto its bounds.
jolt = st.one_of(st.just(0.0), st.floats(-1e-5, 1e-5), st.floats(-1e-5, 1e-5),
                 st.floats(-1e-3, 1e-3), st.floats(-1.0, 1.0))
jolts = st.lists(st.tuples(*[jolt] * 5), min_size=10, max_size=150)
near = st.floats(-1e-2, 1e-2)
start = st.tuples(st.floats(-1.0, 1.0), near, near, st.floats(-0.5, 0.5),
                  st.floats(-1.0, 1.0)).map(lambda s: (s[0], s[1], s[0] + s[2], s[3], s[4]))
velocity = st.tuples(st.floats(-0.5, 0.5), near, near, near, near).map(
    lambda v: (v[0], v[1], v[0] + v[2], v[3], v[4]))


@settings(max_examples=400, deadline=None)
@given(params=afsmc_params(), start=start, velocity=velocity, jolts=jolts)
@example(params=ControllerParams(), start=(0.0,) * 5, velocity=(0.0,) * 5,
         jolts=[(0.0,) * 5] * 10)  # sigma = 0: sign(0) = 0
def test_fused_step_equals_reference_step_bit_for_bit(params, start, velocity, jolts):
    fast, ref, mixed = Afsmc(params), Afsmc(params), Afsmc(params)
    sample = list(start)
    for k, jolt in enumerate(jolts):
        sample = [v + params.period_s * dv + j for v, dv, j in zip(sample, velocity, jolt)]
        u = ref.step_reference(*sample).hex()
        assert fast.step(*sample).hex() == u
        assert bits(fast) == bits(ref)
        # the two share their state: a law may take either at any step
        assert (mixed.step if k % 3 else mixed.step_reference)(*sample).hex() == u
        assert bits(mixed) == bits(ref)


@settings(max_examples=100, deadline=None)
@given(samples=st.lists(sample, min_size=1, max_size=20))
def test_fused_step_equals_reference_step_for_extreme_inputs(samples):
    fast, ref = Afsmc(ControllerParams()), Afsmc(ControllerParams())
    for s in samples:
        assert fast.step(*s).hex() == ref.step_reference(*s).hex()
        assert bits(fast) == bits(ref)


def test_fused_step_is_the_step_and_gaussian_sets_take_the_reference():
    assert Afsmc(ControllerParams()).step.__func__ is Afsmc.step
    law = Afsmc(ControllerParams(fuzzy=FuzzyParams(shape="gaussian")))
    assert law.step.__func__ is Afsmc.step_reference
