"""A bus double for unit tests of the nodes: frames go into ``inbox``, sends into ``sent``;
and the raw CANopen frames a master sends (NMT, SDO, SYNC, RPDO), built by hand from CiA 301
so the tests do not depend on the code under test."""

import struct
from collections import deque

import can

NMT_START, NMT_STOP, NMT_PRE_OP, NMT_RESET_NODE, NMT_RESET_COMM = 0x01, 0x02, 0x80, 0x81, 0x82


class FakeBus:
    own_ids = frozenset()  # what a node sets; NodeBus filters these on recv

    def __init__(self):
        self.inbox: deque[can.Message] = deque()
        self.sent: list[can.Message] = []

    def recv(self, timeout):
        return self.inbox.popleft() if self.inbox else None

    def send(self, msg: can.Message) -> None:
        self.sent.append(msg)

    def clear(self) -> None:
        self.sent.clear()

    def frames(self, cob_id: int) -> list[bytes]:
        return [bytes(m.data) for m in self.sent if m.arbitration_id == cob_id]


def frame(cob_id: int, data: bytes, **kw) -> can.Message:
    return can.Message(arbitration_id=cob_id, data=data, is_extended_id=False, **kw)


def nmt(command: int, node_id: int = 0) -> can.Message:
    return frame(0x000, bytes((command, node_id)))


def sync(counter: int | None = None) -> can.Message:
    return frame(0x080, b"" if counter is None else bytes((counter,)))


def sdo_download(node_id: int, index: int, sub: int, value: int, size: int) -> can.Message:
    """Expedited download with size indicated (CiA 301: ccs 1, e = 1, s = 1)."""
    command = 0x23 | ((4 - size) << 2)
    data = struct.pack("<BHB", command, index, sub) + value.to_bytes(4, "little", signed=value < 0)
    return frame(0x600 + node_id, data)


def sdo_upload(node_id: int, index: int, sub: int) -> can.Message:
    return frame(0x600 + node_id, struct.pack("<BHB4x", 0x40, index, sub))


def sdo_reply(bus: FakeBus, node_id: int) -> tuple[str, int]:
    """('ok', value) of the last SDO reply of a node, or ('abort', code)."""
    data = bus.frames(0x580 + node_id)[-1]
    if data[0] == 0x80:
        return "abort", struct.unpack_from("<I", data, 4)[0]
    if data[0] & 0xE0 == 0x40:  # upload reply (expedited)
        n = 4 - ((data[0] >> 2) & 3) if data[0] & 1 else 4
        return "ok", int.from_bytes(data[4:4 + n], "little")
    return "ok", 0


def rpdo(controlword: int, target_permille: int, cob_id: int = 0x201) -> can.Message:
    return frame(cob_id, struct.pack("<Hh", controlword, target_permille))


def drive_tpdo(data: bytes) -> tuple[int, int, int]:
    """(statusword, position increments, torque actual per mille)."""
    return struct.unpack("<Hih", data)


def encoder_tpdo(data: bytes) -> int:
    return struct.unpack("<I", data)[0]


class RowCollector:
    """What a node records, kept in memory (a run streams it to disk; a test looks at it)."""

    def __init__(self):
        self.rows: list[tuple] = []
        self.events: list[tuple] = []

    def record(self, row) -> None:
        self.rows.append(tuple(row))

    def event(self, t, cycle, kind, text) -> None:
        self.events.append((t, cycle, kind, text))
