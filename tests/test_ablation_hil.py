"""Lockstep HIL equals MIL bit for bit with each ablation switch on (as tests/test_hil.py holds
with them off): the drive applies the actuator's model where it applies the force and the
sensor noise where the servo and the encoder take the state, as the MIL run does."""

from __future__ import annotations

import numpy as np
import pytest

from hil.bus.transport import resolve_bus
from hil.rundir.files import read_node
from hil.rundir.schema import SIGNALS
from hil.runs.mil import run_mil
from hil.runs.orchestrator import run_hil
from test_ablation import _scenario, with_actuator, with_noise

SWITCHES = {
    "actuator": lambda sc: with_actuator(sc, lag_s=0.01, rate=20000.0),
    "white_noise": lambda sc: with_noise(sc, position_std_m=1e-4, angle_std_rad=1e-3, seed=2),
    "band_limited_noise": lambda sc: with_noise(sc, position_std_m=1e-4, angle_std_rad=1e-3,
                                                bandwidth_hz=30.0, seed=3),
}


@pytest.mark.parametrize("switch", list(SWITCHES))
def test_lockstep_equals_mil_with_the_switch_on(switch, crane_fmu, tmp_path):
    sc = SWITCHES[switch](_scenario(duration_s=0.3))
    mil = run_mil(sc, crane_fmu)
    hil = run_hil(sc, resolve_bus("virtual"), "lockstep", tmp_path / "run", record=False)
    assert hil.summary["run"]["outcome"] == "completed"
    assert hil.signals.array.shape == mil.signals.array.shape
    for name in SIGNALS.columns:
        assert np.array_equal(hil.signals[name], mil.signals[name]), name
    controller = read_node(tmp_path / "run", "controller").table
    for name in ("x_meas", "phi_meas", "force_cmd"):
        assert np.array_equal(controller[name], mil.controller[name]), name
    assert hil.summary["control"] == mil.summary["control"]
