"""The simulated rope-angle encoder as a CANopen device: CiA 406, a single-turn absolute
rotary encoder (``configs/canopen/crane_encoder.eds``).

- 0x6004 position value: unsigned measuring units, ``(round(phi / unit) + offset) mod range``
  with one unit = 2 pi / 0x6001 rad and the range 0x6002; a negative angle reads as
  range - n, as on a real single-turn encoder (the master unwraps it);
- 0x6000 bit 0: code sequence (1: counting the other way);
- 0x6001 measuring units per revolution (1..0x6501, the physical resolution, 22 bits),
  0x6002 total measuring range (1..0x6001);
- 0x6003 preset: the position value now becomes the preset (sets the offset);
- 0x2000 (manufacturer): the counter of the SYNC the TPDO answers.
"""

from __future__ import annotations

import math

from canopen.sdo import SdoAbortedError

from hil.canopen.cia301 import ABORT_VALUE_HIGH, ABORT_VALUE_LOW
from hil.canopen.slave import Slave


class RotaryEncoder(Slave):
    """The encoder's objects; the node tells it ``phi_rad`` at each SYNC."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.phi_rad = 0.0
        self.sync_counter = 0
        self.offset = 0
        self._units = None  # (rad per unit, range, sign): read again after any write

    def on_reset(self, application: bool) -> None:
        if application:
            self.offset = 0
        self._units = None

    def _unit(self) -> tuple[float, int, int]:
        if self._units is None:
            self._units = (2.0 * math.pi / self.value(0x6001), self.value(0x6002),
                           -1 if self.value(0x6000) & 1 else 1)
        return self._units

    def raw_units(self) -> int:
        """The angle in measuring units, signed, before the preset and the modulo."""
        unit, _, sign = self._unit()
        return sign * round(self.phi_rad / unit)

    def position_value(self) -> int:
        return (self.raw_units() + self.offset) % self._unit()[1]

    def read_object(self, index: int, sub: int):
        if index == 0x6004:
            return self.position_value()
        if index == 0x2000:
            return self.sync_counter
        return None

    def write_object(self, index: int, sub: int, value) -> None:
        self._units = None
        if index == 0x6001:
            if value == 0:
                raise SdoAbortedError(ABORT_VALUE_LOW)
            if value > self.value(0x6501):
                raise SdoAbortedError(ABORT_VALUE_HIGH)
        elif index == 0x6002:
            if value == 0:
                raise SdoAbortedError(ABORT_VALUE_LOW)
            if value > self.value(0x6001):  # single-turn: at most one revolution
                raise SdoAbortedError(ABORT_VALUE_HIGH)
        elif index == 0x6003:
            if value >= self.value(0x6002):
                raise SdoAbortedError(ABORT_VALUE_HIGH)
            self.offset = (value - self.raw_units()) % self.value(0x6002)
