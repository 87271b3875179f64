"""What the bench writes, read by tools we did not write: fmpy builds and validates the FMU
from its sources, python-can's ``can.logconvert`` converts the CAN log, cantools decodes it
with the shipped DBC, and ``rerun rrd verify`` loads the recording."""

from __future__ import annotations

import shutil
import subprocess
import sys
import zipfile
from dataclasses import replace
from pathlib import Path

import can
import cantools
import fmpy
import numpy as np
import pytest

from hil.bus.transport import resolve_bus
from hil.config.scenario import load_scenario
from hil.recording.rrd import rerun_cli, rerun_env
from hil.rundir.files import read_node
from hil.rundir.schema import RunDir
from hil.runs.orchestrator import run_hil

ROOT = Path(__file__).resolve().parents[1]
FMPY = str(Path(sys.executable).with_name("fmpy"))


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory) -> Path:
    """A short lockstep HIL run on the virtual bus, with its CAN log and recording."""
    base = load_scenario(ROOT / "configs" / "paper_fig4.yaml")
    sc = replace(base, run=replace(base.run, duration_s=1.0, settle_time_s=0.5))
    out = tmp_path_factory.mktemp("tools") / "run"
    result = run_hil(sc, resolve_bus("virtual"), "lockstep", out)
    assert result.summary["run"]["outcome"] == "completed"
    return out


def _without_binaries(src: Path, dst: Path) -> None:
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w", zipfile.ZIP_DEFLATED) as zout:
        for item in zin.infolist():
            if not item.filename.startswith("binaries/"):
                zout.writestr(item, zin.read(item))


def _simulate(fmu: Path) -> np.ndarray:
    t = np.arange(0.0, 2.0, 0.01)
    force = np.array(list(zip(t, 20.0 * np.sin(2 * np.pi * t))),
                     dtype=[("time", float), ("force", float)])
    return fmpy.simulate_fmu(str(fmu), stop_time=2.0, output_interval=1e-3, input=force)


def test_fmpy_validates_the_fmu(crane_fmu):
    proc = subprocess.run([FMPY, "validate", str(crane_fmu)], capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "No problems found" in proc.stdout


@pytest.mark.skipif(shutil.which("cmake") is None, reason="fmpy compile needs cmake")
def test_fmpy_compile_builds_the_same_plant_from_the_fmus_sources(crane_fmu, tmp_path):
    """The FMU is a source FMU too: with its binary removed, ``fmpy compile`` (cmake) builds
    one from ``sources/`` as ``modelDescription.xml`` lists them; it computes the same
    trajectories, bit for bit, as the binary the bench builds."""
    rebuilt = tmp_path / "crane.fmu"
    _without_binaries(crane_fmu, rebuilt)
    with zipfile.ZipFile(rebuilt) as z:
        assert not [n for n in z.namelist() if n.startswith("binaries/")]
    proc = subprocess.run([FMPY, "compile", str(rebuilt)], capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    with zipfile.ZipFile(rebuilt) as z:
        assert "binaries/linux64/crane.so" in z.namelist()
    ours, theirs = _simulate(crane_fmu), _simulate(rebuilt)
    assert len(ours) == len(theirs) > 1000
    assert np.ptp(ours["x"]) > 0.01  # the force moved the trolley
    for name in ("x", "phi", "x_dot", "phi_dot"):
        assert np.array_equal(ours[name], theirs[name]), name


def test_can_logconvert_reads_the_can_log(run_dir, tmp_path):
    """python-can's own converter turns frames.blf into an ASC log with every frame."""
    asc = tmp_path / "frames.asc"
    proc = subprocess.run([sys.executable, "-m", "can.logconvert", str(run_dir / "frames.blf"),
                           str(asc)], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    with can.BLFReader(str(run_dir / "frames.blf")) as reader:
        blf = list(reader)
    with can.ASCReader(str(asc)) as reader:
        converted = list(reader)
    assert len(blf) > 3000  # SYNC, two TPDOs and an RPDO per cycle for 1000 cycles
    assert [(m.arbitration_id, bytes(m.data)) for m in converted] == \
        [(m.arbitration_id, bytes(m.data)) for m in blf]


def test_cantools_decodes_the_log_with_the_shipped_dbc(run_dir):
    """configs/crane.dbc decodes the drive's TPDOs into the positions the drive recorded."""
    db = cantools.database.load_file(str(ROOT / "configs" / "crane.dbc"))
    tpdo = next(m for m in db.messages if m.frame_id == 0x181)
    with can.BLFReader(str(run_dir / "frames.blf")) as reader:
        frames = [m for m in reader if m.arbitration_id == 0x181]
    position = [s.name for s in tpdo.signals if "osition" in s.name]
    assert len(position) == 1, [s.name for s in tpdo.signals]
    decoded = np.array([db.decode_message(0x181, bytes(m.data))[position[0]]
                        for m in frames], dtype=float)
    # the controller's x_meas are these frames as it decoded them, one per cycle: a run of
    # the log's TPDOs in order (those of the start-up and the stop sequence around it)
    x_meas = read_node(run_dir, "controller").table["x_meas"]
    n = len(x_meas)
    offsets = [i for i in range(len(decoded) - n + 1)
               if np.allclose(decoded[i:i + n], x_meas, rtol=0, atol=1e-9)]
    assert len(offsets) >= 1, "the controller's positions are not a run of the log's TPDOs"
    assert np.ptp(x_meas) > 0.05  # the trolley moved: the comparison says something


@pytest.mark.parametrize("node", ["drive", "controller"])
def test_rerun_rrd_verify_loads_the_recording(run_dir, node):
    path = RunDir(run_dir).node_recording(node)
    assert path in RunDir(run_dir).recordings()
    proc = subprocess.run([rerun_cli(), "rrd", "verify", str(path)],
                          capture_output=True, text=True, env=rerun_env(), timeout=300)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    assert "verified without error" in proc.stdout + proc.stderr
