"""The ablation switches the sweeps study: adaptation off (theta stays at theta0, the fused
step still equal to the reference step bit for bit) and the SMC baseline's own gains."""

from __future__ import annotations

import sys
from dataclasses import replace
from pathlib import Path

from hypothesis import given, settings
from hypothesis import strategies as st

sys.path.insert(0, str(Path(__file__).resolve().parent))
from test_laws import afsmc_params, bits, jolts, start, velocity  # noqa: E402

from controller.afsmc import Afsmc
from controller.params import ControllerParams
from controller.smc import Smc

ROOT = Path(__file__).resolve().parents[1]


def _off(params: ControllerParams) -> ControllerParams:
    return replace(params, adaptation=replace(params.adaptation, enabled=False))


@settings(max_examples=150, deadline=None)
@given(params=afsmc_params(), start=start, velocity=velocity, jolts=jolts)
def test_adaptation_off_keeps_theta_and_the_fused_step_equals_the_reference(params, start,
                                                                           velocity, jolts):
    params = _off(params)
    fast, ref = Afsmc(params), Afsmc(params)
    theta0 = (list(fast.theta_f), list(fast.theta_g))
    sample = list(start)
    for jolt in jolts:
        sample = [v + params.period_s * dv + j for v, dv, j in zip(sample, velocity, jolt)]
        assert fast.step(*sample).hex() == ref.step_reference(*sample).hex()
        assert bits(fast) == bits(ref)
    assert (fast.theta_f, fast.theta_g) == theta0


def test_adaptation_on_is_the_default_and_moves_theta():
    assert ControllerParams().adaptation.enabled is True
    law = Afsmc(ControllerParams())
    for k in range(20):
        law.step(0.0, 0.2, 0.0, 0.0, 0.0)
    assert law.theta_f != [0.0] * len(law.theta_f)


@given(sample=st.tuples(*[st.floats(-1.0, 1.0)] * 5))
def test_smc_gains_default_to_the_shared_ones_and_can_differ(sample):
    shared = ControllerParams(kind="smc")
    same = replace(shared, smc_mu_per_s=shared.mu_per_s,
                   smc_switching_gain_n=shared.switching_gain_n)
    assert Smc(shared).step(*sample).hex() == Smc(same).step(*sample).hex()
    own = replace(shared, smc_mu_per_s=50.0, smc_switching_gain_n=0.0)
    law, base = Smc(own), Smc(shared)
    u, u0 = law.step(*sample), base.step(*sample)
    assert law.last.switching_n == 0.0
    if base.last.sigma != 0.0:
        assert u != u0


def test_a_mil_run_with_adaptation_off_holds_theta(crane_fmu):
    from hil.config.scenario import load_scenario
    from hil.runs.mil import run_mil

    s = load_scenario(ROOT / "configs" / "paper_fig4.yaml")
    s = replace(s, run=replace(s.run, duration_s=1.0, settle_time_s=0.5))
    off = replace(s, controller=_off(s.controller))
    table = run_mil(off, crane_fmu).controller
    assert all((table[f"theta_g_{i}"] == 100.0).all() for i in range(12))
    assert run_mil(s, crane_fmu).controller["theta_f_0"].std() > 0
