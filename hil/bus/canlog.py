"""The bus logger: a passive node that writes every frame it sees to a BLF file.

BLF is python-can's binary logging format (``can.BLFWriter``/``can.BLFReader``, also read by
Vector tools). ``read_log`` returns the frames back, for tests and reports.
"""

from __future__ import annotations

import bisect
import errno
import heapq
import itertools
import math
import os
import threading
import time
from pathlib import Path

import can
from can.io import blf

from hil.errors import DiskSpaceError, internal

# python-can's BLF writer, below ``on_message_received``: the object of a classical frame
# and how it is added (``FrameLogger``: the frames a UDP bus hands over without a Message)
_BLF_INTERNALS = ("CAN_MSG_STRUCT", "CAN_MESSAGE")


class _BLFWriter(can.BLFWriter):
    """python-can's BLF writer that knows where its last complete container ends
    (``complete_at``): a disk that fills in the middle of a container's write leaves part
    of it, which a BLF reader cannot read past; the logger cuts the file back to there."""

    def __init__(self, path: str):
        super().__init__(path)
        self.file.flush()
        self.complete_at = self.file.tell()  # (the file header)

    def _flush(self) -> None:
        super()._flush()
        self.file.flush()
        self.complete_at = self.file.tell()


class FrameLogger:
    """Receives from ``bus`` until ``stop`` is set; ``count`` frames written.

    The logger needs every frame and its time, not each frame the moment it comes: it takes
    what is queued, then sleeps ``batch_s`` while the frames queue up (in the kernel's socket
    buffer, 8 MB, or the virtual bus's queue), so it wakes up ``1 / batch_s`` times a second
    instead of once per frame. On a machine with two CPUs, a wake-up per frame took CPU time
    from the nodes in every cycle. The timestamps are the receive times either way (the
    kernel's, or the sender's, or the wire timeline's).

    The file is in timestamp order: each frame is held until the time (``wall``, the clock of
    the timestamps) is ``hold_s`` past its timestamp, then written with those before it. The
    order in which a listener's socket receives frames from several senders is not the order
    the kernel stamped them in: vcan and loopback stamp a frame on its sender's CPU and then
    hand it to every socket in turn, so the answer to a frame, sent from another CPU, can
    reach the logger before the frame does (seen on vcan0 in an emulated guest: an RPDO
    ahead of the encoder TPDO it answers). A frame that comes more than ``hold_s`` late is
    written when it comes; the ones held are written at the end whatever ends the run.

    A bus that hands over what is queued in one go (``queued()``: the UDP bus, one
    ``recvmmsg`` for up to 64 frames, a classical data frame as its identifier and data, no
    ``can.Message``) is drained that way, and those frames go into the file as python-can's
    ``BLFWriter.on_message_received`` writes them, without the Message (``_write``): the
    logger takes every frame of the bus, and at about 16 us a frame it took 30 % of a CPU
    from a lockstep run's nodes; this way it takes about a third of that."""

    BATCH_S = 0.01
    HOLD_S = 0.5

    def __init__(self, bus, path: str | Path, batch_s: float = BATCH_S,
                 hold_s: float = HOLD_S, wall=time.time):
        self.bus = bus
        self.path = Path(path)
        self.stop = threading.Event()
        self.count = 0
        self.batch_s = batch_s
        self.hold_s = hold_s
        self._wall = wall
        # (timestamp, seq, cob_id, data) sorted; cob_id None: data is a can.Message
        self._held: list = []
        self._seq = itertools.count()
        self._queued = getattr(bus, "queued", None)

    def _take(self, first) -> None:
        """``first`` and what is queued behind it, into the frames held, in order."""
        batch, seq, wall = [], self._seq, self._wall
        msg = first
        while msg is not None:
            if msg.channel is not None:
                msg.channel = None  # one bus: BLF channel 1 (names like vcan0 don't map)
            batch.append((msg.timestamp or wall(), next(seq), None, msg))
            msg = None if self._queued else self.bus.recv(0.0)
        if self._queued:
            while got := self._queued():
                for stamp, cob_id, data in got:
                    if cob_id is None and data.channel is not None:
                        data.channel = None
                    batch.append((stamp or wall(), next(seq), cob_id, data))
        self._hold(batch)

    def _hold(self, batch: list) -> None:
        """Merges ``batch`` into the frames held (sorted): usually after them all."""
        batch.sort()
        held = self._held
        if not batch:
            return
        if not held or batch[0] > held[-1]:
            held.extend(batch)
            return
        i = bisect.bisect_right(held, batch[0])
        tail = held[i:]
        del held[i:]
        held.extend(heapq.merge(tail, batch))

    def _write(self, writer, until: float) -> None:
        """Writes the frames held whose timestamp is at or before ``until``, in order."""
        held = self._held
        n = bisect.bisect_right(held, (until, math.inf))
        if not n:
            return
        add, pack, kind, channel = (writer._add_object, blf.CAN_MSG_STRUCT.pack,
                                    blf.CAN_MESSAGE, writer.channel)
        for k in range(n):
            stamp, _, cob_id, data = held[k]
            if cob_id is None:
                writer.on_message_received(data)
            else:  # as on_message_received writes a received classical frame
                add(kind, pack(channel, 0, len(data), cob_id, data), stamp)
            self.count += 1
        del held[:n]

    def run(self) -> int:
        """Logs until ``stop``; returns the frames logged. A full disk ends it with a
        DiskSpaceError (one line): the log then ends at its last complete container."""
        if (any(not hasattr(blf, name) for name in _BLF_INTERNALS)
                or not hasattr(can.BLFWriter, "_add_object")):
            raise internal("python-can", can.__version__,
                           "can.io.blf.CAN_MSG_STRUCT/CAN_MESSAGE/BLFWriter._add_object")
        writer = _BLFWriter(str(self.path))
        try:
            try:
                while not self.stop.is_set():
                    msg = self.bus.recv(0.05)
                    if msg is not None:
                        self._take(msg)
                        self.stop.wait(self.batch_s)
                    self._write(writer, self._wall() - self.hold_s)
                self._take(self.bus.recv(0.0))  # what is still queued
            finally:
                try:
                    self._write(writer, math.inf)
                finally:
                    writer.stop()
        except OSError as exc:
            if exc.errno not in (errno.ENOSPC, errno.EDQUOT, errno.EFBIG):
                raise
            try:  # closed first: nothing buffered may land after the cut
                writer.file.close()
            except OSError:
                pass
            try:
                os.truncate(self.path, writer.complete_at)
            except OSError:
                pass  # (the file is what python-can left: the error below says so)
            raise DiskSpaceError(f"{self.path.name}: the disk filled after {self.count} "
                                 f"frames ({exc.strerror}): the log ends at its last "
                                 "complete container") from exc
        return self.count


def read_log(path: str | Path) -> list[can.Message]:
    with can.BLFReader(str(path)) as reader:
        return list(reader)
