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
