"""The drive's state belongs to its master (issue 17, item 2), frame by frame on the fake bus:
while the drive is enabled, an SDO download that would change the mode of operation (0x6060),
the max torque (0x6072), the SYNC period (0x1006) or a unit (0x6076, 0x608F, 0x6092) is
refused with CiA 301's abort 0x08000022 (present device state), counted ``sdo_refused`` and
reported; the run goes on as before. Before, a foreign 0x6060 := 0 mid-run made the drive
apply 0 N for 3,802 cycles while the run said ``completed``, and 0x6072 := 0 and 0x1006 := 0
were taken too. In any other state the writes are taken, and the master's RPDO may still
carry them."""

import struct

import pytest

from fakebus import drive_tpdo, frame, rpdo, sdo_download, sdo_reply, sdo_upload
from hil.canopen.cia301 import ABORT_DEVICE_STATE
from hil.canopen.cia402 import (DISABLE_OPERATION, ENABLE_OPERATION, QUICK_STOP,
                                SW_DRIVE_FOLLOWS, State)
from hil.drive.servo import MASTERS
from test_drive import DRIVE_ID, T, configure, enable, make_drive, put, state, tick  # noqa: F401
from test_drive_state import RPDO_FORMAT, _remapped

# (index, sub, a new value, size in bytes): each would change what the master set
WRITES = [(0x6060, 0, 0, 1), (0x6072, 0, 0, 2), (0x1006, 0, 0, 4), (0x6076, 0, 1, 4),
          (0x608F, 1, 1, 4), (0x6092, 2, 7, 4)]
FORCE_PERMILLE = 500  # 50 N (0x6076 = 100 N per 1000)


def _upload(node, bus, clock, index, sub):
    put(node, bus, clock, sdo_upload(DRIVE_ID, index, sub))
    return sdo_reply(bus, DRIVE_ID)


def _running(make_drive):
    """A drive enabled in mode 10, applying 50 N; the next SYNC counter."""
    node, bus, clock = make_drive(watchdog_cycles=1000)
    configure(node, bus, clock)
    c = enable(node, bus, clock)
    put(node, bus, clock, rpdo(ENABLE_OPERATION, FORCE_PERMILLE))
    tick(node, bus, clock, c)
    assert node.crane.applied_n == 50.0
    return node, bus, clock, c + 1


def _refused(node) -> list[str]:
    return [e[3] for e in node.report.events if e[2] == "frame_rejected"
            and e[3].startswith("sdo_refused")]


@pytest.mark.parametrize("index, sub, value, size", WRITES)
def test_an_enabled_drive_refuses_an_sdo_write_of_its_masters_objects(make_drive, index, sub,
                                                                       value, size):
    node, bus, clock, c = _running(make_drive)
    before = _upload(node, bus, clock, index, sub)
    put(node, bus, clock, sdo_download(DRIVE_ID, index, sub, value, size))
    assert sdo_reply(bus, DRIVE_ID) == ("abort", ABORT_DEVICE_STATE)
    assert _upload(node, bus, clock, index, sub) == before != ("ok", value)
    # the run is unaffected: the mode, the limit, the units and the SYNC period as they were
    for k in range(3):
        put(node, bus, clock, rpdo(ENABLE_OPERATION, FORCE_PERMILLE))
        tick(node, bus, clock, c + k)
        sw, _, torque = drive_tpdo(bus.frames(0x181)[-1])
        assert sw & SW_DRIVE_FOLLOWS and torque == FORCE_PERMILLE
        assert node.crane.applied_n == 50.0
    assert node.sync.period_s == T and node.devices.scaling.force_n_per_permille == 0.1
    assert node.devices.scaling.position_m_per_increment == 1e-6
    assert node.report.rejected_frames == {"sdo_refused": 1}
    (text,) = _refused(node)
    assert text == (f"sdo_refused: {node.servo.name}: SDO write 0x{index:04X}:{sub} := {value} "
                    f"({MASTERS[index]}) in "
                    f"OPERATION_ENABLED: refused, abort 0x08000022; it stays {before[1]}")


