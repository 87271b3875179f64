"""The node's bus (hil.bus.base): ``open_bus`` builds the layers from the config and the
faults, each an explicit class whose methods are its own (none replaced on an instance);
``send_frame(..., more=True)`` holds a frame on the UDP bus until the next one and sends both
in one ``sendmmsg``, each still a datagram in python-can's format. The UDP tests use one
socket on 127.0.0.1 that sends to itself (unicast: nothing leaves the host)."""

import socket
import time
from types import SimpleNamespace

import can
import pytest
from can.interfaces.udp_multicast.bus import SO_TIMESTAMPNS
from can.interfaces.udp_multicast.utils import pack_message, unpack_message

from hil.bus.base import CanBus, NodeBus
from hil.bus.faults import Drop, FaultyBus
from hil.bus.mmsg import BatchSender
from hil.bus.timeline import WireTimedBus
from hil.bus.transport import BusConfig, open_bus
from hil.bus.udp import UdpBus

PROTOCOL = ("recv", "send", "send_frame", "shutdown")


def layers(bus) -> list:
    out = [bus]
    while isinstance(out[-1], FaultyBus | WireTimedBus):
        out.append(out[-1].inner if isinstance(out[-1], FaultyBus) else out[-1].bus)
    return out


def channel() -> str:
    return f"stack-{time.monotonic_ns()}"


@pytest.mark.parametrize("bitrate, faults, expected", [
    (None, (), [CanBus]),
    (500_000, (), [WireTimedBus, CanBus]),
    (None, (Drop(node="controller"),), [FaultyBus, CanBus]),
    (500_000, (Drop(),), [FaultyBus, WireTimedBus, CanBus]),
    (None, (Drop(node="drive"),), [CanBus]),  # a fault of the other node: no wrapper
], ids=["plain", "wire-timed", "faults", "both", "other-node"])
def test_open_bus_builds_each_layer_once_as_an_explicit_class(bitrate, faults, expected):
    cfg = BusConfig(interface="virtual", channel=channel(), bitrate=bitrate)
    with open_bus(cfg, {0x080}, node="controller", faults=faults, now=lambda: 0.0) as bus:
        stack = layers(bus)
        assert [type(b) for b in stack] == expected
        for b in stack:
            assert isinstance(b, NodeBus) and b.cfg == cfg
            assert not set(PROTOCOL) & set(vars(b)), "a method replaced on the instance"
        assert bus.own_ids == {0x080} and isinstance(bus.python_can, can.BusABC)
        bus.own_ids = {0x080, 0x201}  # as a node sets them: where they are filtered
        filtering = next(b for b in stack if type(b) is (WireTimedBus if bitrate else CanBus))
        assert filtering.own_ids == {0x080, 0x201} and stack[-1].own_ids == (
            set() if bitrate else {0x080, 0x201})  # the wire timeline needs the own frames


def test_the_plain_bus_drops_the_frames_of_its_own_ids():
    name = channel()
    plain = BusConfig(interface="virtual", channel=name)
    with open_bus(plain, {0x080}) as ctrl, open_bus(plain) as other:
        other.send_frame(0x080, b"\x01")  # an ID the controller sends: dropped there
        other.send_frame(0x181, b"\x02")
        assert ctrl.recv(0.5).arbitration_id == 0x181
        assert ctrl.recv(0.05) is None
        ctrl.send_frame(0x080, b"\x03")
        assert bytes(other.recv(0.5).data) == b"\x03"


@pytest.fixture
def udp():
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    sock.setsockopt(socket.SOL_SOCKET, SO_TIMESTAMPNS, 1)
    down = []
    multicast = SimpleNamespace(_socket=sock, _send_destination=sock.getsockname(),
                                timestamp_nanosecond=True)
    yield UdpBus(SimpleNamespace(_multicast=multicast, shutdown=lambda: down.append(1))), down
    sock.close()


def queued(sock) -> list[bytes]:
    out = []
    while True:
        try:
            out.append(sock.recv(4096, socket.MSG_DONTWAIT))
        except BlockingIOError:
            return out


def frame(cob_id: int, data: bytes) -> can.Message:
    return can.Message(arbitration_id=cob_id, data=data, is_extended_id=False)


