"""A bus double for unit tests of the nodes: frames go into ``inbox``, sends into ``sent``."""

from collections import deque

import can

from hil.bus.codec import FrameCodec

CODEC = FrameCodec.from_dbc()


class FakeBus:
    def __init__(self):
        self.inbox: deque[can.Message] = deque()
        self.sent: list[can.Message] = []

    def recv(self, timeout):
        return self.inbox.popleft() if self.inbox else None

    def send(self, msg: can.Message) -> None:
        self.sent.append(msg)

    def frame(self, name: str, *values) -> can.Message:
        m = CODEC.message(name)
        return can.Message(arbitration_id=m.frame_id, data=m.encode(*values),
                           is_extended_id=False)

    def sent_decoded(self, name: str) -> list[tuple]:
        m = CODEC.message(name)
        return [m.decode(msg.data) for msg in self.sent if msg.arbitration_id == m.frame_id]

    def clear(self) -> None:
        self.sent.clear()
