"""Frame layouts from the DBC: where each signal sits and how raw maps to physical.

``message_layout(message)`` turns a cantools ``Message`` into a ``MessageLayout`` (signals
with start bit, length, signedness, factor, offset, raw range) or raises ``FrameError``
naming the message and the signal it cannot compile (big-endian, float, multiplexed,
overlapping, beyond the frame). The codec (``codec.py``) generates its code from these.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from decimal import Decimal

from hil.errors import FrameError

_STRUCT_CODES = {(8, False): "B", (8, True): "b", (16, False): "H", (16, True): "h",
                 (32, False): "I", (32, True): "i", (64, False): "Q", (64, True): "q"}


def _exact(x: int | float) -> Decimal:
    """A float as the decimal its repr shows (1e-06 -> 0.000001), for exact range texts."""
    return Decimal(x) if isinstance(x, int) else Decimal(repr(x))


def _text(d: Decimal) -> str:
    t = format(d.normalize(), "f")
    return "0" if t == "-0" else t


@dataclass(frozen=True)
class SignalLayout:
    """Where one signal sits in its frame and how its raw integer maps to a physical value."""

    name: str
    start_bit: int          # least significant bit, little-endian bit numbering
    length_bits: int
    signed: bool
    factor: int | float
    offset: int | float
    unit: str
    raw_min: int            # smallest raw value accepted (type range, narrowed by the DBC)
    raw_max: int

    @property
    def decodes_to_int(self) -> bool:
        return isinstance(self.factor, int) and isinstance(self.offset, int)

    @property
    def mask(self) -> int:
        return (1 << self.length_bits) - 1

    @property
    def physical_min(self) -> int | float:
        return self.raw_min * self.factor + self.offset

    @property
    def physical_max(self) -> int | float:
        return self.raw_max * self.factor + self.offset

    def range_text(self) -> str:
        """The allowed physical range as exact decimals: ``-2147483.648..2147483.647``."""
        f, o = _exact(self.factor), _exact(self.offset)
        lo, hi = sorted((self.raw_min * f + o, self.raw_max * f + o))
        return f"{_text(lo)}..{_text(hi)}"


@dataclass(frozen=True)
class MessageLayout:
    name: str
    frame_id: int
    dlc: int
    signals: tuple[SignalLayout, ...]   # the order of positional values (see FrameCodec)

    @property
    def packing_order(self) -> tuple[int, ...]:
        """Signal indices by start bit: the order of the fields in ``struct_format``."""
        return tuple(sorted(range(len(self.signals)), key=lambda i: self.signals[i].start_bit))

    @property
    def struct_format(self) -> str | None:
        """The ``struct`` format when every signal is a byte-aligned 8/16/32/64-bit field."""
        fmt, byte = "<", 0
        for s in (self.signals[i] for i in self.packing_order):
            code = _STRUCT_CODES.get((s.length_bits, s.signed))
            if code is None or s.start_bit % 8:
                return None
            fmt += "x" * (s.start_bit // 8 - byte) + code
            byte = (s.start_bit + s.length_bits) // 8
        return fmt + "x" * (self.dlc - byte)


def _raw_bound(physical: float, factor: float, offset: float, upper: bool) -> int:
    """The raw end of a DBC minimum/maximum; within 1e-6 raw of an integer counts as equal."""
    q = (physical - offset) / factor
    n = round(q)
    if abs(q - n) <= 1e-6:
        return n
    return math.floor(q) if upper else math.ceil(q)


def _signal_layout(message, signal) -> SignalLayout:
    where = f"{message.name}.{signal.name}"
    if signal.byte_order != "little_endian":
        raise FrameError(f"{where}: byte order {signal.byte_order} is not supported "
                         "(the compiled codec packs little-endian signals only)",
                         message_name=message.name, signal_name=signal.name)
    if signal.is_float:
        raise FrameError(f"{where}: IEEE float signals are not supported",
                         message_name=message.name, signal_name=signal.name)
    factor, offset = signal.scale, signal.offset
    if factor == 0:
        raise FrameError(f"{where}: factor is 0", message_name=message.name,
                         signal_name=signal.name)
    if float(factor).is_integer() and float(offset).is_integer():
        factor, offset = int(factor), int(offset)   # as cantools' LinearIntegerConversion
    n = signal.length
    lo, hi = (-(1 << (n - 1)), (1 << (n - 1)) - 1) if signal.is_signed else (0, (1 << n) - 1)
    ends = [(signal.minimum, factor > 0), (signal.maximum, factor < 0)]
    for physical, is_lower in ends:   # the DBC min/max narrow the type range, never widen it
        if physical is None:
            continue
        bound = _raw_bound(physical, factor, offset, upper=not is_lower)
        lo, hi = (max(lo, bound), hi) if is_lower else (lo, min(hi, bound))
    if lo > hi:
        raise FrameError(f"{where}: minimum {signal.minimum} and maximum {signal.maximum} "
                         "leave no raw value", message_name=message.name,
                         signal_name=signal.name)
    return SignalLayout(signal.name, signal.start, n, signal.is_signed, factor, offset,
                        signal.unit or "", lo, hi)


def message_layout(message) -> MessageLayout:
    """The layout of a cantools ``Message``; ``FrameError`` if it cannot be compiled."""
    if message.is_multiplexed():
        muxes = [s.name for s in message.signals if s.is_multiplexer]
        raise FrameError(f"{message.name}: multiplexed messages are not supported "
                         f"(multiplexer {', '.join(muxes)})", message_name=message.name)
    signals = tuple(_signal_layout(message, s) for s in message.signals)
    used = 0
    for s in signals:
        bits = s.mask << s.start_bit
        if s.start_bit + s.length_bits > 8 * message.length:
            raise FrameError(f"{message.name}.{s.name}: bits {s.start_bit}.."
                             f"{s.start_bit + s.length_bits - 1} lie beyond the "
                             f"{message.length}-byte frame", message_name=message.name,
                             signal_name=s.name)
        if used & bits:
            raise FrameError(f"{message.name}.{s.name}: overlaps another signal",
                             message_name=message.name, signal_name=s.name)
        used |= bits
    return MessageLayout(message.name, message.frame_id, message.length, signals)
