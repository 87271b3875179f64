"""The simulated drive and encoder, frame by frame, as CANopen slaves: a fake bus and a fake
clock, the real FMU, the frames a master would send built by hand from CiA 301."""

import struct
from dataclasses import replace

import pytest

from fakebus import (NMT_PRE_OP, NMT_RESET_COMM, NMT_START, NMT_STOP, FakeBus, RowCollector,
                     drive_tpdo, encoder_tpdo, frame, nmt, rpdo, sdo_download, sdo_reply,
                     sdo_upload, sync)
from hil.canopen.network import load_network
from hil.config.scenario import RunParams, Scenario
from hil.cycle import FakeClock
from hil.canopen.cia402 import (DISABLE_OPERATION, DISABLE_VOLTAGE, ENABLE_OPERATION, FAULT_RESET, QUICK_STOP,
                              SHUTDOWN, State, state_from_statusword)
from hil.drive.node import DriveNode
from hil.drive.phase import Phase
from hil.rundir.schema import DRIVE

T = 1e-3
COL = {n: i for i, n in enumerate(DRIVE.columns)}
DRIVE_ID, ENCODER_ID = 1, 2
NETWORK = load_network()


@pytest.fixture
def make_drive(crane_fmu):
    nodes = []

    def make(mode="lockstep", duration_s=0.05, **drive):
        sc = Scenario(run=RunParams(duration_s=duration_s, settle_time_s=0.0))
        if drive:
            sc = replace(sc, drive=replace(sc.drive, **drive))
        bus, clock = FakeBus(), FakeClock(100.0)
        node = DriveNode(sc, crane_fmu, NETWORK, bus, mode, clock=clock, recorder=RowCollector())
        node.devices.power_on()
        nodes.append(node)
        return node, bus, clock

    yield make
    for n in nodes:
        n.crane.plant.close()


def put(node, bus, clock, msg):
    node.on_frame(msg, clock.now())


def configure(node, bus, clock, overflow=240, mode=10):
    """What a master does before NMT start: the mode, the SYNC counter overflow, the SYNC
    period (0x1006, us), and synchronous PDOs (transmission type 1; the EDS default is 255,
    event-driven)."""
    for node_id, index, sub, value, size in ((DRIVE_ID, 0x6060, 0, mode, 1),
                                             (DRIVE_ID, 0x1019, 0, overflow, 1),
                                             (DRIVE_ID, 0x1006, 0, round(T * 1e6), 4),
                                             (DRIVE_ID, 0x1400, 2, 1, 1),
                                             (DRIVE_ID, 0x1800, 2, 1, 1),
                                             (ENCODER_ID, 0x1800, 2, 1, 1)):
        put(node, bus, clock, sdo_download(node_id, index, sub, value, size))
        assert sdo_reply(bus, node_id) == ("ok", 0)
    put(node, bus, clock, nmt(NMT_START))


def tick(node, bus, clock, counter=None, dt=T):
    clock.advance(dt)
    bus.clear()
    put(node, bus, clock, sync(counter))


def state(bus):
    return state_from_statusword(drive_tpdo(bus.frames(0x181)[-1])[0])


def enable(node, bus, clock, counter=1):
    """Shutdown, Enable operation by RPDO, each acting at the next SYNC."""
    for cw in (SHUTDOWN, ENABLE_OPERATION):
        put(node, bus, clock, rpdo(cw, 0))
        tick(node, bus, clock, counter)
        counter += 1
    assert state(bus) is State.OPERATION_ENABLED and node.started
    return counter


