"""Streaming run data: the ring and its readers, the Arrow stream files, the data writer and
its disk reservation; nothing lost when a process dies, memory flat on the node's side."""

import errno
import json
import os
import signal
import subprocess
import sys
import time
import tracemalloc
from pathlib import Path

import numpy as np
import pytest

from leaks import children

from hil.errors import DiskSpaceError, RunDirError
from hil.rundir.files import read_node, write_node
from hil.rundir.ring import Ring, RingReader
from hil.rundir.schema import CONTROLLER, DRIVE, UNITS, RunDir, Schema, Table
from hil.rundir.sink import NodeSink
from hil.rundir.stream import EOS, StreamFile, read_stream, reserve_bytes, write_table

ROOT = Path(__file__).resolve().parents[1]
COLS = ("seq", "t", "x")




@pytest.fixture(autouse=True)
def no_leaks():
    """Fails a test that leaves a child process (a writer, a recorder) behind."""
    before = children()
    yield
    deadline = time.monotonic() + 5
    while (children() - before) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not (children() - before), "a child process was leaked"


def _rows(start: int, stop: int) -> list[tuple[float, float, float]]:
    return [(k, k * 1e-3, 0.5 * k) for k in range(start, stop)]


# -- the ring ------------------------------------------------------------------------------
def test_each_reader_keeps_its_own_position():
    ring = Ring(COLS, capacity=8)
    try:
        a, b = RingReader(ring.fd), RingReader(ring.fd)
        for row in _rows(0, 5):
            ring.record(row)
        assert a.read()[:, 0].tolist() == [0, 1, 2, 3, 4]
        for row in _rows(5, 7):
            ring.record(row)
        assert a.read()[:, 0].tolist() == [5, 6]
        assert b.read()[:, 0].tolist() == list(range(7))  # b had read nothing yet
        assert a.read().shape == (0, 3) and a.lost == b.lost == 0
        assert np.array_equal(b.read(), np.empty((0, 3)))
    finally:
        ring.release()


def test_a_reader_that_falls_behind_counts_what_it_lost():
    ring = Ring(COLS, capacity=4)
    try:
        slow, fast = RingReader(ring.fd), RingReader(ring.fd)
        for row in _rows(0, 10):
            ring.record(row)
            fast.read()
        # rows 0..5 were overwritten; row 6's slot is the next the node writes: not trusted
        assert slow.read()[:, 0].tolist() == [7, 8, 9]
        assert (slow.lost, slow.done) == (7, 10)
        assert fast.lost == 0 and fast.done == 10
        for row in _rows(10, 12):
            ring.record(row)
        assert slow.read()[:, 0].tolist() == [10, 11] and slow.lost == 7
    finally:
        ring.release()


def test_a_read_that_wraps_around_keeps_the_order():
    ring = Ring(COLS, capacity=8)
    try:
        reader = RingReader(ring.fd)
        for row in _rows(0, 6):
            ring.record(row)
        reader.read()
        for row in _rows(6, 12):
            ring.record(row)
        block = reader.read()
        assert block[:, 0].tolist() == list(range(6, 12))
        assert np.array_equal(block[:, 2], 0.5 * np.arange(6, 12))
    finally:
        ring.release()


def test_counters_reach_the_header_every_snapshot_and_at_close():
    class Report:
        syncs = 0
        misses = 0

    report = Report()
    ring = Ring(COLS, capacity=64, snapshot_rows=10)
    try:
        reader = RingReader(ring.fd)
        assert reader.counters() == {}
        ring.watch(report, ("syncs", "misses"))
        for k, row in enumerate(_rows(0, 15)):
            report.syncs = k + 1
            ring.record(row)
        assert reader.counters() == {"syncs": 10, "misses": 0}  # as of row 10
        report.misses = 3
        ring.close()
        assert reader.closed and reader.counters() == {"syncs": 15, "misses": 3}
    finally:
        ring.release()


