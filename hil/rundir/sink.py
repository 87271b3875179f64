"""What a node records into: its rows into the ring, its events into ``NODE_events.jsonl``.

``NodeSink`` is the ``recorder`` a node gets (``record(row)``, ``event(t, cycle, kind,
text)``). It owns the ring and the data writer, which is always there; other consumers of
the ring (the Rerun recorder) are attached to it and closed with it. No consumer can slow
the loop down or lose the node's data for another: the loop only writes shared memory and,
for each event, one non-blocking ``write`` into a pipe (``EventChannel``), which the data
writer drains into the events file. A ``write`` to a file can block: an append to ext4 waits
for the journal or for dirty-page throttling, measured here at up to 10.7 ms under another
process's ``fsync``s or ``dd``, and three periods without SYNC trip the drive's watchdog.
An event is in the kernel as soon as the call returns: a node killed afterwards loses none
(its writer drains the pipe before it exits).
"""

from __future__ import annotations

import collections
import fcntl
import json
import os
import select
import time
from pathlib import Path

from hil.errors import CraneHilError
from hil.rundir.ring import DEFAULT_CAPACITY, Ring
from hil.rundir.schema import RunDir
from hil.rundir.writer import DataWriter


def event_line(t: float, cycle: int, kind: str, text: str) -> bytes:
    """One line of ``NODE_events.jsonl`` (wall, t, cycle, kind, text), at most ``PIPE_BUF``
    bytes (a longer text is cut): one pipe write of it is atomic."""
    wall = time.monotonic()
    while True:
        line = (json.dumps({"wall": wall, "t": t, "cycle": cycle, "kind": kind, "text": text})
                + "\n").encode()
        if len(line) <= select.PIPE_BUF:
            return line
        text = text[:len(text) - (len(line) - select.PIPE_BUF) - 3] + "..."


class EventLog:
    """``NODE_events.jsonl``: one JSON object per event (wall, t, cycle, kind, text), each
    written with one unbuffered append as it happens, which may block on the disk: for the
    processes that may wait (the data writer, the recorder), never for a node's loop.
    Readers may tail the file."""

    def __init__(self, path: Path, *, truncate: bool = True):
        """``truncate``: start a new file (the node); False: append to it (another writer
        of the same run, such as the recorder saying it stopped)."""
        self.path = Path(path)
        flags = os.O_WRONLY | os.O_CREAT | os.O_APPEND | (os.O_TRUNC if truncate else 0)
        self._fd = os.open(self.path, flags, 0o644)

    def append(self, t: float, cycle: int, kind: str, text: str) -> None:
        os.write(self._fd, event_line(t, cycle, kind, text))

    def close(self) -> None:
        if self._fd >= 0:
            os.close(self._fd)
            self._fd = -1


