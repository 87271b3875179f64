"""The master's deadlines where the scenario does not set them: from what the network file and
the devices declare, as a CANopen master derives its supervision from the consumer and
producer times it configures (``docs/canopen.md``, Timing defaults). Each comes with the text
that says where it came from, for the error that ends a run on it.

- the master's watchdog (``master.watchdog_cycles``, cycles in a row without a valid TPDO of
  the drive): unset, the drive's own watchdog (the longer of its SYNC loss 0x2002 and RPDO
  timeout 0x2003, in SYNC periods, read by SDO at bring-up) ``heartbeat_multiplier`` times
  over, as a heartbeat consumer gives a producer, plus the cycle whose TPDO would report
  the drive's trip: 3 x 3 + 1 = 10 for the bench's drive; ``FALLBACK_WATCHDOG_CYCLES`` for a
  drive that declares no watchdog;
- how long a silent drive may still answer before it is lost (real time, ``on_fault:
  stop``): its heartbeat consumer time (producer time x multiplier), in cycles;
- lockstep, no TPDO at all: ``LOCKSTEP_LOST_S`` of wall time, or the drive's heartbeat
  consumer time if longer (a node the network file lets be silent that long is not lost
  sooner).
"""

from __future__ import annotations

import math

FALLBACK_WATCHDOG_CYCLES = 10  # a drive that declares no watchdog of its own
LOCKSTEP_LOST_S = 1.0  # lockstep: no TPDO at all for this long (wall time): node_lost


def master_watchdog_cycles(given: int | None, drive_watchdog_syncs: int,
                           multiplier: float) -> tuple[int, str]:
    """(cycles, where from) of the master's watchdog: the scenario's ``given``, else from the
    drive's watchdog (``drive_watchdog_syncs``, 0: it declares none)."""
    if given is not None:
        return given, "master.watchdog_cycles"
    if not drive_watchdog_syncs:
        return FALLBACK_WATCHDOG_CYCLES, ("master.watchdog_cycles unset, the drive declares "
                                          f"no watchdog: {FALLBACK_WATCHDOG_CYCLES}")
    cycles = math.ceil(multiplier * drive_watchdog_syncs) + 1
    return cycles, (f"{multiplier:g} x the drive's watchdog of {drive_watchdog_syncs} SYNCs "
                    "(0x2002, 0x2003) + 1, master.watchdog_cycles unset")


def verdict_cycles(consumer_s: float | None, period_s: float) -> int:
    """The cycles a silent drive may still answer in: its heartbeat consumer time (0: none)."""
    return math.ceil(consumer_s / period_s) if consumer_s else 0


def lockstep_lost(consumer_s: float | None) -> tuple[float, str]:
    """(seconds of wall time, where from) without any TPDO before lockstep ends node_lost."""
    if consumer_s and consumer_s > LOCKSTEP_LOST_S:
        return consumer_s, f"the limit {consumer_s:.1f} s: the drive's heartbeat consumer time"
    return LOCKSTEP_LOST_S, f"the limit {LOCKSTEP_LOST_S:.1f} s"
