"""The run's clock, on which every fault of a scenario is scheduled: the cycle k of the
master's SYNC since time zero (cycle 0 is the SYNC that found the drive enabled), t = k *
period_s.

Why not each node's own time: the drive's time moves only with the SYNCs it takes, so a
window that drops SYNCs at the drive stopped the very clock it was judged by, and never
closed (50 SYNCs dropped, the watchdog tripped, the run over); and the wall clock is not the
run's in lockstep, which runs much faster or slower than real time. The master's SYNC count
is the one clock both nodes share in both modes:

- the master has it: its tick since time zero (``hil.runs.assembly`` reads it);
- a SYNC consumer counts the master's SYNCs where they come from the wire, before any fault
  acts on them (``SyncClock``, fed by ``hil.bus.faults.FaultyBus``): a SYNC a fault loses
  still moves the clock.

With a SYNC counter (the network file's ``sync_overflow``, CiA 301 0x1019: 1..overflow,
advanced every slot) a SYNC moves the clock by its counter's step, so the ticks a real-time
master skipped after a stall count as they do for the master, and a repeated or old SYNC (a
second source's) moves nothing; without a counter each SYNC is one cycle. A SYNC unlike the
master's (with a counter where the master sends none, or without one where it does) is a
second source's, and moves nothing.
"""

from __future__ import annotations

from collections.abc import Callable


class SyncClock:
    """A SYNC consumer's run clock. ``saw(data)`` for every SYNC received (before the faults);
    ``cycle()``: k, None before the node's time zero; ``now()``: k * ``period_s`` [s], -1
    before time zero (no window starts before 0).

    ``node_cycle()``: the node's own cycle since its time zero, None before it. It places
    cycle 0 once, at the first SYNC or reading after the node's time zero: the node's zero
    SYNC is then the last one counted (or, when a SYNC already waited behind it, the one
    before: the node has taken that one too, and its own cycle says so).
    """

    __slots__ = ("period_s", "overflow", "node_cycle", "slots", "last", "zero")

    def __init__(self, period_s: float, overflow: int, node_cycle: Callable[[], int | None]):
        self.period_s = period_s
        self.overflow = overflow  # the SYNC counter's 1..overflow; 0: SYNCs without one
        self.node_cycle = node_cycle
        self.slots = -1  # the master's SYNC slots seen; the first SYNC is slot 0
        self.last: int | None = None  # the counter of the last SYNC counted
        self.zero: int | None = None  # the slot of cycle 0

    def _place_zero(self) -> None:
        k = self.node_cycle()
        if k is not None:
            self.zero = self.slots - k

    def saw(self, data: bytes) -> None:
        """A SYNC from the wire: the slots it moves the clock by (its counter's step)."""
        if self.zero is None:
            self._place_zero()  # before this SYNC counts: it is past the node's zero SYNC
        if (len(data) == 1) != bool(self.overflow):
            return  # with a counter where the master sends none, or the other way round
        step = 1
        if self.overflow:
            counter = data[0]
            if not 1 <= counter <= self.overflow:
                return  # not a counter the master sends: a second source's
            if self.last is not None:
                step = (counter - self.last) % self.overflow
                if step == 0 or step > self.overflow // 2:
                    return  # the same counter again, or an older one: no slot
            self.last = counter
        self.slots += step

    def cycle(self) -> int | None:
        if self.zero is None:
            self._place_zero()
            if self.zero is None:
                return None
        return self.slots - self.zero

    def now(self) -> float:
        k = self.cycle()
        return -1.0 if k is None else k * self.period_s
