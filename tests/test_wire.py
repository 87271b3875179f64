"""A classical CAN frame's length in bit times (hil/bus/wire.py): hand-checked cases, the
bounds of the frame format, and an independent bit-by-bit implementation on random frames."""

from types import SimpleNamespace

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hil.bus.wire import (FrameBits, crc15, frame_bits, frame_bits_breakdown, frame_bits_max,
                          frame_bits_min, message_bits, stuff_bit_count, wire_time_s)

# --- an independent implementation: the bit string itself -------------------------------


def _bits(value: int, width: int) -> list[int]:
    return [(value >> i) & 1 for i in range(width - 1, -1, -1)]


def naive_crc15(bits: list[int]) -> int:
    """Polynomial long division over GF(2): bits * x^15 mod (x^15 + 0x4599)."""
    generator = _bits(0x8000 | 0x4599, 16)
    work = list(bits) + [0] * 15
    for i in range(len(bits)):
        if work[i]:
            for j, g in enumerate(generator):
                work[i + j] ^= g
    return int("".join(map(str, work[-15:])), 2)


def naive_stuff(bits: list[int]) -> list[int]:
    """The transmitted stream: after five equal bits on the wire (stuff bits included), the
    complement."""
    out: list[int] = []
    for b in bits:
        out.append(b)
        if len(out) >= 5 and len(set(out[-5:])) == 1:
            out.append(1 - b)
    return out


def naive_frame(ident: int, data: bytes, extended: bool, remote: bool, dlc: int) -> list[int]:
    """SOF through the CRC sequence, unstuffed, field by field as ISO 11898-1 lists them."""
    rtr = [1 if remote else 0]
    if extended:
        head = [0] + _bits(ident >> 18, 11) + [1, 1] + _bits(ident & 0x3FFFF, 18) + rtr + [0, 0]
    else:
        head = [0] + _bits(ident, 11) + rtr + [0, 0]
    body = head + _bits(dlc, 4) + [b for byte in data for b in _bits(byte, 8)]
    return body + _bits(naive_crc15(body), 15)


def naive_frame_bits(ident, data, extended=False, remote=False, dlc=None) -> int:
    dlc = len(data) if dlc is None else dlc
    stream = naive_stuff(naive_frame(ident, data, extended, remote, dlc))
    return len(stream) + 1 + 2 + 7 + 3  # CRC delimiter, ACK slot + delimiter, EOF, intermission


@st.composite
def frames(draw):
    extended = draw(st.booleans())
    ident = draw(st.integers(0, (1 << 29 if extended else 1 << 11) - 1))
    remote = draw(st.booleans())
    dlc = draw(st.integers(0, 15))
    data = b"" if remote else draw(st.binary(min_size=min(dlc, 8), max_size=min(dlc, 8)))
    return ident, data, extended, remote, dlc


@settings(max_examples=2000, deadline=None)
@given(frames())
def test_frame_bits_equals_the_naive_bit_string(frame):
    ident, data, extended, remote, dlc = frame
    assert frame_bits(ident, data, extended=extended, remote=remote, dlc=dlc) == \
        naive_frame_bits(ident, data, extended, remote, dlc)


@settings(max_examples=2000, deadline=None)
@given(frames())
def test_frame_bits_within_the_bounds_of_the_frame_format(frame):
    ident, data, extended, remote, dlc = frame
    bits = frame_bits_breakdown(ident, data, extended=extended, remote=remote, dlc=dlc)
    n = 0 if remote else min(dlc, 8)
    g = (54 if extended else 34) + 8 * n  # SOF through CRC: the stuffed part
    assert bits.stuffed_field == g
    assert 0 <= bits.stuff <= (g - 1) // 4
    assert frame_bits_min(dlc, extended=extended, remote=remote) <= bits.total \
        <= frame_bits_max(dlc, extended=extended, remote=remote)


