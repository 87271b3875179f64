"""A plant FMU of another maker behind the bench: a crane exported with PythonFMU in the test
(tests/plant_makers.py: other names, its own integrator, no disturbance inputs, no velocity
outputs) through MIL, lockstep HIL and a short real-time run."""

from __future__ import annotations

import os
import shutil
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from plant_makers import OTHER_CRANE, OTHER_CRANE_MAP, export
from hil.bus.transport import resolve_bus
from hil.config.scenario import load_scenario
from hil.paths import CONFIGS
from hil.plant.fmu import CranePlant, open_plant
from hil.recording.rrd import recording_labels
from hil.rundir.schema import SIGNALS, RunDir
from hil.runs.mil import run_mil
from hil.runs.orchestrator import run_hil

pytest.importorskip("pythonfmu")


@pytest.fixture(scope="module")
def other_crane(tmp_path_factory) -> Path:
    return export(OTHER_CRANE, "other_crane", tmp_path_factory.mktemp("other_crane"))


def with_plant(scenario, fmu: Path, duration_s: float | None = None):
    sc = replace(scenario, plant=replace(scenario.plant, fmu=str(fmu),
                                         variables=OTHER_CRANE_MAP))
    if duration_s is not None:
        sc = replace(sc, run=replace(sc.run, duration_s=duration_s,
                                     settle_time_s=duration_s / 2))
    return sc


def test_its_tracking_matches_the_projects_crane(other_crane, crane_fmu):
    """paper_fig3 (no disturbance, one payload): the same physics, another integrator. RK2
    against RK4 at 0.1 ms substeps differs by about 1e-9 m a step; the switching law (sign
    of sigma, at 1 um quantisation) turns that into a different chattering sequence, and the
    runs part by at most 0.43 mm and 0.61 mrad (measured): the tolerance is 1 mm and
    1 mrad, and the RMS tracking error within 1 %."""
    sc = load_scenario(CONFIGS / "paper_fig3.yaml")
    own, other = run_mil(sc, crane_fmu), run_mil(with_plant(sc, other_crane), crane_fmu)
    assert np.max(np.abs(other.signals["x"] - own.signals["x"])) < 1e-3
    assert np.max(np.abs(other.signals["phi"] - own.signals["phi"])) < 1e-3
    rms_own, rms_other = (r.summary["control"]["rms_error_m"] for r in (own, other))
    assert rms_other == pytest.approx(rms_own, rel=0.01)
    assert other.summary["control"]["all_finite"]


def test_without_velocity_outputs_the_velocity_is_the_difference_of_positions(
        other_crane, crane_fmu):
    sc = with_plant(load_scenario(CONFIGS / "paper_fig3.yaml"), other_crane, 0.2)
    s = run_mil(sc, crane_fmu).signals
    period = sc.controller.period_s
    assert s["x_dot"][0] == 0.0 and s["phi_dot"][0] == 0.0
    # over the plant's own time between two readings (its sum of steps: equal to the period
    # to within rounding)
    np.testing.assert_allclose(s["x_dot"][1:], np.diff(s["x"]) / period, rtol=1e-9, atol=0)
    np.testing.assert_allclose(s["phi_dot"][1:], np.diff(s["phi"]) / period, rtol=1e-9,
                               atol=0)


def test_the_plant_reads_each_role_under_the_fmus_own_name(other_crane):
    class Scenario:
        plant = with_plant(load_scenario(CONFIGS / "paper_fig3.yaml"), other_crane).plant
        controller = load_scenario(CONFIGS / "paper_fig3.yaml").controller

        @staticmethod
        def payload(t):
            return 2.24

    with open_plant(Scenario, "unused: the scenario names its own FMU") as plant:
        assert plant.roles == OTHER_CRANE_MAP
        x, phi, *_ = plant.outputs()
        assert (x, phi) == (0.0, 0.2)
        plant.step(1e-3, 50.0, 7.0, 7.0, 9.0)  # no disturbance or payload input: not written
        x, *_ = plant.outputs()
        assert x > 0.0


@pytest.mark.skipif(os.geteuid() != 0 or shutil.which("ip") is None,
                    reason="needs root and iproute2 for the private network namespace")
