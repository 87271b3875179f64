"""Forged RPDOs (issue 17, item 2): a synchronous RPDO beyond one per SYNC slot, a second
source's or a duplicate (a CAN frame names no sender), is counted ``rpdo_forged`` in the
drive's report and its events; as CiA 301 devices buffer a synchronous RPDO, the last one
received before the SYNC acts. A SYNC that carries lost slots explains one RPDO per slot.
A second RPDO in one SYNC window once drove the trolley 16 m with no frame counted."""

from __future__ import annotations

from fakebus import rpdo
from hil.canopen.cia402 import ENABLE_OPERATION, QUICK_STOP
from hil.drive.phase import Phase
from test_drive import T, configure, enable, make_drive, put, tick  # noqa: F401


def forged(node) -> int:
    return node.report.rejected_frames.get("rpdo_forged", 0)


def test_a_second_rpdo_in_one_sync_window_is_counted_and_the_last_one_acts(make_drive):
    node, bus, clock = make_drive()
    configure(node, bus, clock)
    c = enable(node, bus, clock)
    put(node, bus, clock, rpdo(ENABLE_OPERATION, 100))   # the master's
    put(node, bus, clock, rpdo(ENABLE_OPERATION, -900))  # a second source's
    tick(node, bus, clock, c)
    assert forged(node) == 1 and node.servo.target_permille == -900
    texts = [e[3] for e in node.report.events if e[2] == "frame_rejected"]
    assert texts == ["rpdo_forged: DRIVE_RPDO1 (0x201): 2 in one SYNC window of 1 slot(s), a "
                     "second source's or a duplicate: the last one acts"]


def test_one_rpdo_per_sync_is_never_counted(make_drive):
    node, bus, clock = make_drive()
    configure(node, bus, clock)
    c = enable(node, bus, clock)
    for k in range(10):
        put(node, bus, clock, rpdo(ENABLE_OPERATION, k))
        tick(node, bus, clock, c + k)
    assert forged(node) == 0 and node.report.rejected_frames == {}


def test_three_in_one_window_count_two(make_drive):
    node, bus, clock = make_drive()
    configure(node, bus, clock)
    c = enable(node, bus, clock)
    for target in (1, 2, 3):
        put(node, bus, clock, rpdo(ENABLE_OPERATION, target))
    tick(node, bus, clock, c)
    assert forged(node) == 2 and node.servo.target_permille == 3


def test_a_lost_sync_explains_the_rpdo_of_its_slot(make_drive):
    """Real time: SYNC c + 1 never came; the master sent its RPDO anyway, so SYNC c + 2 finds
    two in its window, and counts 2 slots: nothing forged, the lost slot counted."""
    node, bus, clock = make_drive(mode="realtime")
    configure(node, bus, clock)
    c = enable(node, bus, clock)
    put(node, bus, clock, rpdo(ENABLE_OPERATION, 0))
    tick(node, bus, clock, c)
    put(node, bus, clock, rpdo(ENABLE_OPERATION, 5))
    clock.advance(T)                                     # SYNC c + 1 lost
    put(node, bus, clock, rpdo(ENABLE_OPERATION, 7))
    tick(node, bus, clock, c + 2)
    assert node.report.lost_syncs == 1
    assert forged(node) == 0 and node.servo.target_permille == 7
    put(node, bus, clock, rpdo(ENABLE_OPERATION, 8))      # and the next window is one slot
    put(node, bus, clock, rpdo(ENABLE_OPERATION, 9))
    tick(node, bus, clock, c + 3)
    assert forged(node) == 1