def test_boot_up_pre_operational_and_no_pdo_before_nmt_start(make_drive):
    node, bus, clock = make_drive()
    assert bus.frames(0x700 + DRIVE_ID) == [b"\x00"] and bus.frames(0x700 + ENCODER_ID) == [b"\x00"]
    assert node.servo.nmt_state == node.encoder.nmt_state == 0x7F
    tick(node, bus, clock, 1)
    assert bus.sent == []  # no PDO in PRE-OPERATIONAL
    put(node, bus, clock, nmt(NMT_START))
    # the EDS's TPDOs are event-driven (255): sent at once, then on change or event timer
    assert [m.arbitration_id for m in bus.sent] == [0x181, 0x182]
    tick(node, bus, clock, 2)
    assert bus.sent == []  # nothing changed: the crane waits for an enabled drive
    clock.advance(0.05)
    node.devices.poll(clock.now())
    assert [m.arbitration_id for m in bus.sent] == [0x181, 0x182]  # the 50 ms event timer
    sw, pos, _ = drive_tpdo(bus.frames(0x181)[0])
    assert state_from_statusword(sw) is State.SWITCH_ON_DISABLED and pos == 0
    units = encoder_tpdo(bus.frames(0x182)[0])
    assert units == round(0.2 / (2 * 3.141592653589793 / 2 ** 22))
    assert node.recorder.rows == []  # the crane waits for an enabled drive


def test_time_zero_is_the_first_enabled_sync_and_a_command_acts_one_cycle_later(make_drive):
    node, bus, clock = make_drive()
    configure(node, bus, clock)
    c = enable(node, bus, clock)
    assert [r[COL["seq"]] for r in node.recorder.rows] == [0]
    assert node.recorder.rows[0][COL["t"]] == 0.0
    put(node, bus, clock, rpdo(ENABLE_OPERATION, 500))  # 50 N: 500 per mille of 100 N
    assert node.crane.applied_n == 0.0  # not before the next SYNC
    tick(node, bus, clock, c)
    rows = node.recorder.rows
    assert rows[0][COL["force_applied"]] == 0.0
    assert rows[1][COL["force_applied"]] == 50.0  # in effect over [T, 2T)
    assert rows[1][COL["t"]] == T and rows[1][COL["rpdo_on_time"]]
    assert drive_tpdo(bus.frames(0x181)[-1])[2] == 500  # torque actual value
    assert node.report.deadline_misses == 0


def test_no_mode_no_force_and_the_force_is_clipped_to_the_max_torque(make_drive):
    node, bus, clock = make_drive(force_limit_n=150.0)
    configure(node, bus, clock, mode=0)  # no mode of operation
    for cw in (SHUTDOWN, ENABLE_OPERATION):
        put(node, bus, clock, rpdo(cw, 800))
        tick(node, bus, clock)
    assert state(bus) is State.OPERATION_ENABLED
    assert node.crane.applied_n == 0.0 and not node.started  # enabled, but in no mode of operation
    # the mode and the limit are set while the drive is not enabled (enabled, an SDO write
    # changing them is refused: tests/test_drive_guard.py)
    put(node, bus, clock, rpdo(DISABLE_OPERATION, 10000))
    tick(node, bus, clock)
    assert state(bus) is State.SWITCHED_ON
    put(node, bus, clock, sdo_download(DRIVE_ID, 0x6060, 0, 10, 1))
    assert sdo_reply(bus, DRIVE_ID) == ("ok", 0)
    put(node, bus, clock, sdo_download(DRIVE_ID, 0x6072, 0, 1500, 2))  # 150 N
    assert sdo_reply(bus, DRIVE_ID) == ("ok", 0)
    put(node, bus, clock, rpdo(ENABLE_OPERATION, 10000))
    tick(node, bus, clock)
    assert node.started and node.crane.applied_n == 150.0


