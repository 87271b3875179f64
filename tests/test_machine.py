"""The machine under a run: /proc/stat parsing, steal windows, the machine section and its
lines, and the longest gaps between a node's cycles. No timing: recorded /proc texts."""

import json
from pathlib import Path

import numpy as np
import pytest

from hil.errors import MachineError
from hil.rundir.machine import machine_lines
from hil.rundir.metrics import longest_gaps
from hil.runs.machine import (MachineSampler, cpu_model, machine_result, machine_summary,
                              parse_loadavg, parse_proc_stat)

DATA = Path(__file__).parent / "data"
# Recorded 100 ms apart on a 2-CPU VM: 1 jiffy stolen from the aggregate and from cpu0.
BEFORE = (DATA / "proc_stat_before.txt").read_text()
AFTER = (DATA / "proc_stat_after.txt").read_text()
LOAD = (1.59, 2.31, 3.88)


def stat_text(steal0: int, steal1: int, busy: int = 0) -> str:
    """A /proc/stat text of two CPUs with the given steal jiffies (and user jiffies)."""
    line = "{} {} 0 10 1000 5 0 2 {} 0 0"
    return "\n".join([line.format("cpu ", 2 * busy, steal0 + steal1),
                      line.format("cpu0", busy, steal0), line.format("cpu1", busy, steal1),
                      "intr 123 0 0", "ctxt 42", "btime 1700000000"]) + "\n"


def test_parse_proc_stat_of_a_recorded_text():
    cpus = parse_proc_stat(BEFORE, ticks_per_s=100)
    assert set(cpus) == {"cpu", "cpu0", "cpu1"}
    assert cpus["cpu"]["steal"] == pytest.approx(20.82)
    assert cpus["cpu0"]["user"] == pytest.approx(3598.26)
    assert cpus["cpu1"]["iowait"] == pytest.approx(10.96)
    assert cpus["cpu"]["idle"] == pytest.approx(3403.45)
    assert parse_proc_stat(BEFORE)["cpu"]["steal"] > 0  # SC_CLK_TCK of this machine


def test_parse_proc_stat_of_an_old_kernel_and_of_garbage():
    old = parse_proc_stat("cpu  100 0 50 1000\ncpu0 100 0 50 1000\n", ticks_per_s=100)
    assert old["cpu"]["steal"] == 0 and old["cpu"]["iowait"] == 0
    assert old["cpu"]["user"] == 1.0
    with pytest.raises(MachineError, match="'cpu' line"):
        parse_proc_stat("intr 1 2 3\n", ticks_per_s=100)


def test_loadavg_and_cpu_model():
    assert parse_loadavg("1.59 2.31 3.88 3/128 7029\n") == LOAD
    info = "processor\t: 0\nvendor_id\t: AuthenticAMD\nmodel name\t: AMD EPYC 7B13\n"
    assert cpu_model(info) == "AMD EPYC 7B13"
    assert cpu_model("processor\t: 0\n") == ""


def test_result_of_two_recorded_samples():
    samples = [(10.0, parse_proc_stat(BEFORE, 100)), (10.1, parse_proc_stat(AFTER, 100))]
    r = machine_result(samples, LOAD, LOAD)
    assert r.cpus == ["cpu0", "cpu1"]
    assert r.totals["cpu"]["steal"] == 0.01 and r.totals["cpu"]["user"] == 0.19
    assert r.totals["cpu0"]["steal"] == 0.01 and r.totals["cpu1"]["steal"] == 0
    assert r.steal_pct() == pytest.approx(5.0)  # 10 ms of 2 CPUs x 100 ms
    assert r.steal_pct("cpu0") == pytest.approx(10.0)
    assert r.longest_steal("cpu1") is None
    with pytest.raises(MachineError, match="1 sample"):
        machine_result([(10.0, parse_proc_stat(BEFORE, 100))], LOAD, LOAD)


