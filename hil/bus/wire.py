"""How long a classical CAN frame occupies the bus: its exact length in bit times.

ISO 11898-1 (CAN 2.0A/B) data or remote frame, in transmission order:

    SOF | identifier (11) | RTR | IDE | r0 | DLC (4) | data (8 n) | CRC (15)   <- stuffed
        standard, 2.0A: 19 + 8 n + 15 = 34 + 8 n bits
    SOF | ID-A (11) | SRR | IDE | ID-B (18) | RTR | r1 | r0 | DLC | data | CRC  <- stuffed
        extended, 2.0B: 39 + 8 n + 15 = 54 + 8 n bits
    CRC delimiter (1) | ACK slot (1) | ACK delimiter (1) | EOF (7) | intermission (3)
        13 bits, fixed form, never stuffed

Dominant is 0, recessive 1: SOF, IDE (standard), r0, r1 and RTR of a data frame are 0; SRR,
IDE (extended) and RTR of a remote frame are 1. The CRC is the 15-bit CRC of ISO 11898-1
(generator x^15 + x^14 + x^10 + x^8 + x^7 + x^4 + x^3 + 1, 0x4599, register starting at 0) over
the unstuffed bits from SOF to the end of the data field. Bit stuffing: after five
consecutive equal bits the transmitter inserts one of the opposite value, which counts in
the next run; it applies from SOF through the last CRC bit (a stuff bit after the last CRC
bit included). Stuffing is computed on the real bit stream, so the length depends on the
identifier and the data, not only on the DLC.

Bounds (Davis, Burns, Bril, Lukkien 2007, "Controller Area Network (CAN) schedulability
analysis: refuted, revisited and revised", eq. 3), with g = 34 (standard) or 54 (extended)
stuffed bits of header and CRC and n data bytes:

    g + 8 n + 13  <=  bits  <=  g + 8 n + 13 + floor((g + 8 n - 1) / 4)

(the worst case: a stuff bit after the 5th bit, then after every 4th, each stuff bit
starting the next run). A remote frame has no data field: n = 0 whatever its DLC.

Pure Python, no python-can: ``frame_bits`` takes the identifier and the bytes, ``message_bits``
anything with python-can's ``Message`` attributes.
"""

from __future__ import annotations

from typing import NamedTuple

CRC15_POLY = 0x4599
CRC_BITS = 15
TAIL_BITS = 13  # CRC delimiter, ACK slot, ACK delimiter, EOF (7), intermission (3)
INTERMISSION_BITS = 3
MAX_DATA = 8  # classical CAN: DLC 9..15 still means 8 data bytes


def _crc15_table() -> tuple[int, ...]:
    table = []
    for byte in range(256):
        crc = byte << 7
        for _ in range(8):
            crc = (crc << 1) ^ CRC15_POLY if crc & 0x4000 else crc << 1
        table.append(crc & 0x7FFF)
    return tuple(table)


_CRC_TABLE = _crc15_table()


def crc15(value: int, n_bits: int) -> int:
    """The CAN CRC-15 of the ``n_bits`` lowest bits of ``value``, first bit sent = highest.

    The register starts at 0, so leading zero bits leave it at 0: the stream is padded on the
    left to whole bytes and run through a byte table (the bit-serial register of ISO 11898-1
    gives the same, see tests/test_wire.py)."""
    n_bytes = (n_bits + 7) // 8
    crc = 0
    for byte in value.to_bytes(n_bytes, "big"):
        crc = ((crc << 8) & 0x7FFF) ^ _CRC_TABLE[((crc >> 7) ^ byte) & 0xFF]
    return crc


def _stuff_step(value: int, count: int, bit: int) -> tuple[int, int, int]:
    """One bit into the stuffing state (last value, how many of it in a row): the new state
    and 1 when a stuff bit follows it (of the opposite value, starting the next run)."""
    count = count + 1 if bit == value else 1
    if count == 5:
        return 1 - bit, 1, 1
    return bit, count, 0


def _stuff_table() -> tuple[tuple[int, ...], ...]:
    """For each state (value * 4 + count - 1) and byte: stuff bits << 3 | the state after it."""
    table = []
    for state in range(8):
        row = []
        for byte in range(256):
            value, count, stuff = state >> 2, (state & 3) + 1, 0
            for i in range(7, -1, -1):
                value, count, s = _stuff_step(value, count, byte >> i & 1)
                stuff += s
            row.append(stuff << 3 | value << 2 | count - 1)
        table.append(tuple(row))
    return tuple(table)


_STUFF_TABLE = _stuff_table()


