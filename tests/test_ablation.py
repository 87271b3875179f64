"""The ablation switches of issue 19 (hil.plant.effects, the scenario's ``drive.actuator`` and
``sensors``): each model as specified, and in a MIL run each switch changes what it should and
nothing else; off (the default), the loop is the drive's own model."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from hil.config.scenario import MEMORY_LIMIT_BYTES, SensorNoiseParams, hil_problems, \
    load_scenario, memory_problems
from hil.errors import ConfigError
from hil.plant.effects import Actuator, SensorNoise, clip, quantise
from hil.runs.mil import run_mil

ROOT = Path(__file__).resolve().parents[1]
PERIOD_S = 1e-3
POS_RES_M, ANG_RES_RAD, FORCE_RES_N, LIMIT_N = 1e-6, 2 * math.pi / 2 ** 22, 0.1, 200.0


# --- the pure models ---

def test_actuator_off_passes_the_force_unchanged():
    a = Actuator(0.0, 0.0, PERIOD_S)
    forces = [0.1 * k - 3.7 for k in range(50)] + [-0.0, math.inf]
    assert [a.apply(f) for f in forces] == forces


def test_actuator_lag_is_the_exact_first_order_step_response():
    lag_s = 0.02
    a = Actuator(lag_s, 0.0, PERIOD_S)
    y = [a.apply(10.0) for _ in range(100)]
    expected = 10.0 * (1.0 - np.exp(-np.arange(1, 101) * PERIOD_S / lag_s))
    assert np.allclose(y, expected, rtol=1e-12, atol=1e-12)
    a.reset()
    assert a.apply(0.0) == 0.0


def test_actuator_rate_limit_bounds_each_step_and_then_reaches_the_target():
    a = Actuator(0.0, 1000.0, PERIOD_S)  # 1 N per period
    y = [a.apply(5.5) for _ in range(7)]
    assert y == pytest.approx([1, 2, 3, 4, 5, 5.5, 5.5])
    down = [a.apply(-1.0) for _ in range(7)]
    assert down == pytest.approx([4.5, 3.5, 2.5, 1.5, 0.5, -0.5, -1.0])


def test_sensor_noise_off_is_the_identity_and_on_is_seeded():
    off = SensorNoise(0.0, 0.0, 0.0, 0, PERIOD_S, 100)
    assert off.measured(3, 0.25, -0.125) == (0.25, -0.125)
    a, b = (SensorNoise(1e-3, 2e-3, 0.0, 7, PERIOD_S, 100) for _ in range(2))
    assert np.array_equal(a.x_m, b.x_m) and np.array_equal(a.phi_rad, b.phi_rad)
    other = SensorNoise(1e-3, 2e-3, 0.0, 8, PERIOD_S, 100)
    assert not np.array_equal(a.x_m, other.x_m)
    assert a.measured(5, 1.0, 0.5) == (1.0 + a.x_m[5], 0.5 + a.phi_rad[5])
    assert a.measured(-1, 0.0, 0.0) == (a.x_m[0], a.phi_rad[0])  # before time zero: cycle 0


def test_sensor_noise_channels_are_independent_of_each_other():
    both = SensorNoise(1e-3, 2e-3, 20.0, 3, PERIOD_S, 500)
    angle_only = SensorNoise(0.0, 2e-3, 20.0, 3, PERIOD_S, 500)
    assert np.array_equal(both.phi_rad, angle_only.phi_rad)
    assert not angle_only.x_m.any()


@pytest.mark.parametrize("bandwidth_hz", [0.0, 10.0])
def test_sensor_noise_has_its_std_and_band_limited_noise_is_smoother(bandwidth_hz):
    n = 20000
    noise = SensorNoise(1e-3, 2e-3, bandwidth_hz, 1, PERIOD_S, n)
    assert np.std(noise.x_m) == pytest.approx(1e-3, rel=0.05)
    assert np.std(noise.phi_rad) == pytest.approx(2e-3, rel=0.05)
    # lag-1 correlation: about 0 for white noise, near 1 for 10 Hz at 1 kHz
    r = np.corrcoef(noise.x_m[:-1], noise.x_m[1:])[0, 1]
    assert (abs(r) < 0.05) if bandwidth_hz == 0 else (r > 0.9)


def test_sensor_noise_off_holds_no_grid_and_on_counts_in_the_memory_check():
    assert len(SensorNoise(0.0, 0.0, 0.0, 0, PERIOD_S, 10 ** 6).x_m) == 1
    # a run whose disturbance grid alone fits, but not with the two noise grids
    sc = _scenario()
    duration_s = 0.75 * MEMORY_LIMIT_BYTES / (2 * 48) * PERIOD_S
    long = replace(sc, run=replace(sc.run, duration_s=duration_s, settle_time_s=1.0))
    assert not memory_problems(long)
    (problem,) = memory_problems(with_noise(long, angle_std_rad=1e-3))
    assert "disturbance and sensor-noise grids (4 x" in problem


# --- the scenario keys ---

def _scenario(duration_s: float = 0.5):
    sc = load_scenario(ROOT / "configs" / "paper_fig4.yaml")
    return replace(sc, run=replace(sc.run, duration_s=duration_s, settle_time_s=0.1))


def with_actuator(sc, lag_s=0.0, rate=0.0):
    return replace(sc, drive=replace(sc.drive, actuator=replace(
        sc.drive.actuator, lag_s=lag_s, rate_limit_n_per_s=rate)))


def with_noise(sc, **kwargs):
    return replace(sc, sensors=replace(sc.sensors, noise=SensorNoiseParams(**kwargs)))


def ideal(sc):
    return replace(sc, sensors=replace(sc.sensors, ideal_measurement=True))


def test_the_paper_configs_have_every_ablation_off():
    for name in ("paper_fig3", "paper_fig4", "paper_fig5"):
        sc = load_scenario(ROOT / "configs" / f"{name}.yaml")
        assert sc.drive.actuator.lag_s == sc.drive.actuator.rate_limit_n_per_s == 0.0
        assert sc.sensors.noise == SensorNoiseParams() and not sc.sensors.ideal_measurement


def test_ideal_measurement_is_mil_only_and_excludes_noise(tmp_path):
    assert any("ideal_measurement" in p for p in hil_problems(ideal(_scenario())))
    assert not hil_problems(_scenario())
    f = tmp_path / "s.yaml"
    f.write_text("sensors:\n  ideal_measurement: true\n  noise: {position_std_m: 0.001}\n")
    with pytest.raises(ConfigError, match="ideal_measurement"):
        load_scenario(f)


def test_the_keys_load_from_a_scenario_file(tmp_path):
    f = tmp_path / "s.yaml"
    f.write_text("drive:\n  actuator: {lag_s: 0.01, rate_limit_n_per_s: 5000}\n"
                 "sensors:\n  noise: {position_std_m: 0.001, angle_std_rad: 0.002, "
                 "bandwidth_hz: 20, seed: 4}\n")
    sc = load_scenario(f)
    assert (sc.drive.actuator.lag_s, sc.drive.actuator.rate_limit_n_per_s) == (0.01, 5000)
    assert sc.sensors.noise == SensorNoiseParams(0.001, 0.002, 20.0, 4)


# --- in a MIL run ---

@pytest.fixture(scope="module")
def baseline(crane_fmu):
    return run_mil(_scenario(), crane_fmu)


def _delayed(cmd: np.ndarray, cycles: int = 1) -> np.ndarray:
    return np.concatenate([np.zeros(cycles), cmd[:-cycles]])


def test_all_off_the_loop_is_the_drives_model(baseline):
    c, d = baseline.controller, baseline.drive
    assert np.array_equal(c["x_meas"], [quantise(v, POS_RES_M) for v in d["x"]])
    assert np.array_equal(c["phi_meas"], [quantise(v, ANG_RES_RAD) for v in d["phi"]])
    expected = [clip(quantise(u, FORCE_RES_N), LIMIT_N) for u in _delayed(c["force_cmd"])]
    assert np.array_equal(d["force_applied"], expected)


def test_the_actuator_changes_the_applied_force_only_through_its_model(baseline, crane_fmu):
    run = run_mil(with_actuator(_scenario(), lag_s=0.01, rate=20000.0), crane_fmu)
    c, d = run.controller, run.drive
    drive_force = [clip(quantise(u, FORCE_RES_N), LIMIT_N) for u in _delayed(c["force_cmd"])]
    model = Actuator(0.01, 20000.0, PERIOD_S)
    assert np.array_equal(d["force_applied"], [model.apply(f) for f in drive_force])
    assert not np.array_equal(d["force_applied"], drive_force)
    # the measurement model is untouched; the first cycles (before any force) are equal
    assert np.array_equal(c["x_meas"], [quantise(v, POS_RES_M) for v in d["x"]])
    assert c["force_cmd"][0] == baseline.controller["force_cmd"][0]
    assert np.max(np.abs(np.diff(d["force_applied"]))) <= 20000.0 * PERIOD_S * (1 + 1e-12)


@pytest.mark.parametrize("bandwidth_hz", [0.0, 30.0])
def test_sensor_noise_changes_the_measurements_only(baseline, crane_fmu, bandwidth_hz):
    sc = with_noise(_scenario(), position_std_m=1e-4, angle_std_rad=1e-3,
                    bandwidth_hz=bandwidth_hz, seed=5)
    run = run_mil(sc, crane_fmu)
    c, d = run.controller, run.drive
    noise = SensorNoise.of(sc.sensors.noise, PERIOD_S, sc.n_cycles)
    assert np.array_equal(c["x_meas"], [quantise(v + e, POS_RES_M)
                                        for v, e in zip(d["x"], noise.x_m)])
    assert np.array_equal(c["phi_meas"], [quantise(v + e, ANG_RES_RAD)
                                          for v, e in zip(d["phi"], noise.phi_rad)])
    # the plant starts where it did, the drive's force model is unchanged
    assert d["x"][0] == baseline.drive["x"][0] and d["phi"][0] == baseline.drive["phi"][0]
    assert not np.array_equal(c["x_meas"], baseline.controller["x_meas"])
    expected = [clip(quantise(u, FORCE_RES_N), LIMIT_N) for u in _delayed(c["force_cmd"])]
    assert np.array_equal(d["force_applied"], expected)


def test_ideal_measurement_gives_the_law_the_true_state_and_applies_at_once(baseline,
                                                                           crane_fmu):
    run = run_mil(ideal(_scenario()), crane_fmu)
    c, d = run.controller, run.drive
    assert np.array_equal(c["x_meas"], d["x"]) and np.array_equal(c["phi_meas"], d["phi"])
    assert np.array_equal(d["force_applied"], np.clip(c["force_cmd"], -LIMIT_N, LIMIT_N))
    assert not np.array_equal(c["x_meas"], baseline.controller["x_meas"])
    # the reference and the disturbances are the scenario's, untouched
    for column in ("x_ref", "x_ref_dot", "x_ref_ddot"):
        assert np.array_equal(c[column], baseline.controller[column]), column
    for column in ("eta_x", "eta_phi", "payload_mass"):
        assert np.array_equal(d[column], baseline.drive[column]), column
