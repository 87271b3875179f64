"""Faults on the run's clock (issue 17, item 4): every fault is scheduled on the cycle k of
the master's SYNC since time zero (t = k * period_s), in lockstep and real time alike.

Before: a SYNC-drop window at the drive was judged by the drive's own time, which moves only
with the SYNCs it takes: the window never closed (every SYNC dropped from its start on, the
master's watchdog ended the run); process faults used the wall time since time zero, so in
lockstep ``kill:process=logger,at_s=1`` never fired and the run said ``completed``, no fault
listed. The run clock itself: ``hil.bus.run_clock``.
"""

from dataclasses import replace

import numpy as np
import pytest

from hil.bus.canlog import read_log

from hil.bus.run_clock import SyncClock
from hil.bus.transport import resolve_bus
from hil.config.faults import parse_fault
from hil.rundir.files import read_node
from hil.rundir.summary import summary_table
from hil.runs.orchestrator import run_hil
from test_hil import no_leaks, scenario, udp_usable  # noqa: F401 (no_leaks: autouse)

T = 0.001


class Node:
    """What the clock asks a node: its own cycle, None before its time zero."""

    def __init__(self):
        self.cycle = None

    def __call__(self):
        return self.cycle


def test_the_clock_counts_the_masters_sync_slots_from_the_nodes_time_zero():
    node = Node()
    clock = SyncClock(T, 240, node)
    for counter in (1, 2, 3):  # the start-up: no cycle yet
        clock.saw(bytes([counter]))
    assert clock.cycle() is None and clock.now() == -1.0
    node.cycle = 0  # SYNC 3 found the drive enabled: cycle 0
    assert clock.cycle() == 0
    for counter in (4, 5):
        clock.saw(bytes([counter]))
    assert clock.cycle() == 2 and clock.now() == pytest.approx(2 * T)
    clock.saw(bytes([9]))  # the master skipped 3 ticks (real time, a stall): they count
    assert clock.cycle() == 6
    clock.saw(bytes([9]))  # the same counter again, an older one, one the master never sends
    clock.saw(bytes([7]))
    clock.saw(bytes([250]))
    clock.saw(b"")  # a second source's SYNCs without a counter, or with two bytes
    clock.saw(bytes([10, 0]))
    assert clock.cycle() == 6
    node.cycle = 1000  # read once: the node's later cycles do not move the clock
    assert clock.cycle() == 6


def test_the_counter_wraps_and_a_sync_without_one_is_one_cycle():
    node = Node()
    clock = SyncClock(T, 240, node)
    clock.saw(bytes([239]))
    node.cycle = 0
    for counter in (240, 1, 2):
        clock.saw(bytes([counter]))
    assert clock.cycle() == 3
    node = Node()
    plain = SyncClock(T, 0, node)
    plain.saw(b"")
    node.cycle = 0
    plain.saw(bytes([1]))  # a counter where the master sends none: a second source's
    for _ in range(5):
        plain.saw(b"")
    assert plain.cycle() == 5


def test_cycle_zero_is_placed_right_when_a_sync_waited_behind_the_zero_sync():
    """Real time, a drive behind: SYNC k+1 passed the bus before the drive finished the
    SYNC that found it enabled; the drive then takes both (its own cycle 1)."""
    node = Node()
    clock = SyncClock(T, 240, node)
    clock.saw(bytes([10]))  # the zero SYNC
    clock.saw(bytes([11]))  # waiting behind it: the node not yet started
    node.cycle = 1
    assert clock.cycle() == 1
    clock.saw(bytes([12]))
    assert clock.cycle() == 2


LOSSY = {"lockstep_rx_timeout_s": 0.01, "watchdog_cycles": 100}  # 50 lost cycles in 0.5 s


def short_run(faults, tmp_path, transport="virtual", mode="lockstep", duration_s=2.0,
              master=None):
    s = scenario(duration_s=duration_s)
    if master:
        s = replace(s, master=replace(s.master, **master))
    s = replace(s, faults=tuple(parse_fault(f) for f in faults))
    return run_hil(s, resolve_bus(transport), mode, tmp_path / "run", record=False)


