"""The drive node's state, frame by frame on a fake bus and a fake clock: its phase and the
moves the table allows, the answer that waits for the queue, the SYNC period it takes from
its own 0x1006, and an object written by RPDO meaning what it means written by SDO."""

import struct

import pytest

from fakebus import (NMT_RESET_COMM, NMT_START, frame, nmt, rpdo, sdo_download, sdo_reply,
                     sdo_upload, sync)
from hil.canopen.cia301 import ABORT_VALUE_RANGE
from hil.canopen.cia402 import DISABLE_VOLTAGE, ENABLE_OPERATION, SHUTDOWN, SWITCH_ON, State
from hil.drive.phase import MOVES, Phase, check_move
from hil.errors import NodeError
from test_drive import (COL, DRIVE_ID, ENCODER_ID, T, configure, enable, make_drive,  # noqa: F401
                        put, state, tick)

P = Phase


# -- the phase ---------------------------------------------------------------------------------

def test_every_phase_is_reached_from_waiting_and_every_started_one_can_end():
    reached, todo = {P.WAITING}, [P.WAITING]
    while todo:
        for nxt in MOVES[todo.pop()] - reached:
            reached.add(nxt)
            todo.append(nxt)
    assert reached == set(Phase)
    assert all(P.ENDED in MOVES[p] for p in (P.RUNNING, P.OVER, P.OWN_TIMER))
    assert MOVES[P.ENDED] == frozenset() and P.ENDED not in MOVES[P.WAITING]


@pytest.mark.parametrize("old,new", [(P.WAITING, P.OVER), (P.ENDED, P.RUNNING),
                                     (P.OVER, P.RUNNING), (P.WAITING, P.OWN_TIMER)])
def test_a_move_outside_the_table_is_refused(old, new):
    with pytest.raises(NodeError, match=f"{old.name} -> {new.name}"):
        check_move(old, new)


def test_waiting_running_over_ended(make_drive):
    node, bus, clock = make_drive(duration_s=3 * T)
    configure(node, bus, clock)
    assert node.phase is P.WAITING
    put(node, bus, clock, rpdo(SHUTDOWN, 0))
    tick(node, bus, clock, 1)
    assert node.phase is P.WAITING and not node.started  # ready, not enabled: no time zero
    put(node, bus, clock, rpdo(ENABLE_OPERATION, 0))
    tick(node, bus, clock, 2)
    assert node.phase is P.RUNNING and node.started
    c = 3
    while node.phase is P.RUNNING:
        put(node, bus, clock, rpdo(ENABLE_OPERATION, 0))
        tick(node, bus, clock, c)
        c += 1
    assert node.phase is P.OVER and [r[COL["seq"]] for r in node.recorder.rows] == [0, 1, 2]
    put(node, bus, clock, rpdo(DISABLE_VOLTAGE, 0))
    tick(node, bus, clock, c)
    assert node.phase is P.ENDED and node._finished()


def test_running_own_timer_running_ended(make_drive):
    node, bus, clock = make_drive(mode="realtime", duration_s=1.0, watchdog_cycles=3)
    configure(node, bus, clock)
    c = enable(node, bus, clock)
    clock.advance(0.0036)  # 3.5 periods of 0x1006 without SYNC
    node.on_idle(clock.now())
    assert node.phase is P.OWN_TIMER and node.servo.sm.state is State.FAULT
    for cw in (0x80, SHUTDOWN, ENABLE_OPERATION):  # fault reset, then enabled again
        put(node, bus, clock, rpdo(cw, 0))
        tick(node, bus, clock, c)
        c += 1
    assert node.phase is P.RUNNING
    put(node, bus, clock, rpdo(DISABLE_VOLTAGE, 0))
    tick(node, bus, clock, c)
    assert node.phase is P.ENDED


def test_a_disable_voltage_before_time_zero_does_not_end_the_run(make_drive):
    node, bus, clock = make_drive()
    configure(node, bus, clock, mode=0)  # no mode of operation: enabled, but no time zero
    for c, cw in enumerate((SHUTDOWN, ENABLE_OPERATION, DISABLE_VOLTAGE), start=1):
        put(node, bus, clock, rpdo(cw, 0))
        tick(node, bus, clock, c)
    assert node.phase is P.WAITING and not node._finished()


# -- the answer that waits --------------------------------------------------------------------

