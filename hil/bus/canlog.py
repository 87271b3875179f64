"""The bus logger: a passive node that writes every frame it sees to a BLF file.

BLF is python-can's binary logging format (``can.BLFWriter``/``can.BLFReader``, also read by
Vector tools). ``read_log`` returns the frames back, for tests and reports.
"""

from __future__ import annotations

import errno
import heapq
import itertools
import math
import threading
import time
from pathlib import Path

import can

from hil.errors import DiskSpaceError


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
    written when it comes; the ones held are written at the end whatever ends the run."""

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
        self._held: list = []  # heap (timestamp, seq, message)
        self._seq = itertools.count()

    def _take(self, first) -> None:
        msg, recv, held = first, self.bus.recv, self._held
        while msg is not None:
            msg.channel = None  # one bus: BLF channel 1 (names like vcan0 don't map)
            heapq.heappush(held, (msg.timestamp or self._wall(), next(self._seq), msg))
            msg = recv(0.0)

    def _write(self, writer, until: float) -> None:
        """Writes the frames held whose timestamp is at or before ``until``, in order."""
        held = self._held
        while held and held[0][0] <= until:
            writer.on_message_received(heapq.heappop(held)[2])
            self.count += 1

    def run(self) -> int:
        """Logs until ``stop``; returns the frames logged. A full disk ends it with a
        DiskSpaceError (one line): the log then ends at its last complete container."""
        writer = can.BLFWriter(str(self.path))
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
            raise DiskSpaceError(f"{self.path.name}: the disk filled after {self.count} "
                                 f"frames ({exc.strerror}): the log ends at its last "
                                 "complete container") from exc
        return self.count


def read_log(path: str | Path) -> list[can.Message]:
    with can.BLFReader(str(path)) as reader:
        return list(reader)