def test_a_lockstep_sync_drop_window_at_the_drive_closes(tmp_path, crane_fmu):
    """50 SYNCs dropped at the drive from 1 s on: exactly the window's, cycles 1000 to
    1049; the drive takes them as lost slots when SYNC 1050 comes, and the run completes.
    (Before: every SYNC from 1 s on, the run ended node_lost.)"""
    run = short_run(["drop:ids=0x080,node=drive,start_s=1,end_s=1.05"], tmp_path,
                    master=LOSSY)
    assert run.outcome == "completed", run.summary["run"]
    assert run.summary["faults"]["injected"]["drive"] == {"drop": 50}
    assert run.summary["faults"]["lost_syncs"] == 50
    taken = read_node(run.out, "drive").counters["faults_taken"]["0"]
    assert taken["frames"] == 50
    assert (round(taken["first_t"] / T), round(taken["last_t"] / T)) == (1000, 1049)
    drops = [e for e in read_node(run.out, "drive").events if e["kind"] == "fault_drop"]
    assert [e["text"] for e in drops[:1]] == ["0x080 (rx): dropped (run cycle 1000)"]


def test_a_frame_fault_after_the_runs_end_is_listed_not_fired_and_the_run_is_not_completed(
        tmp_path, crane_fmu, capsys):
    run = short_run(["drop:ids=0x080,node=drive,start_s=1,end_s=1.005",
                     "drop:ids=0x181,start_s=5"], tmp_path)
    assert ("warning: drop:ids=0x181,start_s=5 is due at cycle 5000, after the run's end (it "
            "has 2000 cycles): it will not fire") in capsys.readouterr().err  # said first
    listed = run.summary["faults"]["list"]
    assert listed[0] | {"first": None, "last": None} == {
        "fault": "drop:ids=0x080,node=drive,start_s=1,end_s=1.005", "kind": "drop",
        "fired": True, "frames": 5, "first": None, "last": None}
    assert (listed[0]["first"]["cycle"], listed[0]["last"]["cycle"]) == (1000, 1004)
    assert listed[1] == {"fault": "drop:ids=0x181,start_s=5", "kind": "drop", "fired": False,
                         "frames": 0, "reason": "its window starts after the run's end "
                                                "(cycle 5000; the run has 2000)"}
    assert run.outcome == "failed"
    assert run.summary["run"]["reason"] == (
        "injected fault(s) did not fire: drop:ids=0x181,start_s=5 (its window starts after "
        "the run's end (cycle 5000; the run has 2000))")
    table = summary_table(run.summary)
    assert "NOT FIRED: drop:ids=0x181,start_s=5: its window starts after" in table
    assert "fault drop:ids=0x080,node=drive,start_s=1,end_s=1.005: 5 frame(s), cycles 1000 " \
           "to 1004" in table


# -- process faults: the nodes are processes (the UDP bus in a private namespace) ----------

needs_udp = pytest.mark.skipif(not udp_usable(), reason="needs root and iproute2 for the "
                               "private network namespace of the UDP bus")


@needs_udp
def test_a_lockstep_kill_of_the_logger_fires_at_its_cycle(tmp_path, crane_fmu):
    """Before: on the wall clock since time zero, which a lockstep run does not keep to;
    the run said completed and listed no fault."""
    run = short_run(["kill:process=logger,at_s=1"], tmp_path, transport="udp_multicast")
    faults = run.summary["faults"]
    assert faults["list"] == [{"fault": "kill:process=logger", "kind": "kill", "fired": True,
                               "cycle": 1000, "t": 1.0}]
    assert faults["signals"] == [{"process": "logger", "signal": "SIGKILL", "cycle": 1000,
                                  "t": 1.0}]
    assert faults["injected"]["logger"] == {"kill": 1}
    assert (run.outcome, run.summary["run"]["reason"]) == (
        "node_lost", "logger was killed by SIGKILL: no message")


@needs_udp
def test_a_lockstep_kill_of_the_drive_lands_between_two_cycles(tmp_path, crane_fmu):
    """The controller holds the SYNC of cycle 1000 until the signal is out: the drive
    answered every SYNC up to 999, and the SYNC of cycle 1000 none (lockstep: node_lost
    after 1 s without a TPDO, before cycle 1000 is decided)."""
    run = short_run(["kill:process=drive,at_s=1"], tmp_path, transport="udp_multicast")
    ctrl = read_node(run.out, "controller").table
    assert list(ctrl["seq"].astype(int)) == list(range(1000))
    assert not ctrl["missing"].any()
    assert run.summary["faults"]["list"][0]["cycle"] == 1000
    assert run.outcome == "node_lost"
    assert run.summary["run"]["reason"].startswith("no TPDO from the plant for 1.0 s")


