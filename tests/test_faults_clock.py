"""Faults on the run's clock (issue 17, item 4): every fault is scheduled on the cycle k of
the master's SYNC since time zero (t = k * period_s), in lockstep and real time alike.

Before: a SYNC-drop window at the drive was judged by the drive's own time, which moves only
with the SYNCs it takes: the window never closed (every SYNC dropped from its start on, the
master's watchdog ended the run); process faults used the wall time since time zero, so in
lockstep ``kill:process=logger,at_s=1`` never fired and the run said ``completed``, no fault
listed. The run clock itself: ``hil.bus.run_clock``.
"""

from dataclasses import replace

import pytest

from hil.bus.run_clock import SyncClock
from hil.bus.transport import resolve_bus
from hil.config.faults import parse_fault
from hil.rundir.files import read_node
from hil.runs.orchestrator import run_hil
from test_hil import no_leaks, scenario  # noqa: F401 (no_leaks: autouse)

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
