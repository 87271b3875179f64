"""A tool of someone else's on a run's virtual bus, in a thread: ``on_bus(channel, on_frame)``
calls ``on_frame(bus, msg)`` for every frame it receives until ``thread.stop`` is set (then
``thread.join``); the tests that race the master (a second SYNC, a second RPDO) use it."""

from __future__ import annotations

import threading
from collections.abc import Callable

import can


def on_bus(channel: str, on_frame: Callable[[can.BusABC, can.Message], None]
           ) -> threading.Thread:
    bus = can.Bus(interface="virtual", channel=channel)
    stop = threading.Event()

    def main():
        try:
            while not stop.is_set():
                msg = bus.recv(0.05)
                if msg is not None:
                    on_frame(bus, msg)
        finally:
            bus.shutdown()

    thread = threading.Thread(target=main, daemon=True)
    thread.start()
    thread.stop = stop
    return thread