@needs_udp
def test_a_fault_after_the_runs_end_is_listed_not_fired(tmp_path, crane_fmu):
    run = short_run(["kill:process=logger,at_s=5"], tmp_path, transport="udp_multicast",
                    duration_s=1.0)
    assert run.summary["faults"]["list"] == [{
        "fault": "kill:process=logger,at_s=5", "kind": "kill", "fired": False,
        "reason": "after the run's end (cycle 5000; the run has 1000)"}]
    assert run.summary["faults"]["signals"] == []
    assert run.outcome == "failed" and "did not fire: kill:process=logger,at_s=5" in \
        run.summary["run"]["reason"]


@needs_udp
def test_a_real_time_kill_of_the_logger_fires_at_its_cycle(tmp_path, crane_fmu):
    run = short_run(["kill:process=logger,at_s=0.5"], tmp_path, transport="udp_multicast",
                    mode="realtime", duration_s=1.0)
    fired = run.summary["faults"]["list"][0]
    # the cue of cycle 500, before its SYNC: a master that skipped that tick after a stall
    # (no SYNC, no row) cues at the next SYNC it sends
    seq = read_node(run.out, "controller").table["seq"].astype(int)
    assert fired["fired"] and fired["cycle"] == seq[seq >= 500][0], fired
    assert run.summary["faults"]["signals"][0]["cycle"] == fired["cycle"]
    # (the outcome: node_lost, unless the machine stalled a node before: the failure is there)
    assert any(f.startswith("logger was killed by SIGKILL") for f in
               run.summary["run"]["failures"])


@needs_udp
def test_a_lockstep_babble_window_is_on_the_runs_clock(tmp_path, crane_fmu):
    """The babbler, a process that sees no cycle, is told the run's time at the window's
    edges (cued by the controller): its frames fall between the master's SYNCs of cycles
    1000 and 1500 (before: the wall time since time zero, which a lockstep run does not
    keep to). Its rate stays in wall Hz."""
    run = short_run(["babble:id=0x123,rate_hz=500,start_s=1,end_s=1.5"], tmp_path,
                    transport="udp_multicast")
    assert run.outcome == "completed", run.summary["run"]
    log = list(read_log(run.out / "frames.blf"))
    syncs = np.cumsum([f.arbitration_id == 0x080 and not f.is_extended_id for f in log])
    babbled = [i for i, f in enumerate(log) if f.arbitration_id == 0x123]
    # the cycle of a frame: the SYNCs before it less the enable's (the last is cycle 0); the
    # edges reach the babbler within a pipe's latency, a few lockstep cycles (seen: 5; the
    # controller waits for the window's end to be told before its SYNC of cycle 1500)
    enable = int(read_node(run.out, "controller").counters["enable_cycles"])
    first, last = syncs[babbled[0]] - enable, syncs[babbled[-1]] - enable
    assert 1000 <= first <= 1000 + 50 and 1500 - 50 <= last <= 1500 + 50, (first, last)
    (entry,) = run.summary["faults"]["list"]
    assert entry["fired"] and entry["frames"] == len(babbled)


@needs_udp
def test_frames_the_kernel_dropped_for_the_logger_fail_the_run(tmp_path, crane_fmu):
    """The logger stopped (SIGSTOP) from cycle 100 to the run's end: the kernel queues what
    its 8 MB receive buffer holds (about 10,000 datagrams here) and drops the rest, which
    frames.blf then lacks. The run said completed before; now it fails, naming the count
    (``/proc/self/net/udp``'s drops of the logger's socket)."""
    run = short_run(["pause:process=logger,at_s=0.1,duration_s=60"], tmp_path,
                    transport="udp_multicast", duration_s=10.0)
    reason = run.summary["run"]["reason"]
    assert run.outcome == "failed", run.summary["run"]
    assert reason.startswith("logger: the kernel dropped ") and "frames.blf lacks them" in reason
    dropped = int(reason.split()[4])
    logged = len(read_log(run.out / "frames.blf"))
    assert dropped > 0 and logged + dropped >= 4 * 10_000  # SYNC, RPDO and two TPDOs a cycle
    assert "FAILED: logger: the kernel dropped" in summary_table(run.summary)