def test_missing_rpdos_are_deadline_misses_and_trip_the_watchdog(make_drive):
    node, bus, clock = make_drive(watchdog_cycles=3)
    configure(node, bus, clock)
    c = enable(node, bus, clock)
    put(node, bus, clock, rpdo(ENABLE_OPERATION, 300))
    tick(node, bus, clock, c)
    assert node.crane.applied_n == 30.0
    for k in (1, 2):
        tick(node, bus, clock, c + k)
        assert node.servo.sm.state is State.OPERATION_ENABLED
        assert node.crane.applied_n == 30.0  # the last valid target stays in effect
    tick(node, bus, clock, c + 3)  # the third SYNC in a row without an RPDO
    assert node.report.deadline_misses == 3 and node.report.watchdog_trips == 1
    assert node.servo.sm.state is State.FAULT and node.crane.applied_n == 0.0
    code, register, _ = struct.unpack("<HB5s", bus.frames(0x080 + DRIVE_ID)[0])
    assert (code, register & 1) == (0x8250, 1)  # EMCY: RPDO timeout (CiA 301)
    assert state(bus) is State.FAULT
    put(node, bus, clock, sdo_upload(DRIVE_ID, 0x603F, 0))
    assert sdo_reply(bus, DRIVE_ID) == ("ok", 0x8250)
    kinds = [e[2] for e in node.report.events]
    assert kinds.count("deadline_miss") == 3 and "watchdog" in kinds
    put(node, bus, clock, rpdo(FAULT_RESET, 0))  # rising edge of bit 7, at the next SYNC
    tick(node, bus, clock, c + 4)
    assert state(bus) is State.SWITCH_ON_DISABLED
    assert struct.unpack("<HB5s", bus.frames(0x080 + DRIVE_ID)[-1])[0] == 0  # error reset


def test_lost_sync_stops_the_force_and_the_drive_runs_on_its_own_timer(make_drive):
    node, bus, clock = make_drive(mode="realtime", duration_s=0.02, watchdog_cycles=3)
    configure(node, bus, clock)
    c = enable(node, bus, clock)
    put(node, bus, clock, rpdo(ENABLE_OPERATION, 400))
    tick(node, bus, clock, c)
    assert node.crane.applied_n == 40.0
    clock.advance(0.0034)  # three SYNCs missed: not yet (half a period of tolerance)
    node.on_idle(clock.now())
    assert not node.watchdog.tripped
    clock.advance(0.0002)  # 3.6 ms without SYNC
    node.on_idle(clock.now())
    assert node.watchdog.tripped and node.phase is Phase.OWN_TIMER
    assert node.servo.sm.state is State.FAULT and node.crane.applied_n == 0.0
    while not node._finished():
        clock.advance(T)
        node.on_idle(clock.now())
    rows = node.recorder.rows
    assert rows[-1][COL["t"]] == pytest.approx(0.019, abs=1e-6)  # ran to the scenario's end
    own = [r for r in rows if r[COL["own_timer"]]]
    assert len(own) == 19 - 1 and all(r[COL["force_applied"]] == 0.0 for r in own)
    assert [e[2] for e in node.report.events].count("own_timer") == 1
    # a SYNC that comes back is answered with the state (FAULT), without stepping the crane
    n_rows, t = len(rows), node.t
    tick(node, bus, clock, c + 1)
    assert state(bus) is State.FAULT and len(node.recorder.rows) == n_rows and node.t == t


def test_realtime_steps_by_wall_time_and_lockstep_by_the_period(make_drive):
    for mode, expected in (("realtime", 0.0013), ("lockstep", T)):
        node, bus, clock = make_drive(mode=mode)
        configure(node, bus, clock)
        c = enable(node, bus, clock)
        put(node, bus, clock, rpdo(ENABLE_OPERATION, 0))
        tick(node, bus, clock, c, dt=0.0013)
        assert node.recorder.rows[1][COL["dt"]] == pytest.approx(expected)
        assert node.t == pytest.approx(expected)


def test_the_sync_counter_counts_lost_slots_modulo_0x1019_and_drops_repeats(make_drive):
    node, bus, clock = make_drive()
    configure(node, bus, clock, overflow=240)
    enable(node, bus, clock, counter=238)   # time zero at counter 239
    tick(node, bus, clock, 240)
    tick(node, bus, clock, 2)               # 1 was lost: the counter runs 1..240
    tick(node, bus, clock, 2)               # the same SYNC again
    assert [r[COL["seq"]] for r in node.recorder.rows] == [0, 1, 3]
    assert node.report.lost_syncs == 1 and node.report.rejected_syncs == 1
    assert node.t == pytest.approx(3 * T)  # lockstep: a lost slot still advances the plant


