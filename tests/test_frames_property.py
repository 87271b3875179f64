"""No frame ends a node (issue 17, item 1): random frames of every length (0..8 bytes), and
remote, extended-ID and error frames, on every COB-ID, to the drive node (both its devices)
and to the controller node; what a node cannot parse is refused and counted, one count per
frame, and the node still serves afterwards. On the nodes directly: a fake bus and clock
(``fakebus``, ``scripted_plant``), a few seconds in all."""

from __future__ import annotations

import logging
import struct
from dataclasses import replace
from pathlib import Path

import can
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from fakebus import (NMT_START, FakeBus, RowCollector, frame, nmt, rpdo, sdo_reply, sdo_upload,
                     sync)
from hil.canopen.cia301 import ABORT_COMMAND_SPECIFIER
from hil.canopen.cia402 import ENABLE_OPERATION
from hil.config.scenario import RunParams, Scenario, load_scenario
from hil.control.link import Watch
from hil.control.node import ControllerNode
from hil.cycle import FakeClock
from hil.drive.devices import NMT_COMMANDS
from hil.drive.node import DriveNode
from hil.errors import FrameError
from hil.canopen.network import load_network
from scripted_plant import ScriptedBus, ScriptedPlant
from test_drive import DRIVE_ID, ENCODER_ID, NETWORK, configure, enable, make_drive  # noqa: F401

ROOT = Path(__file__).resolve().parents[1]
SETTINGS = settings(max_examples=20, deadline=None, derandomize=True,
                    suppress_health_check=[HealthCheck.too_slow])
# the COB-IDs some node takes, and their neighbours; any other 11-bit ID is drawn as well
KNOWN_IDS = [0x000, 0x080, 0x081, 0x082, 0x181, 0x182, 0x201, 0x281, 0x581, 0x582, 0x601,
             0x602, 0x701, 0x702, 0x77F, 0x7E5, 0x7FF]
SDO_COMMANDS = [0x00, 0x01, 0x10, 0x21, 0x22, 0x23, 0x2B, 0x2F, 0x40, 0x60, 0x70, 0x80, 0xA0,
                0xC0, 0xE0, 0xFF]
SDO_OBJECTS = [0x1000, 0x1005, 0x1006, 0x1017, 0x1018, 0x1019, 0x1400, 0x1600, 0x1800, 0x1A00,
               0x6040, 0x6060, 0x6071, 0x6072, 0x1234]


def _data_frame(cob_id: int, data: bytes) -> can.Message:
    return can.Message(arbitration_id=cob_id, data=data, is_extended_id=False)


@st.composite
def frames(draw) -> can.Message:
    """A frame of any length on any ID; SDO-like ones often (a command specifier and an
    object the devices have) so that the server's paths are reached, not only its length
    check; remote, extended and error frames too."""
    kind = draw(st.sampled_from(["data"] * 4 + ["sdo", "extended", "remote", "error"]))
    cob_id = draw(st.one_of(st.sampled_from(KNOWN_IDS), st.integers(0, 0x7FF)))
    data = draw(st.binary(max_size=8))
    if kind == "sdo":
        head = struct.pack("<BHB", draw(st.sampled_from(SDO_COMMANDS)),
                           draw(st.sampled_from(SDO_OBJECTS)), draw(st.integers(0, 3)))
        return _data_frame(draw(st.sampled_from([0x601, 0x602])),
                           (head + data)[:draw(st.sampled_from([8, 8, 8, 0, 1, 4, 7]))])
    if kind == "data":
        return _data_frame(cob_id, data)
    if kind == "extended":
        return can.Message(arbitration_id=draw(st.integers(0, 0x1FFFFFFF)), data=data,
                           is_extended_id=True)
    if kind == "remote":
        return can.Message(arbitration_id=cob_id, is_remote_frame=True, dlc=len(data),
                           is_extended_id=False)
    return can.Message(arbitration_id=cob_id, is_error_frame=True, data=data,
                       is_extended_id=False)


class Tracebacks(logging.Handler):
    """What canopen logged with a traceback (its SDO server's catch-all)."""

    def __init__(self):
        super().__init__(logging.DEBUG)
        self.records = []

    def emit(self, record):
        if record.exc_info:
            self.records.append(record)


@pytest.fixture(scope="module")
def tracebacks():
    handler = Tracebacks()
    logger = logging.getLogger("canopen")
    logger.addHandler(handler)
    yield handler
    logger.removeHandler(handler)


# -- the drive -------------------------------------------------------------------------------

