"""A disk that fills mid-run keeps the recording too (issue 17, "A disk that fills mid-run
destroys the run": ``recording.rrd`` was one of the 0-byte files, beside ``signals.csv`` and
``frames.blf``). ``tests/test_full_disk.py`` checks the tables, the summary, ``signals.csv``
and the frame log of such a run; this checks its Rerun recording: the nodes' files are there,
Rerun reads them together, and each node's series holds the cycles it received before its
recorder stopped (for want of disk: ``recording stopped ... below the reserve``), from cycle 0
on without a hole: those rows were measured, and the reserve the recorder keeps is room for
them. On the small disk of the table tests the reserve is not met from the start; on a disk
with room above it that the test fills at once, the recorder meets a full disk itself."""

import subprocess
import sys
import time

import numpy as np
import pytest

from hil.recording.layout import CONTROLLER_LAYOUT, DRIVE_LAYOUT
from hil.recording.recorder import DISK_RESERVE_BYTES
from hil.recording.rrd import read_recording
from hil.rundir.schema import RunDir
from test_full_disk import ROOT, SCENARIO, _fill, needs_root, tmpfs, small_disk  # noqa: F401


# The recorder keeps DISK_RESERVE_BYTES (256 MiB) free: on small_disk (80 MiB) that is not
# met from the start, and each recorder sends the rows of its first check, then stops; on
# this disk it records until the test takes all the room at once.
ROOMY_MIB = DISK_RESERVE_BYTES // 2**20 + 128


@pytest.fixture
def roomy_disk(tmp_path):
    with tmpfs(tmp_path / "roomy", ROOMY_MIB) as mnt:
        yield mnt


def _run_and_fill(tmp_path, disk):
    """A lockstep run into ``disk``, filled once its frames flow; its stderr and its run
    directory."""
    cfg = tmp_path / "s.yaml"
    cfg.write_text(SCENARIO)
    out = disk / "run"
    proc = subprocess.Popen([sys.executable, "-m", "hil.cli", "run", str(cfg), "--out",
                             str(out), "--bus", "virtual", "--mode", "lockstep"],
                            cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    deadline = time.monotonic() + 120
    frames = out / "frames.blf"
    while not (frames.exists() and frames.stat().st_size > 100_000):
        assert proc.poll() is None and time.monotonic() < deadline, "the run did not start"
        time.sleep(0.02)
    _fill(disk)
    _, stderr = proc.communicate(timeout=300)
    return stderr, out


def _readable_from_cycle_0(stderr, out):
    assert "Traceback" not in stderr, stderr[-3000:]
    files = RunDir(out).recordings()
    assert [p.name for p in files] == ["drive.rrd", "controller.rrd"], (files, stderr[-2000:])
    sizes = {p.name: p.stat().st_size for p in files}
    rec = read_recording(files)
    for layout in (DRIVE_LAYOUT, CONTROLLER_LAYOUT):
        entity = "/" + layout[0][0]
        assert entity in rec, (entity, sizes, sorted(rec))
        cycles = rec[entity]["cycle"]
        assert len(cycles) > 0, entity
        assert np.array_equal(cycles, np.arange(len(cycles))), entity  # no hole, no repeat


@needs_root
def test_a_disk_that_fills_mid_run_leaves_each_nodes_recording_readable(tmp_path, small_disk):
    _readable_from_cycle_0(*_run_and_fill(tmp_path, small_disk))


@needs_root
def test_a_disk_above_the_reserve_filled_at_once_leaves_the_recording_readable(
        tmp_path, roomy_disk):
    # no room left for the rows held: the recording ends where the disk refused, said in one
    # line, and what was written before reads back
    stderr, out = _run_and_fill(tmp_path, roomy_disk)
    _readable_from_cycle_0(stderr, out)
    assert "recorder failed" not in stderr, stderr[-2000:]