def test_sync_without_counter_is_accepted(make_drive):
    node, bus, clock = make_drive()
    configure(node, bus, clock)
    for cw in (SHUTDOWN, ENABLE_OPERATION):
        put(node, bus, clock, rpdo(cw, 0))
        tick(node, bus, clock, None)   # canopen's SyncProducer: no data byte
    tick(node, bus, clock, None)
    assert [r[COL["seq"]] for r in node.recorder.rows] == [0, 1]


def test_quick_stop_and_disable_end_the_run(make_drive):
    node, bus, clock = make_drive(fault_reaction="brake", brake_gain_n_s_per_m=100.0)
    configure(node, bus, clock)
    c = enable(node, bus, clock)
    for k in range(20):
        put(node, bus, clock, rpdo(ENABLE_OPERATION, 1000))
        tick(node, bus, clock, c + k)
    x_dot = node.crane.plant.outputs()[2]
    put(node, bus, clock, rpdo(QUICK_STOP, 0))
    tick(node, bus, clock, c + 20)
    assert state(bus) is State.QUICK_STOP_ACTIVE
    assert node.crane.applied_n == pytest.approx(-100.0 * node.crane.plant.outputs()[2], rel=1e-9) \
        and x_dot > 0  # the brake reaction
    assert not node.ended
    put(node, bus, clock, rpdo(DISABLE_VOLTAGE, 0))
    tick(node, bus, clock, c + 21)
    assert state(bus) is State.SWITCH_ON_DISABLED
    assert node.ended and node._finished()


def test_a_disable_voltage_that_re_arms_a_fault_reset_does_not_end_the_run(make_drive):
    """A master recovering the drive (master.on_fault: recover) sends Disable voltage between
    two Fault resets; only its stop sequence (Quick stop, then Disable voltage) ends the run."""
    node, bus, clock = make_drive(watchdog_cycles=3)
    configure(node, bus, clock)
    c = enable(node, bus, clock)
    for k in range(3):  # no RPDO: the watchdog trips
        tick(node, bus, clock, c + k)
    assert node.servo.sm.state is State.FAULT
    for k, cw in enumerate((FAULT_RESET, DISABLE_VOLTAGE, SHUTDOWN, ENABLE_OPERATION)):
        put(node, bus, clock, rpdo(cw, 0))
        tick(node, bus, clock, c + 3 + k)
        assert not node.ended, hex(cw)
    assert node.servo.sm.state is State.OPERATION_ENABLED


def test_sdo_abort_codes(make_drive):
    node, bus, clock = make_drive()
    cases = [(sdo_upload(DRIVE_ID, 0x2100, 0), 0x06020000),           # no such object
             (sdo_upload(DRIVE_ID, 0x1018, 9), 0x06090011),           # no such sub-index
             (sdo_download(DRIVE_ID, 0x6041, 0, 1, 2), 0x06010002),   # read-only
             (sdo_download(DRIVE_ID, 0x6040, 0, 6, 4), 0x06070010),   # 4 bytes to a U16
             (sdo_download(DRIVE_ID, 0x6060, 0, 7, 1), 0x06090030),   # mode 7 unsupported
             (sdo_download(DRIVE_ID, 0x605A, 0, 2, 2), 0x06090030),   # quick stop option
             (sdo_download(DRIVE_ID, 0x6076, 0, 0, 4), 0x06090032),   # a rated force of 0
             (sdo_download(DRIVE_ID, 0x1600, 1, 0x60410010, 4), 0x06010000),  # PDO valid
             (sdo_download(ENCODER_ID, 0x6001, 0, 2 ** 23, 4), 0x06090031)]   # > 0x6501
    for msg, code in cases:
        put(node, bus, clock, msg)
        node_id = msg.arbitration_id - 0x600
        assert sdo_reply(bus, node_id) == ("abort", code), hex(code)
    put(node, bus, clock, sdo_upload(DRIVE_ID, 0x1000, 0))
    assert sdo_reply(bus, DRIVE_ID) == ("ok", 0x00020192)
    put(node, bus, clock, nmt(NMT_STOP))
    bus.clear()
    put(node, bus, clock, sdo_upload(DRIVE_ID, 0x1000, 0))
    assert bus.frames(0x580 + DRIVE_ID) == []  # a stopped device does not answer SDO


