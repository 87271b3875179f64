"""The bus a node sees: one small protocol, one explicit class per layer.

Modelled on python-can (``can.BusABC`` and its interfaces): a node holds a ``NodeBus`` and
calls

- ``recv(timeout)``: the next frame not sent by the node itself (a ``can.Message``), or None
  after ``timeout`` seconds (None: wait for ever);
- ``send(msg)``: a ``can.Message``; ``send_frame(cob_id, data, more=False)``: a classical
  data frame; ``more=True`` says another frame follows at once (as ``MSG_MORE`` does for a
  socket): a transport that can send frames in one go (the UDP bus: one system call) holds
  it until the next frame sent without ``more`` (or ``send``, or ``shutdown``) and sends
  them together, so that the peer wakes once for all of them; SocketCAN sends it ordered
  (below); the virtual bus sends it at once;
- ``send_ordered(cob_id, data)``: a frame sent at once that the next frame must not
  overtake: SocketCAN returns once it is on the bus (``SocketCanBus``), the others send it
  as ``send_frame`` does; a layer that holds no frame for the next (the faults) sends a
  frame given ``more`` this way;
- ``own_ids``: the identifiers the node sends (given at construction; a node whose object
  dictionary changes sets them again); ``shutdown()``; ``with`` closes it;
- ``sender``: who sent the frame ``recv`` returned last, for a transport that can say (the
  UDP bus between wire-timed nodes, ``hil.bus.udp``), else None.

The layers, each wrapping the next, are built by one function from the bus config and the
faults (``hil.bus.transport.open_bus``):

    FaultyBus (faults.py)  ->  WireTimedBus (timeline.py)  ->  UdpBus (udp.py) | CanBus (here)
                                                             | SocketCanBus (here)

Each class says what its ``recv`` does: no layer replaces a method on an instance, so a call
site's ``bus.recv`` is the method of the class of ``bus``. ``CanBus`` is any python-can bus
(socketcan, virtual) with the node's own frames dropped; ``python_can`` is the python-can bus
at the bottom, for the clients that want one (canopen's master, the logger's echo filter).
"""

from __future__ import annotations

import sys
import time
from collections import deque
from collections.abc import Callable, Iterable
from functools import partial


class NodeBus:
    """The protocol; a subclass implements ``recv``, ``send``, ``send_frame`` and ``shutdown``.
    ``cfg``: the bus config (``hil.bus.transport.BusConfig``) it was opened from."""

    cfg = None
    python_can = None  # the python-can bus at the bottom (None: not a python-can bus)
    sender = None  # who sent the frame ``recv`` returned last, where the transport says

    def __init__(self, own_ids: Iterable[int] = frozenset()):
        self._own_ids = frozenset(own_ids)

    @property
    def own_ids(self) -> frozenset[int]:
        return self._own_ids

    @own_ids.setter
    def own_ids(self, ids: Iterable[int]) -> None:
        self._own_ids = frozenset(ids)

    def recv(self, timeout: float | None = None):
        raise NotImplementedError

    def send(self, msg, timeout: float | None = None) -> None:
        raise NotImplementedError

    def send_frame(self, cob_id: int, data: bytes, more: bool = False) -> None:
        raise NotImplementedError

    def send_ordered(self, cob_id: int, data: bytes) -> None:
        """A classical data frame sent at once that the frame sent after it must not overtake:
        a transport on which two frames of one sender can pass each other on the host
        (SocketCAN: ``SocketCanBus``) returns once it is on the bus; the others send it as
        ``send_frame`` does."""
        self.send_frame(cob_id, data)

    def frame(self, cob_id: int, data: bytes) -> Callable[[], None]:
        """A sender of this one frame, made before it is due (the SYNC of each counter
        slot): called, it sends the frame as ``send_frame`` does. A transport may pack it
        here once (the UDP bus), so that nothing is built between a tick and its SYNC."""
        return partial(self.send_frame, cob_id, data)

    def shutdown(self) -> None:
        raise NotImplementedError

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.shutdown()


class WrapperBus(NodeBus):
    """A layer over the bus ``inner`` (set by the subclass): the node's own identifiers, the
    config and the python-can bus at the bottom are the inner bus's (what a node sets
    reaches the bus that filters)."""

    inner: NodeBus

    @property
    def own_ids(self) -> frozenset[int]:
        return self.inner.own_ids

    @own_ids.setter
    def own_ids(self, ids: frozenset[int]) -> None:
        self.inner.own_ids = ids

    @property
    def cfg(self):
        return self.inner.cfg

    @property
    def python_can(self):
        return getattr(self.inner, "python_can", None)


def classical_frame(cob_id: int, data: bytes):
    """A classical data frame of a standard identifier, as python-can's ``can.Message``."""
    import can

    return can.Message(arbitration_id=cob_id, data=data, is_extended_id=False)


