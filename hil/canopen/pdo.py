"""A PDO mapping compiled into a frame codec, for the 1 kHz path.

A mapping is what the object dictionary holds in 0x16xx / 0x1Axx: entries
``index << 16 | sub << 8 | bits``, packed little-endian from bit 0 in order. ``compile_pdo``
turns it, with each object's data type from the object dictionary, into the bench's compiled
``MessageCodec`` (``hil.bus.codec``): raw integers in mapping order, one ``struct`` call per
frame when the objects are byte-aligned (they always are in CiA 402 and 406 mappings). A
mapping changed by SDO is compiled again when the node (re)enters OPERATIONAL.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

from hil.bus.codec import MessageCodec
from hil.bus.layout import MessageLayout, SignalLayout
from hil.errors import ConfigError

# CiA 301 data types of the objects PDOs can map: (bits, signed)
DATA_TYPES = {0x0001: (1, False), 0x0002: (8, True), 0x0003: (16, True), 0x0004: (32, True),
              0x0005: (8, False), 0x0006: (16, False), 0x0007: (32, False),
              0x0010: (24, True), 0x0015: (64, True), 0x0016: (24, False),
              0x001B: (64, False)}


def entry(index: int, sub: int, bits: int) -> int:
    return index << 16 | sub << 8 | bits


def split_entry(value: int) -> tuple[int, int, int]:
    """(index, sub, bits) of a mapping entry."""
    return value >> 16, (value >> 8) & 0xFF, value & 0xFF


def signal_name(name: str) -> str:
    """An object's name as a signal name: ``Position actual value`` -> ``position_actual_value``."""
    return re.sub(r"[^0-9a-z]+", "_", name.lower()).strip("_")


@dataclass(frozen=True)
class MappedVariable:
    index: int
    sub: int
    name: str
    bits: int
    signed: bool


@dataclass(frozen=True)
class Pdo:
    """One PDO as configured: its COB-ID, transmission type and compiled codec."""

    number: int
    cob_id: int
    transmission: int
    variables: tuple[MappedVariable, ...]
    codec: MessageCodec

    @property
    def indices(self) -> tuple[int, ...]:
        return tuple(v.index for v in self.variables)

    @property
    def synchronous(self) -> bool:
        return self.transmission <= 240


def mapped_variables(od, entries: list[int], where: str) -> tuple[MappedVariable, ...]:
    """The objects of mapping ``entries``, checked against the object dictionary."""
    out = []
    for e in entries:
        index, sub, bits = split_entry(e)
        try:
            obj = od[index]
            var = obj[sub] if hasattr(obj, "subindices") else obj
        except KeyError:
            raise ConfigError(where, [f"maps 0x{index:04X}:{sub}, which the object dictionary "
                                      "does not have"]) from None
        size, signed = DATA_TYPES.get(var.data_type, (None, False))
        if size is None or size != bits:
            raise ConfigError(where, [f"maps 0x{index:04X}:{sub} with {bits} bits; its data "
                                      f"type has {size}"])
        out.append(MappedVariable(index, sub, signal_name(var.name), bits, signed))
    return tuple(out)


def compile_pdo(name: str, number: int, cob_id: int, transmission: int,
                variables: tuple[MappedVariable, ...], saturate: frozenset[str] = frozenset()
                ) -> Pdo:
    """``saturate``: signal names clamped to their range instead of raising (a command)."""
    signals, bit = [], 0
    for v in variables:
        lo, hi = (-(1 << (v.bits - 1)), (1 << (v.bits - 1)) - 1) if v.signed else \
            (0, (1 << v.bits) - 1)
        signals.append(SignalLayout(v.name, bit, v.bits, v.signed, 1, 0, "", lo, hi))
        bit += v.bits
    if bit > 64:
        raise ConfigError(name, [f"PDO {number} maps {bit} bits; a CAN frame holds 64"])
    layout = MessageLayout(name, cob_id, (bit + 7) // 8, tuple(signals))
    return Pdo(number, cob_id, transmission, variables, MessageCodec(layout, saturate))