def refused_by_drive(node: DriveNode, msg: can.Message) -> bool | None:
    """Whether the drive cannot parse a frame, from CiA 301 and its COB-IDs as they are now
    (a frame that can be a request, a SYNC or an RPDO may still be refused later for its
    values); None for an SDO segment, refused unless its transfer is open (the tests below)."""
    if msg.is_extended_id or msg.is_remote_frame or msg.is_error_frame:
        return True
    cob, data, devices = msg.arbitration_id, bytes(msg.data), node.devices
    if cob == 0x000:
        return len(data) != 2 or data[0] not in NMT_COMMANDS
    if cob == devices.sync_id:
        return len(data) > 1
    if cob in (0x600 + DRIVE_ID, 0x600 + ENCODER_ID):
        if len(data) == 8 and data[0] & 0xE0 in (0x00, 0x60):
            return None
        return len(data) != 8 or data[0] & 0xE0 == 0xE0
    if cob in node.servo.rpdos:
        return len(data) != node.servo.rpdos[cob].codec.dlc
    if 0x701 <= cob <= 0x77F and cob - 0x700 not in (DRIVE_ID, ENCODER_ID):
        # another node's heartbeat (the master's): seen by every node, refused if it is none
        return len(data) != 1 or data[0] not in (0x00, 0x04, 0x05, 0x7F)
    return True  # no device takes it


def refused(report) -> int:
    return sum(report.rejected_frames.values())


@SETTINGS
@given(st.lists(frames(), min_size=1, max_size=40), st.integers(1, 5))
def test_no_frame_ends_the_drive_and_each_it_cannot_parse_is_counted_once(crane_fmu,
                                                                         tracebacks, msgs,
                                                                         every):
    sc = Scenario(run=RunParams(duration_s=0.05, settle_time_s=0.0))
    bus, clock = FakeBus(), FakeClock(100.0)
    node = DriveNode(sc, crane_fmu, NETWORK, bus, "lockstep", clock=clock,
                     recorder=RowCollector())
    try:
        node.devices.power_on()
        configure(node, bus, clock)
        counter = enable(node, bus, clock)
        for i, msg in enumerate(msgs):
            before, bad = refused(node.report), refused_by_drive(node, msg)
            node.on_frame(msg, clock.now())  # never raises
            if bad is not None:
                assert refused(node.report) == before + bad, msg
            if i % every == 0:  # the master's cycle goes on between them
                clock.advance(1e-3)
                node.on_frame(rpdo(ENABLE_OPERATION, 0), clock.now())
                node.on_frame(sync(counter % 240 + 1), clock.now())
                counter += 1
        # still serving: started again if a frame stopped or reset it, each device answers
        node.on_frame(nmt(NMT_START), clock.now())
        for node_id in (DRIVE_ID, ENCODER_ID):
            bus.clear()
            node.on_frame(sdo_upload(node_id, 0x1000, 0), clock.now())
            assert sdo_reply(bus, node_id)[0] == "ok"
        assert tracebacks.records == []
    finally:
        node.crane.plant.close()


def test_a_0_byte_sdo_request_is_counted_and_unanswered_and_the_drive_still_serves(make_drive):
    """It used to raise ``struct.error`` out of canopen's SdoServer and end the drive (run
    outcome node_lost)."""
    node, bus, clock = make_drive()
    for node_id in (DRIVE_ID, ENCODER_ID):
        bus.clear()
        node.on_frame(frame(0x600 + node_id, b""), clock.now())
        assert bus.frames(0x580 + node_id) == []
        node.on_frame(sdo_upload(node_id, 0x1000, 0), clock.now())
        assert sdo_reply(bus, node_id)[0] == "ok"
    assert node.report.rejected_frames == {"malformed": 2}
    assert any("SDO request of 0 bytes" in e[3] for e in node.report.events)


def test_a_segment_without_its_transfer_gets_the_cia301_abort_and_is_counted(make_drive):
    """An upload segment as the first request raised from canopen's own error handler (its
    abort names the last transfer's object: none yet)."""
    node, bus, clock = make_drive()
    for command in (0x60, 0x00, 0xE0):
        bus.clear()
        node.on_frame(frame(0x600 + ENCODER_ID, struct.pack("<BHB4x", command, 0x1018, 1)),
                      clock.now())
        assert sdo_reply(bus, ENCODER_ID) == ("abort", ABORT_COMMAND_SPECIFIER)
        assert struct.unpack_from("<HB", bus.frames(0x582)[-1], 1) == (0x1018, 1)
    assert node.report.rejected_frames == {"malformed": 3}


