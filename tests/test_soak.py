"""The soak's RSS sampling and its table (the soak itself is not in the suite: it runs for
minutes; ``crane-hil soak --minutes 0.2`` is its smoke test)."""

import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from hil import cli
from hil.errors import ConfigError
from hil.runs.soak import (RssSampler, descendants, parse_stat, process_label, rss_rows,
                           rss_table, soak_scenario, verdict, verdict_line, vm_rss_kb)

# The child allocates and touches 40 MB, starts a grandchild, and waits.
CHILD = ("import subprocess, sys, time\n"
         "g = subprocess.Popen(['sleep', '30'])\n"
         "block = b'x' * 40_000_000\n"
         "print(g.pid, flush=True)\n"
         "time.sleep(30)\n")


def test_parse_stat_with_an_awkward_name():
    rest = " ".join(["S", "77"] + [str(i) for i in range(5, 22)] + ["123456"] + ["0"] * 30)
    assert parse_stat(f"4242 (a (b) c) {rest}") == (4242, 77, 123456)
    assert parse_stat(open("/proc/self/stat").read())[:2] == (os.getpid(), os.getppid())


def test_vm_rss_and_descendants():
    assert vm_rss_kb("Name:\tpython\nVmPeak:\t 9000 kB\nVmRSS:\t   51234 kB\n") == 51234
    assert vm_rss_kb("Name:\tdefunct\nState:\tZ (zombie)\n") is None
    parents = {10: 1, 11: 10, 12: 11, 13: 10, 20: 1, 21: 20}
    assert descendants(10, parents) == {10, 11, 12, 13}
    assert descendants(99, parents) == {99}


@pytest.mark.parametrize("argv, label", [
    (["/venv/bin/python", "-m", "hil.cli", "run", "s.yaml", "--out", "d"], "crane-hil run"),
    (["/venv/bin/python", "/venv/bin/crane-hil", "--debug", "run", "s.yaml"], "crane-hil run"),
    (["python3", "-m", "hil.cli", "drive", "s.yaml", "--bus", "b.yaml"], "drive"),
    (["python3", "-m", "hil.cli", "controller", "s.yaml"], "controller"),
    (["python3", "-m", "hil.cli", "log", "--bus", "b.yaml", "--out", "f.blf"], "logger"),
    (["python3", "-m", "hil.recording.recorder", '{"node": "drive", "ring": "/x"}'],
     "drive recorder"),
    (["python3", "-m", "hil.recording.recorder", "not json"], "recorder"),
    (["ip", "netns", "add", "crane-hil-1-0"], "ip"),
    ([], "?"),
])
def test_process_label(argv, label):
    assert process_label(argv) == label


def series(*processes):
    """{(pid, start): (label, points)} of (label, MB at each second) with a 1 s sampling."""
    return {(100 + i, 0): (label, [(float(k + i), mb) for k, mb in enumerate(values)])
            for i, (label, values) in enumerate(processes)}


def test_rss_rows_start_after_the_warmup_and_extrapolate():
    flat = ("drive", [30.0] * 10 + [50.0] + [50.0] * 50)  # grows in the warm-up only: flat
    leaky = ("controller", [60.0 + k / 2 for k in range(61)])  # 0.5 MB/s = 1800 MB/h
    merge = ("rerun", [400.0 + k * 50 for k in range(15)])  # lives 14 s, at the end
    rows, short = rss_rows(series(flat, leaky, ("ip", [1.0, 1.0]), merge), warmup_s=10,
                           judged_span_s=30)
    assert short == ["ip"]
    drive, ctrl, rerun = rows
    assert drive["judged"] and ctrl["judged"] and not rerun["judged"]
    assert rerun["growth_mb"] == 200.0 and rerun["max_mb"] == 1100.0
    assert (drive["start_mb"], drive["end_mb"], drive["max_mb"]) == (50.0, 50.0, 50.0)
    assert drive["growth_mb"] == 0 and drive["ok"] and drive["span_s"] == 50
    assert ctrl["start_mb"] == 65.0 and ctrl["growth_mb"] == 25.0
    assert ctrl["mb_per_hour"] == pytest.approx(1800.0) and not ctrl["ok"]
    slow = ("logger", [40.0 + k * 0.033 for k in range(61)])  # 19.8 MB per 10 min
    fast = ("logger", [40.0 + k * 0.034 for k in range(61)])  # 20.4 MB per 10 min
    assert rss_rows(series(slow))[0][0]["ok"] and not rss_rows(series(fast))[0][0]["ok"]


