"""The simulated drive, frame by frame (a fake bus and a fake clock, the real FMU)."""

from dataclasses import replace

import pytest

from fakebus import FakeBus, CODEC
from hil.nodes.cia402 import (DISABLE_VOLTAGE, ENABLE_OPERATION, FAULT_RESET, QUICK_STOP, SHUTDOWN,
                        SWITCH_ON, State, state_from_statusword)
from hil.plant.effects import quantise
from hil.cycle import FakeClock
from hil.nodes.drive import DriveNode
from hil.config.scenario import Scenario, RunParams
from hil.rundir.schema import DRIVE

T = 1e-3
COL = {n: i for i, n in enumerate(DRIVE.columns)}


@pytest.fixture
def make_drive(crane_fmu):
    nodes = []

    def make(mode="lockstep", duration_s=0.02, **drive):
        sc = Scenario(run=RunParams(duration_s=duration_s, settle_time_s=0.0))
        if drive:
            sc = replace(sc, drive=replace(sc.drive, **drive))
        bus, clock = FakeBus(), FakeClock(100.0)
        node = DriveNode(sc, crane_fmu, CODEC, bus, mode, clock=clock)
        nodes.append(node)
        return node, bus, clock

    yield make
    for n in nodes:
        n.plant.close()


def command(node, bus, controlword, force=0.0, counter=0):
    bus.clear()
    node.on_rpdo(bus.frame("DRIVE_RPDO1", controlword, force, counter).data)
    replies = bus.sent_decoded("DRIVE_TPDO1")
    return state_from_statusword(replies[-1][0]) if replies else None


def enable(node, bus):
    for cw in (SHUTDOWN, SWITCH_ON, ENABLE_OPERATION):
        command(node, bus, cw)
    assert node.sm.state is State.OPERATION_ENABLED


def sync(node, bus, clock, counter, dt=T):
    clock.advance(dt)
    bus.clear()
    node.on_sync(counter, clock.now())


def test_bring_up_is_answered_with_the_statusword(make_drive):
    node, bus, _ = make_drive()
    assert command(node, bus, SHUTDOWN) is State.READY_TO_SWITCH_ON
    assert command(node, bus, SWITCH_ON) is State.SWITCHED_ON
    assert command(node, bus, ENABLE_OPERATION) is State.OPERATION_ENABLED
    assert bus.sent_decoded("ENCODER_TPDO1") == []  # the encoder only answers SYNCs
    assert [e[2] for e in node.report.events] == ["state"] * 3


def test_sync_sends_the_state_and_the_command_acts_one_cycle_later(make_drive):
    node, bus, clock = make_drive()
    enable(node, bus)
    sync(node, bus, clock, 0)
    (sw, pos, force, c4), = bus.sent_decoded("DRIVE_TPDO1")
    (angle, c8), = bus.sent_decoded("ENCODER_TPDO1")
    assert (pos, angle, c4, c8) == (0.0, quantise(0.2, 1e-6), 0, 0)
    assert state_from_statusword(sw) is State.OPERATION_ENABLED
    node.on_rpdo(bus.frame("DRIVE_RPDO1", ENABLE_OPERATION, 50.0, 0).data)
    assert node.applied == 0.0  # not before the next SYNC
    sync(node, bus, clock, 1)
    rows = node.report.rows
    assert rows[0][COL["force_applied"]] == 0.0
    assert rows[1][COL["force_applied"]] == 50.0  # in effect over [T, 2T)
    assert rows[1][COL["t"]] == T and rows[1][COL["rpdo_on_time"]]
    assert node.report.deadline_misses == 0


def test_force_is_clipped_and_only_applied_when_enabled(make_drive):
    node, bus, clock = make_drive(force_limit_n=150.0)
    command(node, bus, SHUTDOWN)
    command(node, bus, SWITCH_ON)
    sync(node, bus, clock, 0)
    node.on_rpdo(bus.frame("DRIVE_RPDO1", SWITCH_ON, 80.0, 0).data)
    sync(node, bus, clock, 1)
    assert node.applied == 0.0  # switched on, not operation-enabled
    node.on_rpdo(bus.frame("DRIVE_RPDO1", ENABLE_OPERATION, 1000.0, 1).data)
    sync(node, bus, clock, 2)
    assert node.applied == 150.0


def test_missing_rpdos_are_deadline_misses_and_trip_the_watchdog(make_drive):
    node, bus, clock = make_drive(watchdog_cycles=3)
    enable(node, bus)
    sync(node, bus, clock, 0)
    node.on_rpdo(bus.frame("DRIVE_RPDO1", ENABLE_OPERATION, 30.0, 0).data)
    sync(node, bus, clock, 1)
    assert node.applied == 30.0
    for k in (2, 3):
        sync(node, bus, clock, k)
        assert node.sm.state is State.OPERATION_ENABLED
        assert node.applied == 30.0  # the last valid target stays in effect
    sync(node, bus, clock, 4)  # third SYNC in a row without an RPDO
    assert node.report.deadline_misses == 3
    assert node.report.watchdog_trips == 1
    assert node.sm.state is State.FAULT and node.applied == 0.0
    assert bus.sent_decoded("DRIVE_EMCY")[0][0] == 0x8130
    kinds = [e[2] for e in node.report.events]
    assert kinds.count("deadline_miss") == 3 and "watchdog" in kinds
    assert state_from_statusword(bus.sent_decoded("DRIVE_TPDO1")[-1][0]) is State.FAULT
    # a faulted drive still answers a new command with its state (the master's stop sequence)
    assert command(node, bus, QUICK_STOP) is State.FAULT
    assert not node.ended
    # fault reset (rising edge of bit 7), then the drive can be enabled again
    assert command(node, bus, FAULT_RESET) is State.SWITCH_ON_DISABLED