def test_the_same_value_again_is_taken_while_enabled(make_drive):
    """A write that changes nothing (a master or a tool writing its configuration again)."""
    node, bus, clock, c = _running(make_drive)
    for index, sub, size in ((0x6060, 0, 1), (0x6072, 0, 2), (0x1006, 0, 4), (0x6076, 0, 4)):
        value = _upload(node, bus, clock, index, sub)[1]
        put(node, bus, clock, sdo_download(DRIVE_ID, index, sub, value, size))
        assert sdo_reply(bus, DRIVE_ID) == ("ok", 0), hex(index)
    assert "sdo_refused" not in node.report.rejected_frames


def test_quick_stop_active_refuses_them_too(make_drive):
    """Enable operation takes QUICK STOP ACTIVE back to OPERATION ENABLED (transition 16)
    without passing a state where a master sets them."""
    node, bus, clock, c = _running(make_drive)
    put(node, bus, clock, rpdo(QUICK_STOP, 0))
    tick(node, bus, clock, c)
    assert state(bus) is State.QUICK_STOP_ACTIVE
    put(node, bus, clock, sdo_download(DRIVE_ID, 0x6072, 0, 0, 2))
    assert sdo_reply(bus, DRIVE_ID) == ("abort", ABORT_DEVICE_STATE)
    assert "QUICK_STOP_ACTIVE" in _refused(node)[0]


def test_switched_on_takes_them_and_enabled_again_the_drive_applies_what_was_written(make_drive):
    """The path a foreign tool still has: the drive not enabled (here Disable operation), the
    writes are taken; enabled again, the drive applies what they say (no force in mode 0, the
    force clipped to a new 0x6072). The master's supervisor judges that (0x6061, 0x6077):
    tests/test_sdo_guard_run.py."""
    node, bus, clock, c = _running(make_drive)
    put(node, bus, clock, rpdo(DISABLE_OPERATION, FORCE_PERMILLE))
    tick(node, bus, clock, c)
    assert state(bus) is State.SWITCHED_ON and node.crane.applied_n == 0.0
    for index, value, size in ((0x6072, 100, 2), (0x1006, 2000, 4)):
        put(node, bus, clock, sdo_download(DRIVE_ID, index, 0, value, size))
        assert sdo_reply(bus, DRIVE_ID) == ("ok", 0)
    put(node, bus, clock, rpdo(ENABLE_OPERATION, FORCE_PERMILLE))
    tick(node, bus, clock, c + 1)
    assert node.crane.applied_n == 10.0 and node.sync.period_s == 0.002  # clipped to 10 N
    put(node, bus, clock, rpdo(DISABLE_OPERATION, FORCE_PERMILLE))
    tick(node, bus, clock, c + 2)
    put(node, bus, clock, sdo_download(DRIVE_ID, 0x6060, 0, 0, 1))
    assert sdo_reply(bus, DRIVE_ID) == ("ok", 0)
    put(node, bus, clock, rpdo(ENABLE_OPERATION, FORCE_PERMILLE))
    tick(node, bus, clock, c + 3)
    sw, _, torque = drive_tpdo(bus.frames(0x181)[-1])
    assert state(bus) is State.OPERATION_ENABLED and not sw & SW_DRIVE_FOLLOWS
    assert node.crane.applied_n == 0.0 and torque == 0
    assert node.report.rejected_frames == {}


def test_the_masters_rpdo_may_change_them_while_enabled(make_drive):
    """An RPDO is the channel the master mapped: its max torque and mode are taken enabled
    (a master switching modes on the fly), where the same change by SDO is refused."""
    node, bus, clock = make_drive(watchdog_cycles=1000)
    _remapped(node, bus, clock)  # RPDO1: controlword, target, max torque, mode
    configure(node, bus, clock)
    for c, (cw, target, limit) in enumerate(((0x06, 0, 2000), (ENABLE_OPERATION, 500, 2000),
                                              (ENABLE_OPERATION, 500, 200)), start=1):
        put(node, bus, clock, frame(0x201, struct.pack(RPDO_FORMAT, cw, target, limit, 10)))
        tick(node, bus, clock, c)
    assert node.crane.applied_n == 20.0 and node.servo.max_permille == 200
    put(node, bus, clock, sdo_download(DRIVE_ID, 0x6072, 0, 2000, 2))
    assert sdo_reply(bus, DRIVE_ID) == ("abort", ABORT_DEVICE_STATE)
    assert node.servo.max_permille == 200 and node.report.rejected_frames == {"sdo_refused": 1}
