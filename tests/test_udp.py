"""The UDP bus's hot path (hil.bus.udp) against python-can's own wire format: what it sends is
byte for byte what ``pack_message`` gives, and what it receives is the message python-can's
``unpack_message`` makes, by the template or by msgpack. One UDP socket on 127.0.0.1 that
sends to itself (unicast: nothing leaves the host) stands in for the multicast socket."""

import socket
import struct
import threading
import time
from types import SimpleNamespace

import can
import pytest
from can.interfaces.udp_multicast.bus import SO_TIMESTAMPNS
from can.interfaces.udp_multicast.utils import pack_message, unpack_message

from hil.bus.udp import LONG_WAIT_S, TICK_MARGIN_S, UdpBus, _peek_id, _Template

FIELDS = ("arbitration_id", "is_extended_id", "is_remote_frame", "is_error_frame", "channel",
          "dlc", "data", "is_fd", "bitrate_switch", "error_state_indicator")


@pytest.fixture
def frames():
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    sock.setsockopt(socket.SOL_SOCKET, SO_TIMESTAMPNS, 1)
    multicast = SimpleNamespace(_socket=sock, _send_destination=sock.getsockname(),
                                timestamp_nanosecond=True)
    yield UdpBus(SimpleNamespace(_multicast=multicast))
    sock.close()


def same(a: can.Message, b: can.Message) -> bool:
    return all(getattr(a, f) == getattr(b, f) for f in FIELDS)


@pytest.mark.parametrize("cob_id", [0x000, 0x07F, 0x080, 0x0FF, 0x181, 0x201, 0x701, 0x7FF])
@pytest.mark.parametrize("n", range(9))
def test_a_template_packs_what_python_can_packs_and_reads_its_data_back(cob_id, n):
    data = bytes(range(1, n + 1))
    msg = can.Message(arbitration_id=cob_id, data=data, is_extended_id=False, timestamp=12.5)
    packed = pack_message(msg)
    template = _Template(cob_id)
    assert template.pack(12.5, data) == packed
    assert template.data(packed) == data
    assert _peek_id(packed) == cob_id


@pytest.mark.parametrize("msg", [
    can.Message(arbitration_id=0x181, data=b"\1\2", is_extended_id=True),
    can.Message(arbitration_id=0x181, is_remote_frame=True, dlc=2, is_extended_id=False),
    can.Message(arbitration_id=0x181, data=b"\1\2", is_extended_id=False, channel="can0"),
    can.Message(arbitration_id=0x181, data=bytes(12), is_extended_id=False, is_fd=True),
    can.Message(arbitration_id=0x181, data=b"\1\2", is_extended_id=False, is_error_frame=True),
], ids=["extended", "remote", "channel", "fd", "error"])
def test_a_frame_laid_out_otherwise_is_no_template_match(msg):
    assert _Template(0x181).data(pack_message(msg)) is None


def test_sent_frames_are_python_cans_bytes(frames):
    msg = can.Message(arbitration_id=0x201, data=b"\x0f\x00\x10\x27", is_extended_id=False)
    sock = frames._sock
    frames.send(msg)
    assert sock.recv(4096) == pack_message(msg)
    frames.send_frame(0x201, b"\x0f\x00\x10\x27")
    assert sock.recv(4096) == pack_message(msg)  # (timestamp 0.0, as a new Message has)


def test_a_tagged_bus_names_its_frames_sender_and_python_can_reads_them_as_before(frames):
    sock = frames._sock
    multicast = SimpleNamespace(_socket=sock, _send_destination=sock.getsockname(),
                                timestamp_nanosecond=True)
    tagged = [UdpBus(SimpleNamespace(_multicast=multicast), tagged=True) for _ in range(2)]
    tags = [bus._tag for bus in tagged]
    assert tags[0] < 0 and tags[1] < 0 and tags[0] != tags[1]  # two buses of one process
    msg = can.Message(arbitration_id=0x201, data=b"\x0f\x00\x10\x27", is_extended_id=False)
    extended = can.Message(arbitration_id=0x123456, data=b"\1", is_extended_id=True)
    tagged[0].send_frame(0x201, bytes(msg.data))
    tagged[1].send(msg)
    tagged[0].send(extended)
    frames.send_frame(0x201, bytes(msg.data))  # an untagged sender
    packed = [sock.recv(4096) for _ in range(4)]
    # python-can reads each as the frame sent: the tag sits where its receive time goes
    for data, sent in zip(packed, (msg, msg, extended, msg)):
        assert same(unpack_message(data, replace={"timestamp": 1.0}), sent)
    assert unpack_message(packed[2]).timestamp == tags[0]  # (a frame of no template too)
    for data in packed:
        sock.sendto(data, frames._dest)
    senders = []
    for _ in range(4):
        got = tagged[1].recv(1.0)
        assert got.timestamp > 0  # the kernel's receive time, not the tag
        senders.append(tagged[1].sender)
    assert senders == [tags[0], tags[1], tags[0], None]
    assert msg.timestamp == 0.0  # the message sent is not changed


@pytest.mark.parametrize("msg", [
    can.Message(arbitration_id=0x181, data=b"\x37\x02\x10\x00\x00\x00\x05\x00",
                is_extended_id=False),
    can.Message(arbitration_id=0x080, data=b"", is_extended_id=False),
    can.Message(arbitration_id=0x123456, data=b"\1\2\3", is_extended_id=True),
    can.Message(arbitration_id=0x601, data=b"\x40\x00\x10\x00\0\0\0\0", is_extended_id=False,
                channel="vcan0"),
    can.Message(arbitration_id=0x181, dlc=3, is_remote_frame=True, is_extended_id=False),
], ids=["tpdo", "sync", "extended", "channel", "remote"])
def test_received_frames_are_what_python_can_unpacks(frames, msg):
    before = time.time()
    frames._sock.sendto(pack_message(msg), frames._dest)
    got = frames.recv(1.0)
    assert same(got, unpack_message(pack_message(msg)))
    assert before - 1.0 < got.timestamp < time.time() + 1.0  # the kernel's receive time