def series_result():
    """Windows of 100 ms from 100.0 s: 20 ms stolen from cpu1 in [100.3, 100.4), 10 ms from
    cpu0 in [100.1, 100.2)."""
    steals = [(0, 0), (0, 0), (1, 0), (1, 0), (1, 2), (1, 2)]
    samples = [(100.0 + 0.1 * i, parse_proc_stat(stat_text(s0, s1, busy=10 * i), 100))
               for i, (s0, s1) in enumerate(steals)]
    return machine_result(samples, LOAD, (2.0, 2.5, 3.0), kernel="6.1.0", cpu_model="EPYC",
                          schedulers={"controller": "SCHED_FIFO priority 70, pinned to CPU 1"})


def test_steal_windows_and_during_a_gap():
    r = series_result()
    assert r.wall_s == pytest.approx(0.5)
    assert r.longest_steal("cpu1") == {"wall_s": pytest.approx(100.3),
                                       "window_ms": pytest.approx(100.0),
                                       "steal_ms": pytest.approx(20.0)}
    assert r.longest_steal("cpu0")["wall_s"] == pytest.approx(100.1)
    inside = r.steal_during(100.33, 100.34)
    assert inside["window_ms"] == pytest.approx(100.0)
    assert inside["steal_ms_per_cpu"] == {"cpu0": 0.0, "cpu1": pytest.approx(20.0)}
    spanning = r.steal_during(100.15, 100.35)  # three windows
    assert spanning["window_ms"] == pytest.approx(300.0)
    assert spanning["steal_ms_per_cpu"]["cpu0"] == pytest.approx(10.0)
    assert r.steal_during(200.0, 200.1)["steal_ms"] == 0.0


def test_steal_going_backwards_counts_as_zero():
    samples = [(float(i), parse_proc_stat(stat_text(steal, 0), 100))
               for i, steal in enumerate((2, 1, 3))]
    r = machine_result(samples, LOAD, LOAD)
    assert list(r.window_steal["cpu"]) == [0.0, 0.02]
    assert r.totals["cpu"]["steal"] == 0.01


def test_machine_summary_counts_from_time_zero_and_is_json():
    r = series_result()
    gaps = {"controller": [{"cycle": 330, "t_s": 0.33, "wall_s": 100.33, "length_ms": 9.3}]}
    m = machine_summary(r, gaps, t0_wall=100.0)
    assert json.loads(json.dumps(m)) == m
    assert m["cpus"] == 2 and m["kernel"] == "6.1.0" and m["samples"] == 6
    assert m["steal_s"] == pytest.approx(0.03)
    assert m["steal_pct"] == pytest.approx(3.0)
    assert m["per_cpu"]["cpu1"]["steal_pct"] == pytest.approx(4.0)
    assert m["per_cpu"]["cpu1"]["longest_steal"]["t_s"] == pytest.approx(0.3)
    assert m["cpu_s"]["user"] == pytest.approx(1.0)
    assert m["load"] == {"start": list(LOAD), "end": [2.0, 2.5, 3.0]}
    gap = m["gaps"]["controller"][0]
    assert gap["t_s"] == pytest.approx(0.33) and gap["steal_ms"] == pytest.approx(20.0)
    assert m["events"] == []
    trip = {"node": "drive", "wall": 100.305, "kind": "watchdog", "text": "no SYNC for 7 ms"}
    event, = machine_summary(r, events=[trip], t0_wall=100.0)["events"]
    assert event["t_s"] == pytest.approx(0.305) and event["text"] == trip["text"]
    assert event["window_ms"] == pytest.approx(200.0)  # its window and the 10 ms before
    assert event["steal_ms_per_cpu"] == {"cpu0": 0.0, "cpu1": pytest.approx(20.0)}
    assert machine_summary(r)["longest_steal"]["t_s"] >= 0  # from the sampler's start


