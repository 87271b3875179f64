"""A second master's SYNC that takes a lockstep slot (issue 17, "Undetected"): its SYNC comes
with the master's next counter before the master's RPDO of that slot, so the drive takes it
(nothing tells it then from the master's SYNC after a lost RPDO) and steps the plant on the
force before. The master's own SYNC follows its RPDO with the same counter: in lockstep that
tells the slot was taken (``sync_slot_taken``), and the run says so (outcome ``failed``, no
reproduction of the scenario); before, it said ``completed`` (tests/test_outcomes.py's second
master over UDP: slots taken, outcome completed, exit 0). A duplicated SYNC, a lost RPDO and
a lost SYNC are no slot taken."""

import threading

import can
import numpy as np
import pytest

from bus_tool import on_bus
from fakebus import rpdo
from hil.bus.transport import BusConfig
from hil.canopen.cia402 import ENABLE_OPERATION
from hil.drive.sync import SyncGate
from hil.rundir.files import read_node
from hil.rundir.schema import SIGNALS
from hil.rundir.outcome import run_outcome
from hil.runs.lineup import ThreadLineup
from hil.runs.mil import run_mil
from hil.runs.orchestrator import run_hil
from test_drive import T, configure, enable, make_drive, put, tick  # noqa: F401
from test_hil import no_leaks, scenario  # noqa: F401 (autouse)
from test_sync import feed


def _gate():
    g = SyncGate(T, True, lambda: 240)
    feed(g, [(4, 0.0, True)])  # the master's SYNC 4, after its RPDO
    return g


def test_the_masters_sync_after_its_rpdo_tells_its_slot_was_taken():
    g = _gate()
    # a second source's 5 before the master's RPDO: taken (the slot); the master's 5 after
    # its RPDO repeats the counter: reported
    assert feed(g, [(5, 0.0, False), (5, 0.0, True), (6, 0.0, True)]) == [
        (1, 0, [], False), (0, 0, ["sync_slot_taken"], False), (1, 0, [], False)]


@pytest.mark.parametrize("syncs, kinds", [
    ([(5, 0.0, True), (5, 0.0, False)], [[], ["sync_repeated"]]),   # SYNC 5 twice
    ([(5, 0.0, False), (6, 0.0, True)], [[], []]),                  # RPDO of slot 5 lost
    ([(6, 0.0, True), (7, 0.0, True)], [[], []]),                   # SYNC 5 lost (6 held)
    ([(5, 0.0, True), (5, 0.0, True)], [[], ["sync_repeated"]]),    # a second 5 after the pair
])
def test_a_duplicate_or_a_lost_frame_is_no_slot_taken(syncs, kinds):
    assert [k for _, _, k, _ in feed(_gate(), syncs)] == kinds


def test_real_time_reports_none():
    g = SyncGate(T, False, lambda: 240)
    feed(g, [(4, 0.0, True)], stepping=False)
    assert [k for _, _, k, _ in feed(g, [(5, T, False), (5, 1.5 * T, True)])] == [
        [], ["sync_repeated"]]


def test_the_drive_reports_the_slot_a_second_masters_sync_took(make_drive):
    node, bus, clock = make_drive()
    configure(node, bus, clock)
    c = enable(node, bus, clock)
    put(node, bus, clock, rpdo(ENABLE_OPERATION, 100))
    tick(node, bus, clock, c)
    tick(node, bus, clock, c + 1)                         # a second master's, before the RPDO
    put(node, bus, clock, rpdo(ENABLE_OPERATION, 200))    # the master's RPDO of slot c + 1
    tick(node, bus, clock, c + 1)                         # and its SYNC
    events = [e for e in node.report.events if e[2] == "sync_slot_taken"]
    assert len(events) == 1 and node.report.rejected_syncs == 1
    assert events[0][3].startswith(f"SYNC counter {c + 1} after {c + 1}: again after the RPDO")
    assert node.report.deadline_misses == 1 and node.seq == 2  # the slot stepped on 10 N