def test_a_segmented_upload_still_works_segment_by_segment(make_drive):
    """The gate lets a segment through while its transfer is open (0x1008, the device
    name, is longer than 4 bytes), and refuses one after the last."""
    node, bus, clock = make_drive()
    node.on_frame(sdo_upload(DRIVE_ID, 0x1008, 0), clock.now())
    size = struct.unpack_from("<I", bus.frames(0x581)[-1], 4)[0]
    assert bus.frames(0x581)[-1][0] & 0xE3 == 0x41 and size > 4  # segmented, size indicated
    text, toggle = b"", 0
    while True:
        node.on_frame(frame(0x601, bytes((0x60 | toggle,)) + bytes(7)), clock.now())
        reply = bus.frames(0x581)[-1]
        text += reply[1:8 - ((reply[0] >> 1) & 7)]
        toggle ^= 0x10
        if reply[0] & 1:
            break
    assert len(text) == size and node.report.rejected_frames == {}
    node.on_frame(frame(0x601, bytes((0x60 | toggle,)) + bytes(7)), clock.now())
    assert sdo_reply(bus, DRIVE_ID) == ("abort", ABORT_COMMAND_SPECIFIER)


@pytest.mark.parametrize("data", [b"", b"\x01", b"\x01\x00\x00", b"\x03\x00"])
def test_an_nmt_frame_that_is_no_command_is_counted_and_changes_nothing(make_drive, data):
    node, bus, clock = make_drive()
    state = node.servo.nmt_state
    node.on_frame(frame(0x000, data), clock.now())
    assert node.report.rejected_frames == {"malformed": 1}
    assert node.servo.nmt_state == state


# -- the controller ---------------------------------------------------------------------------

def refused_by_controller(msg: can.Message) -> bool:
    """What the controller (default network file) cannot parse while it runs: anything but the
    plant's TPDOs (drive 8 bytes, encoder 4), heartbeats (1 byte, an NMT state), EMCYs (8)."""
    if msg.is_extended_id or msg.is_remote_frame or msg.is_error_frame:
        return True
    cob, n = msg.arbitration_id, len(msg.data)
    if cob in (0x181, 0x182):
        return n != {0x181: 8, 0x182: 4}[cob]
    if cob in (0x701, 0x702):
        return n != 1 or msg.data[0] not in (0x00, 0x04, 0x05, 0x7F)
    if cob in (0x081, 0x082):
        return n != 8
    return True


class Injecting(ScriptedPlant):
    """The scripted plant; before its answer to each SYNC, the next of ``batches``."""

    def __init__(self, clock, batches):
        super().__init__(clock)
        self.batches = list(batches)

    def answer(self, msg):
        out = super().answer(msg)
        if msg.arbitration_id == 0x080 and self.batches:
            out = self.batches.pop(0) + out
        return out


@settings(max_examples=15, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(st.lists(frames().filter(refused_by_controller), max_size=6), min_size=1,
                max_size=24))
def test_no_frame_ends_the_controller_and_each_it_cannot_parse_is_counted_once(batches):
    sc = load_scenario(ROOT / "configs" / "paper_fig3.yaml")
    sc = replace(sc, run=replace(sc.run, duration_s=0.02))
    clock = FakeClock(100.0)
    plant = Injecting(clock, batches)
    bus = ScriptedBus(plant, clock)
    try:
        node = ControllerNode(sc, load_network(sc.network), bus, "lockstep", clock=clock,
                              recorder=RowCollector())
        rep = node.run()
    finally:
        bus.shutdown()
    assert plant.batches == []  # every batch went out before a SYNC's TPDOs, so was read
    assert (rep.outcome, rep.cycles) == ("completed", 20)
    assert refused(rep) == sum(len(b) for b in batches)


def test_a_heartbeat_that_is_none_is_refused_and_the_node_not_heard():
    events = []
    sc = load_scenario(ROOT / "configs" / "paper_fig3.yaml")
    clock = FakeClock(100.0)
    bus = ScriptedBus(ScriptedPlant(clock), clock)
    try:
        node = ControllerNode(sc, load_network(sc.network), bus, "lockstep", clock=clock)
        node.configure()
    finally:
        bus.shutdown()
    watch = Watch(node.link, node.network, 0.0, lambda *e: events.append(e))
    for data in (b"", b"\x05\x05", b"\x33"):
        with pytest.raises(FrameError, match="heartbeat of drive"):
            watch.on_frame(0x701, data, 1.0)
    with pytest.raises(FrameError, match="EMCY of encoder: 2 bytes"):
        watch.on_frame(0x082, b"\x00\x10", 1.0)
    assert set(watch.last_seen.values()) <= {0.0} and events == []
    assert watch.on_frame(0x701, b"\x04", 1.0) and events[-1][1] == "drive reports STOPPED"
