"""Smoke test of python-can's socketcan interface on a real (v)CAN interface.

Marked ``socketcan``: skipped on a kernel without SocketCAN (see conftest.py) and run by
tests/test_socketcan_tier.py in a QEMU guest that has vcan0.
"""

import os

import can
import pytest

pytestmark = pytest.mark.socketcan

CHANNEL = os.environ.get("CRANE_HIL_SOCKETCAN_CHANNEL", "vcan0")


def test_two_buses_exchange_frames():
    """Frames sent on one bus arrive on the other, unchanged; the sender hears no echo."""
    with can.Bus(interface="socketcan", channel=CHANNEL) as a, \
            can.Bus(interface="socketcan", channel=CHANNEL) as b:
        sent = [can.Message(arbitration_id=0x123, data=b"\x01\x02\x03", is_extended_id=False),
                can.Message(arbitration_id=0x1ABCDEF, data=bytes(range(8)), is_extended_id=True),
                can.Message(arbitration_id=0x7FF, data=b"", is_extended_id=False)]
        for msg in sent:
            a.send(msg)
        for msg in sent:
            got = b.recv(timeout=5)
            assert got is not None, f"frame {msg} never arrived"
            assert (got.arbitration_id, got.is_extended_id, bytes(got.data)) == \
                   (msg.arbitration_id, msg.is_extended_id, bytes(msg.data))
        b.send(can.Message(arbitration_id=0x42, data=b"\xff", is_extended_id=False))
        got = a.recv(timeout=5)
        assert got is not None and got.arbitration_id == 0x42  # the other way round too
        assert a.recv(timeout=0.2) is None  # no echo of a's own frames


def test_unknown_channel_raises():
    """A wrong interface name is an error (fails the run), never a silent skip."""
    with pytest.raises((OSError, can.CanError)):
        can.Bus(interface="socketcan", channel="nosuchcan0").shutdown()


def test_a_confirmed_frame_comes_back_to_its_own_socket_and_is_never_received():
    """``SocketCanBus``: a frame sent with ``more=True`` returns once the kernel gave it back
    (no echo given up); the echoes are dropped on receive, another node's frames come."""
    from hil.bus.base import SocketCanBus

    with can.Bus(interface="socketcan", channel=CHANNEL) as raw, \
            can.Bus(interface="socketcan", channel=CHANNEL) as peer:
        master = SocketCanBus(raw, {0x080, 0x201})
        for k in range(50):
            master.send_frame(0x201, bytes([k, 0, 0, 0]), more=True)
            master.send_frame(0x080, b"")
        assert master.unconfirmed == 0
        got = [(m.arbitration_id, bytes(m.data)) for m in iter(lambda: peer.recv(1.0), None)]
        assert got == [f for k in range(50) for f in ((0x201, bytes([k, 0, 0, 0])),
                                                      (0x080, b""))]
        peer.send(can.Message(arbitration_id=0x181, data=b"\x07", is_extended_id=False))
        msg = master.recv(1.0)
        assert (msg.arbitration_id, bytes(msg.data)) == (0x181, b"\x07")
        assert master.recv(0.2) is None  # no echo of the master's own 100 frames
