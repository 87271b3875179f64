"""The drive's SYNC consumer: which SYNCs step the crane, and by how many slots.

CiA 301: with the overflow value 0x1019 set, a SYNC carries a counter 1..0x1019 that its
producer advances every slot; without it, no data. A real drive steps on every SYNC it gets:
jitter is measured (``jitter_max_s``, ``jitter_rms_s``), never a reason to drop a frame, and
the reference the next SYNC is judged against moves with every SYNC taken (a rejected SYNC
never moving it locked a master out after one stall: every later SYNC was "too soon"). The
drive steps the crane by the slots since the last SYNC it took, so a SYNC must never be taken
twice, nor from a second source (a second master, a babbling node). Where there is a counter,
it tells them apart; a SYNC steps nothing when it is:

- unlike the first ones (without a counter where they had one, or the other way round),
  or with a counter outside 1..0x1019: a second source's;
- the same counter again (a duplicate), or a counter behind the last one (an old SYNC, or a
  second master's).

A counter ahead by n > 1 means n - 1 lost slots. In real time it is taken whenever it comes
(a master back from a stall sends the slot it is at, however late or early its tick falls),
the lost slots counted. In lockstep a master sends each slot's RPDO before the next SYNC: a
jump before the RPDO of the last slot is a second source's, and one after it is held until
the next SYNC, which either follows it (it was the master's: taken with its lost slots) or
follows the last SYNC taken (it was a second source's). The held SYNC is not answered. A
second source's SYNC with the master's next counter before that slot's RPDO takes the slot
(nothing tells it from the master's SYNC after a lost RPDO); the master's SYNC that follows
the RPDO repeats its counter: in lockstep that tells the slot was taken, which is reported
(``sync_slot_taken``: the run that had it is no lockstep reproduction, ``hil.rundir.outcome``).

Without a counter nothing tells a second source's SYNC from the master's: each is taken, as a
real drive does, the slots counted from the wall time since the last one (at least one). In
real time, a SYNC rate far from the expected period (more than ``RATE_TOLERANCE`` off over
``RATE_WINDOW`` periods) is reported (``Verdict.rate``): a second source, or a master at
another period.

Before time zero (``stepping`` false) only the first two rules apply. Pure bookkeeping, no
I/O: the drive asks ``judge`` at every SYNC and counts and records what it says.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

RATE_WINDOW = 200       # periods over which the SYNC rate is judged (no counter, real time)
RATE_TOLERANCE = 0.1    # SYNCs per period more than 10 % off the expected one: reported


@dataclass
class Verdict:
    """slots: SYNC slots to step (0: none); lost: of these, the slots whose SYNC never came;
    rejected: (kind, text) of each SYNC found to be repeated, old or a second source's."""

    slots: int = 0
    lost: int = 0
    rejected: list[tuple[str, str]] = field(default_factory=list)
    held: str = ""  # why the SYNC is held (lockstep), if it is
    rate: str = ""  # the SYNC rate is far from the expected period (no counter), if it is


_NEXT = Verdict(slots=1)  # what judge says of the master's next SYNC (shared: read, not changed)


