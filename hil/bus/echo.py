"""A bus for clients that must not hear their own frames.

python-can's UDP multicast bus delivers a sender's frames back to it. The bench's nodes drop
their own COB-IDs (``NodeBus``); a client of its own, such as canopen's master, gets confused
instead (it takes its own RPDO for a periodic one and stops sending controlword changes).
``EchoFreeBus(bus)`` remembers what it sent and drops the first matching frame it receives;
use it wherever a ``can.BusABC`` is asked for: ``canopen.Network(EchoFreeBus(bus))``.
"""

from __future__ import annotations

import collections

import can


class EchoFreeBus(can.BusABC):
    def __init__(self, inner: can.BusABC, memory: int = 256):
        self._inner = inner
        self._echoes: collections.deque = collections.deque(maxlen=memory)
        super().__init__(channel=getattr(inner, "channel", None))
        self.channel_info = f"{inner.channel_info} (own frames dropped)"

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        self._echoes.append((msg.arbitration_id, msg.is_extended_id, bytes(msg.data)))
        self._inner.send(msg, timeout)

    def _recv_internal(self, timeout: float | None):
        msg = self._inner.recv(timeout)
        if msg is not None:
            key = (msg.arbitration_id, msg.is_extended_id, bytes(msg.data))
            if key in self._echoes:
                self._echoes.remove(key)
                return None, False
        return msg, False

    def fileno(self) -> int:
        return self._inner.fileno()

    def shutdown(self) -> None:
        super().shutdown()
        self._inner.shutdown()
