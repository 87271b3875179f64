"""Is the drive applying the force it is commanded? Judged every cycle from what its TPDO
reports: the torque actual value 0x6077 (and the mode of operation display 0x6061, where
mapped), against the commands the controller sent.

A drive in OPERATION ENABLED can stop applying force without leaving that state: a foreign
SDO write of 0x6060 := 0 (no mode) or 0x6072 := 0 (no force allowed) mid-run did it for
3,802 cycles while the statusword still said OPERATION ENABLED (issue 17). The statusword
cannot tell; the force the drive reports can.

The applied force is the command clipped to the drive's limit (0x6072), quantised to its
resolution (one per mille of 0x6076), ``drive.delay_cycles`` cycles late. So a healthy drive
reports a force near 0 only when a command that recent was near 0; ``ForceWatch`` calls a
cycle *not applying* when

- the commands of the last ``delay_cycles + 1`` cycles were all *far* from 0:
  ``|u| >= far_n = max(FAR_SHARE x limit, FAR_QUANTA x resolution)`` (10 N for the shipped
  200 N limit at 0.1 N resolution; a command that far is applied as at least that much, the
  limit being above it, so saturation cannot look like 0), and a sign change passes through
  commands near 0, which reset this count;
- and the drive reports ``|0x6077| <= ZERO_QUANTA x resolution`` (0.2 N), or (0x6061 mapped)
  a mode other than 10 (cyclic synchronous torque).

``cycles = delay_cycles + watchdog_cycles`` such cycles in a row (11 by default) are a
fault: the master tolerates a drive not applying its commands for as long as it tolerates a
drive that sends nothing (``master.watchdog_cycles``), counted from when the first command it
could not have applied yet has had time to act.
"""

from __future__ import annotations

import math

FAR_SHARE = 0.05   # of the drive's force limit: a command this large is plainly not 0
FAR_QUANTA = 10    # ... and at least this many steps of the drive's force resolution
ZERO_QUANTA = 2    # a reported force within this many steps of 0 is no force


class ForceWatch:
    """``cycle(applied_n, command_n)`` once a cycle the drive is enabled (``applied_n``:
    what its TPDO of this cycle reports, ``hil.control.link.PlantLink.drive_values``; NaN when
    this cycle had none, or the drive maps no 0x6077), with the command sent in that cycle:
    True on the cycle the drive has not applied its commands for ``cycles`` cycles, and
    ``failing`` from then until it applies them again."""

    def __init__(self, limit_n: float, resolution_n: float, delay_cycles: int,
                 watchdog_cycles: int):
        self.far_n = max(FAR_SHARE * limit_n, FAR_QUANTA * resolution_n)
        self.zero_n = ZERO_QUANTA * resolution_n
        self.window = delay_cycles + 1      # commands that may still be on their way
        self.cycles = delay_cycles + watchdog_cycles
        self.far_run = 0      # commands in a row (the last one sent) that were far from 0
        self.not_applying = 0  # cycles in a row of a drive not applying a far command
        self.failing = False

    def cycle(self, applied_n: float, command_n: float) -> bool:
        tripped = False
        if self.far_run >= self.window and not math.isnan(applied_n):
            if abs(applied_n) <= self.zero_n:
                self.not_applying += 1
                tripped = self.not_applying == self.cycles
                self.failing = self.failing or tripped
            else:
                self.not_applying, self.failing = 0, False
        self.far_run = self.far_run + 1 if abs(command_n) >= self.far_n else 0
        return tripped

    def rest(self) -> None:
        """The drive is down (no force commanded): nothing to judge until it is back."""
        self.far_run = self.not_applying = 0
        self.failing = False

    def text(self) -> str:
        return (f"commands of at least {self.far_n:.1f} N applied as at most {self.zero_n:.1f} N "
                f"(0x6077), or outside mode 10 (0x6061), for {self.cycles} cycles")
