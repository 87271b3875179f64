"""Whose each watchdog trip of the CPU-hog row was: the scheduler trace's reading (the CPU time
the hypervisor took, from ``sched_stat_runtime`` against the wall clock; each real-time
loop's wait for its CPU) and the rule that says a trip is the host's (hil.bench.schedtrace,
hil.bench.trips). Traces here are lines in the kernel's own format; one test records a real
one where tracefs is there."""

import os
import subprocess
import sys

import numpy as np
import pytest

from hil.bench.schedtrace import SchedTrace, parse, place, union
from hil.bench.trips import attribute, trips
from hil.rundir.schema import CONTROLLER, DRIVE


def line(t: float, cpu: int, name: str, rest: str, comm: str = "sh", pid: int = 500) -> str:
    return f"{comm:>16}-{pid:<7} [{cpu:03d}] d..2.  {t:.6f}: {name}: {rest}"


def switch(t, cpu, prev, nxt, next_prio=120):
    return line(t, cpu, "sched_switch",
                f"prev_comm=x prev_pid={prev} prev_prio=120 prev_state=R ==> next_comm=y "
                f"next_pid={nxt} next_prio={next_prio}", pid=prev)


def runtime(t, cpu, pid, ns):
    return line(t, cpu, "sched_stat_runtime", f"comm=y pid={pid} runtime={ns} [ns]", pid=pid)


def wakeup(t, cpu, pid, prio, target=None):
    """``cpu`` wakes ``pid`` on ``target`` (its own CPU unless said)."""
    return line(t, cpu, "sched_wakeup", f"comm=python3 pid={pid} prio={prio} target_cpu="
                                        f"{cpu if target is None else target:03d}")


# CPU 1: a hog (pid 500) runs from 10.000 s; at 10.006 its update says it ran 0.5 ms of the
# 6 ms: the host took 5.5 ms. The loop (pid 600, FIFO 70: kernel prio 29) is woken at
# 10.0061 and runs 8 us later. CPU 0: a task that ran all of its 1 ms span, nothing stolen.
TRACE = [
    "# tracer: nop",
    switch(10.000, 1, 600, 500),
    runtime(10.006, 1, 500, 500_000),
    wakeup(10.0061, 1, 600, 29),
    wakeup(10.0061, 1, 700, 120),           # a normal task's wake-up: not a loop's wait
    switch(10.006108, 1, 500, 600, 29),
    switch(10.000, 0, 800, 900),
    runtime(10.001, 0, 900, 1_000_000),
    "garbage that is no event",
]


def test_the_time_a_task_did_not_run_between_its_updates_is_what_the_host_took():
    tl = parse(TRACE)
    assert tl.events == 7
    assert list(tl.stopped) == [1]  # CPU 0's span ran in full
    (start, end), = tl.stopped[1]  # the last 5.5 ms of the hog's 6 ms span
    assert start == pytest.approx(10.0005) and end == 10.006
    assert tl.total_stopped_s() == {1: pytest.approx(5.5e-3)}
    # no event inside the span: the take is its one silence's end, 10.0005 to 10.006
    assert tl.stopped_s(1, 10.003, 10.010) == pytest.approx(3.0e-3)
    assert tl.stopped_s(1, 10.000, 10.0005) == pytest.approx(0.0, abs=1e-9)
    assert tl.stopped_s(1, 10.010, 10.020) == 0.0 and tl.stopped_s(0, 9.0, 11.0) == 0.0


def test_a_take_falls_in_the_longest_silences_of_its_span_at_their_ends():
    events = np.array([0.0, 2.0, 3.0, 10.0, 12.0])  # a CPU's events, a span from 0 to 10
    assert place(0.0, 10.0, 5.0, events) == [(5.0, 10.0)]
    assert place(0.0, 10.0, 8.0, events) == [(1.0, 2.0), (3.0, 10.0)]
    assert place(0.0, 10.0, 9.0, events) == [(0.0, 2.0), (3.0, 10.0)]  # (all it can hold)