class SyncGate:
    """``judge(counter, now, stepping, rpdo_fresh)`` for each SYNC received. ``overflow()``:
    the drive's 0x1019 as it is now; ``lockstep``: the run's mode; ``period_s``: the SYNC
    period expected (the drive's 0x1006, which it sets here when written; 0: none expected,
    so no SYNC is judged by its time). ``last_counter``, ``last_wall``: of the last SYNC
    taken. ``jitter_max_s``, ``jitter_rms_s``: of the SYNCs taken in real time while
    stepping, how far each came from its slot (the wall time since the last one minus the
    slots it stepped times the period)."""

    def __init__(self, period_s: float, lockstep: bool, overflow: Callable[[], int]):
        self.lockstep = lockstep
        self.period_s = period_s
        self.overflow = overflow
        self.last_counter: int | None = None
        self.last_wall = 0.0
        self.jitter_max_s = 0.0
        self._jitter_sq_s2, self._jitter_n = 0.0, 0
        self._window: tuple[float | None, int] = (None, 0)  # (its start, SYNCs since)
        self._with_counter: bool | None = None  # what the first SYNC was like
        self._taken = False    # a SYNC was taken: last_wall is one's
        self._paired = False   # the last SYNC taken came after an RPDO (the master pairs them)
        self._held: int | None = None  # lockstep: the counter of a jump waiting for the next

    @property
    def period_s(self) -> float:
        return self._period_s

    @period_s.setter
    def period_s(self, value: float) -> None:
        self._period_s = value
        self._timed = value > 0.0 and not self.lockstep  # SYNCs judged by their time

    def next_due(self) -> float:
        """When the next SYNC is due on the drive's clock: a period after the last one taken
        (0.0: none expected, in lockstep or before the first SYNC)."""
        return self.last_wall + self._period_s if self._timed and self._taken else 0.0

    def jitter_us(self) -> tuple[int, int]:
        """(max, rms) of the jitter, whole us (the drive's report holds integers)."""
        return round(self.jitter_max_s * 1e6), round(self.jitter_rms_s * 1e6)

    @property
    def jitter_rms_s(self) -> float:
        return math.sqrt(self._jitter_sq_s2 / self._jitter_n) if self._jitter_n else 0.0

    def judge(self, counter: int | None, now: float, stepping: bool,
              rpdo_fresh: bool) -> Verdict:
        """``stepping``: the drive steps the crane at SYNCs (time zero passed, the scenario
        not over, no own timer); ``rpdo_fresh``: an RPDO came since the last SYNC taken."""
        overflow = self.overflow()
        last = self.last_counter
        # the master's next SYNC, the one case of every cycle: taken without more ado
        if (counter is not None and last is not None and self._held is None
                and counter == last % (overflow or 256) + 1):
            if stepping and self._timed:  # _measure(elapsed, 1), inline: every cycle's
                off = now - self.last_wall - self._period_s
                off = -off if off < 0.0 else off
                if off > self.jitter_max_s:
                    self.jitter_max_s = off
                self._jitter_sq_s2 += off * off
                self._jitter_n += 1
            self.last_counter, self.last_wall, self._paired = counter, now, rpdo_fresh
            return _NEXT
        if (foreign := self._foreign(counter, overflow)) is not None:
            return foreign
        if counter is None:
            return self._without_counter(now, stepping, rpdo_fresh)
        if last is None:
            return self._take(counter, now, rpdo_fresh, 1)
        return self._counted(counter, now, stepping, rpdo_fresh, overflow or 256)

    def _foreign(self, counter: int | None, overflow: int) -> Verdict | None:
        """A SYNC unlike the first ones, or with a counter outside 1..0x1019: a second
        source's (None: neither)."""
        if self._with_counter is None:
            self._with_counter = counter is not None
        if (counter is not None) != self._with_counter:
            return self._reject("sync_other_source", f"SYNC {self._text(counter)} where the "
                                "master's have " + ("a counter" if self._with_counter else
                                                    "none") + ": a second source's")
        if counter is not None and overflow and not 1 <= counter <= overflow:
            return self._reject("sync_invalid", f"SYNC counter {counter} outside 1..{overflow} "
                                "(0x1019): a second source's")
        return None

    def _without_counter(self, now: float, stepping: bool, rpdo_fresh: bool) -> Verdict:
        """No counter: every SYNC is taken; in real time the wall time since the last SYNC
        tells the slots (at least one; with no period expected, 0x1006 = 0, each is one)."""
        if not (stepping and not self.lockstep and self.period_s > 0.0 and self._taken):
            return self._take(None, now, rpdo_fresh, 1)
        elapsed = now - self.last_wall
        slots = max(1, round(elapsed / self.period_s))
        self._measure(elapsed, slots)
        verdict = self._take(None, now, rpdo_fresh, slots)
        verdict.rate = self._rate(now)
        return verdict

    def _rate(self, now: float) -> str:
        """The SYNCs of the window against its length in periods, once the window is full:
        the text of a rate far from the expected one ("" when it is not, or not yet)."""
        start, n = self._window
        if start is None or now <= start:
            self._window = (now, 0)
            return ""
        span, n = now - start, n + 1
        if span < RATE_WINDOW * self.period_s:
            self._window = (start, n)
            return ""
        self._window = (now, 0)
        per_period = n * self.period_s / span
        if abs(per_period - 1.0) <= RATE_TOLERANCE:
            return ""
        return (f"{n} SYNCs in {span * 1e3:.1f} ms: one every {span / n * 1e6:.0f} us where "
                f"0x1006 expects {self.period_s * 1e6:.0f} us (a second source, or another "
                "period?)")

    def _measure(self, elapsed_s: float, slots: int) -> None:
        """The jitter of a SYNC taken in real time: how far it came from its slot."""
        off = abs(elapsed_s - slots * self.period_s)
        self.jitter_max_s = max(self.jitter_max_s, off)
        self._jitter_sq_s2 += off * off
        self._jitter_n += 1

    def _counted(self, counter: int, now: float, stepping: bool, rpdo_fresh: bool,
                wrap: int) -> Verdict:
        """A counter after a last one: first what a held SYNC turned out to be, then a
        repeat, an old counter, the next one, or a jump."""
        ahead = (counter - self.last_counter) % wrap
        verdict = Verdict()
        if self._held is not None:
            held, self._held = self._held, None
            if counter == held % wrap + 1:  # it follows the held one: that was the master's
                return self._take(counter, now, rpdo_fresh, ahead, held=1)
            if counter == held:
                self._held = held
                return self._reject("sync_repeated", f"SYNC counter {counter} again (held)")
            verdict.rejected.append(("sync_unconfirmed", f"SYNC counter {held} after "
                                     f"{self.last_counter} not followed by {held % wrap + 1} "
                                     f"but by {counter}: a second source's"))
        if ahead == 0 and self.lockstep and rpdo_fresh and not self._paired:
            return self._reject("sync_slot_taken", f"SYNC counter {counter} after {counter}: "
                                "again after the RPDO of its slot, so the one taken before that "
                                "RPDO was a second source's; the slot stepped on the force "
                                "before", verdict)
        if ahead == 0 or ahead > wrap // 2:
            kind = "sync_repeated" if ahead == 0 else "sync_out_of_order"
            return self._reject(kind, f"SYNC counter {counter} after {self.last_counter}: "
                                "ignored", verdict)
        if ahead == 1 or not stepping:
            return self._take(counter, now, rpdo_fresh, 1, verdict=verdict)
        return self._jump(counter, now, rpdo_fresh, ahead, verdict)

    def _jump(self, counter: int, now: float, rpdo_fresh: bool, ahead: int,
              verdict: Verdict) -> Verdict:
        """A counter ahead by more than one while stepping: lost slots, or (lockstep) a
        second source's (the module's docstring says how each mode tells them apart)."""
        if not self.lockstep:
            if self.period_s:
                self._measure(now - self.last_wall, ahead)
        elif self._paired and not rpdo_fresh:
            return self._reject("sync_out_of_order", f"SYNC counter {counter} after "
                                f"{self.last_counter} before the RPDO of its slot: a second "
                                "source's", verdict)
        elif self._paired:
            self._held = counter
            verdict.held = (f"SYNC counter {counter} after {self.last_counter}: held until "
                            "the next SYNC tells whether it is the master's")
            return verdict
        return self._take(counter, now, rpdo_fresh, ahead, verdict=verdict)

    def lost(self) -> None:
        """SYNC was lost (the drive runs on its own timer): the next SYNC's counter is the new
        reference, whatever it is, since a master back from a stall skipped the slots it could
        not send (judged against the old one, a jump of more than half the counter's range
        locked every later SYNC out)."""
        self.last_counter, self._held, self._paired = None, None, False

    def _take(self, counter: int | None, now: float, rpdo_fresh: bool, slots: int,
              held: int = 0, verdict: Verdict | None = None) -> Verdict:
        verdict = verdict or Verdict()
        verdict.slots, verdict.lost = slots, slots - 1 - held
        self._remember(counter, now, rpdo_fresh)
        return verdict

    def _remember(self, counter: int | None, now: float, rpdo_fresh: bool) -> None:
        """The SYNC taken: the reference for the next one."""
        self.last_counter, self.last_wall, self._paired = counter, now, rpdo_fresh
        self._taken = True

    @staticmethod
    def _reject(kind: str, text: str, verdict: Verdict | None = None) -> Verdict:
        verdict = verdict or Verdict()
        verdict.rejected.append((kind, text))
        return verdict

    @staticmethod
    def _text(counter: int | None) -> str:
        return "without a counter" if counter is None else f"with counter {counter}"
