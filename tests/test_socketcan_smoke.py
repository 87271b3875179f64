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
