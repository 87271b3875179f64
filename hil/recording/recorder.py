"""The recorder: a process of its own that turns a node's per-cycle rows into a Rerun file.

Why a process: a writer *thread* shares the node's GIL and, in real-time mode, its
SCHED_FIFO priority and CPU, so each block it sends delays the loop (measured here: the
loop's record call at p99 15-23 us, max 0.5 ms, with a writer thread). With a process the
loop only copies the row into a shared-memory ring (``Recorder.record``, about 1 us) and
the recorder, at normal priority, reads the ring every 20 ms and sends blocks with
``rr.send_columns``. Events (rare) go through a pipe as JSON lines.

If the node dies, even by SIGKILL, the recorder notices (its parent changes), sends what is
in the ring and closes the file properly: the recording holds everything up to the end.

Ring file (in /dev/shm): a header of 8 int64 (0: rows written, 1: closed flag), then
``capacity`` rows of float64.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

from hil.errors import RecordingError

HEADER = 8
POLL_S = 0.02


def _ring(path: Path, capacity: int, ncols: int, mode: str):
    """(mmap, header view, data view) of the ring file; plain ndarray views, because
    np.memmap's subclass costs ~10 us a write."""
    import mmap

    with open(path, "r+b" if mode == "r+" else "rb") as f:
        m = mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_WRITE if mode == "r+" else
                      mmap.ACCESS_READ)
    flat = np.frombuffer(m, dtype=np.float64, count=HEADER + capacity * ncols)
    return m, flat[:HEADER].view(np.int64), flat[HEADER:].reshape(capacity, ncols)


class Recorder:
    """Node side: ``record(row)`` and ``event(...)`` on the loop thread, nothing else."""

    def __init__(self, path: str | Path, recording_id: str, columns: tuple[str, ...],
                 node: str, *, blueprint: bool = False, capacity: int = 16384):
        """``columns``: the node's table columns (``Table.columns``), in row order; ``node``
        names the layout (``layout.LAYOUTS``) and the event log; ``blueprint``: store the
        default blueprint in this file (one file of a run does)."""
        self.columns = columns
        self.capacity = capacity
        shm_dir = "/dev/shm" if os.path.isdir("/dev/shm") else tempfile.gettempdir()
        fd, ring = tempfile.mkstemp(prefix=f"crane-hil-{node}-", suffix=".ring", dir=shm_dir)
        os.close(fd)
        self.ring_path = Path(ring)
        size = (HEADER + capacity * len(columns)) * 8
        with open(self.ring_path, "wb") as f:
            f.truncate(size)
        self._map, self._header, self._data = _ring(self.ring_path, capacity, len(columns), "r+")
        self._data[:] = 0.0  # touch every page now: a first-touch fault costs ~10-20 us
        import struct

        self._pack = struct.Struct(f"<{len(columns)}d").pack_into  # one C call per row
        self._row_bytes = 8 * len(columns)
        config = {"path": str(path), "recording_id": recording_id, "columns": list(columns),
                  "node": node, "blueprint": blueprint,
                  "ring": str(self.ring_path), "capacity": capacity, "parent": os.getpid()}
        self._proc = subprocess.Popen([sys.executable, "-m", "hil.recording.recorder",
                                       json.dumps(config)],
                                      stdin=subprocess.PIPE, stdout=subprocess.DEVNULL,
                                      text=True, start_new_session=True)
        # Not waiting for its "ready": importing Rerun takes ~0.5 s here (15 s in an emulated
        # guest), and the ring holds the rows meanwhile. close() reports a failed start.
        self.node = node
        self._count = 0

    def record(self, row) -> None:
        """Copies one cycle's numbers (in ``columns`` order) into the ring."""
        self._pack(self._map, 8 * HEADER + (self._count % self.capacity) * self._row_bytes, *row)
        self._count += 1
        self._header[0] = self._count

    def event(self, t: float, cycle: int, kind: str, text: str) -> None:
        try:
            self._proc.stdin.write(json.dumps([t, cycle, kind, text]) + "\n")
            self._proc.stdin.flush()
        except (BrokenPipeError, ValueError):
            pass  # the recorder is gone; the node goes on

    def close(self, timeout_s: float = 60.0) -> int:
        """Waits until the recorder has sent everything and closed the file."""
        self._header[1] = 1
        try:
            self._proc.stdin.close()
        except BrokenPipeError:
            pass
        try:
            code = self._proc.wait(timeout_s)
        except subprocess.TimeoutExpired:
            self._proc.kill()
            code = self._proc.wait()
        self.ring_path.unlink(missing_ok=True)
        if code != 0:
            raise RecordingError(f"the {self.node} recorder failed (exit code {code})")
        return code


