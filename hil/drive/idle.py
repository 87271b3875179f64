"""What the drive does between frames (a mixin of ``DriveNode``, ``hil.drive.node``, which
holds the state these read): how long ``run`` waits for the next frame, and whether it polls
for it instead (real time, ``drive.sync_poll_s`` either side of the next SYNC's due time:
docs/design.md, "Polling for the next frame"); and, when no frame came in time, the
no-SYNC watchdog and the own timer that runs the crane once SYNCs have stopped, up to the
slot of the SYNC that ends it."""

from __future__ import annotations

import math
from dataclasses import dataclass

from hil.drive.phase import Phase

WAITING, RUNNING, OWN_TIMER, ENDED = Phase.WAITING, Phase.RUNNING, Phase.OWN_TIMER, Phase.ENDED


@dataclass
class OwnTimer:
    """The own timer's tick due next (clock time), and the last SYNC taken before it began:
    its slot, counter (None: SYNCs without one) and time."""

    next_tick: float = math.inf
    from_slot: int = 0
    from_counter: int | None = None
    from_wall: float = 0.0

    def begin(self, slot: int, counter: int | None, wall: float, period: float) -> None:
        """From the last SYNC taken (its slot, counter and time): the first tick a period
        after it."""
        self.from_slot, self.from_counter, self.from_wall = slot, counter, wall
        self.next_tick = wall + period


class BetweenFrames:
    """``_timeout``, ``_polls``, ``on_idle``, the own timer's tick of ``DriveNode`` and its
    last ticks at the SYNC that ends it."""

    def _timeout(self, now: float, heartbeat_due: float) -> float:
        """How long to wait for the next frame before there is work without one (or the
        drive polls for the next SYNC: ``_polls``)."""
        if self.phase is OWN_TIMER:
            due = self.own.next_tick
        elif self.phase is RUNNING or self.servo.sm.force_enabled:  # watched: on_idle
            due = self.watchdog.due(self.sync.last_wall)
            if self.phase is RUNNING and (poll := self.sc.drive.sync_poll_s):
                if now < (start := self.sync.next_due() - poll):
                    due = min(due, start)
        else:
            due = now + 0.1
        return max(0.0, min(due, heartbeat_due) - now)

    def _polls(self, now: float) -> bool:
        """Whether the drive polls its bus now instead of sleeping in the receive: in real
        time, from ``drive.sync_poll_s`` before the next SYNC is due to that long after
        (docs/design.md, "Polling for the next frame")."""
        poll = self.sc.drive.sync_poll_s
        if not poll or self.phase is not RUNNING or (due := self.sync.next_due()) == 0.0:
            return False  # (lockstep: no SYNC is due at a time, next_due() is 0.0)
        return due - poll <= now < due + poll

    def on_idle(self, now: float) -> None:
        """No frame came in time: run the own timer, or check the no-SYNC watchdog."""
        if self.phase is OWN_TIMER:
            end = self.sc.end_time_s - 1e-9
            while now >= self.own.next_tick and self.t < end:
                self._own_tick(now)
                self.own.next_tick += self.period
            if self.t >= end:
                self._move(ENDED)  # the own timer reached the scenario's end
            return
        if self.phase not in (RUNNING, WAITING):
            return
        # armed while enabled, in any mode (as a CiA 402 drive's communication watchdog): the
        # master's stop sequence disables the drive first
        if self.servo.sm.force_enabled and self.watchdog.on_idle(now, self.sync.last_wall):
            self._trip()
            if self.phase is WAITING and self.exit_on_disable:  # no run: ends (_finished)
                self.event("timeout", f"enabled outside mode 10 (0x6060 = {self.servo.mode}),"
                                      " no SYNC since: no time zero came, the drive ends")
        if self.phase is WAITING:
            return
        if self.watchdog.tripped or now - self.sync.last_wall >= self.watchdog.sync_timeout_s:
            self._move(OWN_TIMER, "own_timer", "SYNC lost: the drive runs the crane on its "
                                               "own timer")
            self.own.begin(self.seq, self.sync.last_counter, self.sync.last_wall, self.period)
            self.sync.lost()
            self.on_idle(now)

    def _own_tick(self, now: float) -> None:
        """No SYNC any more: the drive steps the crane on its own timer (nominal period)."""
        self.seq += 1
        self._advance(self.period)
        x, phi, x_dot, phi_dot = self.crane.plant.outputs()
        self.crane.put_into_effect(self.servo, self.devices.scaling.force_n_per_permille, x_dot)
        self.crane.take_inputs(self.t)
        self._record(x, phi, x_dot, phi_dot, self.period, False, now)

    def _slot_of(self, counter: int | None, now: float) -> int:
        """The slot of a SYNC taken on the own timer: from its counter and the last SYNC's
        before the own timer began (the representative nearest the own ticks' count, for a
        gap longer than the counter's range), or, without a counter, from its time."""
        own = self.own
        seq0, counter0, wall0 = own.from_slot, own.from_counter, own.from_wall
        if counter is None or counter0 is None:
            return seq0 + round((now - wall0) / self.period)
        wrap = self.servo.value(0x1019) or 256
        half = wrap // 2
        return self.seq + (seq0 + (counter - counter0) % wrap - self.seq + half) % wrap - half

    def _own_ticks_to(self, slot: int, now: float) -> None:
        """The own ticks up to ``slot``, at once. A SYNC that came before its slot's own tick
        took that slot without stepping it: every row of the drive after it was a slot
        behind the master's cycles (a recovered soak: one slot per recovery). An own timer
        that already ran past ``slot`` (a SYNC later than a period) is counted and reported:
        its rows after it are that many slots ahead."""
        end = self.sc.end_time_s - 1e-9
        while self.seq < slot and self.t < end:
            self._own_tick(now)
        if self.seq > slot:
            self.report.slots_off += self.seq - slot
            self.event("own_timer_ahead", f"the own timer had stepped slot {self.seq}, the "
                                          f"SYNC back is slot {slot}: the drive's rows after "
                                          f"it are {self.seq - slot} slot(s) ahead")
        if self.t >= end:
            self._move(ENDED)
