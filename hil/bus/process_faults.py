"""Process faults: SIGKILL, or SIGSTOP then SIGCONT, to a node's process at a cycle of the run.

A ``Kill`` or ``Pause`` at ``at_s`` acts at the run's cycle k = ceil(``at_s`` / period_s), the
master's SYNC k since time zero (``hil.bus.run_clock``), in lockstep and real time alike (on
the wall clock since time zero, as before, a lockstep run that is faster than real time ended
before ``kill:process=logger,at_s=1`` fired, and the run said ``completed``).

The source of the run's progress is the controller, because it makes the clock: the master's
bus is a ``CueBus``, which calls ``cue(k)`` just before the SYNC of each cycle k a process
fault is due at goes out (the controller process says ``{"cue": k}`` on stdout and, in
lockstep, waits for the orchestrator's answer on stdin, so the signal lands exactly between
cycle k - 1 and cycle k; in real time it does not wait, and the signal follows within the
pipe's latency). The controller's 250-cycle progress lines are too coarse for it, and the
frame logger sees the SYNCs only once they are out, without holding the run in lockstep (and
``kill:process=logger`` would kill the clock).

``ProcessFaults(procs, faults, period_s, n_cycles)``: the orchestrator's side. ``at_cycle(k)``
sends every signal due by cycle k (a pause's SIGCONT follows ``duration_s`` of wall time
later, from a timer: a stopped process stops the run's clock in lockstep, so the stall is
wall time); ``stop()`` never leaves a process stopped; ``results()`` says for each fault of
the scenario whether and when (cycle, t) it fired, or why not (after the run's end, never
reached, its process already gone).
"""

from __future__ import annotations

import math
import signal
import subprocess
import threading
import time
from collections.abc import Callable, Sequence

from hil.bus.base import WrapperBus
from hil.bus.load import SYNC_ID
from hil.config.faults import PROCESS_FAULTS, Babble, Kill, Pause

EventSink = Callable[[float, float, str, str], None]  # (wall, t, kind, text)


def fault_cycle(spec: Kill | Pause, period_s: float) -> int:
    """The run's cycle a process fault acts at: the first at or after ``at_s``."""
    return run_cycle(spec.at_s, period_s)


def run_cycle(t: float, period_s: float) -> int:
    """The first cycle of the run at or after the run's time ``t`` [s]."""
    return max(0, math.ceil(t / period_s - 1e-9))


def cue_cycles(faults: Sequence, period_s: float, n_cycles: int) -> list[int]:
    """The cycles of the run the orchestrator must be told of: where a process fault is due,
    and where a babble's window opens or closes (a babbling process sees no cycle). Those
    past its last cycle never come: such a fault is not fired, and listed so."""
    edges = [spec.at_s for spec in faults if isinstance(spec, PROCESS_FAULTS)]
    edges += [t for spec in faults if isinstance(spec, Babble)
              for t in (spec.start_s, spec.end_s) if t]  # (0: the babbler's own time zero)
    return sorted({k for t in edges if (k := run_cycle(t, period_s)) < n_cycles})


class CueBus(WrapperBus):
    """The master's bus in a run with process faults: ``cue(k)`` before the SYNC of each cycle
    of ``cycles`` goes out. ``cycle()``: the master's cycle since time zero (None before);
    a real-time master that skipped the cycle cues at the next SYNC it sends, with its k."""

    def __init__(self, bus, cycles: Sequence[int], cycle: Callable[[], int | None],
                 cue: Callable[[int], None]):
        self.inner, self.cycle, self.cue = bus, cycle, cue
        self._due = sorted(cycles)

    def _before_sync(self) -> None:
        k = self.cycle()
        if k is not None and k >= self._due[0]:
            while self._due and self._due[0] <= k:
                self._due.pop(0)
            self.cue(k)

    def recv(self, timeout: float | None = None):
        return self.inner.recv(timeout)

    def send(self, msg, timeout: float | None = None) -> None:
        if self._due and msg.arbitration_id == SYNC_ID:
            self._before_sync()
        self.inner.send(msg, timeout)

    def send_frame(self, cob_id: int, data: bytes, more: bool = False) -> None:
        if self._due and cob_id == SYNC_ID:
            self._before_sync()
        self.inner.send_frame(cob_id, data, more)

    def shutdown(self) -> None:
        self.inner.shutdown()


