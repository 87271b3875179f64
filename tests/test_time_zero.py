"""Time zero is one SYNC for both nodes: the drive's first SYNC enabled, and the master's
SYNC whose TPDO reported OPERATION ENABLED. Each node records its time zero's SYNC counter
(``zero_sync_counter``); a run whose two differ is failed, since every cycle of the master
would be paired with another slot's row of the drive (the master's side, a late answer at
time zero: ``tests/test_control_node.py``)."""

from __future__ import annotations

from hil.rundir.outcome import run_outcome
from test_drive import T, configure, enable, make_drive  # noqa: F401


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
