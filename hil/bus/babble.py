"""A babbling node: frames at a fixed ID and rate on a bus handle of its own.

``Babbler(bus, spec, now)`` sends ``spec.dlc`` bytes at ``spec.id`` (a standard ID, or an
extended one; data frames, or remote frames) every ``1 / rate_hz`` s of wall time while
``now()`` is in [``start_s``, ``end_s``); ``start()`` runs it in a thread,
``run(stop)`` in the caller's. ``bus`` is a ``NodeBus`` (``open_bus``; or anything with
``send``) opened where the other nodes' bus is: in the run's namespace or process.

Frame k of the window is due at t_w + k / rate_hz (t_w: when the window opened), never "last
+ period", so the rate does not drift: a babbler that fell behind (a stall of its process)
sends the frames it owes back to back, up to ``CATCH_UP_S`` worth; beyond that it skips to
the present and counts the frames it skipped. On real CAN ID 0x000 wins every
arbitration, so the other nodes wait; the virtual and UDP buses have no arbitration: there
the babble only loads the receivers, which read and skip each frame.
"""

from __future__ import annotations

import random
import threading
import time
from collections.abc import Callable

from hil.config.faults import Babble

# The longest stall made up for by frames sent back to back: the count of frames then
# depends on the scenario only, not on how loaded the machine was.
CATCH_UP_S = 1.0
POLL_S = 0.001  # how often to look at now() before the window opens (a lockstep run's
#   cycle is 0.2-0.3 ms: its window's start is told the babbler on the run's clock, and
#   a 10 ms poll found it 45-50 cycles late)


class Babbler:
    """bus: where to send; spec: the ``Babble`` fault; now: the run's time [s] (default: wall
    time since ``run`` started); on_event: (wall, t, kind, text) at the window's start/end."""

    def __init__(self, bus, spec: Babble, now: Callable[[], float] | None = None,
                 on_event: Callable[[float, float, str, str], None] | None = None,
                 wall: Callable[[], float] = time.monotonic):
        self.bus = bus
        self.spec = spec
        self.now = now
        self.on_event = on_event
        self.wall = wall
        self.sent = 0      # frames sent
        self.skipped = 0   # frames not sent because the babbler fell behind
        self.errors = 0    # sends the bus refused (a full queue)
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def _event(self, t: float, text: str) -> None:
        if self.on_event is not None:
            self.on_event(self.wall(), t, "fault_babble", text)

    def run(self, stop: threading.Event | None = None) -> int:
        """Babbles until the window ends or ``stop`` is set; returns the frames sent."""
        import can

        stop = stop if stop is not None else self._stop
        spec, wall = self.spec, self.wall
        t_start = wall()
        now = self.now if self.now is not None else (lambda: wall() - t_start)
        end = float("inf") if spec.end_s is None else spec.end_s
        while (t := now()) < spec.start_s:
            if stop.wait(min(max(spec.start_s - t, 0.0), POLL_S)):
                return self.sent
        if t >= end:
            return self.sent
        rng = random.Random(f"{spec.seed}:babble")
        fixed = None if spec.data is None else bytes(spec.data)
        period = 1.0 / spec.rate_hz
        kind = (" extended" if spec.extended else "") + (" remote" if spec.remote else "")
        self._event(t, f"babble starts: 0x{spec.id:03x}{kind}, {spec.rate_hz:g} Hz, "
                       f"{spec.dlc} bytes")
        t_window, k = wall(), 0
        while not stop.is_set() and now() < end:
            due = t_window + k * period
            early = due - wall()
            if early > 0:
                if stop.wait(early) or now() >= end:  # (the frame due at end_s is not sent)
                    break
            elif -early > CATCH_UP_S:
                behind = int(-early / period)
                self.skipped += behind
                k += behind
            data = (None if spec.remote else fixed if fixed is not None
                    else rng.randbytes(spec.dlc))
            try:
                self.bus.send(can.Message(arbitration_id=spec.id, data=data, dlc=spec.dlc,
                                          is_extended_id=spec.extended,
                                          is_remote_frame=spec.remote))
                self.sent += 1
            except can.CanError:
                self.errors += 1
            k += 1
        self._event(now(), f"babble ends: {self.sent} frames sent, {self.skipped} skipped, "
                    f"{self.errors} refused")
        return self.sent

    def start(self) -> Babbler:
        """Runs the babbler in a daemon thread (``stop()`` ends it)."""
        self._thread = threading.Thread(target=self.run, daemon=True, name="babbler")
        self._thread.start()
        return self

    def stop(self) -> int:
        """Stops the thread; returns the frames sent."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
        return self.sent