def test_machine_lines():
    m = machine_summary(series_result(), {"controller": [
        {"cycle": 4210, "t_s": 4.21, "wall_s": 100.33, "length_ms": 9.3}]}, t0_wall=96.12,
        events=[{"node": "drive", "wall": 100.345, "kind": "watchdog", "text": "tripped"}])
    lines = machine_lines(m)
    assert lines[0] == "machine: 2 CPUs (EPYC), kernel 6.1.0, load 1.59 -> 2.00"
    assert lines[1].startswith("machine stole 3 % of the CPU (0.03 s over 2 CPUs in 0.5 s; "
                               "cpu0 2 %, cpu1 4 %; longest 20 ms in 100 ms at t = 4.2 s;")
    assert lines[1].endswith("resolution 10 ms per CPU)")
    assert "controller: SCHED_FIFO priority 70, pinned to CPU 1" in lines
    assert lines[-2] == ("controller's longest gap 9.3 ms at t = 4.21 s (cycle 4210); the "
                         "machine stole 20 ms of CPU in that 100 ms window (cpu0 0 ms, "
                         "cpu1 20 ms)")
    assert lines[-1] == ("drive watchdog at t = 4.225 s: the machine stole 20 ms of CPU in "
                         "that 100 ms window (cpu0 0 ms, cpu1 20 ms)")
    calm = machine_result([(0.0, parse_proc_stat(stat_text(0, 0), 100)),
                           (1.0, parse_proc_stat(stat_text(0, 0, busy=5), 100))], LOAD, LOAD)
    calm_lines = machine_lines(machine_summary(calm, {"drive": [
        {"cycle": 7, "t_s": 0.5, "wall_s": 0.5, "length_ms": 3.0}]}))
    assert calm_lines[1] == "machine stole no CPU time (resolution 10 ms per CPU)"
    assert calm_lines[2] == ("drive's longest gap 3.0 ms at t = 0.50 s (cycle 7); the machine "
                             "stole 0 ms of CPU in that 1000 ms window")
    assert len(calm_lines) == 3  # no scheduler given, no event


def test_longest_gaps_of_a_wall_column():
    wall = 50.0 + np.arange(1000) * 1e-3
    wall[101:] += 4e-3  # a 5 ms gap after row 100
    wall[401:] += 8.3e-3  # a 9.3 ms gap after row 400
    wall[700] = np.nan  # a row without time: the gap spans it (2 ms)
    gaps = longest_gaps(wall, top=3)
    assert [g["cycle"] for g in gaps] == [400, 100, 699]
    assert gaps[0]["length_ms"] == pytest.approx(9.3)
    assert gaps[0]["t_s"] == pytest.approx(0.4 + 4e-3)
    assert gaps[0]["wall_s"] == pytest.approx(wall[400])
    assert gaps[2]["length_ms"] == pytest.approx(2.0)
    assert len(longest_gaps(wall)) == 5
    assert longest_gaps(np.array([1.0])) == [] and longest_gaps(np.array([])) == []


def fake_proc(tmp_path: Path) -> Path:
    (tmp_path / "stat").write_text(BEFORE)
    (tmp_path / "loadavg").write_text("1.59 2.31 3.88 3/128 7029\n")
    (tmp_path / "cpuinfo").write_text("processor\t: 0\nmodel name\t: Test CPU\n")
    return tmp_path


def test_sampler_samples_at_start_and_end(tmp_path):
    with MachineSampler(interval_s=10.0, proc=fake_proc(tmp_path)) as sampler:
        (tmp_path / "stat").write_text(AFTER)
    r = sampler.result({"drive": "SCHED_OTHER"})
    assert len(sampler.samples) == 2  # start and end; the thread's first tick is 10 s away
    assert r.totals["cpu"]["steal"] == pytest.approx(r.resolution_s)  # one jiffy
    assert r.cpu_model == "Test CPU" and r.load_start == LOAD
    assert r.schedulers == {"drive": "SCHED_OTHER"}


def test_sampler_thread_and_missing_proc(tmp_path):
    import time

    with MachineSampler(interval_s=0.01) as sampler:
        deadline = time.monotonic() + 5
        while len(sampler.samples) < 4 and time.monotonic() < deadline:
            time.sleep(0.01)
    assert len(sampler.samples) >= 5
    walls = [w for w, _ in sampler.samples]
    assert walls == sorted(walls)
    assert sampler.result().cpus  # this machine's CPUs
    with pytest.raises(MachineError, match="cannot read"):
        with MachineSampler(proc=tmp_path / "nothing"):
            pass