@pytest.mark.parametrize("dlc", range(16))
def test_bounds_per_dlc_are_the_frame_format_formulas(dlc):
    n = min(dlc, 8)
    # standard: 8n + 44 fixed-form and stuffed bits, worst-case stuffing over the 34 + 8n bits
    # from SOF to the CRC end, 3 bits of intermission (Davis et al. 2007, eq. 3)
    assert frame_bits_max(dlc) == 8 * n + 44 + (34 + 8 * n - 1) // 4 + 3
    assert frame_bits_max(dlc, extended=True) == 8 * n + 64 + (54 + 8 * n - 1) // 4 + 3
    assert frame_bits_min(dlc) == 8 * n + 47
    assert frame_bits_min(dlc, extended=True) == 8 * n + 67
    assert frame_bits_max(dlc, remote=True) == frame_bits_max(0) == 55
    assert frame_bits_max(8) == 135 and frame_bits_max(8, extended=True) == 160


# --- hand-checked cases --------------------------------------------------------------------


@pytest.mark.parametrize("bits, stuff", [
    ("0000", 0),
    ("00000", 1),  # five equal bits: a stuff bit follows, also at the end of the field
    ("0" * 10, 2),
    ("1" * 34, 6),  # all recessive: one stuff bit per five
    ("000001111", 2),  # the stuff bit 1 starts the run of ones: 1 + 1111 is five
    ("0000011110000", 3),  # the worst case: a stuff bit after the 5th bit, then every 4th
    ("0000" "1" "0000" "1" "0000", 0),  # runs of four never stuff
    ("1111100000", 2),
])
def test_stuff_bits_of_hand_written_streams(bits, stuff):
    assert stuff_bit_count(int(bits, 2), len(bits)) == stuff
    assert len(naive_stuff([int(b) for b in bits])) - len(bits) == stuff


def test_all_dominant_frames_by_hand():
    # ID 0, DLC 0: SOF, 11 ID bits, RTR, IDE, r0, 4 DLC bits all 0, and the CRC of zeros is 0:
    # 34 dominant bits, a stuff bit after bits 5, 10, ..., 30: 6; plus the 13 fixed bits
    assert crc15(0, 19) == 0
    assert frame_bits_breakdown(0x000, b"") == FrameBits(34, 6, 13)
    assert frame_bits(0x000, b"") == 53
    # the header of a remote frame of ID 0x7FF, DLC 0: SOF, 12 recessive (ID, RTR), 7 dominant
    # (IDE, r0, DLC): 0 11111[0] 11111[0] 11 00000[1] 00: three stuff bits
    assert stuff_bit_count(0b0111111111111_0000000, 20) == 3


def test_crc_is_the_bit_serial_register_of_iso_11898_1():
    import random

    rng = random.Random(4599)
    for _ in range(500):
        n = rng.randint(1, 120)
        value = rng.getrandbits(n)
        reg = 0  # CRC_RG = 0; per bit: CRCNXT = NXTBIT ^ CRC_RG(14); shift; xor 0x4599
        for bit in _bits(value, n):
            nxt = bit ^ (reg >> 14) & 1
            reg = (reg << 1) & 0x7FFF
            if nxt:
                reg ^= 0x4599
        assert crc15(value, n) == reg == naive_crc15(_bits(value, n))


def test_wire_time_and_message_attributes():
    sync = SimpleNamespace(arbitration_id=0x080, data=bytearray([7]), is_extended_id=False,
                           is_remote_frame=False, dlc=1)
    bits = frame_bits(0x080, bytes([7]))
    assert message_bits(sync).total == bits
    assert wire_time_s(0x080, bytes([7]), bitrate=500_000) == pytest.approx(bits / 500e3)
    remote = SimpleNamespace(arbitration_id=0x701, data=bytearray(), is_extended_id=False,
                             is_remote_frame=True, dlc=1)
    assert message_bits(remote).total == naive_frame_bits(0x701, b"", remote=True, dlc=1)


@pytest.mark.parametrize("call", [
    lambda: frame_bits(0x800, b""),  # 12 bits in a standard ID
    lambda: frame_bits(1 << 29, b"", extended=True),
    lambda: frame_bits(0x100, bytes(3), dlc=2),
    lambda: frame_bits(0x100, b"\x01", remote=True),
    lambda: frame_bits(0x100, b"", dlc=16),
])
def test_inconsistent_frames_are_refused(call):
    with pytest.raises(ValueError):
        call()
