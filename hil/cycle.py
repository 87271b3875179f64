"""The one clock abstraction of the bench: fixed-cycle ticks at t0 + k * period.

Tick k is always computed as ``t0 + k * period`` (never "now + period", which drifts). The
timer sleeps to an absolute deadline and spins the last ``spin_s`` (sleep wake-ups on a
loaded Linux machine are late by tens to hundreds of microseconds; the spin absorbs that).
A tick already further behind than one period is skipped, not burst: the bench then sends
fewer SYNCs, as a late master would, and counts the skip. Tests drive it with ``FakeClock``.
"""

from __future__ import annotations

import gc
import os
import time
from collections.abc import Callable
from contextlib import contextmanager
from dataclasses import dataclass


class MonotonicClock:
    """Wall clock: ``time.monotonic`` (CLOCK_MONOTONIC), sleeping then spinning."""

    def __init__(self, spin_s: float = 200e-6):
        self.spin_s = spin_s

    now = staticmethod(time.monotonic)  # the C function itself: no Python frame per reading

    def sleep_until(self, deadline: float) -> None:
        now = self.now
        remaining = deadline - now() - self.spin_s
        if remaining > 0:
            time.sleep(remaining)
        while now() < deadline:
            pass


class FrameClock(MonotonicClock):
    """The clock of python-can's frame timestamps: ``time.time`` (CLOCK_REALTIME), sleeping
    then spinning. For code that compares receive timestamps with the time now (the wire-timed
    bus): no offset between two clocks to measure, so none to get wrong. A step of the system
    time (``date -s``, an NTP step, not a slew) moves it; runs are seconds to minutes long."""

    now = staticmethod(time.time)


class FakeClock:
    """A clock that only moves when told to (or when slept on)."""

    def __init__(self, t: float = 0.0):
        self.t = t

    def now(self) -> float:
        return self.t

    def sleep_until(self, deadline: float) -> None:
        self.t = max(self.t, deadline)

    def advance(self, dt: float) -> None:
        self.t += dt


@dataclass
class Tick:
    index: int  # k: the tick's number on the grid t0 + k * period
    due: float  # t0 + k * period, clock time
    lateness_s: float  # now - due when the timer returned


class CycleTimer:
    """Waits for successive ticks of the grid t0 + k * period."""

    def __init__(self, period_s: float, clock=None):
        self.period_s = period_s
        self.clock = clock if clock is not None else MonotonicClock()
        self.t0: float | None = None
        self.next_index = 0
        self.skipped = 0

    def start(self, t0: float | None = None) -> None:
        self.t0 = self.clock.now() if t0 is None else t0
        self.next_index = 0
        self.skipped = 0

    def wait(self, then: Callable[[int, float], None] | None = None) -> Tick:
        """Sleeps until the next tick is due and returns it (skipping ticks already missed).
        ``then(index, due)``: called the moment the tick is due, before anything is built
        for it (a node's SYNC: after a sleep, each object made costs microseconds of cold
        cache; docs/benchmarks.md, "When the SYNC leaves")."""
        if self.t0 is None:
            self.start()
        k = self.next_index
        due = self.t0 + k * self.period_s
        now = self.clock.now()
        if now - due > self.period_s:  # more than a whole period behind: skip to the latest
            latest = int((now - self.t0) // self.period_s)
            self.skipped += latest - k
            k = latest
            due = self.t0 + k * self.period_s
        else:
            self.clock.sleep_until(due)
            now = self.clock.now()
        self.next_index = k + 1
        if then is not None:
            then(k, due)
        return Tick(k, due, now - due)


def try_realtime(priority: int = 50, cpu: int | None = None) -> str:
    """Asks for SCHED_FIFO (and a CPU) for this process; returns what it got, in words.

    With ``SCHED_RESET_ON_FORK``: a process or thread this one starts afterwards (the data
    writer, the recorder, canopen's notifier) begins at SCHED_OTHER. Inheriting the loop's
    priority and CPU, each consumer process used to run its start-up (~0.15-0.25 s of Python
    imports) at the loop's priority on the loop's CPU: a SCHED_FIFO task is not preempted
    by one of equal priority, so the loop could not run meanwhile (stalls of 145-250 ms).
    """
    notes = []
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO | os.SCHED_RESET_ON_FORK,
                              os.sched_param(priority))
        notes.append(f"SCHED_FIFO priority {priority} (not inherited)")
    except (PermissionError, OSError, AttributeError) as exc:
        notes.append(f"SCHED_OTHER (SCHED_FIFO refused: {exc.__class__.__name__}: {exc})")
    if cpu is not None and hasattr(os, "sched_setaffinity"):
        try:
            if cpu in os.sched_getaffinity(0):
                os.sched_setaffinity(0, {cpu})
                notes.append(f"pinned to CPU {cpu}")
        except OSError as exc:
            notes.append(f"not pinned ({exc})")
    return ", ".join(notes)


@contextmanager
def no_collection():
    """No garbage collection inside (a loop's run): a full collection in a 1 kHz loop stalls
    it for 30-50 ms. Collects first and freezes what survives, so nothing of the set-up is
    scanned again; collection is back on at the end."""
    gc.collect()
    gc.freeze()
    gc.disable()
    try:
        yield
    finally:
        gc.enable()
        gc.unfreeze()