def test_a_loop_s_wait_for_its_cpu_runs_from_its_wake_up_to_its_switch_in():
    waits = parse(TRACE).loop_waits_us(1, 29)
    assert waits == pytest.approx([8.0], abs=1e-3)
    assert len(parse(TRACE).loop_waits_us(1, 39)) == 0  # (another priority: another loop)


def test_a_loop_waits_from_its_wake_up_or_from_being_preempted_and_only_then():
    """Woken by the other CPU's frame while still running, the loop is preempted 0.5 ms
    later (switched out runnable) and runs again 0.2 ms after that: a wait of 200 us, from
    the preemption. Then it sleeps, woken while on its way (a wake-up that pairs with
    nothing), and its timer wakes it 14 ms later: a wait of 6 us, not 14 ms."""
    def out(t, pid, prio, state, nxt):
        return line(t, 0, "sched_switch", f"prev_comm=x prev_pid={pid} prev_prio={prio} "
                                          f"prev_state={state} ==> next_comm=y next_pid={nxt} "
                                          f"next_prio=120")
    trace = [switch(40.000, 0, 1, 600, 39), wakeup(40.0005, 1, 600, 39, target=0),
             out(40.001, 600, 39, "R+", 700), switch(40.0012, 0, 700, 600, 39),
             wakeup(40.0015, 1, 600, 39, target=0), out(40.002, 600, 39, "S", 500),
             wakeup(40.016, 0, 600, 39), switch(40.016006, 0, 500, 600, 39)]
    assert parse(trace).loop_waits_us(0, 39) == pytest.approx([200.0, 6.0], abs=1e-3)


def test_a_cpu_silent_after_a_wake_up_from_another_cpu_ran_nothing_of_the_guest():
    """CPU 1 wakes the drive's loop (kernel prio 39) on CPU 0 at 20.001; CPU 0 records
    nothing until 20.003 (its hog's update says it ran all of its span: the task clock left
    nothing out) and switches to the loop 8 us later: a wait of 8 us, not 2 ms."""
    trace = [switch(20.000, 0, 1, 500), wakeup(20.001, 1, 600, 39, target=0),
             runtime(20.003, 0, 500, 3_000_000), switch(20.003008, 0, 500, 600, 39)]
    assert parse(trace).loop_waits_us(0, 39) == pytest.approx([8.0], abs=1e-3)
    local = [switch(20.000, 0, 1, 500), wakeup(20.001, 0, 600, 39),
             runtime(20.003, 0, 500, 3_000_000), switch(20.003008, 0, 500, 600, 39)]
    assert parse(local).loop_waits_us(0, 39) == pytest.approx([2008.0], abs=1e-3)


def timer(t, cpu, name, addr, ns_field, ns):
    return line(t, cpu, name, f"hrtimer={addr} function=hrtimer_wakeup {ns_field}={ns}")


def test_a_timer_that_fires_late_is_time_its_cpu_was_stopped_even_when_the_task_clock_ran():
    """The host's own work for a vCPU is not steal: the task clock counts it as run. A timer
    due at 30.001 that fires at 30.0038 (its clock's now 2.8 ms past its expiry) is 2.8 ms
    in which CPU 1 took no interrupt; one 30 us late is an ordinary timer."""
    trace = [switch(30.000, 1, 1, 500),
             timer(30.0002, 1, "hrtimer_start", "00ab", "expires", 5_001_000_000),
             timer(30.0038, 1, "hrtimer_expire_entry", "00ab", "now", 5_003_800_000),
             runtime(30.0039, 1, 500, 3_900_000),  # the task clock: it ran all of it
             timer(30.0040, 1, "hrtimer_start", "00cd", "expires", 5_004_000_000),
             timer(30.00403, 1, "hrtimer_expire_entry", "00cd", "now", 5_004_030_000)]
    tl = parse(trace)
    assert tl.stopped[1] == pytest.approx(np.array([[30.001, 30.0038]]))
    assert tl.stopped_s(1, 30.0, 30.01) == pytest.approx(2.8e-3)
    # both kinds of evidence over one stop count it once
    both = parse(trace[:3] + [runtime(30.0039, 1, 500, 1_900_000)])
    assert both.total_stopped_s() == {1: pytest.approx(2.8e-3)}


