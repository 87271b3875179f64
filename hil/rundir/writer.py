"""The data writer: a process of its own per node that streams the node's ring into
``NODE.arrow`` (``stream.py``) and keeps ``NODE.json`` current.

It is always started (with or without a Rerun recording), by the node side
(``DataWriter``), which first reserves the disk space the node's rows will need
(``posix_fallocate``) and fails with ``DiskSpaceError`` before anything runs if it cannot.
The process drops the real-time priority and CPU pinning it inherits, reads the ring every
``POLL_S``, writes a block every ``BLOCK_ROWS`` rows or ``BLOCK_S`` seconds, whichever comes
first, and writes the counters the node copies into the ring's header to ``NODE.json`` every
``COUNTERS_S`` (``"final": false``; the node side writes the final file at its end).
Between two reads of the ring it waits on the node's event pipe (``sink.EventChannel``) and
appends what comes to ``NODE_events.jsonl`` at once.

It runs in a session of its own (Ctrl-C in a terminal does not reach it) and notices when
its node is gone (its parent changes, e.g. after a SIGKILL): it then writes what is still in
the ring, closes the file properly and exits. At the end it releases the reserved space it
did not use (``ftruncate``) and prints one JSON line: the rows written and lost. The event
pipe it reads to its end first (the node closed it, or died).
"""

from __future__ import annotations

import json
import os
import select
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from hil.errors import DiskSpaceError, RunDirError
from hil.rundir.ring import Ring, RingReader, consumer_priority
from hil.rundir.space import Reservation, hold_appends, is_full, reserve, write_atomic
from hil.rundir.stream import StreamFile, reserve_bytes

POLL_S = 0.05
BLOCK_ROWS = 1000
BLOCK_S = 0.5
COUNTERS_S = 2.0
READY_WAIT_S = 30.0  # how long lockstep waits for its writer's start (an emulated guest: s)
COUNTERS_BYTES = 1 << 16  # the room held for the final NODE.json (about 2 kB today)
EVENTS_BYTES = 1 << 18    # held past the events file's end: 2,500 events (a run: about 50)