def test_a_remap_in_cia_301_order_changes_the_frames(make_drive):
    node, bus, clock = make_drive()
    writes = [(0x1800, 1, 0x80000000 | 0x181, 4), (0x1800, 2, 1, 1), (0x1A00, 0, 0, 1),
              (0x1A00, 1, 0x60640020, 4), (0x1A00, 2, 0x20000008, 4), (0x1A00, 0, 2, 1),
              (0x1800, 1, 0x181, 4)]
    for index, sub, value, size in writes:
        put(node, bus, clock, sdo_download(DRIVE_ID, index, sub, value, size))
        assert sdo_reply(bus, DRIVE_ID) == ("ok", 0), (hex(index), sub)
    put(node, bus, clock, nmt(NMT_START))
    tick(node, bus, clock, 7)
    (data,) = bus.frames(0x181)
    assert struct.unpack("<iB", data) == (0, 7)  # position, then the SYNC counter echo
    bus.clear()
    put(node, bus, clock, nmt(NMT_RESET_COMM))  # back to the EDS: the default mapping
    put(node, bus, clock, nmt(NMT_START))
    assert len(bus.frames(0x181)[0]) == 8


def test_heartbeat_reports_the_nmt_state(make_drive):
    node, bus, clock = make_drive()
    put(node, bus, clock, sdo_download(DRIVE_ID, 0x1017, 0, 100, 2))
    bus.clear()
    for _ in range(3):
        node.devices.poll(clock.now())
        clock.advance(0.05)
    assert bus.frames(0x700 + DRIVE_ID) == [b"\x7f", b"\x7f"]  # at 0 and 100 ms
    put(node, bus, clock, nmt(NMT_START, DRIVE_ID))
    assert node.encoder.nmt_state == 0x7F  # addressed to the drive only
    clock.advance(0.1)
    node.devices.poll(clock.now())
    assert bus.frames(0x700 + DRIVE_ID)[-1] == b"\x05"


def test_the_slaves_are_polled_when_a_heartbeat_is_due_or_a_frame_moved_it(make_drive):
    """Between frames ``Devices.poll`` asks the slaves only once the next heartbeat is due;
    an SDO write of 0x1017 moves it (the new period from the next poll on), and so does an
    NMT command (the state in the heartbeat)."""
    node, bus, clock = make_drive()
    put(node, bus, clock, sdo_download(DRIVE_ID, 0x1017, 0, 100, 2))
    calls = []
    for slave in node.devices.slaves:
        slave.poll = (lambda poll: lambda now: calls.append(now) or poll(now))(slave.poll)
    bus.clear()
    due = node.devices.poll(clock.now())  # the heartbeat at once, the next in 100 ms
    assert due == pytest.approx(clock.now() + 0.1) and len(calls) == 2
    for _ in range(9):
        clock.advance(0.01)
        assert node.devices.poll(clock.now()) == due
    assert len(calls) == 2 and bus.frames(0x700 + DRIVE_ID) == [b"\x7f"]
    put(node, bus, clock, sdo_download(DRIVE_ID, 0x1017, 0, 20, 2))  # 90 ms in: 20 ms now
    node.devices.poll(clock.now())
    assert len(calls) == 4 and bus.frames(0x700 + DRIVE_ID)[-1] == b"\x7f"
    clock.advance(0.02)
    assert node.devices.poll(clock.now()) == pytest.approx(clock.now() + 0.02)
    assert len(bus.frames(0x700 + DRIVE_ID)) == 3  # at 0, 90 (the new period) and 110 ms
    put(node, bus, clock, nmt(NMT_START, DRIVE_ID))
    clock.advance(0.02)
    node.devices.poll(clock.now())
    assert bus.frames(0x700 + DRIVE_ID)[-1] == b"\x05"


