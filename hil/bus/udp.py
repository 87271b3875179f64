"""The UDP multicast bus's hot path: python-can's socket read and written directly.

python-can's ``UdpMulticastBus`` costs about 15 us per frame received and 5 us per frame
sent on top of the system calls (a ``select`` before every read, the ancillary data parsed
field by field, ``msgpack`` into a dict, ``Message(check=True)``, the bus's filter and
logging layers), and every node also receives its own frames back, which it then drops. At
four frames a cycle per node that is most of a lockstep cycle (``crane-hil bench``).

``UdpBus`` (a ``hil.bus.base.NodeBus``) speaks the same wire format on the same socket, so
it and python-can (the logger, canopen's master during the start-up, a node of someone else)
interoperate frame for frame:

- ``send(msg)``: the bytes python-can's ``pack_message`` gives (tests/test_udp.py checks
  them byte for byte), from a template per identifier for the classical data frames the
  nodes send, else through ``pack_message`` itself; one ``sendto``; ``send_frame(cob_id,
  data)`` the same for a classical data frame, without building a ``can.Message``;
  with ``more=True`` it is held and goes with the next frame sent without it, all in one
  ``sendmmsg`` (``mmsg.py``: the peer wakes once for all of them);
- ``tagged=True`` (the wire-timed nodes, ``hil.bus.timeline``): every datagram's timestamp
  field, where python-can puts the message's timestamp, carries the sender's tag (negative:
  the process id and a count of its buses). Any python-can receiver replaces that field with
  its receive time, so it reads the frame as before. ``recv`` says the tag of each frame it
  returns in ``sender`` (None for one untagged: a python-can sender's timestamp is never
  negative);
- ``recv(timeout)``: the node's own frames are dropped by the kernel (``udp_filter.py``: a
  socket filter on ``own_ids``: never queued, never read). A wait of ``LONG_WAIT_S`` or more
  (lockstep's: the master waits up to a second for its TPDOs, the drive for the next SYNC
  until its heartbeat is due) is one blocking read with the socket's receive timeout
  (``SO_RCVTIMEO``): the wake-up and the frame in one system call, where a read that found
  nothing, a ``select`` and the read after it took three (``_wait_for``). A shorter one (a
  real-time deadline) first reads without waiting (``MSG_DONTWAIT``: a frame already queued
  costs one system call), only then a ``select`` for the time left, whose timer is precise
  (the receive timeout counts in the kernel's ticks, 1-10 ms); the kernel's
  receive timestamp, as python-can takes it; a frame whose identifier is in ``own_ids`` is
  dropped before it is unpacked (the identifier sits at a fixed offset of python-can's
  encoding); a classical data frame laid out byte for byte as the template of its
  identifier gives its data without msgpack; anything else is unpacked in full.

It depends on internals of python-can's UDP bus (its socket and send destination) and says
so with the installed version if they move (``hil.errors.internal``).
"""

from __future__ import annotations

import copy
import itertools
import os
import select
import socket
import struct
import time

import can
import msgpack
from can.interfaces.udp_multicast.utils import pack_message

from hil.bus.base import NodeBus
from hil.bus.mmsg import BatchReceiver, BatchSender
from hil.bus.udp_filter import attach
from hil.errors import BusError, internal

_TIMESPEC = struct.Struct("@ll")
_TIMEVAL = struct.Struct("@ll")
LONG_WAIT_S = 0.025  # a wait this long or longer blocks in the read (SO_RCVTIMEO)
TICK_MARGIN_S = 0.01  # what SO_RCVTIMEO may add to a wait: it rounds up to a kernel tick
#   (CONFIG_HZ 100: 10 ms), so it is set at most the wait minus this
_FLOAT = struct.Struct(">d")
_BUSES = itertools.count()  # the UdpBus objects of this process (their tags)
# python-can's pack_message: a map of 11 keys, in this order, the timestamp first
_HEAD = b"\x8b\xa9timestamp\xcb"  # then the float64 timestamp (8 bytes)
_ARB = b"\xaearbitration_id"  # at offset 20; the identifier's encoding at 35
_ID_AT = len(_HEAD) + 8 + len(_ARB)
_DATA_AT = len(_HEAD) + 8  # the template's middle part
_DATA_KEYS = [b"\xa4data\xc4" + bytes((n,)) for n in range(9)]


