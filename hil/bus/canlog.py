"""The bus logger: a passive node that writes every frame it sees to a BLF file.

BLF is python-can's binary logging format (``can.BLFWriter``/``can.BLFReader``, also read by
Vector tools). ``read_log`` returns the frames back, for tests and reports.
"""

from __future__ import annotations

import threading
from pathlib import Path

import can


class FrameLogger:
    """Receives from ``bus`` until ``stop`` is set; ``count`` frames written.

    The logger needs every frame and its time, not each frame the moment it comes: it takes
    what is queued, then sleeps ``batch_s`` while the frames queue up (in the kernel's socket
    buffer, 8 MB, or the virtual bus's queue), so it wakes up ``1 / batch_s`` times a second
    instead of once per frame. On a machine with two CPUs, a wake-up per frame took CPU time
    from the nodes in every cycle. The timestamps are the receive times either way (the
    kernel's, or the sender's, or the wire timeline's)."""

    BATCH_S = 0.01

    def __init__(self, bus, path: str | Path, batch_s: float = BATCH_S):
        self.bus = bus
        self.path = Path(path)
        self.stop = threading.Event()
        self.count = 0
        self.batch_s = batch_s

    def _drain(self, writer, first) -> None:
        msg, recv = first, self.bus.recv
        while msg is not None:
            msg.channel = None  # one bus: BLF channel 1 (names like vcan0 don't map)
            writer.on_message_received(msg)
            self.count += 1
            msg = recv(0.0)

    def run(self) -> int:
        writer = can.BLFWriter(str(self.path))
        try:
            while not self.stop.is_set():
                msg = self.bus.recv(0.05)
                if msg is not None:
                    self._drain(writer, msg)
                    self.stop.wait(self.batch_s)
            self._drain(writer, self.bus.recv(0.0))  # what is still queued
        finally:
            writer.stop()
        return self.count


def read_log(path: str | Path) -> list[can.Message]:
    with can.BLFReader(str(path)) as reader:
        return list(reader)