def test_leaving_operational_while_enabled_faults_the_drive(make_drive):
    node, bus, clock = make_drive()
    configure(node, bus, clock)
    enable(node, bus, clock)
    bus.clear()
    put(node, bus, clock, nmt(NMT_PRE_OP))  # 0x6007 = 1 in the EDS: fault
    assert node.servo.sm.state is State.FAULT
    # EMCY: communication, generic (no heartbeat was lost: 0x8130 would say so)
    assert struct.unpack("<HB5s", bus.frames(0x080 + DRIVE_ID)[0])[0] == 0x8100


def test_bad_frames_are_counted_by_kind_never_fatal(make_drive):
    node, bus, clock = make_drive()
    configure(node, bus, clock)
    bad = [frame(0x201, b"\x01\x02"),                                  # RPDO too short
           frame(0x080, b"\x01\x02"),                                  # SYNC with 2 bytes
           can_message(0x201, b"\x0f\x00\xe8\x03", is_extended_id=True),   # extended id
           can_message(0x201, b"", is_remote_frame=True),                  # remote frame
           frame(0x123, b"\x00")]                                      # nobody's id
    for msg in bad:
        put(node, bus, clock, msg)
    assert node.report.rejected_frames == {"malformed": 2, "extended": 1, "remote": 1,
                                           "unknown_id": 1}
    assert node.servo.target_permille == 0  # the extended-id frame was not taken as an RPDO


def can_message(cob_id, data, **kw):
    import can

    kw.setdefault("is_extended_id", False)
    return can.Message(arbitration_id=cob_id, data=data, **kw)


def test_the_watchdog_re_arms_after_a_fault_reset_and_a_re_enable(make_drive):
    """Once tripped, reset and enabled again, a second loss of SYNC and RPDO trips it again:
    the drive must not push the crane on its own timer while enabled."""
    node, bus, clock = make_drive(mode="realtime", duration_s=0.05, watchdog_cycles=3)
    configure(node, bus, clock)
    c = enable(node, bus, clock)
    for k in range(3):  # no RPDO: the third SYNC trips it
        tick(node, bus, clock, c + k)
    assert node.report.watchdog_trips == 1 and node.servo.sm.state is State.FAULT
    c += 3
    for cw in (FAULT_RESET, SHUTDOWN, ENABLE_OPERATION):
        put(node, bus, clock, rpdo(cw, 300))
        tick(node, bus, clock, c)
        c += 1
    assert node.servo.sm.state is State.OPERATION_ENABLED and not node.watchdog.tripped
    clock.advance(0.0036)  # SYNC and RPDO gone
    node.on_idle(clock.now())
    assert node.report.watchdog_trips == 2 and node.servo.sm.state is State.FAULT
    assert node.crane.applied_n == 0.0
    # one event of kind watchdog per trip (what the bench and the summary count), the re-arm
    # an event of its own
    kinds = [e[2] for e in node.report.events]
    assert kinds.count("watchdog") == 2 and kinds.count("watchdog_rearmed") == 1


def test_an_old_or_second_masters_sync_steps_nothing(make_drive):
    node, bus, clock = make_drive()
    configure(node, bus, clock, overflow=240)
    c = enable(node, bus, clock, counter=10)   # time zero at counter 11
    tick(node, bus, clock, c)                  # 12
    tick(node, bus, clock, c - 1)              # 11 again: old
    tick(node, bus, clock, 200)                # far behind (a second master): old
    tick(node, bus, clock, c + 1)              # 13
    assert [r[COL["seq"]] for r in node.recorder.rows] == [0, 1, 2]
    assert node.report.rejected_syncs == 2 and node.report.lost_syncs == 0
    assert node.t == pytest.approx(2 * T)