def _peek_id(data: bytes) -> int | None:
    """The arbitration id of a frame packed by python-can, without unpacking it (None when
    the bytes are laid out otherwise)."""
    if data[:12] != _HEAD or data[20:_ID_AT] != _ARB:
        return None
    b = data[_ID_AT]
    if b < 0x80:
        return b
    if b == 0xCC:
        return data[_ID_AT + 1]
    if b == 0xCD:
        return data[_ID_AT + 1] << 8 | data[_ID_AT + 2]
    if b == 0xCE:
        return int.from_bytes(data[_ID_AT + 1:_ID_AT + 5], "big")
    return None


def _sender_tag(data: bytes) -> float | None:
    """The tag a ``tagged`` UdpBus puts in a datagram's timestamp field (negative), or None
    (a python-can sender's: its message's timestamp, 0 or a time)."""
    if data[:12] != _HEAD:
        return None
    tag = _FLOAT.unpack_from(data, 12)[0]
    return tag if tag < 0 else None


class _Template:
    """``pack_message`` of a classical standard data frame of one identifier, with channel
    None: the bytes around the timestamp and the data, which are the only parts that vary."""

    def __init__(self, arbitration_id: int):
        probe = can.Message(arbitration_id=arbitration_id, data=b"", is_extended_id=False,
                            timestamp=0.0)
        packed = pack_message(probe)
        d_key = msgpack.packb("data") + msgpack.packb(b"", use_bin_type=True)
        self.middle = packed[len(_HEAD) + 8:packed.index(b"\xa3dlc")] + b"\xa3dlc"
        self.tail = packed[packed.index(d_key) + len(d_key):]

    def pack(self, timestamp: float, data: bytes) -> bytes:
        n = len(data)
        return b"".join((_HEAD, _FLOAT.pack(timestamp), self.middle, bytes((n,)),
                         b"\xa4data\xc4", bytes((n,)), data, self.tail))

    def data(self, packed: bytes) -> bytes | None:
        """The data bytes of ``packed`` if it is laid out as this template (after the head),
        else None."""
        k = _DATA_AT + len(self.middle)
        if packed[_DATA_AT:k] != self.middle:
            return None
        n = packed[k]
        if n > 8 or packed[k + 1:k + 8] != _DATA_KEYS[n] or packed[k + 8 + n:] != self.tail:
            return None
        return packed[k + 8:k + 8 + n]


