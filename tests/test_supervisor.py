"""The controller's view of the drive, cycle by cycle (``hil.control.supervisor``): what it
does when the drive faults or goes silent, and the outcome it gives the run."""

import pytest

from hil.errors import StopRun
from hil.canopen.cia402 import QUICK_STOP
from hil.control.supervisor import Supervisor

T = 1e-3
ENABLED, FAULT = 0x0237, 0x0218  # statuswords: OPERATION ENABLED, FAULT


def supervisor(on_fault="stop", verdict_cycles=0):
    events = []
    return Supervisor(on_fault, 10, T, lambda kind, text: events.append(kind),
                      verdict_cycles=verdict_cycles), events


def run(sup, cycles, got_drive, statusword, k0=0):
    return [sup.cycle(k0 + k, got_drive, statusword) for k in range(cycles)]


def test_a_silent_drive_without_a_heartbeat_to_judge_by_is_lost_at_once():
    sup, events = supervisor()
    run(sup, 5, True, ENABLED)
    with pytest.raises(StopRun) as stop:
        run(sup, 10, False, ENABLED, k0=5)
    assert stop.value.outcome == "node_lost" and "for 10 cycles from t = 0.005 s" in \
        stop.value.reason
    assert events == ["master_watchdog"]


def test_a_silent_drive_that_answers_again_is_a_drive_fault():
    """A 50 ms silence: the drive's own watchdog trips; the master quick-stops it and waits
    for its heartbeat consumer, and the drive answers first, reporting FAULT."""
    sup, events = supervisor(verdict_cycles=300)
    run(sup, 5, True, ENABLED)
    assert run(sup, 50, False, ENABLED, k0=5)[9:] == [QUICK_STOP] * 41  # law off from 10
    with pytest.raises(StopRun) as stop:
        sup.cycle(55, True, FAULT)
    assert stop.value.outcome == "drive_fault"
    assert stop.value.reason.endswith("it answered again at t = 0.055 s: FAULT")
    assert sup.drive_faults == 1 and sup.downtime_cycles == 41


def test_a_drive_silent_beyond_the_heartbeat_consumer_time_is_lost():
    sup, _ = supervisor(verdict_cycles=300)
    with pytest.raises(StopRun) as stop:
        run(sup, 310, False, ENABLED)
    assert stop.value.outcome == "node_lost" and stop.value.reason.endswith(
        "nor in the 300 ms after")


def test_recover_brings_the_drive_back_and_counts_it():
    sup, events = supervisor("recover", verdict_cycles=300)
    run(sup, 20, False, ENABLED)
    assert sup.cycle(20, True, FAULT) is not None  # a fault reset on the way back
    assert sup.cycle(21, True, ENABLED) is None and sup.resumed and sup.recoveries == 1
    assert sup.outcome(True)[0] == "recovered" and "1 recovered" in sup.outcome(True)[1]
    assert sup.outcome(False)[0] == "drive_fault"  # cycles that did not run to their end



def test_the_watchdogs_reason_gives_how_late_the_masters_own_syncs_were():
    """A master that stalled is told apart from a drive that did: the largest lateness of
    the master's timer during the silence is in the reason."""
    late = iter([0.0] * 5 + [0.0012, 0.0153, 0.0004] + [0.0] * 10)
    sup = Supervisor("stop", 10, T, lambda kind, text: None, lateness_s=lambda: next(late))
    run(sup, 5, True, ENABLED)
    with pytest.raises(StopRun) as stop:
        run(sup, 10, False, ENABLED, k0=5)
    assert stop.value.reason.endswith("(master.watchdog_cycles; the master's SYNCs meanwhile "
                                      "up to 15.3 ms late)")