@pytest.mark.parametrize("transport", ["virtual", "udp_multicast"])
def test_lockstep_with_the_foreign_plant_reproduces_its_mil_run(other_crane, crane_fmu,
                                                                transport, tmp_path):
    sc = with_plant(load_scenario(CONFIGS / "paper_fig3.yaml"), other_crane, 1.0)
    mil = run_mil(sc, crane_fmu)
    hil = run_hil(sc, resolve_bus(transport), "lockstep", tmp_path / "run")
    assert hil.summary["run"]["outcome"] == "completed"
    for name in SIGNALS.columns:
        assert np.array_equal(hil.signals[name], mil.signals[name]), name


@pytest.mark.skipif(os.geteuid() != 0 or shutil.which("ip") is None,
                    reason="needs root and iproute2 for the private network namespace")
def test_a_real_time_run_with_the_foreign_plant(other_crane, tmp_path):
    """A shared 2-core machine stalls a process for milliseconds now and then: the drive's
    watchdog waits 20 cycles and the master recovers, as the bench's real-time runs do."""
    sc = with_plant(load_scenario(CONFIGS / "paper_fig3.yaml"), other_crane, 1.0)
    sc = replace(sc, drive=replace(sc.drive, watchdog_cycles=20),
                 master=replace(sc.master, on_fault="recover"))
    r = run_hil(sc, resolve_bus("udp_multicast"), "realtime", tmp_path / "run")
    s = r.summary
    assert s["run"]["outcome"] in ("completed", "recovered"), s["run"]  # recovered: a stall
    assert s["run"]["cycles"] + s["timing"]["skipped_ticks"] == 1000
    assert s["control"]["all_finite"]
    files = RunDir(tmp_path / "run").recordings()
    assert len(files) == 2  # the drive's and the controller's
    # the roles under the bench's names, the FMU's own names beside them
    labels = recording_labels(files)
    for role, name in OTHER_CRANE_MAP.items():
        entity = "drive/force_applied" if role == "force" else f"plant/{role}"
        assert labels[entity].endswith(f"(FMU: {name})"), labels


def test_crane_plant_keeps_its_default_roles(crane_fmu):
    with CranePlant(crane_fmu, {}, 2.24) as plant:
        assert plant.roles == {r: r for r in ("force", "eta_x", "eta_phi", "payload_mass",
                                              "x", "phi", "x_dot", "phi_dot")}


def _readme_example() -> dict:
    """The scenario of the README's "Bringing your own plant", as it is printed there."""
    import yaml

    readme = (Path(__file__).resolve().parents[1] / "README.md").read_text()
    block = readme.split("# my_crane.yaml\n", 1)[1].split("```", 1)[0]
    return yaml.safe_load(block)


def test_the_readmes_example_runs_mil_and_the_report(other_crane, tmp_path, capsys):
    import yaml

    from hil import cli

    data = _readme_example()
    assert data["plant"]["variables"] == OTHER_CRANE_MAP
    data["plant"]["fmu"] = str(other_crane)
    data["run"] = {"duration_s": 1.0, "settle_time_s": 0.5}
    config = tmp_path / "my_crane.yaml"
    config.write_text(yaml.safe_dump(data))
    assert cli.main(["mil", str(config), "--out", str(tmp_path / "mil")]) == 0
    assert cli.main(["report", str(tmp_path / "mil"), "--out", str(tmp_path / "report")]) == 0
    assert list((tmp_path / "report").glob("*.png"))
    summary = (tmp_path / "mil" / "summary.json").read_text()
    assert '"all_finite": true' in summary


def test_a_velocity_the_fmu_gives_is_read_the_other_derived(crane_fmu):
    """The project's crane with the phi_dot role left out: x_dot is the FMU's, phi_dot the
    difference of the angles."""
    roles = {r: r for r in ("force", "eta_x", "eta_phi", "payload_mass", "x", "phi", "x_dot")}
    with CranePlant(crane_fmu, {}, 2.24) as full, \
            CranePlant(crane_fmu, {}, 2.24, roles=roles) as part:
        previous = None
        for k in range(50):
            a, b = full.outputs(), part.outputs()
            assert b[:3] == a[:3]
            if previous is None:
                assert b[3] == 0.0
            else:
                assert b[3] == pytest.approx((b[1] - previous) / 1e-3, rel=1e-9)
                assert b[3] != a[3]  # the FMU's own phi_dot is not what is read
            previous = b[1]
            for plant in (full, part):
                plant.step(1e-3, 20.0, 0.0, 0.0, 2.24)