def stuff_bit_count(value: int, n_bits: int) -> int:
    """Stuff bits a transmitter inserts into the ``n_bits`` bits of ``value`` (highest first,
    from the first bit after bus idle): the first bits one by one (up to a whole number of
    bytes left, and at least one, which starts the first run), then a byte at a time through
    a table of the stuffing state."""
    head = n_bits % 8 or min(8, n_bits)
    value_, count, stuff = -1, 0, 0
    for i in range(n_bits - 1, n_bits - 1 - head, -1):
        value_, count, s = _stuff_step(value_, count, value >> i & 1)
        stuff += s
    body = n_bits - head
    if body:
        state = value_ << 2 | count - 1
        table = _STUFF_TABLE
        for octet in (value & ((1 << body) - 1)).to_bytes(body // 8, "big"):
            entry = table[state][octet]
            stuff += entry >> 3
            state = entry & 7
    return stuff


class FrameBits(NamedTuple):
    """A frame's length on the bus, in bit times (a tuple: cheap on the hot path)."""

    stuffed_field: int  # SOF through the CRC sequence, before stuffing: 34 + 8 n or 54 + 8 n
    stuff: int  # stuff bits inserted in that field
    tail: int = TAIL_BITS  # CRC delimiter, ACK, EOF and intermission: never stuffed

    @property
    def total(self) -> int:
        return self.stuffed_field + self.stuff + self.tail

    @property
    def to_end_of_frame(self) -> int:
        """Bits from SOF to the last EOF bit: when a receiver has the frame."""
        return self.total - INTERMISSION_BITS


def _data_length(data: bytes, remote: bool, dlc: int | None) -> tuple[int, int]:
    """(DLC field, data bytes on the wire); raises ValueError for an inconsistent frame."""
    if dlc is None:
        dlc = len(data)
    if not 0 <= dlc <= 15:
        raise ValueError(f"DLC (={dlc}) must be in 0..15")
    if remote:
        if data:
            raise ValueError("a remote frame carries no data")
        return dlc, 0
    if len(data) != min(dlc, MAX_DATA):
        raise ValueError(f"DLC {dlc} needs {min(dlc, MAX_DATA)} data bytes, got {len(data)}")
    return dlc, len(data)


def frame_bits_breakdown(arbitration_id: int, data: bytes = b"", *, extended: bool = False,
                         remote: bool = False, dlc: int | None = None) -> FrameBits:
    """The bit times of one classical CAN frame, with its stuff bits apart (see the module
    docstring for the frame format). ``dlc`` defaults to ``len(data)``."""
    data = bytes(data)
    dlc, n = _data_length(data, remote, dlc)
    rtr = 1 if remote else 0
    if extended:
        if not 0 <= arbitration_id < 1 << 29:
            raise ValueError(f"extended identifier 0x{arbitration_id:x} must be 29 bits")
        id_a, id_b = arbitration_id >> 18, arbitration_id & 0x3FFFF
        # SOF, ID-A, SRR = 1, IDE = 1, ID-B, RTR, r1 = 0, r0 = 0, DLC
        header = (((((id_a << 2 | 0b11) << 18 | id_b) << 1 | rtr) << 2) << 4) | dlc
        header_bits = 39
    else:
        if not 0 <= arbitration_id < 1 << 11:
            raise ValueError(f"standard identifier 0x{arbitration_id:x} must be 11 bits")
        # SOF, identifier, RTR, IDE = 0, r0 = 0, DLC
        header = ((arbitration_id << 1 | rtr) << 2) << 4 | dlc
        header_bits = 19
    message_bits = header_bits + 8 * n
    message = header << 8 * n | int.from_bytes(data, "big") if n else header
    field = message << CRC_BITS | crc15(message, message_bits)
    field_bits = message_bits + CRC_BITS
    return FrameBits(field_bits, stuff_bit_count(field, field_bits))


def frame_bits(arbitration_id: int, data: bytes = b"", *, extended: bool = False,
               remote: bool = False, dlc: int | None = None) -> int:
    """The exact number of bit times the frame occupies on the bus, intermission included."""
    return frame_bits_breakdown(arbitration_id, data, extended=extended, remote=remote,
                                dlc=dlc).total


def wire_time_s(arbitration_id: int, data: bytes = b"", *, bitrate: float,
                extended: bool = False, remote: bool = False, dlc: int | None = None) -> float:
    """The frame's time on the bus in seconds at ``bitrate`` [bit/s]."""
    return frame_bits(arbitration_id, data, extended=extended, remote=remote,
                      dlc=dlc) / bitrate


def message_bits(msg) -> FrameBits:
    """``frame_bits_breakdown`` of a python-can ``Message`` (or anything with its attributes:
    ``arbitration_id``, ``data``, ``is_extended_id``, ``is_remote_frame``, ``dlc``)."""
    remote = bool(msg.is_remote_frame)
    return frame_bits_breakdown(msg.arbitration_id, b"" if remote else bytes(msg.data),
                                extended=bool(msg.is_extended_id), remote=remote,
                                dlc=msg.dlc)


def _stuffed_field(n_data: int, extended: bool) -> int:
    return (54 if extended else 34) + 8 * n_data


def frame_bits_min(dlc: int, *, extended: bool = False, remote: bool = False) -> int:
    """A lower bound of ``frame_bits`` for any frame of this DLC: no stuff bit at all."""
    n = 0 if remote else min(dlc, MAX_DATA)
    return _stuffed_field(n, extended) + TAIL_BITS


def frame_bits_max(dlc: int, *, extended: bool = False, remote: bool = False) -> int:
    """The worst case of ``frame_bits`` for any frame of this DLC (worst-case stuffing)."""
    n = 0 if remote else min(dlc, MAX_DATA)
    g = _stuffed_field(n, extended)
    return g + TAIL_BITS + (g - 1) // 4