def test_lost_sync_stops_the_force_and_the_drive_runs_on_its_own_timer(make_drive):
    node, bus, clock = make_drive(mode="realtime", duration_s=0.02, watchdog_cycles=3)
    enable(node, bus)
    sync(node, bus, clock, 0, dt=0.0)
    node.on_rpdo(bus.frame("DRIVE_RPDO1", ENABLE_OPERATION, 40.0, 0).data)
    sync(node, bus, clock, 1)
    assert node.applied == 40.0
    clock.advance(0.0029)
    node.on_idle(clock.now())
    assert not node.watchdog.tripped
    clock.advance(0.0002)  # 3.1 ms without SYNC
    node.on_idle(clock.now())
    assert node.watchdog.tripped and node.own_timer
    assert node.sm.state is State.FAULT and node.applied == 0.0
    while not node._finished():
        clock.advance(T)
        node.on_idle(clock.now())
    rows = node.report.rows
    assert rows[-1][COL["t"]] == pytest.approx(0.019)  # kept running to the scenario's end
    own = [r for r in rows if r[COL["own_timer"]]]
    assert len(own) == 19 - 1 and all(r[COL["force_applied"]] == 0.0 for r in own)
    assert [e[2] for e in node.report.events].count("own_timer") == 1
    # a SYNC that comes back is answered with the state (FAULT), without stepping the crane
    n_rows = len(rows)
    bus.clear()
    node.on_frame(bus.frame("SYNC", 42), clock.now())
    (sw, *_), = bus.sent_decoded("DRIVE_TPDO1")
    assert state_from_statusword(sw) is State.FAULT and len(node.report.rows) == n_rows


def test_realtime_steps_by_wall_time_and_lockstep_by_the_period(make_drive):
    for mode, expected in (("realtime", 0.0013), ("lockstep", T)):
        node, bus, clock = make_drive(mode=mode)
        enable(node, bus)
        sync(node, bus, clock, 0)
        sync(node, bus, clock, 1, dt=0.0013)
        assert node.report.rows[1][COL["dt"]] == pytest.approx(expected)
        assert node.t == pytest.approx(expected)


def test_a_lost_sync_keeps_its_slot(make_drive):
    node, bus, clock = make_drive()
    enable(node, bus)
    sync(node, bus, clock, 255)
    sync(node, bus, clock, 1)  # 0 was lost; the counter wraps at 256
    assert [r[COL["seq"]] for r in node.report.rows] == [0, 2]


def test_quick_stop_and_disable_end_the_run(make_drive):
    node, bus, clock = make_drive(fault_reaction="brake", brake_gain_n_s_per_m=100.0)
    enable(node, bus)
    sync(node, bus, clock, 0)
    node.on_rpdo(bus.frame("DRIVE_RPDO1", ENABLE_OPERATION, 100.0, 0).data)
    for k in range(1, 20):
        sync(node, bus, clock, k)
        node.on_rpdo(bus.frame("DRIVE_RPDO1", ENABLE_OPERATION, 100.0, k).data)
    x_dot = node.plant.outputs()[2]
    assert command(node, bus, QUICK_STOP) is State.QUICK_STOP_ACTIVE
    assert node.applied == pytest.approx(-100.0 * x_dot)  # the brake reaction
    assert not node.ended
    assert command(node, bus, DISABLE_VOLTAGE) is State.SWITCH_ON_DISABLED
    assert node.ended and node._finished()


def test_disable_voltage_ends_the_run_of_a_faulted_drive(make_drive):
    node, bus, clock = make_drive(watchdog_cycles=1)
    enable(node, bus)
    sync(node, bus, clock, 0)
    sync(node, bus, clock, 1)  # no RPDO: the watchdog trips
    assert node.sm.state is State.FAULT
    assert command(node, bus, DISABLE_VOLTAGE) is State.FAULT
    assert node.ended


def test_the_same_command_again_is_not_answered_in_the_cyclic_phase(make_drive):
    node, bus, clock = make_drive()
    enable(node, bus)
    sync(node, bus, clock, 0)
    bus.clear()
    node.on_rpdo(bus.frame("DRIVE_RPDO1", ENABLE_OPERATION, 1.0, 0).data)
    assert bus.sent == []  # only SYNCs make TPDOs while the loop runs


def test_a_malformed_frame_is_counted_not_fatal(make_drive):
    import can

    node, bus, clock = make_drive()
    rpdo = CODEC.message("DRIVE_RPDO1")
    node.on_frame(can.Message(arbitration_id=rpdo.frame_id, data=b"\x01\x02"), clock.now())
    assert node.report.decode_errors == 1
    assert node.sm.state is State.SWITCH_ON_DISABLED