class EventChannel:
    """A node's events on their way to ``NODE_events.jsonl``, without waiting for the disk.

    The file is created (emptied) now, so readers may open it at once. Each event is one
    non-blocking write of its line into a pipe (``PIPE_BYTES``) whose read end the data
    writer gets (``pipe_fd``, ``file_fd``; ``started()`` once it has them) and drains into
    the file. Should the pipe be full (the writer stopped, or slow), lines wait here, up to
    ``MAX_PENDING`` (then they are counted in ``dropped``), and go on with the next event or
    at ``close``; should the writer be gone (a broken pipe), they go into the file directly.
    The data writer holds room past the file's end (``writer.EVENTS_BYTES``) until it
    finishes, so that a disk the run fills loses no event up to then.
    """

    PIPE_BYTES = 1 << 20   # about 10,000 events
    MAX_PENDING = 100_000

    def __init__(self, path: Path):
        self.path = Path(path)
        self.file_fd = os.open(self.path, os.O_WRONLY | os.O_CREAT | os.O_APPEND | os.O_TRUNC
                               | os.O_CLOEXEC, 0o644)
        self.pipe_fd, self._pipe = os.pipe2(os.O_CLOEXEC | os.O_NONBLOCK)
        try:
            fcntl.fcntl(self._pipe, fcntl.F_SETPIPE_SZ, self.PIPE_BYTES)
        except OSError:  # above /proc/sys/fs/pipe-max-size: the default 64 KiB
            pass
        self._pending: collections.deque[bytes] = collections.deque()
        self._direct = False  # the writer is gone: lines go into the file
        self._last = (0.0, 0)
        self.dropped = 0

    def started(self) -> None:
        """The data writer holds the read end now: ours goes, so that a writer that dies
        breaks the pipe (rather than filling it)."""
        if self.pipe_fd >= 0:
            os.close(self.pipe_fd)
            self.pipe_fd = -1

    def append(self, t: float, cycle: int, kind: str, text: str) -> None:
        line = event_line(t, cycle, kind, text)
        self._last = (t, cycle)
        if self._pending and not self._flush():
            if len(self._pending) < self.MAX_PENDING:
                self._pending.append(line)
            else:
                self.dropped += 1
        elif not self._put(line):
            self._pending.append(line)

    def _put(self, line: bytes) -> bool:
        """One line into the pipe (or the file, the writer gone); False when the pipe is full."""
        if not self._direct:
            try:
                os.write(self._pipe, line)  # all or nothing: at most PIPE_BUF bytes
                return True
            except BlockingIOError:
                return False
            except BrokenPipeError:
                self._direct = True
        os.write(self.file_fd, line)
        return True

    def _flush(self) -> bool:
        """The waiting lines, oldest first, while the pipe takes them; True when none waits."""
        while self._pending:
            if not self._put(self._pending[0]):
                return False
            self._pending.popleft()
        return True

    def close(self, timeout_s: float = 60.0) -> None:
        """The waiting lines go, waiting for the writer now (the loop is over) up to
        ``timeout_s``, after which they go into the file; then the pipe closes and the
        writer reads it to its end."""
        if self._pipe < 0:
            return
        if self.dropped:
            self._pending.append(event_line(*self._last, "events_dropped",
                                            f"{self.dropped} events were not written: the "
                                            f"data writer was {self.MAX_PENDING} behind"))
        deadline = time.monotonic() + timeout_s
        while not self._flush():
            remaining = deadline - time.monotonic()
            if remaining <= 0 or not select.select([], [self._pipe], [], remaining)[1]:
                self._direct = True  # the writer is stuck: its lines go into the file
        self.started()
        for fd in (self._pipe, self.file_fd):
            os.close(fd)
        self._pipe = self.file_fd = -1


class NodeSink:
    """A node's rows and events, streamed to its run directory while it runs."""

    def __init__(self, out: str | Path, node: str, columns: tuple[str, ...],
                 expected_rows: int, *, realtime: str = "", capacity: int = DEFAULT_CAPACITY):
        """``columns``: the node's table columns in row order; ``expected_rows``: the rows
        of the run (the disk reservation); ``realtime``: the scheduling the node got."""
        rd = RunDir(out)
        rd.path.mkdir(parents=True, exist_ok=True)
        self.node = node
        self.columns = tuple(columns)
        self.ring = Ring(self.columns, capacity, name=node)
        self.events = EventChannel(rd.node_events(node))
        try:
            self.writer = DataWriter(self.ring, rd.node_table(node), rd.node_counters(node),
                                     node, expected_rows, realtime=realtime,
                                     events=(self.events.pipe_fd, self.events.file_fd))
        except BaseException:
            self.events.close()
            self.events.path.unlink(missing_ok=True)  # nothing ran: nothing left behind
            self.ring.release()
            raise
        self.events.started()
        self.consumers: list = [self.writer]
        self.record = self.ring.record  # the loop calls the ring's method itself
        self._closed = False

    def attach(self, consumer) -> None:
        """Another reader of the ring, closed with the sink (``consumer.close(timeout_s)``)."""
        self.consumers.append(consumer)

    def watch(self, report: object, names: tuple[str, ...]) -> None:
        """The data writer keeps ``NODE.json`` current with these integer fields of
        ``report`` (copied into the ring's header now and then, not every row)."""
        self.ring.watch(report, names)

    def event(self, t: float, cycle: int, kind: str, text: str) -> None:
        self.events.append(t, cycle, kind, text)
        self.ring.snapshot()

    def __enter__(self) -> NodeSink:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self, timeout_s: float = 60.0) -> dict:
        """Closes the ring and waits for every consumer to finish; raises the first failure
        (the data writer's before the recorder's) once all are closed. The room the data
        writer held for the final counters is free then: the caller writes them next.
        Returns the data writer's ``{"rows", "lost", ...}``."""
        if self._closed:
            return self.writer.result
        self._closed = True
        self.events.close()  # before the ring: the writer drains the pipe, then finishes
        self.ring.close()
        failures: list[CraneHilError] = []
        for consumer in self.consumers:
            try:
                consumer.close(timeout_s)
            except CraneHilError as exc:
                failures.append(exc)
        self.ring.release()
        if len(failures) == 1:
            raise failures[0]
        if failures:
            raise failures[0].__class__("; ".join(str(f) for f in failures))
        return self.writer.result
