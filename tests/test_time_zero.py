"""The drive's rows and the master's cycles are of the same SYNC slots, which signals.csv
pairs by number. Time zero is one SYNC for both nodes: the drive's first SYNC enabled, and
the master's SYNC whose TPDO reported OPERATION ENABLED. Each node records its time zero's
SYNC counter (``zero_sync_counter``); a run whose two differ is failed (the master's side, a
late answer at time zero: ``tests/test_control_node.py``). After a recovery, the SYNC that
ends the drive's own timer is the slot its counter says."""

from __future__ import annotations

from fakebus import rpdo, sync
from hil.canopen.cia402 import ENABLE_OPERATION, FAULT_RESET, SHUTDOWN
from hil.drive.phase import Phase
from hil.rundir.outcome import run_outcome
from test_drive import COL, T, configure, enable, make_drive, put, tick  # noqa: F401


def test_the_drive_records_the_counter_of_the_sync_that_was_its_time_zero(make_drive):
    node, bus, clock = make_drive()
    configure(node, bus, clock)
    assert node.report.zero_sync_counter == -1  # not enabled yet
    c = enable(node, bus, clock, counter=7)  # Shutdown at SYNC 7, Enable operation at 8
    assert c == 9 and node.report.zero_sync_counter == 8 and node.seq == 0


def _outcome(drive: int, controller: int):
    ctrl = {"outcome": "completed", "final": True}
    faults = {"watchdog_trips": 0, "drive_faults": 0, "drive_events": [],
              "zero_sync_counters": {"drive": drive, "controller": controller}}
    return run_outcome(ctrl, faults, [], "", 2000, 2000, {}, T)


def test_a_run_whose_nodes_took_time_zero_at_different_syncs_is_failed():
    assert _outcome(4, 4) == ("completed", "")
    assert _outcome(-1, 5) == ("completed", "")  # a node that left no counter: not judged
    assert _outcome(0, 0) == ("completed", "")  # SYNCs without a counter: the same
    outcome, reason = _outcome(4, 5)
    assert outcome == "failed"
    assert reason == ("time zero was the SYNC with counter 4 at the drive and the one with "
                      "counter 5 at the master: each cycle of the master is paired with "
                      "another slot's row of the drive (the drive's answer to its first SYNC "
                      "enabled did not reach the master in time)")


def test_the_sync_that_ends_the_own_timer_before_its_own_tick_still_steps_its_slot(make_drive):
    """A recovery: the master stalls, the drive trips and runs the crane on its own timer
    (one tick a period from the last SYNC), the master resets and re-enables it. Each SYNC
    of the master's comes 10 us before the own tick of its slot. The one that finds the drive
    enabled ends the own timer before that tick: it is its slot (by its counter) all the same,
    and the next SYNC steps the slot after it. (Before, it took its slot without stepping it,
    and every row after it was a slot behind the master's cycles: one slot per recovery in a
    10-minute soak.)"""
    node, bus, clock = make_drive(mode="realtime", duration_s=0.05, watchdog_cycles=3)
    configure(node, bus, clock)
    c = enable(node, bus, clock, counter=1)  # time zero at counter 2
    put(node, bus, clock, rpdo(ENABLE_OPERATION, 100))
    tick(node, bus, clock, c)  # slot 1
    wall0 = clock.now()
    clock.advance(0.0036)  # the master stalls: 3.6 periods without SYNC
    node.on_idle(clock.now())
    assert node.phase is Phase.OWN_TIMER and node.seq == 1 + 3  # own ticks of slots 2 to 4
    for slot, cw in ((5, FAULT_RESET), (6, SHUTDOWN), (7, ENABLE_OPERATION)):
        clock.t = wall0 + (slot - 1) * T - 10e-6  # its SYNC, 10 us before the slot's own tick
        put(node, bus, clock, rpdo(cw, 0))
        put(node, bus, clock, sync(c + slot - 1))
        if slot < 7:
            clock.t += 20e-6
            node.on_idle(clock.now())  # the own tick of the slot, due 10 us after the SYNC
            assert node.seq == slot
    assert node.phase is Phase.RUNNING and node.seq == 7
    put(node, bus, clock, rpdo(ENABLE_OPERATION, 0))
    tick(node, bus, clock, c + 7)  # slot 8, the master's cycle 8
    assert node.seq == 8 and node.recorder.rows[-1][COL["seq"]] == 8
    assert node.report.slots_off == 0


def test_an_own_timer_past_the_sync_that_ends_it_is_counted_and_fails_the_run(make_drive):
    """The SYNC that ends the own timer came more than a period late, after the own tick of
    the slot after its own: that slot's row was stepped ahead of the master's cycles."""
    node, bus, clock = make_drive(mode="realtime", duration_s=0.05, watchdog_cycles=3)
    configure(node, bus, clock)
    c = enable(node, bus, clock, counter=1)
    tick(node, bus, clock, c)  # slot 1
    wall0 = clock.now()
    clock.advance(0.0036)
    node.on_idle(clock.now())
    for slot, cw in ((5, FAULT_RESET), (6, SHUTDOWN)):
        clock.t = wall0 + (slot - 1) * T + 10e-6
        node.on_idle(clock.now())
        put(node, bus, clock, rpdo(cw, 0))
        put(node, bus, clock, sync(c + slot - 1))
    clock.t = wall0 + 7 * T + 10e-6
    node.on_idle(clock.now())  # the own ticks of slots 7 and 8: the SYNC of 7 is late
    put(node, bus, clock, rpdo(ENABLE_OPERATION, 0))
    put(node, bus, clock, sync(c + 6))
    assert node.phase is Phase.RUNNING and node.report.slots_off == 1
    assert [e[3] for e in node.report.events if e[2] == "own_timer_ahead"] == [
        "the own timer had stepped slot 8, the SYNC back is slot 7: the drive's rows after it "
        "are 1 slot(s) ahead"]
    ctrl = {"outcome": "completed", "final": True}
    faults = {"watchdog_trips": 1, "drive_faults": 1, "drive_events": [], "slots_off": 1}
    outcome, reason = run_outcome({**ctrl, "outcome": "recovered"}, faults, [], "", 50, 50, {},
                                  T)
    assert outcome == "failed" and reason.startswith("the drive's own timer had stepped 1 "
                                                     "slot(s) past the SYNC that ended it")