def test_more_holds_a_frame_until_the_next_then_sends_both_as_python_cans_datagrams(udp):
    bus, _ = udp
    bus.send_frame(0x181, bytes(range(8)), True)
    bus.send_frame(0x182, b"\1\2\3\4", True)
    assert queued(bus.socket) == []  # held
    bus.send_frame(0x201, b"\x0f\0\0\0")
    assert queued(bus.socket) == [pack_message(frame(0x181, bytes(range(8)))),
                                  pack_message(frame(0x182, b"\1\2\3\4")),
                                  pack_message(frame(0x201, b"\x0f\0\0\0"))]
    bus.send_frame(0x080, b"\x01")  # without more: at once
    assert [unpack_message(d).arbitration_id for d in queued(bus.socket)] == [0x080]


def test_a_frame_made_in_advance_is_the_datagram_send_frame_sends_and_follows_held_ones(udp):
    """``frame(cob_id, data)``: the SYNC of each slot, packed before its tick; sent, it is
    byte for byte what ``send_frame`` sends, after any frame held (``more``)."""
    bus, _ = udp
    sync = bus.frame(0x080, b"\x07")
    sync()
    bus.send_frame(0x080, b"\x07")
    first, second = queued(bus.socket)
    assert first == second == pack_message(frame(0x080, b"\x07"))
    bus.send_frame(0x201, b"\x0f\0\0\0", True)
    sync()
    assert [unpack_message(d).arbitration_id for d in queued(bus.socket)] == [0x201, 0x080]


def test_a_frame_made_in_advance_meets_the_faults_of_the_layer_it_was_made_on():
    """On a layer over the transport (here the faults), ``frame`` sends through that layer's
    ``send_frame``: a SYNC made in advance is dropped as any other."""
    sent = []

    class Bottom(NodeBus):
        def send(self, msg, timeout=None):
            sent.append(msg.arbitration_id)

        def send_frame(self, cob_id, data, more=False):
            sent.append(cob_id)

    drop = Drop(node="controller", ids=(0x080,), direction="tx")
    bus = FaultyBus(Bottom(), "controller", (drop,), now=lambda: 1.0)
    bus.frame(0x080, b"\x01")()
    bus.frame(0x201, b"\x0f\0\0\0")()
    assert sent == [0x201] and bus.counts[("drop", 0x080)] == 1


@pytest.mark.parametrize("then", ["send", "recv", "shutdown"])
def test_a_held_frame_goes_out_before_a_message_a_receive_or_the_end(udp, then):
    bus, down = udp
    bus.send_frame(0x201, b"\x0f\0\0\0", True)
    if then == "send":
        bus.send(frame(0x080, b"\x01"))
        assert [unpack_message(d).arbitration_id for d in queued(bus.socket)] == [0x201, 0x080]
        return
    if then == "recv":
        assert bus.recv(1.0).arbitration_id == 0x201  # it never waits on a receive
    else:
        bus.shutdown()
        assert down and [unpack_message(d).arbitration_id
                         for d in queued(bus.socket)] == [0x201]


class CountingSocket(socket.socket):
    sendtos = 0

    def sendto(self, *args):
        CountingSocket.sendtos += 1
        return super().sendto(*args)


def test_a_batch_is_one_system_call_and_a_batch_too_large_falls_back_to_sendto():
    with CountingSocket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.bind(("127.0.0.1", 0))
        sender = BatchSender(sock, sock.getsockname(), slots=2)
        assert sender.available, "libc has sendmmsg on Linux"
        CountingSocket.sendtos = 0
        sender.send([b"one", b"two"])
        assert CountingSocket.sendtos == 0 and queued(sock) == [b"one", b"two"]
        sender.send([b"a", b"b", b"c"])  # more than the slots
        assert CountingSocket.sendtos == 3 and queued(sock) == [b"a", b"b", b"c"]


def test_the_kernel_drops_the_own_frames_and_passes_everything_else(udp):
    bus, _ = udp
    own = {0x000, 0x07F, 0x080, 0x0FF, 0x201, 0x7FF}
    bus.own_ids = own
    ids = [0x000, 0x001, 0x07F, 0x080, 0x081, 0x0FF, 0x100, 0x201, 0x202, 0x7FF, 0x700]
    for i in ids:
        bus.send_frame(i, b"\x01")
    ext = can.Message(arbitration_id=0x12345, data=b"\1", is_extended_id=True)  # (0xce)
    bus.send(ext)
    bus.socket.sendto(b"short", bus._dest)  # shorter than the identifier's offset
    got = queued(bus.socket)
    assert [unpack_message(d).arbitration_id for d in got[:-2]] == [i for i in ids
                                                                     if i not in own]
    assert got[-2:] == [pack_message(ext), b"short"]
    bus.own_ids = set()  # detached: every frame comes back
    bus.send_frame(0x080, b"\x01")
    assert [unpack_message(d).arbitration_id for d in queued(bus.socket)] == [0x080]
