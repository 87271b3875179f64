"""The crane as an FMI 3.0 Co-Simulation FMU (fmu/fmi3/fmi3_cs.c beside the FMI 2.0 glue,
the same model.c): its model descriptions come from one table, fmpy validates and rebuilds
it, and every run of it equals the FMI 2.0 crane bit for bit."""

from __future__ import annotations

import ctypes
import re
import shutil
import subprocess
import sys
import zipfile
from dataclasses import replace
from pathlib import Path

import fmpy
import numpy as np
import pytest
from fmpy import read_model_description
from fmpy.fmi3 import FMU3Slave
from fmpy.validation import validate_fmu

from hil.bus.transport import resolve_bus
from hil.config.scenario import load_scenario
from hil.paths import CONFIGS, FMU_DIR
from hil.plant import build as fmu_build
from hil.plant import crane_md
from hil.plant.fmu import CranePlant, check_plant
from hil.rundir.schema import SIGNALS
from hil.runs.mil import run_mil
from hil.runs.orchestrator import run_hil

PAPER = ("paper_fig3", "paper_fig4", "paper_fig5")
FMPY = str(Path(sys.executable).with_name("fmpy"))


@pytest.fixture(scope="session")
def crane3_fmu() -> Path:
    return fmu_build.fmu_path(fmi_version=3)


def fmi3(scenario):
    return replace(scenario, plant=replace(scenario.plant, fmi_version=3))


def test_the_model_descriptions_are_written_from_one_table():
    for name, text in crane_md.written().items():
        assert (FMU_DIR / name).read_text() == text, f"fmu/{name}: run python -m hil.plant.crane_md"


def test_both_model_descriptions_declare_the_same_variables(crane_fmu, crane3_fmu):
    two, three = (read_model_description(str(p)) for p in (crane_fmu, crane3_fmu))
    assert three.fmiVersion == "3.0" and two.fmiVersion == "2.0"
    kinds = {"Real": "Float64", "Integer": "Int32"}
    fields = ("name", "valueReference", "causality", "variability", "start", "unit")
    by_three = {v.name: v for v in three.modelVariables}
    for v in two.modelVariables:
        w = by_three.pop(v.name)
        assert [getattr(v, f) for f in fields] == [getattr(w, f) for f in fields], v.name
        assert kinds[v.type] == w.type
    assert [(v.name, v.causality) for v in by_three.values()] == [("time", "independent")]


def test_fmpy_validates_the_fmi3_crane(crane3_fmu):
    assert validate_fmu(str(crane3_fmu)) == []


def test_archive_layout(crane3_fmu):
    assert set(zipfile.ZipFile(crane3_fmu).namelist()) == {
        "modelDescription.xml", "binaries/x86_64-linux/crane.so", "sources/buildDescription.xml",
        "sources/config.h", "sources/model.h", "sources/model.c", "sources/variables.h",
        "sources/fmi3_cs.c"}


def test_every_fmi3_function_is_exported(crane3_fmu, tmp_path):
    header = (fmu_build.fmi_headers_dir() / "fmi3Functions.h").read_text()
    declared = set(re.findall(r"FMI3_Export\s+fmi3\w+TYPE\s+(fmi3\w+)\s*;", header))
    assert len(declared) == 75
    unzipped = Path(fmpy.extract(str(crane3_fmu), unzipdir=str(tmp_path / "u")))
    lib = ctypes.CDLL(str(unzipped / "binaries" / "x86_64-linux" / "crane.so"))
    assert sorted(n for n in declared if not hasattr(lib, n)) == []