def test_without_a_counter_every_sync_steps_the_drive_even_one_too_early(make_drive):
    """A real drive steps on every SYNC: one 0.2 ms after the last (jitter, or a second
    source: nothing tells them apart without a counter) steps the crane by its wall time."""
    node, bus, clock = make_drive(mode="realtime")
    configure(node, bus, clock)
    for cw in (SHUTDOWN, ENABLE_OPERATION):
        put(node, bus, clock, rpdo(cw, 0))
        tick(node, bus, clock, None)
    tick(node, bus, clock, None)
    tick(node, bus, clock, None, dt=0.0002)
    tick(node, bus, clock, None, dt=0.0008)
    rows = node.recorder.rows
    assert [r[COL["seq"]] for r in rows] == [0, 1, 2, 3]
    assert [r[COL["dt"]] for r in rows[2:]] == pytest.approx([0.0002, 0.0008])
    assert node.report.rejected_syncs == 0


def test_after_sync_was_lost_the_next_counter_is_the_new_reference(make_drive):
    """A master that stalled for longer than the watchdog skips the slots it missed: its
    counter comes back far ahead (here 150 after 5, more than half of 0x1019 = 240). The
    drive, on its own timer by then, takes it as the new reference and answers it; it must
    not ignore every later SYNC as an old one."""
    node, bus, clock = make_drive(mode="realtime", duration_s=0.5, watchdog_cycles=3)
    configure(node, bus, clock, overflow=240)
    c = enable(node, bus, clock, counter=3)
    put(node, bus, clock, rpdo(ENABLE_OPERATION, 100))
    tick(node, bus, clock, c)
    clock.advance(0.145)  # the master stalls 145 ms
    node.on_idle(clock.now())
    assert node.phase is Phase.OWN_TIMER and node.servo.sm.state is State.FAULT
    back = (c + 145) % 240
    for k in range(3):
        tick(node, bus, clock, back + k)
        assert bus.frames(0x181), "the drive answers the SYNC"
        assert drive_tpdo(bus.frames(0x181)[-1])[0] is not None
    assert node.report.rejected_syncs == 0 and node.sync.last_counter == back + 2
    # and the master can bring it back: fault reset, re-enable, the SYNCs step the crane
    c = back + 3
    for cw in (FAULT_RESET, SHUTDOWN, ENABLE_OPERATION):
        put(node, bus, clock, rpdo(cw, 0))
        tick(node, bus, clock, c)
        c += 1
    assert state(bus) is State.OPERATION_ENABLED and node.phase is not Phase.OWN_TIMER
    n = len(node.recorder.rows)
    put(node, bus, clock, rpdo(ENABLE_OPERATION, 0))
    tick(node, bus, clock, c)
    assert len(node.recorder.rows) == n + 1 and node.report.rejected_syncs == 0


def test_disable_voltage_to_a_faulted_drive_is_a_recovery_not_the_end(make_drive):
    """A master bringing a drive back from FAULT sends Disable voltage to re-arm the edge of
    Fault reset; only Disable voltage to a switched-on drive (the stop sequence) ends the
    drive's run."""
    node, bus, clock = make_drive(mode="lockstep", duration_s=0.05, watchdog_cycles=3)
    configure(node, bus, clock)
    c = enable(node, bus, clock)
    for k in range(3):  # no RPDO: the watchdog trips, FAULT
        tick(node, bus, clock, c + k)
    c += 3
    assert node.servo.sm.state is State.FAULT
    for cw in (FAULT_RESET, DISABLE_VOLTAGE, FAULT_RESET, SHUTDOWN, ENABLE_OPERATION):
        put(node, bus, clock, rpdo(cw, 0))
        tick(node, bus, clock, c)
        c += 1
        assert not node.ended, cw
    assert state(bus) is State.OPERATION_ENABLED
    put(node, bus, clock, rpdo(DISABLE_VOLTAGE, 0))  # switched on: the end
    tick(node, bus, clock, c)
    assert node.ended