def _outcome(faults):
    ctrl = {"outcome": "completed", "final": True}
    return run_outcome(ctrl, {"watchdog_trips": 0, "drive_faults": 0, "drive_events": [],
                              **faults}, [], "", 2000, 2000, {}, T)


def test_a_run_with_a_slot_taken_is_failed_not_completed():
    assert _outcome({"sync_slots_taken": []}) == ("completed", "")
    outcome, reason = _outcome({"sync_slots_taken": [0.512, 0.7]})
    assert outcome == "failed"
    assert reason == ("a second source's SYNC took 2 lockstep slot(s) of the master's, the first "
                      "at t = 0.512 s: the plant stepped them on the force before, no "
                      "reproduction of the scenario")


# -- end to end: a lockstep run on the virtual bus with a second master on it ---------------

ATTEMPTS = (300, 600, 900, 1200)  # the master's SYNC counts at which the second one sends


def _second_master(channel: str, out: dict) -> threading.Thread:
    """A second master on the run's bus: after the drive's TPDO1 answering the master's SYNC
    of each count in ``ATTEMPTS``, it sends at once a SYNC with the master's next counter,
    racing the master's RPDO (the master sends it once both TPDOs are in and its law ran):
    seen winning 4 of 4 and 1 of 4 races in two runs here."""
    seen = {"syncs": 0, "last": 0}
    sent = out["sent"] = []

    def on_frame(bus, msg):
        if msg.arbitration_id == 0x080 and msg.dlc == 1:
            seen["syncs"], seen["last"] = seen["syncs"] + 1, msg.data[0]
        elif msg.arbitration_id == 0x181 and seen["syncs"] in ATTEMPTS \
                and seen["syncs"] not in sent:
            sent.append(seen["syncs"])
            bus.send(can.Message(arbitration_id=0x080, data=[seen["last"] % 240 + 1],
                                 is_extended_id=False))

    return on_bus(channel, on_frame)


def test_a_lockstep_run_whose_slot_a_second_master_took_is_not_completed(monkeypatch, tmp_path,
                                                                          crane_fmu):
    out, tools, enter = {}, [], ThreadLineup.__enter__

    def entered(lineup):
        opened = enter(lineup)
        tools.append(_second_master(lineup.bus.channel, out))
        return opened

    monkeypatch.setattr(ThreadLineup, "__enter__", entered)
    sc = scenario("paper_fig4", 1.5)
    try:
        run = run_hil(sc, BusConfig(interface="virtual", channel="second-master"), "lockstep",
                      tmp_path / "run", record=False)
    finally:
        for tool in tools:
            tool.stop.set()
            tool.join(10)
    s, taken = run.summary, run.summary["faults"]["sync_slots_taken"]
    misses = s["timing"]["deadline_misses"]
    print(f"second master's SYNCs at {out['sent']}: {len(taken)} slot(s) taken at {taken}, "
          f"deadline misses {misses}; {s['run']['outcome']}: {s['run']['reason']}")
    assert out["sent"] == list(ATTEMPTS)
    assert len(taken) == misses  # each slot taken is a deadline miss, and each miss one
    mil = run_mil(sc, crane_fmu)
    drive = read_node(run.out, "drive").table
    missed = np.flatnonzero(~drive["rpdo_on_time"].astype(bool))
    first = missed[0] if len(missed) else len(mil.signals)
    for column in SIGNALS.columns:  # MIL's bit for bit up to the first slot taken
        assert np.array_equal(run.signals[column][:first], mil.signals[column][:first]), column
    if taken:  # the plant stepped those slots on the force before: no reproduction
        force = drive["force_applied"]
        assert all(force[k] == force[k - 1] for k in missed)
        assert run.outcome == "failed" and s["run"]["reason"].startswith(
            f"a second source's SYNC took {len(taken)} lockstep slot(s)")
    else:  # each came after the master's RPDO: it stepped its slot on the master's
        # command, as the master's SYNC would have (that one is then a repeat): MIL's
        assert run.outcome == "completed" and first == len(mil.signals)
