"""The lockstep master's RPDO and the SYNC after it on SocketCAN (``hil.bus.base.SocketCanBus``).

A kernel queues a sent frame at every socket of the host in one pass, the sender's own
included when it asked for its echoes; but two frames sent one after the other from two CPUs
can pass each other (each waits in its CPU's backlog). ``Kernel`` models that on the host
(which has no SocketCAN) with python-can's ``Message``: a frame sent waits until a socket
reads, and the kernel then delivers the newest waiting frame first, the worst order a
deferred backlog gives. Plain python-can sending RPDO then SYNC lets the SYNC reach the drive
first (the defect a lockstep run on vcan0 had); ``SocketCanBus`` sends the SYNC only once
the RPDO's echo came, so the drive reads them in the order sent, also under the frame faults
of the master (``FaultyBus``)."""

import socket

import can
import pytest

from hil.bus.base import CanBus, SocketCanBus
from hil.bus.faults import FaultyBus
from hil.config.faults import Drop, Duplicate


class Kernel:
    """The sockets of one vcan device; ``pending``: frames sent and not yet delivered."""

    def __init__(self, newest_first: bool = True):
        self.sockets: list = []
        self.pending: list = []
        self.newest_first = newest_first

    def deliver_one(self) -> bool:
        """One backlog pass: the newest frame waiting (or the oldest), to every socket that
        takes it."""
        if not self.pending:
            return False
        sender, msg = self.pending.pop(-1 if self.newest_first else 0)
        for s in self.sockets:
            if s is not sender or s.own_echoes:  # (python-can: is_rx False for all of them)
                s.queue.append(can.Message(arbitration_id=msg.arbitration_id, data=msg.data,
                                           is_extended_id=False, is_rx=False))
        return True


class RawSocket:
    def __init__(self, owner):
        self.owner = owner
        self.options: list = []

    def setsockopt(self, level, name, value):
        self.options.append((level, name, value))
        if (level, name) == (socket.SOL_CAN_RAW, socket.CAN_RAW_RECV_OWN_MSGS):
            self.owner.own_echoes = bool(value)


class FakeSocketcan:
    """What ``SocketCanBus`` reads of python-can's ``SocketcanBus``: ``send``, ``recv``,
    ``socket``, ``shutdown``."""

    def __init__(self, kernel: Kernel):
        self.kernel = kernel
        self.queue: list = []
        self.own_echoes = False
        self.socket = RawSocket(self)
        kernel.sockets.append(self)

    def send(self, msg, timeout=None):
        self.kernel.pending.append((self, msg))

    def recv(self, timeout=None):
        while not self.queue and self.kernel.deliver_one():
            pass
        return self.queue.pop(0) if self.queue else None

    def shutdown(self):
        pass


def frame(cob_id, data=b""):
    return can.Message(arbitration_id=cob_id, data=data, is_extended_id=False)


@pytest.mark.parametrize("transport, order", [
    (CanBus, [0x080, 0x201]),  # the defect: the SYNC overtakes the RPDO sent before it
    (SocketCanBus, [0x201, 0x080]),
], ids=["python-can", "confirmed"])
def test_the_sync_after_a_confirmed_rpdo_reaches_the_drive_after_it(transport, order):
    kernel = Kernel()
    master = transport(FakeSocketcan(kernel), {0x080, 0x201})
    drive = CanBus(FakeSocketcan(kernel), {0x181})
    master.send_frame(0x201, b"\x0f\x00\x10\x00", more=True)  # the lockstep master's RPDO
    master.send_frame(0x080, b"")
    assert [drive.recv(0.0).arbitration_id for _ in range(2)] == order
    assert drive.recv(0.0) is None


@pytest.mark.parametrize("faults, order", [
    ([Drop(ids=(0x181,), node="controller", probability=0.5)], [0x201, 0x080]),
    ([Duplicate(ids=(0x201,), direction="tx", node="controller")], [0x201, 0x201, 0x080]),
], ids=["a fault on another frame", "the RPDO duplicated"])
def test_a_confirmed_rpdo_stays_confirmed_under_the_controllers_frame_faults(faults, order):
    """The faults hold no frame for the next one, so what they send now of an RPDO given
    ``more`` goes out confirmed (``send_ordered``): a lockstep run with frame faults on the
    controller keeps its order on SocketCAN too."""
    kernel = Kernel()
    master = FaultyBus(SocketCanBus(FakeSocketcan(kernel), {0x080, 0x201}), "controller",
                       faults, now=lambda: 0.0)
    drive = CanBus(FakeSocketcan(kernel), {0x181})
    master.send_frame(0x201, b"\x0f\x00\x10\x00", more=True)
    master.send_frame(0x080, b"")
    assert [m.arbitration_id for m in iter(lambda: drive.recv(0.0), None)] == order
    assert master.inner.unconfirmed == 0


def test_echoes_are_asked_for_at_the_first_confirmed_frame_only():
    """The bring-up (canopen's master on the same socket) sees no echo of its own frames."""
    kernel = Kernel()
    raw = FakeSocketcan(kernel)
    master, drive = SocketCanBus(raw, {0x080, 0x201, 0x601}), FakeSocketcan(kernel)
    master.send_frame(0x601, bytes(8))
    assert raw.socket.options == [] and not raw.own_echoes
    drive.send(frame(0x581, bytes(8)))
    assert master.recv(0.0).arbitration_id == 0x581
    master.send_frame(0x201, bytes(4), more=True)
    assert raw.socket.options == [(socket.SOL_CAN_RAW, socket.CAN_RAW_RECV_OWN_MSGS, 1)]
    master.send_frame(0x201, bytes(4), more=True)
    assert len(raw.socket.options) == 1


def test_frames_of_others_read_while_waiting_are_kept_and_echoes_dropped():
    kernel = Kernel(newest_first=False)
    raw = FakeSocketcan(kernel)
    master, drive = SocketCanBus(raw, {0x080, 0x201}), FakeSocketcan(kernel)
    master.send_frame(0x201, b"\x01", more=True)  # echoes on from here
    master.send_frame(0x080, b"")  # its echo waits for the master's next read
    drive.send(frame(0x181, b"\x02"))
    drive.send(frame(0x701, b"\x05"))
    # the SYNC's echo, 0x181 and 0x701 reach the master before its RPDO's echo
    master.send_frame(0x201, b"\x03", more=True)
    assert raw.queue == [] and master.unconfirmed == 0
    got = [(m.arbitration_id, bytes(m.data)) for m in iter(lambda: master.recv(0.0), None)]
    assert got == [(0x181, b"\x02"), (0x701, b"\x05")]  # kept, in the order read


def test_an_echo_that_never_comes_is_given_up_counted_and_reported(capsys, monkeypatch):
    monkeypatch.setattr(SocketCanBus, "ECHO_TIMEOUT_S", 0.01)

    class Silent(FakeSocketcan):  # a socket that never gets its own frames back
        def send(self, msg, timeout=None):
            pass

    master = SocketCanBus(Silent(Kernel()), {0x201})
    master.send_frame(0x201, b"\x01", more=True)
    assert master.unconfirmed == 1
    master.shutdown()
    assert "1 frame(s) whose echo did not come in 10 ms" in capsys.readouterr().err