def test_a_drive_left_in_quick_stop_without_sync_runs_on_and_finishes(make_drive):
    """The master vanished in its stop sequence: Quick stop came, Disable voltage and SYNC
    never did. The drive trips no watchdog (no force is enabled), but it does not wait (or
    spin) forever either: it runs the crane on its own timer to the scenario's end."""
    node, bus, clock = make_drive(mode="realtime", duration_s=0.03, watchdog_cycles=3)
    configure(node, bus, clock)
    c = enable(node, bus, clock)
    put(node, bus, clock, rpdo(QUICK_STOP, 0))
    tick(node, bus, clock, c)
    assert node.servo.sm.state is State.QUICK_STOP_ACTIVE and not node.servo.force_enabled
    t, poll = clock.now(), node.sc.drive.sync_poll_s
    due = node.sync.next_due()  # sleeps until it polls for the next SYNC, a poll before due
    assert poll > 0 and node._timeout(t, float("inf")) == pytest.approx(due - poll - t)
    clock.advance(due + poll - t)  # no SYNC in the poll: it waits for the watchdog, no spin
    assert not node._polls(clock.now()) and node._timeout(clock.now(), float("inf")) > 0.0015
    clock.advance(0.0036 - (due + poll - t))
    node.on_idle(clock.now())
    assert node.phase is Phase.OWN_TIMER and node.report.watchdog_trips == 0
    assert node._timeout(clock.now(), float("inf")) > 0.0  # the own timer's next tick
    for _ in range(40):
        clock.advance(T)
        node.on_idle(clock.now())
    assert node._finished()
    assert node.recorder.rows[-1][COL["t"]] == pytest.approx(0.029, abs=1e-6)


def test_a_drive_that_stays_behind_still_answers_every_half_period(make_drive):
    """Real time: a SYNC is answered once no frame waits, and after a stall only the last
    one. On a machine too slow for the drive (the emulated SocketCAN guest) a frame always
    waits: the drive used to answer its first SYNC and never again, and the master never
    saw it enabled. Now the last SYNC taken is answered half a period after the first one
    left unanswered."""
    node, bus, clock = make_drive(mode="realtime", duration_s=1.0)
    frames = [sdo_download(node_id, index, sub, value, size)  # configure(), inside run()
              for node_id, index, sub, value, size in ((DRIVE_ID, 0x6060, 0, 10, 1),
                                                        (DRIVE_ID, 0x1019, 0, 240, 1),
                                                        (DRIVE_ID, 0x1006, 0, 1000, 4),
                                                        (DRIVE_ID, 0x1400, 2, 1, 1),
                                                        (DRIVE_ID, 0x1800, 2, 1, 1),
                                                        (ENCODER_ID, 0x1800, 2, 1, 1))]
    frames.append(nmt(NMT_START))
    for k in range(1, 41):  # SYNC and RPDO each period; each frame takes 0.4 periods
        frames += [sync(k), rpdo(SHUTDOWN if k < 20 else ENABLE_OPERATION, 0)]
    bus.inbox.extend(frames)
    recv = bus.recv

    def slow_recv(timeout):
        msg = recv(timeout)
        if msg is None:
            node.stop_event.set()  # the backlog is over: end the loop
        clock.advance(0.4 * T)
        return msg

    bus.recv = slow_recv
    node.run()
    answers = bus.frames(0x181)
    # 40 SYNCs in 32 periods of frames (80 of them, 0.4 periods each): an answer to a SYNC
    # at least every other SYNC (its TPDOs, event-driven before NMT start, come once more)
    assert 20 <= len(answers) <= 41, len(answers)
    assert state(bus) is State.OPERATION_ENABLED  # the master could see it come up