def test_rss_rows_end_with_the_control_loop():
    # grows 1 MB/s until t = 40 s, then writes its files and frees its rows
    node = ("controller", [50.0 + min(k, 40) for k in range(45)] + [60.0] * 5)
    row, = rss_rows(series(node), until_s=40)[0]
    assert (row["start_mb"], row["end_mb"], row["max_mb"]) == (60.0, 90.0, 90.0)
    assert row["span_s"] == 30 and row["mb_per_hour"] == pytest.approx(3600.0)
    assert rss_rows(series(node))[0][0]["end_mb"] == 60.0  # without the loop's end
    assert rss_rows(series(node), until_s=10.5)[1] == ["controller"]  # one sample in it


def test_table_and_verdict():
    rows, _ = rss_rows(series(("drive", [50.0] * 61),
                              ("controller", [60.0 + k / 2 for k in range(61)]),
                              ("rerun", [400.0 + k * 50 for k in range(15)])), judged_span_s=30)
    table = rss_table(rows).splitlines()
    assert table[0].split() == ["process", "pid", "start", "MB", "end", "MB", "max", "MB",
                                "growth", "MB", "MB/hour", "target"]
    assert table[2].split()[0] == "drive" and table[2].split()[-1] == "ok"
    assert table[3].split()[-3:] == ["+25.0", "+1800", "FAIL"]
    assert table[4].split()[-1] == "-"  # not judged
    assert verdict_line(rows) == ("RSS target (growth of every process <= 20 MB per 10 min): "
                                  "FAIL: controller +300.0 MB (extrapolated from 50 s)")
    assert verdict_line([rows[0], rows[2]]).endswith("PASS (extrapolated from 50 s)")
    assert "not judged" in verdict_line(rows[2:])
    assert (verdict(rows), verdict([rows[0], rows[2]]), verdict(rows[2:])) == (
        "fail", "pass", "not judged")
    long_rows, _ = rss_rows(series(("drive", [50.0] * 700)))
    assert verdict_line(long_rows).endswith("): PASS")
    assert "not judged" in verdict_line([])


def test_rss_sampler_follows_a_process_tree_also_when_orphaned():
    child = subprocess.Popen([sys.executable, "-c", CHILD], stdout=subprocess.PIPE, text=True)
    grandchild = int(child.stdout.readline())
    try:
        sampler = RssSampler(child.pid)
        sampler.sample()
        labels = {key[0]: (label, points) for key, (label, points) in sampler.series.items()}
        assert set(labels) == {child.pid, grandchild}
        assert labels[grandchild][0] == "sleep"
        assert labels[child.pid][1][0][1] > 40.0  # MB: the touched block
        child.kill()
        child.wait()
        sampler.sample()  # the grandchild is now an orphan: still followed
        assert len(labels[grandchild][1]) == 2 and len(labels[child.pid][1]) == 1
    finally:
        child.kill()
        child.wait()
        child.stdout.close()
        os.kill(grandchild, 9)
        while os.path.exists(f"/proc/{grandchild}") and "Z" not in _state(grandchild):
            time.sleep(0.01)


def _state(pid: int) -> str:
    try:
        return open(f"/proc/{pid}/stat").read().rsplit(")", 1)[1].split()[0]
    except OSError:
        return "gone"


def test_rss_sampler_thread():
    child = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(30)"])
    try:
        with RssSampler(child.pid, interval_s=0.01) as sampler:
            deadline = time.monotonic() + 5
            while (not sampler.series or len(next(iter(sampler.series.values()))[1]) < 3) \
                    and time.monotonic() < deadline:
                time.sleep(0.01)
        (label, points), = sampler.series.values()
        assert label == Path(sys.executable).name and len(points) >= 3
        assert [t for t, _ in points] == sorted(t for t, _ in points)
    finally:
        child.kill()
        child.wait()


def test_soak_scenario_and_bad_minutes(capsys):
    s = soak_scenario(0.2)
    assert s.run.duration_s == pytest.approx(12.0) and s.run.settle_time_s == 5.0
    assert s.reference.duration_s == 4.0 and s.name == "soak_0.2min"
    assert s.master.on_fault == "recover"  # a stall of the machine does not end the soak
    assert soak_scenario(10).run.duration_s == 600.0
    with pytest.raises(ConfigError, match="minutes"):
        soak_scenario(0)
    assert cli.main(["soak", "--minutes", "-1", "--out", "unused"]) == 2
    assert capsys.readouterr().err == "error: crane-hil soak: --minutes (=-1.0) must be > 0\n"


@pytest.mark.parametrize("verdict_, code, exit_code", [
    ("pass", 0, 0), ("not judged", 0, 0), ("fail", 0, 1), ("pass", 1, 1), ("pass", 5, 0),
    ("pass", 3, 1), ("fail", 5, 1)])
