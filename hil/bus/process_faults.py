"""Process faults: SIGKILL, or SIGSTOP then SIGCONT, to a node's process at given times.

``ProcessFaults(process, proc, faults, now)`` takes the ``Kill`` and ``Pause`` specs of
``faults`` whose ``process`` is ``process`` (``drive``, ``controller`` or ``logger``) and, in a
thread (``start()``), signals ``proc`` (a ``subprocess.Popen``) when ``now()`` reaches their
``at_s`` (a pause: SIGCONT at ``at_s + duration_s``). ``stop()`` ends the thread and never
leaves the process stopped.

``now`` must keep running while the process is stopped: the run's wall time since its start,
not the paused node's own time (which would stand still, and the SIGCONT never come).
"""

from __future__ import annotations

import signal
import subprocess
import threading
import time
from collections.abc import Callable, Sequence

from hil.config.faults import Kill, Pause

POLL_S = 0.005  # longest sleep between two looks at now()


class ProcessFaults:
    """process: the name in the specs; proc: its Popen; now: the run's time [s]; on_event:
    (wall, t, kind, text) per signal sent. ``sent`` lists (t, signal name) in order."""

    def __init__(self, process: str, proc: subprocess.Popen, faults: Sequence,
                 now: Callable[[], float],
                 on_event: Callable[[float, float, str, str], None] | None = None,
                 wall: Callable[[], float] = time.monotonic):
        self.process = process
        self.proc = proc
        self.now = now
        self.on_event = on_event
        self.wall = wall
        actions = []
        for spec in faults:
            if isinstance(spec, Kill | Pause) and spec.process == process:
                if isinstance(spec, Kill):
                    actions.append((spec.at_s, len(actions), signal.SIGKILL, "kill"))
                else:
                    actions.append((spec.at_s, len(actions), signal.SIGSTOP, "pause"))
                    actions.append((spec.at_s + spec.duration_s, len(actions),
                                    signal.SIGCONT, "pause"))
        self.actions = sorted(actions)
        self.sent: list[tuple[float, str]] = []
        self._stopped = False  # SIGSTOP sent, SIGCONT not yet
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def __bool__(self) -> bool:
        return bool(self.actions)

    def _signal(self, sig: signal.Signals, kind: str) -> None:
        t = self.now()
        if self.proc.poll() is not None:
            text = f"{sig.name} not sent: {self.process} had already exited"
        else:
            self.proc.send_signal(sig)
            self.sent.append((t, sig.name))
            self._stopped = sig == signal.SIGSTOP
            text = f"{sig.name} to {self.process} (pid {self.proc.pid})"
        if self.on_event is not None:
            self.on_event(self.wall(), t, f"fault_{kind}", text)

    def run(self) -> None:
        """Sends each signal when its time comes, until done or ``stop()``."""
        for at, _, sig, kind in self.actions:
            while (t := self.now()) < at:
                if self._stop.wait(min(max(at - t, 0.0), POLL_S)):
                    return
            self._signal(sig, kind)

    def start(self) -> ProcessFaults:
        self._thread = threading.Thread(target=self.run, daemon=True,
                                        name=f"process-faults-{self.process}")
        self._thread.start()
        return self

    def stop(self) -> None:
        """Ends the thread; a process still stopped gets its SIGCONT."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
        if self._stopped:
            self._signal(signal.SIGCONT, "pause")

    def __enter__(self) -> ProcessFaults:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()
