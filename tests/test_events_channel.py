"""A node's loop never waits for the disk or shares its priority with what it starts.

Events go through a non-blocking pipe that the data writer drains (``EventChannel``): an
append to ext4 may wait for the journal for milliseconds, three periods of which trip the
drive's watchdog. And the processes a real-time node starts (the data writer, the recorder)
begin at SCHED_OTHER: at the loop's SCHED_FIFO priority on its CPU their start-up stalled the
loop for 145-250 ms.
"""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from hil.rundir.schema import DRIVE
from hil.rundir.sink import EventChannel, NodeSink

ROOT = Path(__file__).resolve().parents[1]


def lines(path: Path) -> list[dict]:
    return [json.loads(line) for line in path.read_text().splitlines()]


def test_events_reach_the_file_through_the_data_writer(tmp_path):
    with NodeSink(tmp_path, "drive", DRIVE.columns, 100) as sink:
        for k in range(2000):
            sink.event(k * 1e-3, k, "test", f"event {k}")
    got = lines(tmp_path / "drive_events.jsonl")
    assert [e["cycle"] for e in got] == list(range(2000))  # all, in order


def test_a_full_pipe_keeps_the_lines_and_a_gone_writer_sends_them_to_the_file(tmp_path):
    ch = EventChannel(tmp_path / "e.jsonl")
    reader = ch.pipe_fd
    ch.started = lambda: None  # keep our read end: nobody drains the pipe
    n = 0
    while not ch._pending:  # fill the pipe until a line must wait
        ch.append(0.0, n, "test", "x" * 200)
        n += 1
    waiting = len(ch._pending)
    for k in range(10):
        ch.append(0.0, n + k, "test", "y")
    assert len(ch._pending) == waiting + 10 and ch.dropped == 0  # nothing lost, no wait
    os.close(reader)  # the writer is gone: a broken pipe
    ch.pipe_fd = -1
    del ch.started
    ch.close(timeout_s=1.0)
    got = lines(tmp_path / "e.jsonl")
    # what was in the pipe died with its reader; everything that waited went to the file
    assert [e["cycle"] for e in got] == list(range(n - waiting, n + 10))


def test_a_long_event_is_cut_to_one_atomic_pipe_write(tmp_path):
    with NodeSink(tmp_path, "drive", DRIVE.columns, 100) as sink:
        sink.event(0.0, 0, "test", "z" * 10_000)
    (got,) = lines(tmp_path / "drive_events.jsonl")
    assert got["text"].endswith("...") and len(json.dumps(got)) + 1 <= 4096


@pytest.mark.skipif(os.geteuid() != 0, reason="SCHED_FIFO needs root")
def test_what_a_real_time_node_starts_runs_at_sched_other():
    child = ("import os\nfrom hil.cycle import try_realtime\nprint(try_realtime(10))\n"
             "import subprocess, sys\n"
             "print(subprocess.run([sys.executable, '-c', 'import os; "
             "print(os.sched_getscheduler(0))'], capture_output=True, text=True).stdout)\n"
             "print(os.sched_getscheduler(0) & ~os.SCHED_RESET_ON_FORK)\n")
    out = subprocess.run([sys.executable, "-c", child], cwd=ROOT, capture_output=True,
                         text=True, timeout=60).stdout.split()
    assert out[:3] == ["SCHED_FIFO", "priority", "10"]
    assert int(out[-2]) == os.SCHED_OTHER  # the child
    assert int(out[-1]) == os.SCHED_FIFO   # the node itself