class CanBus(NodeBus):
    """A python-can bus (``bus``: socketcan, virtual, or any ``can.BusABC``) for one node:
    ``recv`` drops the frames whose identifiers are in ``own_ids``."""

    def __init__(self, bus, own_ids: Iterable[int] = frozenset(), cfg=None):
        super().__init__(own_ids)
        self.python_can = bus
        self.cfg = cfg

    def recv(self, timeout: float | None = None):
        recv, own = self.python_can.recv, self._own_ids
        if not own:
            return recv(timeout)
        deadline = None if timeout is None else time.monotonic() + timeout
        while True:
            msg = recv(timeout)
            if msg is None or msg.arbitration_id not in own:
                return msg
            if deadline is not None:
                timeout = max(0.0, deadline - time.monotonic())

    def send(self, msg, timeout: float | None = None) -> None:
        self.python_can.send(msg, timeout)

    def send_frame(self, cob_id: int, data: bytes, more: bool = False) -> None:
        self.python_can.send(classical_frame(cob_id, data))

    def shutdown(self) -> None:
        self.python_can.shutdown()


class SocketCanBus(CanBus):
    """A SocketCAN bus: a frame sent with ``more=True`` (the lockstep master's RPDO, which its
    next SYNC must not overtake) returns once it came back as the node's own frame.

    Two frames sent one after the other by one process can reach another socket in the
    opposite order: each goes through the receive backlog of the CPU that sent it, so when
    the sender moves to the other CPU between them while the first CPU's backlog waits (a
    loaded machine defers it to ``ksoftirqd``), the second is delivered first. A lockstep
    run on vcan0 (an emulated guest, the nodes not pinned) left MIL with the RPDOs of two
    slots in one of the drive's SYNC windows; read so, the SYNC reached the drive before the
    RPDO sent before it, and the drive stepped that slot on the old force.

    The kernel queues a frame at every socket of the host in one pass, the sender's own
    included (``CAN_RAW_RECV_OWN_MSGS``; a real controller echoes a frame once it is on the
    wire): once its echo is back, every other node has it, and the next frame queues behind
    it. Echoes are asked for at the first such frame (not during the bring-up, where
    canopen's master reads this bus) and dropped on receive from then on, as the node's own
    identifiers are. An echo is known by its identifier and data: python-can's ``is_rx`` is
    False for every frame sent on the host (``MSG_DONTROUTE``), the other nodes' on vcan0
    too. The frames of others read while waiting are kept for ``recv``. An echo that does
    not come in ``ECHO_TIMEOUT_S`` is given up, counted in ``unconfirmed`` and reported at
    ``shutdown``."""

    ECHO_TIMEOUT_S = 0.1

    def __init__(self, bus, own_ids: Iterable[int] = frozenset(), cfg=None):
        super().__init__(bus, own_ids, cfg)
        self._kept: deque = deque()  # frames of others read while waiting for an echo
        self._echoes = False  # the socket receives the node's own frames
        self.unconfirmed = 0

    def recv(self, timeout: float | None = None):
        if self._kept:
            return self._kept.popleft()
        return super().recv(timeout)  # (echoes: of the node's own identifiers, dropped)

    def send_frame(self, cob_id: int, data: bytes, more: bool = False) -> None:
        if more:
            self.send_ordered(cob_id, data)
        else:
            self.python_can.send(classical_frame(cob_id, data))

    def send_ordered(self, cob_id: int, data: bytes) -> None:
        if not self._echoes:
            self._ask_for_echoes()
        self.python_can.send(classical_frame(cob_id, data))
        self._wait_for_echo(cob_id, bytes(data))

    def _ask_for_echoes(self) -> None:
        import socket

        self.python_can.socket.setsockopt(socket.SOL_CAN_RAW, socket.CAN_RAW_RECV_OWN_MSGS, 1)
        self._echoes = True

    def _wait_for_echo(self, cob_id: int, data: bytes) -> None:
        recv, own, kept = self.python_can.recv, self._own_ids, self._kept
        deadline = time.monotonic() + self.ECHO_TIMEOUT_S
        while (left := deadline - time.monotonic()) > 0.0:
            msg = recv(left)
            if msg is None:
                break
            if msg.arbitration_id == cob_id and msg.data == data:
                return
            if msg.arbitration_id not in own:  # (else an earlier own frame's echo)
                kept.append(msg)
        self.unconfirmed += 1

    def shutdown(self) -> None:
        if self.unconfirmed:
            print(f"socketcan bus: {self.unconfirmed} frame(s) whose echo did not come in "
                  f"{self.ECHO_TIMEOUT_S * 1e3:g} ms: the frame sent after each could reach "
                  "another node first", file=sys.stderr)
        super().shutdown()