def test_own_frames_are_dropped_and_fd_frames_ignored(frames):
    frames.own_ids = frozenset({0x080})
    frames.send_frame(0x080, b"\x01")
    frames.send(can.Message(arbitration_id=0x181, data=bytes(12), is_fd=True,
                            is_extended_id=False))
    frames.send_frame(0x181, b"\x02")
    got = frames.recv(1.0)
    assert (got.arbitration_id, bytes(got.data)) == (0x181, b"\x02")
    assert frames.recv(0.0) is None


def _rcvtimeo_s(bus) -> float:
    sec, usec = struct.unpack("@ll", bus._sock.getsockopt(socket.SOL_SOCKET, socket.SO_RCVTIMEO,
                                                          struct.calcsize("@ll")))
    return sec + usec * 1e-6


@pytest.mark.parametrize("wait_s", [0.0, 0.01, LONG_WAIT_S, 0.2])
def test_a_wait_with_nothing_queued_ends_empty_and_the_receive_timeout_never_exceeds_it(
        frames, wait_s):
    """A long wait blocks in the read itself (SO_RCVTIMEO), which the kernel rounds up to its
    tick (the value read back is the kernel's): set ``TICK_MARGIN_S`` inside the wait, it
    stays within it; a short one selects."""
    assert frames.recv(wait_s) is None
    rcvtimeo = _rcvtimeo_s(frames)
    assert rcvtimeo == 0.0 if wait_s < LONG_WAIT_S else 0.0 < rcvtimeo <= wait_s
    assert TICK_MARGIN_S < LONG_WAIT_S / 2  # (the first timeout set: half the wait)


def test_a_blocking_read_takes_a_frame_sent_while_it_waits_and_one_queued_before(frames):
    frames.send_frame(0x181, b"\x01")
    first = frames.recv(2.0)
    sender = threading.Timer(0.05, frames.send_frame, (0x182, b"\x02"))
    sender.start()
    second = frames.recv(2.0)
    sender.join()
    assert [(m.arbitration_id, bytes(m.data)) for m in (first, second)] == [
        (0x181, b"\x01"), (0x182, b"\x02")]
    frames.send_frame(0x183, b"\x03")
    frames._sock.settimeout(0.5)  # as python-can's send with a timeout leaves it
    assert frames.recv(None).arbitration_id == 0x183  # a wait for ever: no receive timeout
    assert _rcvtimeo_s(frames) == 0.0 and frames._sock.gettimeout() is None


def test_a_frame_that_came_while_the_wait_was_stopped_past_its_deadline_is_received(
        frames, monkeypatch):
    """A process stopped inside its wait (a host that takes the CPU away) finds, when it runs
    again, the frame that came meanwhile and its deadline past: the frame is what the wait
    returns, not a timeout (the drive took such a timeout for "no SYNC" with the SYNCs waiting
    in its socket, and tripped its watchdog)."""
    import hil.bus.udp as udp
    real_select = udp.select.select

    def stopped(rlist, wlist, xlist, timeout):
        frames.send_frame(0x080, b"")        # the master's SYNC comes while this one is stopped
        time.sleep(timeout + 0.003)          # and it runs again past its deadline
        return real_select(rlist, wlist, xlist, 0.0)

    monkeypatch.setattr(udp.select, "select", stopped)
    msg = frames.recv(0.002)
    assert msg is not None and msg.arbitration_id == 0x080


MIXED = [can.Message(arbitration_id=0x181, data=b"\x37\x02\x10\x00\x00\x00\x05\x00",
                     is_extended_id=False),
         can.Message(arbitration_id=0x080, data=b"", is_extended_id=False),
         can.Message(arbitration_id=0x123456, data=b"\1\2\3", is_extended_id=True),
         can.Message(arbitration_id=0x181, dlc=3, is_remote_frame=True, is_extended_id=False),
         can.Message(arbitration_id=0x701, data=b"\x05", is_extended_id=False,
                     channel="vcan0")]


def test_queued_hands_over_every_frame_in_batches_as_recv_would(frames):
    # 150 frames sent, the 30 SYNCs the node's own (the kernel's filter drops them): 120
    # queued, two recvmmsg batches (64 a call), then nothing; a classical data frame as
    # (stamp, id, data), anything else as the Message recv gives
    frames.own_ids = frozenset({0x080})
    sent = [MIXED[i % len(MIXED)] for i in range(150)]
    before = time.time()
    for msg in sent:
        frames._sock.sendto(pack_message(msg), frames._dest)
    batches = []
    while got := frames.queued():
        batches.append(got)
    assert [len(b) for b in batches] == [64, 56]
    kept = [m for m in sent if m.arbitration_id != 0x080]
    for (stamp, cob_id, data), msg in zip([e for b in batches for e in b], kept, strict=True):
        assert before - 1.0 < stamp < time.time() + 1.0  # the kernel's receive time
        if cob_id is None:
            assert same(data, unpack_message(pack_message(msg)))
            assert data.timestamp == stamp
        else:
            assert (cob_id, data) == (msg.arbitration_id, bytes(msg.data))
            assert not (msg.is_extended_id or msg.is_remote_frame or msg.channel)
    assert frames.queued() == []