def test_recording_a_row_allocates_nothing_that_stays():
    """20000 record calls on the node's side: memory stays flat (a list of rows would grow
    by ~100 bytes a row)."""
    ring = Ring(CONTROLLER.columns, capacity=1024)
    row = tuple(float(i) for i in range(len(CONTROLLER.columns)))
    try:
        for _ in range(2000):  # warm-up: first calls may cache things
            ring.record(row)
        tracemalloc.start()
        before, _ = tracemalloc.get_traced_memory()
        tracemalloc.reset_peak()
        for _ in range(20000):
            ring.record(row)
        after, peak = tracemalloc.get_traced_memory()
        tracemalloc.stop()
        assert after - before < 512, after - before
        assert peak - before < 4096, peak - before  # not even temporarily
    finally:
        ring.release()


# -- the stream files ----------------------------------------------------------------------
def _blocks(n_blocks=4, rows=50, ncols=3):
    return [np.column_stack([np.arange(b * rows, (b + 1) * rows, dtype=float)]
                            + [np.random.default_rng(b).normal(size=rows)
                               for _ in range(ncols - 1)])
            for b in range(n_blocks)]


def _write(path: Path, blocks, columns=COLS, close=True) -> list[int]:
    """Writes the blocks; returns the file offset after the schema and after each block."""
    fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_TRUNC, 0o644)
    try:
        f = StreamFile(fd, "drive", columns)
        ends = [f.offset]
        for b in blocks:
            f.write(b)
            ends.append(f.offset)
        if close:
            os.ftruncate(fd, f.close())
    finally:
        os.close(fd)
    return ends


def test_a_closed_stream_reads_back_complete_with_its_metadata(tmp_path):
    import pyarrow as pa
    import pyarrow.ipc as ipc

    blocks = _blocks()
    _write(tmp_path / "drive.arrow", blocks, columns=("seq", "t", "phi"))
    content = read_stream(tmp_path / "drive.arrow")
    assert content.complete
    assert np.array_equal(content.table.array, np.concatenate(blocks))
    assert content.table.columns == ("seq", "t", "phi")
    assert content.units == {"t": "s", "phi": "rad"}
    # an ordinary Arrow IPC stream, one record batch per block
    with pa.memory_map(str(tmp_path / "drive.arrow")) as src:
        reader = ipc.open_stream(src)
        assert reader.schema.metadata[b"node"] == b"drive"
        assert json.loads(reader.schema.metadata[b"columns"]) == ["seq", "t", "phi"]
        assert [b.num_rows for b in reader] == [50, 50, 50, 50]


def test_a_file_cut_anywhere_reads_up_to_its_last_complete_block(tmp_path):
    blocks = _blocks()
    full = tmp_path / "full.arrow"
    ends = _write(full, blocks)
    data = full.read_bytes()
    cut = tmp_path / "cut.arrow"
    for size in sorted({*range(0, len(data), 97), *ends, *(e - 1 for e in ends),
                        len(data) - len(EOS)}):
        cut.write_bytes(data[:size])
        content = read_stream(cut)
        whole = sum(1 for e in ends[1:] if e <= size)
        if size < ends[0]:
            assert content.table is None, size
            continue
        assert not content.complete, size
        assert np.array_equal(content.table.array,
                              np.concatenate(blocks[:whole]) if whole else np.empty((0, 3))), size


