"""The bus logger: a passive node that writes every frame it sees to a BLF file.

BLF is python-can's binary logging format (``can.BLFWriter``/``can.BLFReader``, also read by
Vector tools). ``read_log`` returns the frames back, for tests and reports.
"""

from __future__ import annotations

import threading
from pathlib import Path

import can


class FrameLogger:
    """Receives from ``bus`` until ``stop`` is set; ``count`` frames written."""

    def __init__(self, bus, path: str | Path):
        self.bus = bus
        self.path = Path(path)
        self.stop = threading.Event()
        self.count = 0

    def run(self) -> int:
        writer = can.BLFWriter(str(self.path))
        try:
            while not self.stop.is_set():
                msg = self.bus.recv(0.05)
                if msg is not None:
                    msg.channel = None  # one bus: BLF channel 1 (names like vcan0 don't map)
                    writer.on_message_received(msg)
                    self.count += 1
            while (msg := self.bus.recv(0.0)) is not None:  # what is still queued
                msg.channel = None
                writer.on_message_received(msg)
                self.count += 1
        finally:
            writer.stop()
        return self.count


def read_log(path: str | Path) -> list[can.Message]:
    with can.BLFReader(str(path)) as reader:
        return list(reader)
