"""What shows whether the adaptive part acts (hil.rundir.metrics.law_diagnostics) and the
AFSMC's assumptions checked against a plant (controller.assumptions)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from controller.assumptions import assumption_warnings, input_gain, lowest_input_gain
from controller.params import ControllerParams
from hil.rundir.metrics import law_diagnostics
from hil.rundir.schema import CONTROLLER

PAPER = ControllerParams()


def test_the_paper_g_lower_is_not_a_lower_bound_of_g():
    assert input_gain(PAPER, 2.70, 2.24, 0.795, 0.0) == pytest.approx(0.1374, abs=1e-4)
    assert PAPER.g_lower == pytest.approx(0.2024, abs=1e-4)
    warnings = assumption_warnings(PAPER, 2.70, [2.24], 0.795, 0.2)
    assert len(warnings) == 1 and "not a lower bound" in warnings[0]


def test_a_rope_near_alpha_u_over_alpha_a_is_named_and_a_long_one_passes():
    assert lowest_input_gain(PAPER, 2.70, [2.24], 0.5, 0.2) == pytest.approx(0.0, abs=1e-12)
    short = assumption_warnings(PAPER, 2.70, [2.24], 0.5, 0.2)
    assert any("near alpha_u / alpha_a = 0.5 m" in w for w in short)
    assert assumption_warnings(PAPER, 2.70, [0.5, 2.24, 5.0], 1.5, 0.2) == []
    smc = ControllerParams(kind="smc")
    assert assumption_warnings(smc, 2.70, [2.24], 0.5, 0.2) == []


def _controller(n=100, **columns):
    schema = CONTROLLER.extended(("theta_f_0", "theta_f_1", "theta_g_0", "theta_g_1"))
    return schema.from_columns({k: np.asarray(v, dtype=float) for k, v in columns.items()}, n)


def test_time_at_the_bounds_and_the_terms_of_the_command():
    at_max = np.where(np.arange(100) >= 75, 150.0, 100.0)  # theta_g_0 at its bound 25 %
    table = _controller(theta_f_0=np.zeros(100), theta_f_1=np.full(100, -200.0),
                        theta_g_0=at_max, theta_g_1=np.full(100, 100.0),
                        w=np.full(100, 3.0), sigma=np.full(100, -0.5),
                        switching=np.full(100, 100.0))
    d = law_diagnostics(table, {"theta_f": (-200.0, 200.0), "theta_g": (50.0, 150.0)}, 1235.0)
    assert d["theta_f_at_bound_share"] == 0.5
    assert d["theta_g_at_bound_share"] == 0.125
    assert (d["w_rms_n"], d["sigma_term_rms_n"], d["switching_rms_n"]) == (3.0, 617.5, 100.0)
    none = law_diagnostics(table, {}, 1.0)
    assert math.isnan(none["theta_f_at_bound_share"]) and math.isnan(none["theta_g_at_bound_share"])
