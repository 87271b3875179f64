"""A disk that fills mid-run keeps the recording too (issue 17, "A disk that fills mid-run
destroys the run": ``recording.rrd`` was one of the 0-byte files, beside ``signals.csv`` and
``frames.blf``). ``tests/test_full_disk.py`` checks the tables, the summary, ``signals.csv``
and the frame log of such a run; this checks its Rerun recording: the nodes' files are there,
Rerun reads them together, and each node's series holds the cycles it received before its
recorder stopped (for want of disk: ``recording stopped ... below the reserve``), from cycle 0
on without a hole: those rows were measured, and the reserve the recorder keeps is room for
them."""

import subprocess
import sys
import time

import numpy as np
import pytest

from hil.recording.layout import CONTROLLER_LAYOUT, DRIVE_LAYOUT
from hil.recording.rrd import read_recording
from hil.rundir.schema import RunDir
from test_full_disk import ROOT, SCENARIO, _fill, needs_root, small_disk  # noqa: F401


@needs_root
@pytest.mark.xfail(strict=True, reason="open (issue 17, item 3; hil/recording/recorder.py): "
                   "when the disk runs low the recorder stops (_follow returns) without sending "
                   "the rows it holds for its next block (up to SEND_ROWS = 5000 rows or SEND_S "
                   "= 5 s): on this 80 MiB disk it stopped at its first check (73 MB free, "
                   "below its 268 MB reserve) and drive.rrd and controller.rrd hold the events "
                   "only, no series, while the tables hold every row")
def test_a_disk_that_fills_mid_run_leaves_each_nodes_recording_readable(tmp_path, small_disk):
    cfg = tmp_path / "s.yaml"
    cfg.write_text(SCENARIO)
    out = small_disk / "run"
    proc = subprocess.Popen([sys.executable, "-m", "hil.cli", "run", str(cfg), "--out",
                             str(out), "--bus", "virtual", "--mode", "lockstep"],
                            cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    deadline = time.monotonic() + 120
    frames = out / "frames.blf"
    while not (frames.exists() and frames.stat().st_size > 100_000):
        assert proc.poll() is None and time.monotonic() < deadline, "the run did not start"
        time.sleep(0.02)
    _fill(small_disk)
    _, stderr = proc.communicate(timeout=300)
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