def test_a_deferred_answer_waits_for_the_queue_and_its_row_for_the_next_frame(make_drive):
    node, bus, clock = make_drive(mode="realtime")
    configure(node, bus, clock)
    c = enable(node, bus, clock)
    rows = len(node.recorder.rows)
    node.answer.deferred = True  # what run() does in real time
    put(node, bus, clock, rpdo(ENABLE_OPERATION, 100))
    tick(node, bus, clock, c)
    assert bus.frames(0x181) == [] and node.answer.since == clock.now()
    assert node.answer.row is not None and len(node.recorder.rows) == rows
    clock.advance(1e-4)
    put(node, bus, clock, rpdo(ENABLE_OPERATION, 100))  # a frame came first: the row now
    assert node.answer.row is None and len(node.recorder.rows) == rows + 1
    assert bus.frames(0x181) == [] and node.answer.since == clock.now() - 1e-4  # still due
    node._send_answer()
    assert len(bus.frames(0x181)) == 1 and node.answer.since == 0.0
    node._send_answer()  # nothing waits: the TPDOs again, no second row
    assert len(node.recorder.rows) == rows + 1


def test_an_answer_at_once_leaves_nothing_pending(make_drive):
    node, bus, clock = make_drive()
    configure(node, bus, clock)
    c = enable(node, bus, clock)
    put(node, bus, clock, rpdo(ENABLE_OPERATION, 0))
    tick(node, bus, clock, c)
    assert len(bus.frames(0x181)) == 1
    assert node.answer.since == 0.0 and node.answer.row is None


# -- 0x1006 ------------------------------------------------------------------------------------

def _slots_lost_by_a_late_sync(node, bus, clock, period_us) -> int:
    """Time zero with SYNCs without a counter, then one 2 ms after the last: one slot lost
    for a period of 1 ms, none for 2 ms."""
    configure(node, bus, clock, overflow=0)
    put(node, bus, clock, sdo_download(DRIVE_ID, 0x1006, 0, period_us, 4))
    assert sdo_reply(bus, DRIVE_ID) == ("ok", 0)
    for cw in (SHUTDOWN, ENABLE_OPERATION, ENABLE_OPERATION):
        put(node, bus, clock, rpdo(cw, 0))
        tick(node, bus, clock, dt=period_us * 1e-6)
    before = node.report.lost_syncs
    put(node, bus, clock, rpdo(ENABLE_OPERATION, 0))
    tick(node, bus, clock, dt=0.002)
    assert node.report.rejected_syncs == 0  # every SYNC steps the drive
    return node.report.lost_syncs - before


def test_the_sync_period_the_drive_expects_is_its_0x1006_as_the_master_writes_it(make_drive):
    node, bus, clock = make_drive(mode="realtime")
    assert _slots_lost_by_a_late_sync(node, bus, clock, 1000) == 1
    node, bus, clock = make_drive(mode="realtime")
    assert _slots_lost_by_a_late_sync(node, bus, clock, 2000) == 0
    assert node.sync.period_s == 0.002 and node.period == T  # the run's time base stays
    assert node.watchdog.sync_timeout_s == pytest.approx(3.5 * 0.002)
    put(node, bus, clock, sdo_upload(DRIVE_ID, 0x1006, 0))
    assert sdo_reply(bus, DRIVE_ID) == ("ok", 2000)


def test_without_0x1006_no_period_is_expected_and_a_reset_restores_that(make_drive):
    node, bus, clock = make_drive(mode="realtime", lockstep_sync_timeout_s=1.5)
    assert node.sync.period_s == 0.0 and node.watchdog.sync_timeout_s == 1.5  # EDS: 0
    put(node, bus, clock, sdo_download(DRIVE_ID, 0x1006, 0, 1000, 4))
    assert node.sync.period_s == 0.001
    put(node, bus, clock, nmt(NMT_RESET_COMM))
    assert node.sync.period_s == 0.0 and node.watchdog.sync_timeout_s == 1.5


def test_the_encoders_0x1006_is_its_own(make_drive):
    node, bus, clock = make_drive(mode="realtime")
    put(node, bus, clock, sdo_download(ENCODER_ID, 0x1006, 0, 5000, 4))
    assert sdo_reply(bus, ENCODER_ID) == ("ok", 0) and node.sync.period_s == 0.0


def test_lockstep_judges_no_sync_by_its_time_whatever_0x1006_says(make_drive):
    node, bus, clock = make_drive(lockstep_sync_timeout_s=2.0)
    put(node, bus, clock, sdo_download(DRIVE_ID, 0x1006, 0, 1000, 4))
    assert node.sync.period_s == 0.001 and node.watchdog.sync_timeout_s == 2.0


# -- one meaning per object ------------------------------------------------------------------