def test_cli_soak_exit_code(monkeypatch, verdict_, code, exit_code):
    import hil.runs.soak as soak

    seen = []

    def fake_run_soak(minutes, bus, out):
        seen.append((minutes, bus, out))
        return {"verdict": verdict_, "soak": {"run_exit_code": code}}

    monkeypatch.setattr(soak, "run_soak", fake_run_soak)
    assert cli.main(["soak", "--minutes", "0.2", "--bus", "udp_multicast"]) == exit_code
    assert seen == [(0.2, "udp_multicast", Path("runs/soak"))]


def test_node_timing_of_a_run_dir(tmp_path):
    import numpy as np

    from hil.rundir.files import write_node
    from hil.rundir.schema import CONTROLLER, DRIVE
    from hil.rundir.machine import node_timing

    def table(schema, wall):
        return schema.from_columns({"wall": wall, "seq": np.arange(len(wall))}, len(wall))

    ctrl_wall = 100.0 + np.arange(2000) * 1e-3  # the controller stops at 102 s
    ctrl_wall[1500:] += 0.02  # a 21 ms gap after row 1499
    drive_wall = 99.9995 + np.arange(5000) * 1e-3  # the drive runs on to 105 s alone
    trip = {"wall": 102.1, "t": 2.1, "kind": "watchdog", "text": "watchdog tripped"}
    write_node(tmp_path, "controller", table(CONTROLLER, ctrl_wall), [], {})
    write_node(tmp_path, "drive", table(DRIVE, drive_wall),
               [(100.0, 0.0, "start", "time zero"), tuple(trip.values())], {})
    gaps, loop, events = node_timing(tmp_path)
    assert loop == (100.0, pytest.approx(104.9985))
    assert gaps["controller"][0]["cycle"] == 1499
    assert gaps["controller"][0]["length_ms"] == pytest.approx(21.0)
    assert len(gaps["drive"]) == 5
    assert events == [{"node": "drive", **trip}]
    assert node_timing(tmp_path / "empty") == ({}, None, [])


def test_peaks_cover_every_process_its_end_included():
    from hil.runs.soak import PEAK_TARGET_MB, peak_line, peaks

    merge = ("rerun", [100.0, 900.0, 200.0])  # lives 3 s, at the end: too short for a growth
    rows = peaks(series(("drive", [50.0] * 20 + [120.0]), merge))
    assert [(r["process"], r["max_mb"], r["at_s"], r["ok"]) for r in rows] == [
        ("rerun", 900.0, 2.0, False), ("drive", 120.0, 20.0, True)]
    assert peak_line(rows) == (f"peak RSS target (every process, the run's end included, <= "
                               f"{PEAK_TARGET_MB:g} MB): FAIL: rerun 900 MB at 2 s")
    assert peak_line(rows[1:]).endswith(": PASS (highest: drive 120 MB)")
    assert [r["ok"] for r in peaks(series(("x", [PEAK_TARGET_MB]), ("y", [PEAK_TARGET_MB + 0.1])))
            ] == [False, True]


def test_disk_use_counts_allocated_blocks_per_recorded_hour(tmp_path):
    from hil.runs.soak import DISK_TARGET_GB_PER_HOUR, disk_line, disk_use

    (tmp_path / "drive.arrow").write_bytes(b"x" * 1_000_000)
    with open(tmp_path / "controller.arrow", "wb") as f:  # a reservation not given back
        os.posix_fallocate(f.fileno(), 0, 3_000_000)
    (tmp_path / "sub").mkdir()
    disk = disk_use(tmp_path, recorded_s=3.6)
    assert disk["by_file"]["controller.arrow"] >= 3_000_000 and "sub" not in disk["by_file"]
    assert disk["bytes"] == sum(disk["by_file"].values())
    assert disk["gb_per_hour"] == pytest.approx(disk["bytes"] / 1e6)  # 3.6 s: 1000 x
    assert disk["ok"] == (disk["gb_per_hour"] <= DISK_TARGET_GB_PER_HOUR)
    assert disk_use(tmp_path, 0.0)["ok"] is False  # nothing recorded: nothing to judge by
    line = disk_line(disk)
    assert line.startswith(f"disk per recorded hour (target <= {DISK_TARGET_GB_PER_HOUR:g} GB)"
                           f": {disk['gb_per_hour']:.2f} GB, FAIL (")
    assert "largest: controller.arrow 3 MB, drive.arrow 1 MB" in line


def test_recorded_time_is_the_longer_of_the_two_nodes():
    from hil.runs.soak import recorded_s

    run = {"sim_s": 58.0, "drive_rows": 600000, "period_s": 1e-3}  # the drive ran on alone
    assert recorded_s({"run": run}) == pytest.approx(600.0)
    assert recorded_s({"run": {**run, "drive_rows": 1000}}) == 58.0
    assert recorded_s({}) == 0.0  # no summary