def _spinning_loop_trace(tick_late_ns: int) -> list[str]:
    """The controller's loop (kernel prio 29) is switched in on CPU 1 at 50.000 to spin to
    its deadline, and CPU 1 records nothing more until 50.0056 (the task clock: 2.8 ms of it
    run); the tick due at 50.002 fires ``tick_late_ns`` late, then the loop goes on."""
    came = 50.002 + tick_late_ns * 1e-9
    return [timer(49.999, 1, "hrtimer_start", "00ef", "expires", 7_002_000_000),
            switch(50.000, 1, 500, 600, 29),
            timer(came, 1, "hrtimer_expire_entry", "00ef", "now", 7_002_000_000 + tick_late_ns),
            runtime(came + 1e-6, 1, 600, 2_800_000)]


def test_a_loop_silent_on_its_cpu_with_a_late_timer_inside_was_stopped_a_period_after():
    """As the trace of a trip the first two kinds of evidence put on the machine: the
    silence began 2 ms before the late tick's due time, and neither the task clock (the
    steal placed at the silence's end) nor the late tick covers its start."""
    tl = parse(_spinning_loop_trace(3_600_000))  # (came at 50.0056)
    assert tl.stopped_s(1, 50.0, 50.002) == pytest.approx(0.0, abs=1e-9)
    tl.add_loop_silences({1: 29}, 1e-3, [(49.0, 51.0)])
    assert tl.stopped[1] == pytest.approx(np.array([[50.001, 50.0056]]))


def test_a_loop_silent_without_a_late_timer_or_outside_the_run_or_not_the_loop_is_no_stop():
    """A loop that computes for long has its tick on time: its silence is its own. A silence
    outside the run's span (the start-up, at the loop's priority) or of another task is not
    judged."""
    own = parse(_spinning_loop_trace(20_000))  # the tick 20 us late: ordinary
    before = own.total_stopped_s()
    own.add_loop_silences({1: 29}, 1e-3, [(49.0, 51.0)])
    assert own.total_stopped_s() == before
    for loops, spans in (({1: 29}, [(50.01, 51.0)]), ({1: 39}, [(49.0, 51.0)]),
                         ({0: 29}, [(49.0, 51.0)])):
        tl = parse(_spinning_loop_trace(3_600_000))
        before = tl.total_stopped_s()
        tl.add_loop_silences(loops, 1e-3, spans)
        assert tl.total_stopped_s() == before, (loops, spans)


def test_a_loop_s_waits_are_counted_within_the_run_s_spans_only():
    trace = [switch(40.000, 0, 1, 500), wakeup(40.001, 0, 600, 39),
             switch(40.001010, 0, 500, 600, 39), switch(40.0011, 0, 600, 500),
             wakeup(45.001, 0, 600, 39), switch(45.001020, 0, 500, 600, 39)]
    tl = parse(trace)
    assert tl.loop_waits_us(0, 39) == pytest.approx([10.0, 20.0], abs=1e-3)
    assert tl.loop_waits_us(0, 39, [(44.0, 46.0)]) == pytest.approx([20.0], abs=1e-3)


def test_intervals_of_both_kinds_are_merged_into_one_cover():
    assert union([(3.0, 5.0), (0.0, 1.0), (4.0, 6.0), (6.0, 7.0)]).tolist() == [
        [0.0, 1.0], [3.0, 7.0]]


def _drive(rows):
    return DRIVE.from_columns({"seq": np.array([r[0] for r in rows], dtype=float),
                               "wall": np.array([r[1] for r in rows])}, len(rows))


def _controller(seqs):
    n = len(seqs)
    return CONTROLLER.from_columns({"seq": np.array(seqs, dtype=float),
                                    "sync_lateness_us": np.full(n, 3.0),
                                    "stale": np.zeros(n), "missing": np.zeros(n)}, n)