class DataWriter:
    """The node side of the data writer: reserves the space, starts the process."""

    def __init__(self, ring: Ring, table_path: Path, counters_path: Path, node: str,
                 expected_rows: int, *, realtime: str = "",
                 events: tuple[int, int] | None = None):
        """``expected_rows``: the rows the run will have (the reservation); ``realtime``:
        what scheduling the node got, for ``NODE.json``; ``events``: the read end of the
        node's event pipe and the events file, both open (``sink.EventChannel``)."""
        self.node = node
        self.table_path = Path(table_path)
        self.reserved = reserve_bytes(len(ring.columns), expected_rows)
        fd = os.open(self.table_path, os.O_RDWR | os.O_CREAT | os.O_TRUNC, 0o644)
        self.counters_room = Reservation(Path(counters_path).parent, Path(counters_path).name,
                                         COUNTERS_BYTES, f"{node}'s counters", held=False)
        try:
            reserve(fd, self.reserved, f"{node}'s data", self.table_path)
            self.counters_room.hold()  # the final counters find room on a disk the run filled
            if events:  # so do the events, up to EVENTS_BYTES
                hold_appends(events[1], EVENTS_BYTES)
            config = {"node": node, "columns": list(ring.columns), "ring_fd": ring.fd,
                      "table_fd": fd, "counters": str(counters_path), "realtime": realtime,
                      "parent": os.getpid(), "events": events}
            self._proc = subprocess.Popen(
                [sys.executable, "-m", "hil.rundir.writer", json.dumps(config)],
                pass_fds=(ring.fd, fd, *(events or ())), stdin=subprocess.DEVNULL,
                stdout=subprocess.PIPE, text=True, start_new_session=True)
        except BaseException:
            os.close(fd)
            self.table_path.unlink(missing_ok=True)
            self.counters_room.release()
            raise
        os.close(fd)
        self.result: dict = {}

    @property
    def pid(self) -> int:
        return self._proc.pid

    def wait_ready(self, timeout_s: float = READY_WAIT_S) -> bool:
        """Waits until the writer process has started (its imports done, the ring mapped),
        at most ``timeout_s``; False if it did not say so by then, or ended (``close``
        reports why). Lockstep waits for it (``hil.runs.assembly``): a writer that starts
        while the loop runs takes the CPU from the nodes for its first half second."""
        out = self._proc.stdout
        if out is None or not select.select([out], [], [], timeout_s)[0]:
            return False
        return out.readline().strip() == "ready"

    def close(self, timeout_s: float = 60.0) -> dict:
        """Waits until the writer has written everything (the ring must be closed), then
        frees the room held for the final counters; returns ``{"rows": written, "lost":
        overwritten before written, "unwritten_rows", "disk_full"}``."""
        try:
            out, _ = self._proc.communicate(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            self._proc.kill()
            out, _ = self._proc.communicate()
        finally:
            self.counters_room.release()
        lines = [ln for ln in out.splitlines() if ln.startswith("{")]
        self.result = json.loads(lines[-1]) if lines else {}
        code = self._proc.returncode
        if code != 0:
            raise RunDirError(f"the {self.node} data writer failed (exit code {code}): "
                              f"{self.table_path.name} ends at its last complete block")
        if self.result.get("lost"):
            raise RunDirError(f"the {self.node} data writer lost {self.result['lost']} rows "
                              "(ring overrun)")
        if self.result.get("disk_full"):
            raise DiskSpaceError(f"the disk filled during the run: {self.result['disk_full']}")
        return self.result


# -- the writer process --------------------------------------------------------------------
class _EventDrain:
    """The writer's end of a node's event pipe: complete lines go into the events file."""

    def __init__(self, pipe_fd: int | None, file_fd: int | None):
        self.pipe, self.file = pipe_fd, file_fd
        self.ended = pipe_fd is None
        self._partial = b""
        self.unwritten = 0  # event lines the full disk did not take

    def wait(self, timeout_s: float) -> None:
        """Until an event comes, at most ``timeout_s``."""
        if self.ended:
            time.sleep(timeout_s)
        else:
            select.select([self.pipe], [], [], timeout_s)

    def drain(self) -> None:
        while not self.ended:
            try:
                data = os.read(self.pipe, 1 << 16)
            except BlockingIOError:
                return
            if not data:  # every write end is closed
                self.ended = True
                break
            data = self._partial + data
            cut = data.rfind(b"\n") + 1
            self._write(data[:cut])
            self._partial = data[cut:]

    def finish(self, timeout_s: float = 10.0) -> None:
        """Reads the pipe to its end, then closes both files."""
        deadline = time.monotonic() + timeout_s
        self.drain()
        while not self.ended and (remaining := deadline - time.monotonic()) > 0:
            self.wait(remaining)
            self.drain()
        self._write(self._partial)
        if self.file is not None:  # the room held past its end goes back
            os.ftruncate(self.file, os.fstat(self.file).st_size)
        for fd in (self.pipe, self.file):
            if fd is not None:
                os.close(fd)

    def _write(self, data: bytes) -> None:
        """Appends ``data``; on a full disk the lines it could not take are counted (the pipe
        is still drained: the node never waits)."""
        view = memoryview(data)
        try:
            while view and not self.unwritten:
                view = view[os.write(self.file, view):]
        except OSError as exc:
            if not is_full(exc):
                raise
        self.unwritten += bytes(view).count(b"\n")


class _TableOut:
    """``NODE.arrow`` as the writer writes it: within its reservation, so a full disk only
    stops it when the run outgrew that (then later rows are counted, not written: the file
    ends at its last complete block) or when the counters file found no room."""

    def __init__(self, fd: int, node: str, columns: tuple[str, ...]):
        self.fd = fd
        self.out = StreamFile(fd, node, columns)
        self.unwritten = 0
        self.full = ""  # the first write the full disk refused, one line

    def write(self, rows: np.ndarray) -> None:
        for i in range(0, len(rows), BLOCK_ROWS):
            block = rows[i:i + BLOCK_ROWS]
            if self.unwritten:
                self.unwritten += len(block)
                continue
            try:
                self.out.write(block)
            except OSError as exc:
                if not is_full(exc):
                    raise
                self.note(f"{len(block)} rows and the rest not written to the table "
                          f"({exc.strerror})")
                self.unwritten += len(block)

    def counters(self, path: Path, value: dict) -> None:
        try:
            write_atomic(path, value)
        except DiskSpaceError as exc:
            self.note(str(exc))

    def note(self, text: str) -> None:
        self.full = self.full or text

    def close(self) -> None:
        """The end-of-stream marker (or, on a full disk, the end at the last complete
        block); the unused rest of the reservation goes back."""
        try:
            end = self.out.close()
        except OSError as exc:
            if not is_full(exc):
                raise
            self.note(f"the table's end marker not written ({exc.strerror})")
            end = self.out.offset
        os.ftruncate(self.fd, end)
        os.fsync(self.fd)
        os.close(self.fd)


def _serve(cfg: dict) -> None:
    consumer_priority()
    ring = RingReader(cfg["ring_fd"])
    counters_path = Path(cfg["counters"])
    parent = cfg["parent"]
    out = _TableOut(cfg["table_fd"], cfg["node"], tuple(cfg["columns"]))
    events = _EventDrain(*(cfg.get("events") or (None, None)))
    pending: list = []
    n_pending = 0
    last_block, last_counters = time.monotonic(), -COUNTERS_S
    counters: dict = {}
    try:
        print("ready", flush=True)  # (DataWriter.wait_ready; close() reads the "{" line)
    except OSError:  # the node is gone already: the loop below sees it
        pass
    while True:
        closed = ring.closed or os.getppid() != parent  # before reading: nothing is missed
        events.drain()
        block = ring.read()
        if len(block):
            pending.append(block)
            n_pending += len(block)
        now = time.monotonic()
        due = closed or now - last_block >= BLOCK_S
        if n_pending >= BLOCK_ROWS or (n_pending and due):
            rows = np.concatenate(pending)
            n = len(rows) if due else len(rows) - len(rows) % BLOCK_ROWS  # whole blocks
            out.write(rows[:n])
            pending, n_pending, last_block = [rows[n:]], len(rows) - n, now
        if closed or now - last_counters >= COUNTERS_S:
            last_counters = now
            current = ring.counters()
            if current and current != counters:
                counters = current
                out.counters(counters_path, (json.dumps(
                    {**current, "realtime": cfg["realtime"], "final": False}, indent=2)
                    + "\n").encode())
        if closed:
            break
        events.wait(POLL_S)
    events.finish()
    out.close()
    if events.unwritten:
        out.note(f"{events.unwritten} events not written to the events file")
    result = {"rows": out.out.rows, "lost": ring.lost, "unwritten_rows": out.unwritten,
              "disk_full": out.full}
    try:
        print(json.dumps(result), flush=True)
    except OSError:  # the node is gone, and its end of the pipe with it
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())


if __name__ == "__main__":
    _serve(json.loads(sys.argv[1]))
