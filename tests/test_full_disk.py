"""A disk that fills mid-run loses nothing already measured (issue 17, item 3).

A short lockstep run on the virtual bus writes into a small tmpfs (you need root to mount
one); once its frames are flowing, the test fills the tmpfs with a file of its own. The run
must end with outcome ``failed`` and the cause in one line (no traceback), each node's table
must hold the rows it measured (the tables are inside their reservations), the summary and
``signals.csv`` must be written from what exists (their room is held from the start), and no
``*.tmp`` or reservation file may be left behind.
"""

import json
import os
import subprocess
import sys
import time
from contextlib import contextmanager
from pathlib import Path

import pytest

from hil.bus.canlog import read_log
from hil.rundir.files import read_node, read_signals
from hil.rundir.schema import NODES
from test_hil import udp_usable

ROOT = Path(__file__).resolve().parents[1]
TMPFS_MIB = 80  # above prepare_run_dir's 64 MiB, a few runs of 10 s at most
# 30 s of scenario: lockstep over UDP runs 3,000-5,000 cycles/s, and a run of 10 s was once
# over before the disk was filled (the run completed)
SCENARIO = "name: full-disk\nrun: {duration_s: 30.0, settle_time_s: 1.0}\n"

needs_root = pytest.mark.skipif(os.geteuid() != 0, reason="mounting a tmpfs needs root")
BUSES = ["virtual", pytest.param("udp_multicast", marks=pytest.mark.skipif(
    not udp_usable(), reason="needs iproute2 for the private network namespace"))]


@contextmanager
def tmpfs(path: Path, mib: int):
    """A tmpfs of ``mib`` MiB mounted at ``path`` (made here) while the block runs."""
    path.mkdir()
    subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={mib}m", "tmpfs", str(path)],
                   check=True)
    try:
        yield path
    finally:
        subprocess.run(["umount", "-l", str(path)], check=True)


@pytest.fixture
def small_disk(tmp_path):
    with tmpfs(tmp_path / "disk", TMPFS_MIB) as mnt:
        yield mnt


def _fill(directory: Path) -> None:
    """Writes into ``directory`` until the disk refuses."""
    with open(directory / "filler", "wb") as f:
        try:
            while True:
                f.write(b"\0" * (1 << 20))
                f.flush()
        except OSError:
            pass


@needs_root
@pytest.mark.parametrize("bus", BUSES)
def test_a_disk_that_fills_mid_run_ends_failed_with_every_measured_row_readable(
        tmp_path, small_disk, bus):
    """On the virtual bus the nodes and the logger are threads; over UDP they are processes,
    whose causes come from their stderr files on the full disk."""
    cfg = tmp_path / "s.yaml"
    cfg.write_text(SCENARIO)
    out = small_disk / "run"
    proc = subprocess.Popen([sys.executable, "-m", "hil.cli", "run", str(cfg), "--out",
                             str(out), "--bus", bus, "--mode", "lockstep"],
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
    assert proc.returncode != 0
    summary = json.loads((out / "summary.json").read_text())
    run = summary["run"]
    assert run["outcome"] == "failed"
    assert "No space left on device" in run["reason"] and "\n" not in run["reason"]
    assert "no message" not in run["reason"]  # every process told its cause
    errors = [ln for ln in stderr.splitlines() if ln.startswith("error")]
    assert len(errors) <= 1, stderr[-3000:]
    signals = read_signals(out / "signals.csv")
    assert len(signals.array) > 0
    for node in NODES:
        table = read_node(out, node).table
        assert table is not None and len(table.array) > 0, node
    controller_rows = len(read_node(out, "controller").table.array)
    assert controller_rows >= len(signals.array)  # every measured row is there
    assert len(read_log(frames)) > 0  # the log up to its last complete container
    left = [p.name for p in out.iterdir() if p.name.endswith((".tmp", ".reserve"))]
    assert not left, left