EVENTS = [
    {"wall": 50.0042, "t": 4.0, "cycle": 4000, "kind": "deadline_miss", "text": "no RPDO"},
    {"wall": 50.0062, "t": 4.0, "cycle": 4000, "kind": "watchdog",
     "text": "watchdog tripped: no SYNC for 6.2 ms; fault reaction zero_force"},
    {"wall": 50.0150, "t": 4.01, "cycle": 4009, "kind": "watchdog_rearmed", "text": "re-armed"},
    {"wall": 50.1030, "t": 4.1, "cycle": 4100, "kind": "watchdog",
     "text": "watchdog tripped: no valid RPDO for 3 cycles; fault reaction zero_force"},
]


def test_each_trip_has_its_window_and_limit_and_the_re_arm_is_none():
    drive = _drive([(3999, 49.999), (4000, 50.0000), (4100, 50.1030)])
    found = trips(EVENTS, drive, _controller(range(3990, 4101)), 1e-3, 3)
    assert [t["cycle"] for t in found] == [4000, 4100]
    sync, rpdo = found
    assert sync["kind"] == "sync_loss" and sync["window_s"] == [50.0, 50.0062]
    assert sync["limit_s"] == pytest.approx(3.5e-3) and sync["deadline_misses"] == [4000]
    assert [r["seq"] for r in sync["controller"]] == list(range(3995, 4003))  # 2 after
    assert rpdo["kind"] == "rpdo_timeout" and rpdo["limit_s"] == pytest.approx(3e-3)
    assert rpdo["window_s"] == [pytest.approx(50.1), 50.103]


def test_a_trip_is_the_host_s_only_when_without_its_take_the_silence_was_short():
    drive = _drive([(4000, 50.0000), (4100, 50.1030)])
    found = trips(EVENTS, drive, None, 1e-3, 3)
    # the controller's CPU: 5.5 ms taken inside the SYNC loss's 6.2 ms (0.7 ms left); the RPDO
    # timeout's window on either loop's CPU: nothing taken
    spans = [switch(49.9990, 1, 1, 500), runtime(50.0060, 1, 500, 1_500_000)]
    tl = parse(spans)
    own = attribute(found, tl, {"controller": 1, "drive": 0}, 1e-3)
    assert [t["cause"] for t in found] == ["host", "guest"] and own == 1
    assert found[0]["stopped_ms"] == pytest.approx(5.5)
    assert found[0]["stopped_ms_by_node"] == {"controller": pytest.approx(5.5), "drive": 0.0}
    # a take of 2 ms leaves 4.2 ms of silence, over the limit less a period: the machine's
    small = parse([switch(49.9990, 1, 1, 500), runtime(50.0060, 1, 500, 5_000_000)])
    again = trips(EVENTS[:2], drive, None, 1e-3, 3)
    assert attribute(again, small, {"controller": 1}, 1e-3) == 1
    assert again[0]["cause"] == "guest"
    # no trace, or the CPU that had to act not pinned: not traced, counted as the machine's
    for timeline, cpus in ((None, {"controller": 1}), (tl, {"drive": 0})):
        unknown = trips(EVENTS[:2], drive, None, 1e-3, 3)
        assert attribute(unknown, timeline, cpus, 1e-3) == 1
        assert unknown[0]["cause"] == "not traced" and unknown[0]["stopped_ms"] is None


def test_a_real_trace_of_a_busy_child_reads_its_runtime_and_leaves_no_instance():
    trace = SchedTrace(5.0)
    with trace:
        if trace.unavailable:
            pytest.skip(f"no scheduler trace here: {trace.unavailable}")
        subprocess.run([sys.executable, "-c", "import time\nt = time.monotonic()\n"
                        "while time.monotonic() - t < 0.2: pass"], check=True)
    assert not trace.unavailable, trace.unavailable
    assert trace.timeline.events > 0 and trace.lost == 0
    assert all(s >= 0 for s in trace.timeline.total_stopped_s().values())
    assert not trace.dir.exists()
    assert os.path.basename(trace.dir).startswith("crane-hil-")