def test_the_masters_quick_stop_after_the_last_cycle_is_no_forgery(make_drive):
    """The controller's stop sequence sends Quick stop before the SYNC after the scenario's
    last cycle, so that window holds the last command and Quick stop (a clean run counted one
    rpdo_forged at its end); the windows before it and after it are judged."""
    node, bus, clock = make_drive(duration_s=3 * T)
    configure(node, bus, clock)
    c = enable(node, bus, clock)
    while node.seq < 2:
        put(node, bus, clock, rpdo(ENABLE_OPERATION, 0))
        tick(node, bus, clock, c)
        c += 1
    put(node, bus, clock, rpdo(ENABLE_OPERATION, 0))  # the last cycle's command
    put(node, bus, clock, rpdo(QUICK_STOP, 0))        # the stop sequence's first
    tick(node, bus, clock, c)
    assert node.phase is Phase.OVER and forged(node) == 0
    put(node, bus, clock, rpdo(QUICK_STOP, 0))
    put(node, bus, clock, rpdo(QUICK_STOP, 0))
    tick(node, bus, clock, c + 1)
    assert forged(node) == 1


def test_a_lockstep_run_whose_drive_had_a_forged_rpdo_is_failed_not_completed():
    """In lockstep each SYNC window holds the master's one RPDO: a second one means a frame
    out of the master's order or a second source's, and the drive acted on the last one
    (a CI run's lockstep ended ``completed``, not bit-identical, with 2 counted). In real
    time a late RPDO of the master's own lands in the next window: counted, reported, and
    judged by the supervisor's force watch, not by the count."""
    from hil.rundir.outcome import run_outcome

    def outcome(forged_at, lockstep):
        faults = {"watchdog_trips": 0, "drive_faults": 0, "drive_events": [],
                  "rejected_frames": {"drive": {"rpdo_forged": len(forged_at)},
                                      "controller": {}},
                  "rpdos_forged_at": forged_at}
        return run_outcome({"outcome": "completed", "final": True}, faults, [], "", 2000,
                           2000, {}, T, lockstep=lockstep)

    assert outcome([], lockstep=True) == ("completed", "")
    assert outcome([0.2514, 0.3], lockstep=False) == ("completed", "")
    assert outcome([0.2514, 0.3], lockstep=True) == (
        "failed", "the drive had 2 RPDO(s) beyond one per SYNC window, the first at "
        "t = 0.251 s (out of the master's order, or a second source's): it acted on the last "
        "one of each window, no reproduction of the scenario")


def test_a_lockstep_run_with_a_second_source_s_rpdo_ends_failed_with_the_count(monkeypatch,
                                                                               tmp_path):
    """End to end on the virtual bus: a second source repeats the master's RPDO of a few
    cycles at once (the drive's window then holds two); the run is failed, its summary has
    the count and the first time."""
    import can

    from bus_tool import on_bus
    from hil.bus.transport import BusConfig
    from hil.runs.lineup import ThreadLineup
    from hil.runs.orchestrator import run_hil
    from test_hil import no_leaks, scenario  # noqa: F401 (autouse)

    at, sent, tools, enter = (300, 301, 302), [], [], ThreadLineup.__enter__
    syncs = [0]

    def repeat(bus, msg):  # the master's RPDO of the cycles ``at``, once more at once
        if msg.arbitration_id == 0x080 and msg.dlc == 1:
            syncs[0] += 1
        elif msg.arbitration_id == 0x201 and syncs[0] in at and syncs[0] not in sent:
            sent.append(syncs[0])
            bus.send(can.Message(arbitration_id=0x201, data=msg.data, is_extended_id=False))

    def entered(lineup):
        opened = enter(lineup)
        tools.append(on_bus(lineup.bus.channel, repeat))
        return opened

    monkeypatch.setattr(ThreadLineup, "__enter__", entered)
    try:
        run = run_hil(scenario("paper_fig4", 0.5), BusConfig(interface="virtual",
                                                             channel="forged-rpdo"),
                      "lockstep", tmp_path / "run", record=False)
    finally:
        for tool in tools:
            tool.stop.set()
            tool.join(10)
    faults, r = run.summary["faults"], run.summary["run"]
    assert sent == list(at)
    assert faults["rejected_frames"]["drive"]["rpdo_forged"] == len(at)
    assert len(faults["rpdos_forged_at"]) == len(at)
    assert r["outcome"] == "failed" and r["reason"].startswith(
        f"the drive had {len(at)} RPDO(s) beyond one per SYNC window, the first at t = "), r