# -- the recorder process ------------------------------------------------------------------
def _normal_priority() -> None:
    """A child inherits SCHED_FIFO and the CPU pinning of a real-time node: drop both, so the
    recorder only ever runs when the loops leave the CPU to it."""
    try:
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
        os.sched_setaffinity(0, range(os.cpu_count() or 1))
    except (OSError, AttributeError):
        pass


def _serve(cfg: dict) -> None:
    _normal_priority()
    import rerun as rr

    from hil.recording.layout import (APP_ID, LATENESS_COLUMN, LAYOUTS, default_blueprint,
                                      log_lateness_histogram, resolve)
    from hil.recording.rrd import send_block, warm_up

    warm_up()
    columns = tuple(cfg["columns"])
    rec = rr.RecordingStream(APP_ID, recording_id=cfg["recording_id"])
    rec.save(cfg["path"], default_blueprint=default_blueprint() if cfg["blueprint"] else None)
    resolved = resolve(LAYOUTS[cfg["node"]], columns)
    t_col, seq_col = columns.index("t"), columns.index("seq")
    wall_col = columns.index("wall") if "wall" in columns else None
    hist_col = columns.index(LATENESS_COLUMN) if LATENESS_COLUMN in columns else None
    capacity = cfg["capacity"]
    _, header, data = _ring(Path(cfg["ring"]), capacity, len(columns), "r")
    events: list = []
    lock = threading.Lock()

    def read_events():
        for line in sys.stdin:
            with lock:
                events.append(json.loads(line))

    reader = threading.Thread(target=read_events, daemon=True)
    reader.start()
    done, lost, wall0, hist = 0, 0, None, []
    while True:
        closed = bool(header[1]) or os.getppid() != cfg["parent"]
        count = int(header[0])
        if count - done > capacity:  # the loop lapped us: those rows are gone
            lost += count - done - capacity
            done = count - capacity
        while done < count:
            start, stop = done % capacity, min(capacity, done % capacity + (count - done))
            block = np.array(data[start:stop])
            if wall0 is None and wall_col is not None:
                wall0 = block[0, wall_col]
            send_block(rec, resolved, block, t_col, seq_col, wall_col, wall0 or 0.0)
            if hist_col is not None:
                hist.append(block[:, hist_col])
            done += stop - start
        with lock:
            pending, events[:] = list(events), []
        for t, cycle, kind, text in pending:
            rec.set_time("sim_time", duration=t)
            rec.set_time("cycle", sequence=int(cycle))
            level = ("WARN" if kind in ("deadline_miss", "stale", "missing") else
                     "ERROR" if kind in ("watchdog", "emcy", "own_timer") else "INFO")
            rec.log(f"events/{cfg['node']}", rr.TextLog(f"[{kind}] {text}", level=level))
        if closed and done >= int(header[0]) and not reader.is_alive() and not events:
            break  # the node closed (or died: its end of the pipe closed too), all sent
        time.sleep(POLL_S)
    if hist:
        log_lateness_histogram(rec, np.concatenate(hist))
    if lost:
        rec.log(f"events/{cfg['node']}", rr.TextLog(f"[recorder] {lost} rows lost (ring "
                                                    "overrun)", level="ERROR"))
    rec.flush()
    rec.disconnect()
    if os.getppid() != cfg["parent"]:
        Path(cfg["ring"]).unlink(missing_ok=True)  # the node died: nobody else will


if __name__ == "__main__":
    _serve(json.loads(sys.argv[1]))