class UdpBus(NodeBus):
    """``recv``/``send`` on the socket of a python-can ``UdpMulticastBus`` (``bus``)."""

    MAX_DATAGRAM = 4096

    def __init__(self, bus, own_ids: frozenset[int] = frozenset(), cfg=None, *,
                 tagged: bool = False):
        super().__init__(own_ids)
        multicast = getattr(bus, "_multicast", None)
        sock = getattr(multicast, "_socket", None)
        dest = getattr(multicast, "_send_destination", None)
        if not isinstance(sock, socket.socket) or dest is None:
            raise internal("python-can", can.__version__,
                           "UdpMulticastBus._multicast._socket/_send_destination")
        if not getattr(multicast, "timestamp_nanosecond", False):
            raise BusError("this kernel gives no SO_TIMESTAMPNS receive timestamps")
        self.python_can = bus
        self.cfg = cfg
        self._sock = sock
        self._dest = dest
        self._anc = socket.CMSG_SPACE(_TIMESPEC.size)
        self._templates: dict[int, _Template] = {}
        sock.settimeout(None)  # blocking: a read with MSG_DONTWAIT never waits, select does
        self._sendto = sock.sendto
        self._recvmsg = sock.recvmsg
        self._batch = BatchSender(sock, dest)
        self._receiver: BatchReceiver | None = None  # (queued(): made on its first call)
        self._held: list[bytes] = []  # datagrams sent with more=True, not yet out
        self._rcvtimeo = 0.0  # the socket's SO_RCVTIMEO [s] (0: none, a read waits for ever)
        self.tagged = tagged
        # in every datagram's timestamp: the process and the bus (a process may open two)
        self._tag = -float(os.getpid() << 16 | next(_BUSES) & 0xFFFF) if tagged else 0.0
        self.own_ids = self._own_ids  # the kernel's filter too

    @property
    def own_ids(self) -> frozenset[int]:
        return self._own_ids

    @own_ids.setter
    def own_ids(self, ids) -> None:
        """Also in the kernel: the socket's filter drops them before they are queued."""
        self._own_ids = frozenset(ids)
        attach(self._sock, self._own_ids)

    @property
    def socket(self) -> socket.socket:
        """The socket under python-can's bus (read and written here)."""
        return self._sock

    # -- send ------------------------------------------------------------------------------
    def pack(self, msg) -> bytes:
        """What python-can's ``pack_message(msg)`` gives."""
        data = msg.data
        if (msg.is_extended_id or msg.is_remote_frame or msg.is_error_frame or msg.is_fd
                or msg.channel is not None or msg.dlc != len(data) or len(data) > 8
                or msg.bitrate_switch or msg.error_state_indicator):
            return pack_message(self._tagged(msg))
        template = self._templates.get(msg.arbitration_id)
        if template is None:
            template = self._templates[msg.arbitration_id] = _Template(msg.arbitration_id)
        return template.pack(self._tag if self.tagged else msg.timestamp, bytes(data))

    def _tagged(self, msg):
        """``msg``, or (``tagged``) a copy of it with the tag as its timestamp."""
        if not self.tagged:
            return msg
        msg = copy.copy(msg)
        msg.timestamp = self._tag
        return msg

    def send(self, msg, timeout: float | None = None) -> None:
        if self._held:
            self._flush_or_raise()
        try:
            self._sendto(self.pack(msg), self._dest)
        except OSError as exc:
            raise can.CanOperationError("failed to send via socket") from exc

    def _template(self, cob_id: int) -> _Template:
        template = self._templates.get(cob_id)
        if template is None:
            template = self._templates[cob_id] = _Template(cob_id)
        return template

    def send_frame(self, cob_id: int, data: bytes, more: bool = False) -> None:
        """``send`` of ``can.Message(arbitration_id=cob_id, data=data, is_extended_id=False)``
        without the message (the nodes' cyclic frames: 5.1 instead of 8.1 us a frame);
        ``more``: held, to go with the next frame in one system call."""
        packed = self._template(cob_id).pack(self._tag, data)
        if more:
            self._held.append(packed)
            return
        if self._held:
            self._held.append(packed)
            self._flush_or_raise()
            return
        try:
            self._sendto(packed, self._dest)
        except OSError as exc:
            raise can.CanOperationError("failed to send via socket") from exc

    def frame(self, cob_id: int, data: bytes):
        """A sender of this one frame, packed now (``NodeBus.frame``): called, one system
        call (after the frames held, if any, in order)."""
        packed, sendto, dest = self._template(cob_id).pack(self._tag, bytes(data)), \
            self._sendto, self._dest

        def send() -> None:
            if self._held:
                self.send_frame(cob_id, data)
                return
            try:
                sendto(packed, dest)
            except OSError as exc:
                raise can.CanOperationError("failed to send via socket") from exc
        return send

    def _flush(self) -> None:
        held, self._held = self._held, []
        self._batch.send(held)

    def _flush_or_raise(self) -> None:
        try:
            self._flush()
        except OSError as exc:
            raise can.CanOperationError("failed to send via socket") from exc

    # -- receive ---------------------------------------------------------------------------
    def _read(self, flags: int):
        """(datagram, timestamp) or None when nothing is queued (``MSG_DONTWAIT``)."""
        try:
            data, anc, _, _ = self._recvmsg(self.MAX_DATAGRAM, self._anc, flags)
        except BlockingIOError:
            return None
        if anc:
            sec, nsec = _TIMESPEC.unpack(anc[0][2])
            return data, sec + nsec * 1e-9
        return data, time.time()

    def _wait_for(self, left: float | None) -> None:
        """The receive timeout for a blocking read that may wait ``left`` seconds (None: for
        ever): never longer than ``left`` with the kernel's rounding, and kept while it is
        at least a quarter of the wait (lockstep's waits, about equal every cycle, set it
        once; a read that woke early finds the time left and sets it again)."""
        if left is None:
            want = 0.0
        else:
            now = self._rcvtimeo
            if 0.0 < now <= left - TICK_MARGIN_S and left <= 4.0 * now:
                return
            want = 0.5 * left  # (LONG_WAIT_S: at least 12.5 ms, past the margin)
        if want != self._rcvtimeo:
            sec = int(want)
            self._sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVTIMEO,
                                  _TIMEVAL.pack(sec, int((want - sec) * 1e6)))
            self._rcvtimeo = want

    def recv(self, timeout: float | None = None):
        """The next frame whose identifier is not in ``own_ids``, or None after ``timeout``
        seconds (None: wait for ever)."""
        if self._held:  # a frame sent with more=True never waits on a receive
            self._flush_or_raise()
        own, read, sock = self._own_ids, self._read, self._sock
        if sock.gettimeout() is not None:  # python-can's send with a timeout sets one
            sock.settimeout(None)  # (with one, a read would wait before MSG_DONTWAIT)
        deadline = None if timeout is None else time.monotonic() + timeout
        left = timeout
        while True:
            if left is None or left >= LONG_WAIT_S:
                self._wait_for(left)
                got = read(0)  # blocks until a frame comes or the receive timeout
            else:
                got = read(socket.MSG_DONTWAIT)
                if got is None:
                    if left <= 0 or not select.select((sock,), (), (), left)[0]:
                        return None
                    # readable: read it even if the wait ran past its deadline (a process
                    # stopped in its wait finds the frame that came meanwhile)
                    got = read(socket.MSG_DONTWAIT)
            if got is None:  # (a select's wake-up without a frame, or the timeout)
                left = None if deadline is None else deadline - time.monotonic()
                if left is not None and left <= 0:
                    return None
                continue
            data, stamp = got
            cob_id = _peek_id(data)
            if own and cob_id in own:
                left = None if deadline is None else deadline - time.monotonic()
                continue
            if self.tagged:
                self.sender = _sender_tag(data)
            if cob_id is not None and cob_id <= 0x7FF:  # a classical frame as the nodes send
                payload = self._template(cob_id).data(data)
                if payload is not None:
                    return can.Message(timestamp=stamp, arbitration_id=cob_id, data=payload,
                                       is_extended_id=False, check=False)
            msg = self._unpack(data, stamp)
            if msg is None:
                left = None if deadline is None else deadline - time.monotonic()
                continue
            return msg

    def _unpack(self, data: bytes, stamp: float):
        """The Message of a datagram in full; None for an FD frame (python-can ignores them)
        or one of the node's own."""
        try:
            fields = msgpack.unpackb(data, raw=False)
            fields["timestamp"] = stamp
            msg = can.Message(check=True, **fields)
        except Exception as exc:  # noqa: BLE001 - as python-can reports it
            raise can.CanOperationError("could not unpack received message") from exc
        if msg.is_fd or (self._own_ids and msg.arbitration_id in self._own_ids):
            return None
        return msg

    def queued(self) -> list:
        """The frames queued on the socket now, without waiting, at most 64 a call (none:
        empty): ``(timestamp, cob_id, data)`` for a classical data frame laid out as the
        nodes send them, ``(timestamp, None, message)`` for any other; the node's own left
        out. For a reader of every frame (the bus logger): one ``recvmmsg`` for them all
        (``mmsg.BatchReceiver``) and no ``can.Message`` for the frames the nodes send."""
        if self._held:
            self._flush_or_raise()
        if self._receiver is None:
            self._receiver = BatchReceiver(self._sock)
        if not self._receiver.available:  # (a libc without recvmmsg)
            msg = self.recv(0.0)
            return [] if msg is None else [(msg.timestamp, None, msg)]
        own, got = self._own_ids, []
        for data, stamp in self._receiver.receive():
            if stamp is None:
                stamp = time.time()
            cob_id = _peek_id(data)
            if cob_id is not None and cob_id <= 0x7FF:
                if own and cob_id in own:
                    continue
                payload = self._template(cob_id).data(data)
                if payload is not None:
                    got.append((stamp, cob_id, payload))
                    continue
            msg = self._unpack(data, stamp)
            if msg is not None:
                got.append((stamp, None, msg))
        return got

    def shutdown(self) -> None:
        try:
            if self._held:  # frames sent with more=True and nothing after them
                self._flush()
        except OSError:
            pass  # the bus is going away: as a send that failed
        finally:
            self.python_can.shutdown()
