"""The processes of a run, seen from the orchestrator, and the signals that stop a run.

``Child``: a node process (``python -m hil.cli ...``) whose JSON-line stdout a thread reads
into a queue, whose stderr goes to ``RunDir.stderr``. It runs in a session of its own, so a
Ctrl-C at the terminal reaches only the orchestrator, which stops the run in order (the
controller first: it sends Quick stop); and it knows the orchestrator's pid, so it dies with
it (``processes.die_with_parent``).

``Interrupts``: while a run is on, SIGINT and SIGTERM do not raise in the orchestrator: they
mark the run interrupted and call what was registered (forwarding the stop to the
controller). ``crane-hil run`` enters it before its start-up, which checks it between steps.
"""

from __future__ import annotations

import json
import os
import queue
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path

from hil.errors import RunError, StartInterrupted
from hil.rundir.schema import RunDir
from hil.runs.processes import PARENT_ENV


# The cause is near the top of a failing child's stderr: no more of it is read than this.
STDERR_HEAD_BYTES = 1 << 20
TRACEBACK = "Traceback (most recent call last):"


def first_error(lines: list[str]) -> str:
    """A failing process's cause from its stderr lines: its first ``error: ...`` line (the
    CLI's one line); else the exception of its first traceback; else its first line that is
    not a warning. What comes after the cause (``UdpMulticastBus was not properly shut down``
    from python-can as the process exits, a traceback a stop raised) is not the cause."""
    lines = [ln.rstrip() for ln in lines if ln.strip()]
    for ln in lines:
        if ln.startswith("error: "):
            return ln.removeprefix("error: ")
    if TRACEBACK in lines:
        after = lines[lines.index(TRACEBACK) + 1:]
        exception = next((ln for ln in after if not ln.startswith((" ", "\t"))), None)
        if exception is not None:
            return exception
    return next((ln for ln in lines if not ln.startswith("warning: ")),
                lines[0] if lines else "no message")


def node_command(prefix: list[str], *args: str) -> list[str]:
    return [*prefix, sys.executable, "-m", "hil.cli", *args]


class Child:
    """``stdin``: a pipe to the process (``tell``), else none."""

    def __init__(self, name: str, cmd: list[str], out: Path, stdin: bool = False):
        self.name = name
        self.lines: queue.Queue = queue.Queue()
        self.stderr_path = RunDir(out).stderr(name)
        self._stderr = open(self.stderr_path, "w")
        env = dict(os.environ, **{PARENT_ENV: str(os.getpid())})
        self.proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=self._stderr,
                                     stdin=subprocess.PIPE if stdin else subprocess.DEVNULL,
                                     text=True, bufsize=1, env=env,
                                     start_new_session=True)
        self.done: dict = {}
        self.said_error = ""
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        for line in self.proc.stdout:
            try:
                item = json.loads(line)
            except json.JSONDecodeError:
                item = {"text": line.rstrip()}
            if "done" in item:
                self.done = item
            if "error" in item:  # its error line, also on stdout: its stderr may be on a full disk
                self.said_error = str(item["error"])
            self.lines.put(item)
        self.lines.put(None)

    def wait_for(self, key: str, timeout_s: float,
                 cancel: threading.Event | None = None) -> dict:
        """The first line with ``key``; ``RunError`` if the process ends or says nothing
        in time, ``StartInterrupted`` as soon as ``cancel`` is set."""
        deadline = time.monotonic() + timeout_s
        while (remaining := deadline - time.monotonic()) > 0:
            if cancel is not None and cancel.is_set():
                raise StartInterrupted(f"interrupted while waiting for the {self.name}")
            try:
                item = self.lines.get(timeout=min(remaining, 0.05))
            except queue.Empty:
                continue
            if item is None:  # its output ended: it exits
                try:
                    how = f"(exit code {self.proc.wait(5.0)})"
                except subprocess.TimeoutExpired:
                    how = "(its output ended, the process did not)"
                break
            if key in item:
                return item
        else:
            how = f"in {timeout_s:g} s (still running)"
        raise RunError(f"the {self.name} process did not report {key!r} {how}: "
                       f"{self.first_error()}")

    def tell(self, line: str) -> None:
        """One line to the process's stdin (a process that is gone misses it)."""
        try:
            self.proc.stdin.write(line + "\n")
            self.proc.stdin.flush()
        except (BrokenPipeError, OSError, ValueError):
            pass

    def first_error(self) -> str:
        """The cause of the process's failure, from its stderr file (``first_error``), else
        the error it said on stdout (a full disk took its stderr's lines)."""
        if not self._stderr.closed:
            self._stderr.flush()
        with open(self.stderr_path, "rb") as f:
            head = f.read(STDERR_HEAD_BYTES).decode("utf-8", errors="replace")
        lines = head.splitlines()
        return first_error(lines) if lines or not self.said_error else self.said_error

    def signal(self, signum: int) -> None:
        if self.proc.poll() is None:
            try:
                self.proc.send_signal(signum)
            except ProcessLookupError:
                pass

    def stop(self, timeout_s: float = 5.0) -> int:
        self.signal(signal.SIGTERM)
        try:
            code = self.proc.wait(timeout_s)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            code = self.proc.wait()
        self._reader.join(1.0)
        self._stderr.close()
        return code


def exit_text(code: int) -> str:
    """``exited with 1`` or ``was killed by SIGKILL``."""
    if code < 0:
        try:
            return f"was killed by {signal.Signals(-code).name}"
        except ValueError:
            return f"was killed by signal {-code}"
    return f"exited with {code}"


class Interrupts:
    """``with Interrupts() as interrupts: ...``; ``interrupts.on_stop(callback)``."""

    def __init__(self):
        self.requested = threading.Event()
        self.signal_name = ""
        self._callbacks: list[Callable[[], None]] = []
        self._previous: dict = {}

    def on_stop(self, callback: Callable[[], None]) -> None:
        self._callbacks.append(callback)
        if self.requested.is_set():
            callback()

    def _handler(self, signum, frame) -> None:
        self.signal_name = signal.Signals(signum).name
        self.requested.set()
        for callback in self._callbacks:
            callback()

    def __enter__(self) -> Interrupts:
        if threading.current_thread() is threading.main_thread():
            for signum in (signal.SIGINT, signal.SIGTERM):
                self._previous[signum] = signal.signal(signum, self._handler)
        return self

    def __exit__(self, *exc) -> None:
        for signum, handler in self._previous.items():
            signal.signal(signum, handler)
