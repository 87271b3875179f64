"""The drive's SYNC consumer: which SYNCs step the crane, and by how many slots.

CiA 301: with the overflow value 0x1019 set, a SYNC carries a counter 1..0x1019 that its
producer advances every slot; without it, no data. The drive steps the crane by the slots
since the last SYNC it took, so a SYNC must never be taken twice, nor from a second source
(a second master, a babbling node). It steps nothing for:

- a SYNC unlike the first ones (without a counter where they had one, or the other way round),
  or with a counter outside 1..0x1019: a second source's;
- the same counter again (a duplicate), or a counter behind the last one (an old SYNC, or a
  second master's);
- a counter ahead by n > 1, which means n - 1 lost slots, or a second master whose counter
  runs ahead. In real time such a SYNC must come at least n - 1.5 periods after the last one
  (a master that skipped ticks sends it that late; a second source's comes at any time). In
  lockstep a master sends each slot's RPDO before the next SYNC: a jump before the RPDO of the
  last slot is a second source's, and one after it is held until the next SYNC, which either
  follows it (it was the master's: taken with its lost slots) or follows the last SYNC taken
  (it was a second source's). The held SYNC is not answered.
- without a counter, in real time, a SYNC less than half a period after the last one.

Before time zero (``stepping`` false) only the first two rules apply. Pure bookkeeping, no
I/O: the drive asks ``judge`` at every SYNC and counts and records what it says.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field


@dataclass
class Verdict:
    """slots: SYNC slots to step (0: none); lost: of these, the slots whose SYNC never came;
    rejected: (kind, text) of each SYNC found to be repeated, old or a second source's."""

    slots: int = 0
    lost: int = 0
    rejected: list[tuple[str, str]] = field(default_factory=list)
    held: str = ""  # why the SYNC is held (lockstep), if it is


_NEXT = Verdict(slots=1)  # what judge says of the master's next SYNC (shared: read, not changed)


class SyncGate:
    """``judge(counter, now, stepping, rpdo_fresh)`` for each SYNC received. ``overflow()``:
    the drive's 0x1019 as it is now; ``lockstep``: the run's mode; ``period_s``: the SYNC
    period expected (the drive's 0x1006, which it sets here when written; 0: none expected,
    so no SYNC is judged by its time). ``last_counter``, ``last_wall``: of the last SYNC
    taken."""

    def __init__(self, period_s: float, lockstep: bool, overflow: Callable[[], int]):
        self.period_s = period_s
        self.lockstep = lockstep
        self.overflow = overflow
        self.last_counter: int | None = None
        self.last_wall = 0.0
        self._with_counter: bool | None = None  # what the first SYNC was like
        self._paired = False   # the last SYNC taken came after an RPDO (the master pairs them)
        self._held: int | None = None  # lockstep: the counter of a jump waiting for the next

    def judge(self, counter: int | None, now: float, stepping: bool,
              rpdo_fresh: bool) -> Verdict:
        """``stepping``: the drive steps the crane at SYNCs (time zero passed, the scenario
        not over, no own timer); ``rpdo_fresh``: an RPDO came since the last SYNC taken."""
        overflow = self.overflow()
        last = self.last_counter
        # the master's next SYNC, the one case of every cycle: taken without more ado
        if (counter is not None and last is not None and self._held is None
                and counter == last % (overflow or 256) + 1):
            self._remember(counter, now, rpdo_fresh)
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
        """No counter: in real time the wall time since the last SYNC tells the slots (with
        no period expected, 0x1006 = 0, each SYNC is one)."""
        timed = stepping and not self.lockstep and self.period_s > 0.0
        if timed and now - self.last_wall < 0.5 * self.period_s:
            return self._reject("sync_early", f"SYNC {(now - self.last_wall) * 1e6:.0f} us "
                                "after the last (a second source?)")
        slots = max(1, round((now - self.last_wall) / self.period_s)) if timed else 1
        return self._take(None, now, rpdo_fresh, slots)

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
        if ahead == 0 or ahead > wrap // 2:
            kind = "sync_repeated" if ahead == 0 else "sync_out_of_order"
            return self._reject(kind, f"SYNC counter {counter} after {self.last_counter}: "
                                "ignored", verdict)
        if ahead == 1 or not stepping:
            return self._take(counter, now, rpdo_fresh, 1, verdict=verdict)
        return self._jump(counter, now, rpdo_fresh, ahead, verdict)

    def _jump(self, counter: int, now: float, rpdo_fresh: bool, ahead: int,
              verdict: Verdict) -> Verdict:
        """A counter ahead by more than one while stepping: lost slots, or a second source's
        (the module's docstring says how each mode tells them apart)."""
        if not self.lockstep:
            elapsed = now - self.last_wall
            if elapsed < (ahead - 1.5) * self.period_s:
                return self._reject("sync_out_of_order", f"SYNC counter {counter} after "
                                    f"{self.last_counter}, {elapsed * 1e3:.2f} ms later: too "
                                    f"soon for {ahead - 1} lost slot(s), a second source's",
                                    verdict)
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

    @staticmethod
    def _reject(kind: str, text: str, verdict: Verdict | None = None) -> Verdict:
        verdict = verdict or Verdict()
        verdict.rejected.append((kind, text))
        return verdict

    @staticmethod
    def _text(counter: int | None) -> str:
        return "without a counter" if counter is None else f"with counter {counter}"