def test_a_crash_inside_a_reserved_file_never_reads_a_half_written_block(tmp_path, monkeypatch):
    """The space is reserved (zeros) before the writer starts: a writer killed in the middle
    of a block must not leave a block that reads as zeros. Each message's prefix is written
    last, so every crash point reads as the blocks finished before it."""
    blocks = _blocks(3)
    calls = []
    real = os.pwrite
    monkeypatch.setattr(os, "pwrite", lambda fd, data, off: calls.append(1) or real(fd, data,
                                                                                    off))
    ends = _write(tmp_path / "count.arrow", blocks)
    n_calls = len(calls)

    class Crash(Exception):
        pass

    for crash_at in range(n_calls):
        path = tmp_path / f"crash{crash_at}.arrow"
        fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_TRUNC, 0o644)
        os.posix_fallocate(fd, 0, 1 << 16)
        made = []

        def pwrite(fd_, data, off, made=made, crash_at=crash_at):
            if len(made) == crash_at:
                n = real(fd_, bytes(data)[: len(data) // 2], off)  # half of it, then dead
                raise Crash(n)
            made.append(1)
            return real(fd_, data, off)

        monkeypatch.setattr(os, "pwrite", pwrite)
        with pytest.raises(Crash):
            f = StreamFile(fd, "drive", COLS)
            for b in blocks:
                f.write(b)
            f.close()
        monkeypatch.setattr(os, "pwrite", real)
        os.close(fd)
        content = read_stream(path)
        assert not content.complete
        if content.table is None:
            continue  # the schema itself was not finished
        rows = len(content.table)
        assert rows % 50 == 0 and rows <= 150, (crash_at, rows)
        assert np.array_equal(content.table.array, np.concatenate(blocks)[:rows]), crash_at
    assert ends and n_calls >= 8


def test_reservation_covers_what_a_table_needs(tmp_path):
    """Random values: what compression cannot shrink, the most a table can need."""
    rng = np.random.default_rng(7)
    for columns, rows in ((DRIVE.columns, 3000), (CONTROLLER.columns + ("a",) * 24, 3000)):
        blocks = [rng.standard_normal((100, len(columns))) for _ in range(rows // 100)]
        ends = _write(tmp_path / "t.arrow", blocks, columns=tuple(f"c{i}" for i in
                                                                  range(len(columns))))
        assert ends[-1] + len(EOS) <= reserve_bytes(len(columns), rows)
        assert reserve_bytes(len(columns), rows) < 1.5 * (ends[-1] + len(EOS))


def test_whole_tables_and_old_npz_tables_read_back(tmp_path):
    table = Table(Schema("drive", COLS), np.column_stack([np.arange(5.0)] * 3))
    write_node(tmp_path, "drive", table, [(1.0, 0.0, "state", "up")], {"syncs": 5})
    out = read_node(tmp_path, "drive")
    assert out.complete and np.array_equal(out.table.array, table.array)
    assert out.events == [{"wall": 1.0, "t": 0.0, "kind": "state", "text": "up"}]
    assert out.counters == {"syncs": 5}
    np.savez(tmp_path / "controller.npz", rows=table.array, columns=np.array(COLS))
    old = read_node(tmp_path, "controller")  # a run directory from before the Arrow files
    assert np.array_equal(old.table.array, table.array) and old.table.columns == COLS
    write_table(tmp_path / "x.arrow", "x", table)
    assert read_stream(tmp_path / "x.arrow").complete


def test_an_event_line_cut_short_is_dropped_only_at_the_end(tmp_path):
    (tmp_path / "drive_events.jsonl").write_text('{"t": 0, "kind": "a", "text": ""}\n{"t": 1, "ki')
    assert [e["kind"] for e in read_node(tmp_path, "drive").events] == ["a"]
    (tmp_path / "drive_events.jsonl").write_text('{"t": 0, "ki\n{"t": 1, "kind": "b"}\n')
    with pytest.raises(RunDirError, match="drive_events.jsonl:1"):
        read_node(tmp_path, "drive")


def test_units_name_real_columns():
    assert set(UNITS) <= set(DRIVE.columns) | set(CONTROLLER.columns)


# -- the data writer: a process per node ---------------------------------------------------
NODE = """
import json, sys, time
from pathlib import Path
from hil.rundir.schema import DRIVE
from hil.rundir.sink import NodeSink

class Report:
    syncs = 0
    misses = 0

out, n, mode = Path(sys.argv[1]), int(sys.argv[2]), sys.argv[3]
report = Report()
sink = NodeSink(out, "drive", DRIVE.columns, n)
sink.watch(report, ("syncs", "misses"))
consumers = {"writer": sink.writer.pid}
if mode == "recorded":
    from hil.recording.recorder import Recorder

    rec = Recorder(sink.ring, out / "drive.rrd", "rid", "drive", out / "drive_events.jsonl")
    sink.attach(rec)
    consumers["recorder"] = rec.pid
print(json.dumps(consumers), flush=True)
row = [0.0] * len(DRIVE.columns)
for k in range(n):
    row[0], row[1], row[2] = k, k * 1e-3, 0.5 * k
    report.syncs = k + 1
    sink.record(row)
    if k == 10:
        report.misses += 1
        sink.event(k * 1e-3, k, "deadline_miss", "test event")
    if mode == "recorded":
        time.sleep(1e-3)
print("recorded", flush=True)
if mode == "sleep":
    time.sleep(60)  # to be killed
try:
    sink.close()
    print("closed", flush=True)
except Exception as exc:
    print(f"close: {exc.__class__.__name__}: {exc}", flush=True)
"""


def _node(out: Path, n: int, mode: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-c", NODE, str(out), str(n), mode], cwd=ROOT,
                            stdout=subprocess.PIPE, text=True)


def _wait_for_complete(out: Path, node: str = "drive", timeout_s: float = 30.0):
    deadline = time.monotonic() + timeout_s
    while not (o := read_node(out, node)).complete and time.monotonic() < deadline:
        time.sleep(0.1)
    return o


def test_a_node_killed_by_sigkill_leaves_its_table_events_and_counters(tmp_path):
    node = _node(tmp_path, 2500, "sleep")
    json.loads(node.stdout.readline())
    assert node.stdout.readline().strip() == "recorded"
    node.send_signal(signal.SIGKILL)
    node.wait()
    out = _wait_for_complete(tmp_path)  # the writer notices, writes the ring, closes
    assert out.complete, "drive.arrow was not closed after its node died"
    assert np.array_equal(out.table["seq"], np.arange(2500))
    assert np.array_equal(out.table["x"], 0.5 * np.arange(2500))
    assert [e["kind"] for e in out.events] == ["deadline_miss"]
    assert out.events[0]["cycle"] == 10
    # as the node last copied them: at its event, and every 1000 rows (not at its death)
    assert out.counters == {"syncs": 2000, "misses": 1, "realtime": "", "final": False}
    # the reservation's unused rest was released
    assert (tmp_path / "drive.arrow").stat().st_size < reserve_bytes(len(DRIVE.columns), 2500)
    assert (tmp_path / "drive.arrow").read_bytes().endswith(EOS)


@pytest.mark.parametrize("victim", ["recorder", "writer"])
def test_killing_one_consumer_affects_neither_the_node_nor_the_other(tmp_path, victim):
    from hil.recording.rrd import read_recording

    node = _node(tmp_path, 2000, "recorded")
    pids = json.loads(node.stdout.readline())
    deadline = time.monotonic() + 30  # into the run: the writer has written a block
    while time.monotonic() < deadline and not len(getattr(read_node(tmp_path, "drive").table,
                                                          "array", ())):
        time.sleep(0.05)
    os.kill(pids[victim], signal.SIGKILL)
    assert node.stdout.readline().strip() == "recorded"  # the node went on to the end
    last = node.stdout.readline().strip()
    assert node.wait(60) == 0
    table = read_node(tmp_path, "drive")
    if victim == "recorder":
        assert last.startswith("close: RecordingError: the drive recorder failed (exit code -9)")
        assert table.complete and np.array_equal(table.table["seq"], np.arange(2000))
        assert [e["kind"] for e in table.events] == ["deadline_miss"]
    else:
        assert last.startswith("close: RunDirError: the drive data writer failed (exit code -9)")
        assert not table.complete  # read up to its last block, what the writer had written
        assert 0 < len(table.table) < 2000
        assert np.array_equal(table.table["seq"], np.arange(len(table.table)))
        rec = read_recording(tmp_path / "drive.rrd")
        assert np.array_equal(rec["/plant/x"]["cycle"], np.arange(2000))


def _batch_rows(path: Path) -> list[int]:
    import pyarrow as pa
    import pyarrow.ipc as ipc

    with pa.memory_map(str(path)) as src:
        return [b.num_rows for b in ipc.open_stream(src)]


def _rows_written(path: Path) -> int:
    from hil.rundir.stream import read_stream

    try:
        content = read_stream(path)
    except Exception:  # noqa: BLE001 - not even a schema yet
        return 0
    return len(content.table) if content.table is not None else 0


def test_blocks_are_1000_rows_or_half_a_second_whichever_comes_first(tmp_path):
    row = tuple(range(len(DRIVE.columns)))
    with NodeSink(tmp_path / "fast", "drive", DRIVE.columns, 3500) as sink:
        for _ in range(3500):  # a burst: blocks by rows
            sink.record(row)
    fast = _batch_rows(tmp_path / "fast" / "drive.arrow")
    assert sum(fast) == 3500 and max(fast) == 1000 and len(fast) <= 5, fast
    with NodeSink(tmp_path / "slow", "drive", DRIVE.columns, 200) as sink:
        sink.record(row)  # the writer is up once it wrote this row's block (after 0.5 s)
        deadline = time.monotonic() + 60
        while not _rows_written(tmp_path / "slow" / "drive.arrow"):
            assert time.monotonic() < deadline, "the data writer never wrote a block"
            time.sleep(0.05)
        for _ in range(159):  # 100 rows a second: blocks by time
            sink.record(row)
            time.sleep(0.01)
    slow = _batch_rows(tmp_path / "slow" / "drive.arrow")
    # the first row's block, then blocks by time while the 159 rows take 1.59 s or more: the
    # writer wrote some before the close (how many: the machine's wake-ups)
    assert sum(slow) == 160 and slow[0] == 1 and max(slow) < 159, slow


def test_a_sink_without_its_writer_fails_loudly_at_close(tmp_path):
    sink = NodeSink(tmp_path, "drive", DRIVE.columns, 100)
    sink.record(tuple(range(len(DRIVE.columns))))
    os.kill(sink.writer.pid, signal.SIGKILL)
    with pytest.raises(RunDirError, match="data writer failed"):
        sink.close()


# -- the disk reservation ------------------------------------------------------------------
def _tmpfs(tmp_path, name: str, size: str):
    """A tmpfs of ``size`` mounted under ``tmp_path`` (root only), unmounted afterwards."""
    mnt = tmp_path / name
    mnt.mkdir()
    proc = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(mnt)],
                          capture_output=True, text=True)
    if proc.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {proc.stderr.strip()}")
    try:
        yield mnt
    finally:
        subprocess.run(["umount", "--lazy", str(mnt)], check=True)


@pytest.fixture
def tiny_fs(tmp_path):
    """A 1 MB tmpfs."""
    yield from _tmpfs(tmp_path, "tiny", "1m")


def test_the_reservation_fails_before_anything_runs_on_a_tiny_filesystem(tiny_fs):
    need = reserve_bytes(len(CONTROLLER.columns), 100000) / 1e6
    with pytest.raises(DiskSpaceError, match=rf"not enough disk space for the controller's "
                                             rf"data in .*: it needs {need:.1f} MB, 1\.0 MB free"):
        NodeSink(tiny_fs, "controller", CONTROLLER.columns, 100000)
    assert list(tiny_fs.iterdir()) == []  # nothing left behind, no process started
    with NodeSink(tiny_fs, "drive", DRIVE.columns, 2000) as sink:
        sink.record(tuple(range(len(DRIVE.columns))))  # a small table fits
    assert len(read_node(tiny_fs, "drive").table) == 1


@pytest.fixture
def small_fs(tmp_path):
    """A 100 MB tmpfs: past the run directory's 64 MiB floor, short of what a 20-minute
    run's tables need."""
    yield from _tmpfs(tmp_path, "small", "100m")


def test_a_run_on_a_full_disk_is_one_error_line_and_runs_nothing(small_fs):
    cfg = small_fs.parent / "sc.yaml"
    cfg.write_text("run: {duration_s: 1200.0, settle_time_s: 1.0}\n")
    proc = subprocess.run([sys.executable, "-m", "hil.cli", "run", str(cfg), "--out",
                           str(small_fs / "run"), "--bus", "virtual", "--mode", "lockstep"],
                          cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 1
    lines = proc.stderr.strip().splitlines()
    assert lines[-1].startswith("error: not enough disk space for the drive's data in ")
    assert "Traceback" not in proc.stderr
    assert not (small_fs / "run" / "drive.arrow").exists()


def test_a_simulated_fallocate_failure_is_a_disk_space_error(tmp_path, monkeypatch):
    def no_space(fd, offset, length):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(os, "posix_fallocate", no_space)
    with pytest.raises(DiskSpaceError, match=r"drive's data .* \(No space left on device\)"):
        NodeSink(tmp_path, "drive", DRIVE.columns, 1000)
    assert not (tmp_path / "drive.arrow").exists()


def test_without_fallocate_the_free_space_is_checked(tmp_path, monkeypatch):
    import shutil
    from collections import namedtuple

    def unsupported(fd, offset, length):
        raise OSError(errno.EOPNOTSUPP, os.strerror(errno.EOPNOTSUPP))

    monkeypatch.setattr(os, "posix_fallocate", unsupported)
    NodeSink(tmp_path, "drive", DRIVE.columns, 1000).close()  # enough space: no error
    usage = namedtuple("usage", "total used free")
    monkeypatch.setattr(shutil, "disk_usage", lambda path: usage(10**6, 10**6 - 1000, 1000))
    with pytest.raises(DiskSpaceError, match="it needs .* MB, 0.0 MB free"):
        NodeSink(tmp_path, "drive", DRIVE.columns, 1000)


# -- in a run ------------------------------------------------------------------------------
def test_a_run_without_recording_still_has_its_tables(tmp_path):
    from dataclasses import replace

    from hil.bus.transport import resolve_bus
    from hil.config.scenario import load_scenario
    from hil.runs.orchestrator import run_hil

    s = load_scenario(ROOT / "configs" / "paper_fig3.yaml")
    s = replace(s, run=replace(s.run, duration_s=1.0, settle_time_s=0.5))
    r = run_hil(s, resolve_bus("virtual"), "lockstep", tmp_path, record=False)
    assert RunDir(tmp_path).recordings() == [] and not (tmp_path / "drive.rrd").exists()
    for node in ("drive", "controller"):
        out = read_node(tmp_path, node)
        assert out.complete and len(out.table) == 1000, node
        assert out.counters["final"] is True
    drive = read_node(tmp_path, "drive").table
    assert np.array_equal(drive["x"], r.signals["x"])
    assert any(e["kind"] == "state" for e in read_node(tmp_path, "drive").events)


def test_a_controller_killed_before_the_settle_time_still_gives_a_summary(tmp_path):
    """Its table now survives the kill: 300 cycles, all before t = settle_time_s."""
    from hil.config.scenario import load_scenario
    from hil.rundir.summary import hil_summary

    s = load_scenario(ROOT / "configs" / "paper_fig3.yaml")  # settles at 6 s
    for node, schema, n in (("drive", DRIVE, 3000), ("controller", CONTROLLER, 300)):
        rows = np.zeros((n, len(schema.columns)))
        rows[:, 0], rows[:, 1] = np.arange(n), np.arange(n) * 1e-3
        write_node(tmp_path, node, Table(schema, rows), [], {})
    _, summary = hil_summary(tmp_path, s, mode="realtime", bus="test", wall_s=3.0,
                             failures=["controller exited with -9"])
    c = summary["control"]
    assert np.isnan(c["max_abs_error_after_settle_m"]) and np.isnan(
        c["max_abs_sway_after_settle_rad"])  # not measured: null in summary.json
    assert c["final_error_m"] == 0.0 and summary["run"]["cycles"] == 300



def test_the_writer_says_when_it_has_started_and_a_gone_one_never_does(tmp_path):
    with NodeSink(tmp_path / "up", "drive", DRIVE.columns, 10) as sink:
        assert sink.writer.wait_ready(60.0)
        sink.record(tuple(range(len(DRIVE.columns))))
    assert len(read_node(tmp_path / "up", "drive").table) == 1
    sink = NodeSink(tmp_path / "gone", "drive", DRIVE.columns, 10)
    os.kill(sink.writer.pid, signal.SIGKILL)
    assert not sink.writer.wait_ready(60.0)  # (its pipe ends: at once)
    with pytest.raises(RunDirError, match="data writer failed"):
        sink.close()


def test_a_lockstep_ring_holds_the_whole_run_up_to_its_bound():
    from dataclasses import replace

    from hil.config.scenario import RunParams, Scenario
    from hil.rundir.ring import DEFAULT_CAPACITY
    from hil.runs.assembly import LOCKSTEP_RING_ROWS, expected_rows, ring_rows

    def scenario(seconds):
        return replace(Scenario(), run=RunParams(duration_s=seconds, settle_time_s=0.0))

    assert ring_rows(scenario(60.0), "realtime") == DEFAULT_CAPACITY
    assert ring_rows(scenario(5.0), "lockstep") == DEFAULT_CAPACITY
    assert ring_rows(scenario(60.0), "lockstep") == expected_rows(scenario(60.0)) > 60_000
    assert ring_rows(scenario(3600.0), "lockstep") == LOCKSTEP_RING_ROWS