@pytest.mark.skipif(shutil.which("cmake") is None, reason="fmpy compile needs cmake")
def test_fmpy_compile_rebuilds_it_from_its_build_description(crane3_fmu, tmp_path):
    rebuilt = tmp_path / "crane3.fmu"
    with zipfile.ZipFile(crane3_fmu) as zin, zipfile.ZipFile(rebuilt, "w") as zout:
        for item in zin.infolist():
            if not item.filename.startswith("binaries/"):
                zout.writestr(item, zin.read(item))
    proc = subprocess.run([FMPY, "compile", str(rebuilt)], capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    assert "binaries/x86_64-linux/crane.so" in zipfile.ZipFile(rebuilt).namelist()
    sc = load_scenario(CONFIGS / "paper_fig3.yaml")
    sc = replace(sc, run=replace(sc.run, duration_s=1.0, settle_time_s=0.5))
    ours, theirs = run_mil(fmi3(sc), None), run_mil(replace(sc, plant=replace(
        sc.plant, fmu=str(rebuilt), start_values=sc.plant.fmu_start_values())), None)
    assert np.ptp(ours.signals["x"]) > 0.001
    for name in ("x", "phi", "x_dot", "phi_dot"):
        assert np.array_equal(ours.signals[name], theirs.signals[name]), name


@pytest.mark.parametrize("name", PAPER)
def test_mil_equals_the_fmi2_crane_bit_for_bit(name, crane_fmu):
    sc = load_scenario(CONFIGS / f"{name}.yaml")
    two, three = run_mil(sc, crane_fmu), run_mil(fmi3(sc), crane_fmu)
    for column in SIGNALS.columns:
        assert np.array_equal(two.signals[column], three.signals[column]), column


# the paper scenarios cut short as in tests/test_hil.py (fig5 past its payload change at 2 s)
LOCKSTEP_S = {"paper_fig3": 0.5, "paper_fig4": 2.0, "paper_fig5": 2.2}


@pytest.mark.parametrize("name", PAPER)
def test_lockstep_equals_the_fmi2_mil_run_bit_for_bit(name, crane_fmu, tmp_path):
    sc = load_scenario(CONFIGS / f"{name}.yaml")
    sc = replace(sc, run=replace(sc.run, duration_s=LOCKSTEP_S[name],
                                 settle_time_s=LOCKSTEP_S[name] / 2))
    mil = run_mil(sc, crane_fmu)
    hil = run_hil(fmi3(sc), resolve_bus("virtual"), "lockstep", tmp_path / "run")
    assert hil.summary["run"]["outcome"] == "completed"
    for column in SIGNALS.columns:
        assert np.array_equal(hil.signals[column], mil.signals[column]), column


def test_as_a_users_fmu_it_passes_the_checks_and_runs_as_the_fmi2_crane(crane3_fmu, crane_fmu):
    """The FMI 3.0 crane named as plant.fmu: the path of any FMI 3.0 plant."""
    resolved = check_plant(crane3_fmu, {}, {"M": 2.7}, 1e-3)
    assert resolved.fmi_version == 3 and len(resolved.roles) == 8
    sc = load_scenario(CONFIGS / "paper_fig4.yaml")
    sc = replace(sc, run=replace(sc.run, duration_s=1.0, settle_time_s=0.5))
    own = replace(sc, plant=replace(sc.plant, fmu=str(crane3_fmu),
                                    start_values=sc.plant.fmu_start_values()))
    assert np.array_equal(run_mil(own, crane_fmu).signals.array,
                          run_mil(sc, crane_fmu).signals.array)


def _slave(crane3_fmu, tmp_path, log: list):
    md = read_model_description(str(crane3_fmu))
    unzipped = fmpy.extract(str(crane3_fmu), unzipdir=str(tmp_path / "s"))
    slave = FMU3Slave(guid=md.instantiationToken, unzipDirectory=unzipped,
                      modelIdentifier="crane", instanceName="crane")
    slave.instantiate(logMessage=lambda env, status, category, message: log.append(
        (status, category.decode(), message.decode())))
    return slave, {v.name: v.valueReference for v in md.modelVariables}


def test_the_glue_checks_values_and_modes(crane3_fmu, tmp_path):
    log: list = []
    slave, vr = _slave(crane3_fmu, tmp_path, log)
    try:
        slave.enterInitializationMode(startTime=0.5)
        slave.exitInitializationMode()
        assert slave.getFloat64([vr["time"], vr["phi"]]) == [0.5, 0.2]
        with pytest.raises(Exception):
            slave.setFloat64([vr["payload_mass"]], [0.0])
        assert log[-1][1:] == ("logStatusError", "fmi3SetFloat64: payload_mass = 0 [kg] is "
                               "out of range, must be > 0; nothing was set.")
        with pytest.raises(Exception):
            slave.setFloat64([vr["M"]], [3.0])
        assert "fixed parameter" in log[-1][2]
        with pytest.raises(Exception):
            slave.setFloat64([vr["time"]], [1.0])
        assert "independent variable" in log[-1][2]
        slave.setFloat64([vr["force"]], [10.0])
        slave.doStep(0.5, 1e-3)
        assert slave.getFloat64([vr["time"]]) == [0.5 + 1e-3]
        assert slave.getFloat64([vr["x"]])[0] > 0.0
        assert slave.getInt32([vr["coriolis_form"]]) == [0]
    finally:
        slave.terminate()
        slave.freeInstance()


def test_crane_plant_steps_the_fmi3_crane_like_the_fmi2_one(crane_fmu, crane3_fmu):
    with CranePlant(crane_fmu, {}, 2.24) as two, CranePlant(crane3_fmu, {}, 2.24) as three:
        assert (two.fmi_version, three.fmi_version) == (2, 3)
        for k in range(200):
            assert two.outputs() == three.outputs()
            for plant in (two, three):
                plant.step(1e-3, 30.0 * np.sin(k / 20), 1.0, -0.5, 2.24)


@pytest.mark.skipif(shutil.which("ip") is None, reason="needs iproute2 for the namespace")
def test_a_real_time_run_of_the_fmi3_crane(tmp_path):
    import os

    if os.geteuid() != 0:
        pytest.skip("needs root for the private network namespace")
    sc = load_scenario(CONFIGS / "paper_fig4.yaml")
    sc = replace(fmi3(sc), run=replace(sc.run, duration_s=1.0, settle_time_s=0.5),
                 drive=replace(sc.drive, watchdog_cycles=20),
                 master=replace(sc.master, on_fault="recover"))
    r = run_hil(sc, resolve_bus("udp_multicast"), "realtime", tmp_path / "run")
    # (recover: a stall of a loaded host that trips a watchdog is recovered, and said so)
    assert r.summary["run"]["outcome"] in ("completed", "recovered"), r.summary["run"]
    assert r.summary["run"]["cycles"] + r.summary["timing"]["skipped_ticks"] == 1000