class ProcessFaults:
    """procs: the run's processes by name (``drive``, ``controller``, ``logger``: their
    ``subprocess.Popen``); faults: the scenario's (its ``Kill`` and ``Pause`` are taken, by
    their place in the list); on_event: (wall, t, kind, text) per signal sent. ``sent``
    lists (process, signal name, cycle, t) in order."""

    def __init__(self, procs: dict[str, subprocess.Popen], faults: Sequence, period_s: float,
                 n_cycles: int, on_event: EventSink | None = None,
                 wall: Callable[[], float] = time.monotonic):
        self.procs, self.period_s, self.n_cycles = procs, period_s, n_cycles
        self.on_event, self.wall = on_event, wall
        self.specs = {i: s for i, s in enumerate(faults) if isinstance(s, PROCESS_FAULTS)}
        self.pending = sorted((fault_cycle(s, period_s), i) for i, s in self.specs.items())
        self.sent: list[tuple[str, str, int, float]] = []
        self._results: dict[int, dict] = {}
        self._stopped: set[str] = set()  # SIGSTOP sent, SIGCONT not yet
        self._timers: list[threading.Timer] = []
        self._lock = threading.Lock()
        self.last_cycle = -1  # the last cycle cued

    def __bool__(self) -> bool:
        return bool(self.specs)

    def _signal(self, process: str, sig: signal.Signals, kind: str, k: int,
                t: float | None = None) -> bool:
        t = k * self.period_s if t is None else t
        proc = self.procs.get(process)
        if proc is None or proc.poll() is not None:
            text, sent = f"{sig.name} not sent: {process} had already exited", False
        else:
            proc.send_signal(sig)
            self.sent.append((process, sig.name, k, t))
            if sig == signal.SIGSTOP:
                self._stopped.add(process)
            elif sig == signal.SIGCONT:
                self._stopped.discard(process)
            text, sent = f"{sig.name} to {process} (pid {proc.pid}) at cycle {k}", True
        if self.on_event is not None:
            self.on_event(self.wall(), t, f"fault_{kind}", text)
        return sent

    def at_cycle(self, k: int) -> None:
        """The run is at cycle ``k`` (the SYNC of k not yet out): every signal due by then."""
        with self._lock:
            self.last_cycle = max(self.last_cycle, k)
            while self.pending and self.pending[0][0] <= k:
                _, index = self.pending.pop(0)
                spec = self.specs[index]
                kind = "kill" if isinstance(spec, Kill) else "pause"
                sig = signal.SIGKILL if kind == "kill" else signal.SIGSTOP
                if not self._signal(spec.process, sig, kind, k):
                    self._results[index] = {"fired": False, "reason": f"no {spec.process} "
                                            f"process running at cycle {k}"}
                    continue
                self._results[index] = {"fired": True, "cycle": k, "t": k * self.period_s}
                if kind == "pause":
                    timer = threading.Timer(spec.duration_s, self._resume,
                                            (spec.process, k, self.wall()))
                    timer.daemon = True
                    self._timers.append(timer)
                    timer.start()

    def _resume(self, process: str, k: int, stopped_wall: float) -> None:
        """The SIGCONT of a pause from cycle ``k``: its time is the SIGSTOP's and the wall time
        since (the run's time in real time; no cue tells the cycle in between)."""
        with self._lock:
            if process in self._stopped:
                t = k * self.period_s + self.wall() - stopped_wall
                self._signal(process, signal.SIGCONT, "pause", round(t / self.period_s), t)

    def stop(self) -> None:
        """Ends the timers; a process still stopped gets its SIGCONT."""
        for timer in self._timers:
            timer.cancel()
        with self._lock:
            for process in sorted(self._stopped):
                self._signal(process, signal.SIGCONT, "pause", self.last_cycle)

    def results(self) -> dict[int, dict]:
        """Per fault (its place in the scenario's list): fired, with its cycle and t [s], or
        not, with the reason."""
        out = dict(self._results)
        for k, index in self.pending:
            if k >= self.n_cycles:
                why = f"after the run's end (cycle {k}; the run has {self.n_cycles})"
            else:
                why = f"the run ended before cycle {k}"
            out[index] = {"fired": False, "reason": why}
        return out