RPDO_ENTRIES = ((0x6040, 16), (0x6071, 16), (0x6072, 16), (0x6060, 8))  # a synchronous RPDO1
RPDO_FORMAT = "<HhHb"


def _remapped(node, bus, clock):
    """RPDO1 remapped in CiA 301 order to the controlword, target, max torque and mode."""
    writes = [(0x1400, 1, 0x80000201, 4), (0x1400, 2, 1, 1), (0x1600, 0, 0, 1)]
    writes += [(0x1600, n, index << 16 | bits, 4)
               for n, (index, bits) in enumerate(RPDO_ENTRIES, start=1)]
    writes += [(0x1600, 0, len(RPDO_ENTRIES), 1), (0x1400, 1, 0x201, 4)]
    for index, sub, value, size in writes:
        put(node, bus, clock, sdo_download(DRIVE_ID, index, sub, value, size))
        assert sdo_reply(bus, DRIVE_ID) == ("ok", 0), (hex(index), sub)


def _drive_written_by(how, make_drive, steps):
    """A drive whose four objects are written at each step, by SDO or in one RPDO, each step
    followed by a SYNC; what it shows after each."""
    node, bus, clock = make_drive(watchdog_cycles=1000)  # SDO writes are no RPDO in time
    _remapped(node, bus, clock)
    configure(node, bus, clock)
    seen = []
    for c, values in enumerate(steps, start=1):
        if how == "rpdo":
            put(node, bus, clock, frame(0x201, struct.pack(RPDO_FORMAT, *values)))
        else:
            for (index, _), value in zip(RPDO_ENTRIES, values):
                size = 1 if index == 0x6060 else 2
                put(node, bus, clock, sdo_download(DRIVE_ID, index, 0, value & 0xFFFF, size))
        tick(node, bus, clock, c)
        uploads = []
        for index, _ in RPDO_ENTRIES:
            put(node, bus, clock, sdo_upload(DRIVE_ID, index, 0))
            uploads.append(sdo_reply(bus, DRIVE_ID)[1])
        servo = node.servo
        seen.append((servo.sm.state, servo.mode, servo.max_permille, servo.target_permille,
                     node.crane.applied_n, node.phase, uploads))
    rows = [(r[COL["x"]], r[COL["force_applied"]]) for r in node.recorder.rows]
    return seen, rows, node, bus


def test_an_object_written_by_rpdo_or_by_sdo_has_the_same_effect(make_drive):
    # the max torque changes in SWITCHED ON: enabled, an SDO download may not change it (the
    # master's RPDO may: tests/test_drive_guard.py); written again unchanged, it is taken
    steps = [(SHUTDOWN, 0, 2000, 10), (SWITCH_ON, 0, 200, 10),
             (ENABLE_OPERATION, 300, 200, 10), (ENABLE_OPERATION, 100, 200, 10),
             (ENABLE_OPERATION, -300, 200, 10), (DISABLE_VOLTAGE, 0, 200, 10)]
    by_sdo, rows_sdo, node, _ = _drive_written_by("sdo", make_drive, steps)
    assert "sdo_refused" not in node.report.rejected_frames
    by_rpdo, rows_rpdo, _, _ = _drive_written_by("rpdo", make_drive, steps)
    assert by_rpdo == by_sdo
    # an SDO download acts at once, a synchronous RPDO at the SYNC after it: the RPDO's
    # Disable voltage comes after that SYNC's step (one row more), the SDO's before it
    assert rows_rpdo[:-1] == rows_sdo and len(rows_sdo) == 3
    assert [s[4] for s in by_sdo] == [0.0, 0.0, 20.0, 10.0, -20.0, 0.0]  # clipped to 0x6072
    assert by_sdo[-1][5] is P.ENDED  # a Disable voltage after time zero ends the run


def test_a_value_the_servo_refuses_is_refused_by_rpdo_as_by_sdo(make_drive):
    steps = [(SHUTDOWN, 0, 2000, 3)]  # mode 3: not in 0x6502
    by_rpdo, _, node, _ = _drive_written_by("rpdo", make_drive, steps)
    assert node.report.rejected_frames == {"rpdo_value": 1}
    by_sdo, _, node, bus = _drive_written_by("sdo", make_drive, [(SHUTDOWN, 0, 2000, 10)])
    put(node, bus, node.clock, sdo_download(DRIVE_ID, 0x6060, 0, 3, 1))
    assert sdo_reply(bus, DRIVE_ID) == ("abort", ABORT_VALUE_RANGE)
    assert by_rpdo == by_sdo and node.servo.mode == 10  # the mode stays where it was
