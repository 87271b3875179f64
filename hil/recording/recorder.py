"""The recorder: a process of its own that turns a node's ring into a Rerun file.

Why a process: a writer *thread* shares the node's GIL and, in real-time mode, its
SCHED_FIFO priority and CPU, so each block it sends delays the loop (measured here: the
loop's record call at p99 15-23 us, max 0.5 ms, with a writer thread). With a process the
loop only copies the row into the shared-memory ring (``hil.rundir.ring``), and the recorder,
at normal priority, reads the ring every 20 ms with its own read position and sends the rows
with ``rr.send_columns`` in blocks of up to ``SEND_ROWS`` rows or ``SEND_S``. It is one more
reader of the ring, next to the data writer that streams the node's table to disk
(``hil.rundir.writer``): the recording is optional, and neither depends on the other. Events
it reads from ``NODE_events.jsonl``, which the node
appends to as they happen.

If the node dies, even by SIGKILL, the recorder notices (its parent changes), sends what is
in the ring and closes the file properly: the recording holds everything up to the end.

Node data goes first: every ``DISK_CHECK_S`` from the first rows on (a recorder up before the
loop has nothing to keep yet) the recorder checks the free space where it writes, and when it
falls below ``DISK_RESERVE_BYTES``, it stops recording: an event in the
recording and in ``NODE_events.jsonl`` (kind ``recording_stopped``), a line on stderr, the
file closed. (The nodes' files are not merged after the run, so no room is kept for a copy.)
"""

from __future__ import annotations

import json
import math
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from hil.errors import RecordingError
from hil.rundir.ring import Ring, RingReader, consumer_priority
from hil.rundir.sink import EventLog

POLL_S = 0.02
# Rows go to Rerun in blocks of SEND_ROWS or every SEND_S, whichever comes first: each
# send_columns is one chunk (of the node's one entity; with an entity per signal it was one
# per entity), and a file sink keeps an index entry per chunk until the end, about 0.8 kB
# each: in a 10-minute soak at 1 kHz, blocks of 1000 rows grew the controller's recorder
# (then 21 entities) by 21.7 MB (of 20 rows, by ~240 MB). A recorder killed
# with its node still sends what the ring holds; one killed alone loses its last block.
SEND_ROWS = 5000
SEND_S = 5.0
DISK_CHECK_S = 1.0
DISK_RESERVE_BYTES = 256 * 2**20
LOST_ROWS = 3  # the exit code of a recorder that lost rows (a ring overrun)


class Recorder:
    """The node side: starts the recorder process on ``ring``; ``close`` waits for it."""

    def __init__(self, ring: Ring, path: str | Path, recording_id: str, node: str,
                 events: str | Path, *, blueprint: bool = False,
                 disk_reserve_bytes: int = DISK_RESERVE_BYTES,
                 labels: dict[str, str] | None = None):
        """``node`` names the layout (``layout.LAYOUTS``); ``events``: the node's
        ``NODE_events.jsonl``; ``blueprint``: store the default blueprint in this file (one
        file of a run does); ``disk_reserve_bytes``: the free space recording never takes;
        ``labels``: signal -> the name its series shows (a plant FMU's own variable names
        beside the bench's roles)."""
        self.node = node
        config = {"path": str(path), "recording_id": recording_id,
                  "columns": list(ring.columns), "node": node, "blueprint": blueprint,
                  "ring_fd": ring.fd, "events": str(events), "parent": os.getpid(),
                  "disk_reserve_bytes": disk_reserve_bytes, "labels": labels or {}}
        self._proc = subprocess.Popen([sys.executable, "-m", "hil.recording.recorder",
                                       json.dumps(config)], pass_fds=(ring.fd,),
                                      stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                                      start_new_session=True)
        # Not waiting for its "ready": importing Rerun takes ~0.5 s here (15 s in an emulated
        # guest), and the ring holds the rows meanwhile. close() reports a failed start.

    @property
    def pid(self) -> int:
        return self._proc.pid

    def close(self, timeout_s: float = 60.0) -> None:
        """Waits until the recorder has sent everything and closed the file (the ring must
        be closed first)."""
        try:
            code = self._proc.wait(timeout_s)
        except subprocess.TimeoutExpired:
            self._proc.kill()
            code = self._proc.wait()
        if code == LOST_ROWS:
            raise RecordingError(f"the {self.node} recorder lost rows the node overwrote before "
                                 f"it read them (ring overrun): its recording lacks them (the "
                                 f"count: {self.node}_events.jsonl, recording_lost)")
        if code != 0:
            raise RecordingError(f"the {self.node} recorder failed (exit code {code})")


# -- the recorder process ------------------------------------------------------------------
class _EventTail:
    """The events the node appended to its events file since the last call."""

    def __init__(self, path: Path):
        self._file = open(path, "rb")  # noqa: SIM115 - open for the process's lifetime
        self._partial = b""

    def read(self) -> list[dict]:
        data = self._partial + self._file.read()
        *lines, self._partial = data.split(b"\n")
        return [json.loads(line) for line in lines if line.strip()]


def _low_disk(cfg: dict) -> str | None:
    """Why recording must stop now, or None."""
    try:
        free = shutil.disk_usage(Path(cfg["path"]).parent).free
    except OSError:
        return None
    if free >= cfg["disk_reserve_bytes"]:
        return None
    return (f"recording stopped: {free / 1e6:.0f} MB free on the disk, below the reserve of "
            f"{cfg['disk_reserve_bytes'] / 1e6:.0f} MB (the node's data goes on)")


class _Blocks:
    """The rows read from the ring and not yet sent; they go to Rerun as one block of up to
    ``SEND_ROWS`` rows, or after ``SEND_S``. Also keeps the SYNC lateness column for the
    histogram at the end, and the time and cycle of the last row."""

    def __init__(self, rec, series, columns: tuple[str, ...]):
        from hil.recording.layout import LATENESS_COLUMN

        self.rec, self.series = rec, series
        self.t_col, self.seq_col = columns.index("t"), columns.index("seq")
        self.wall_col = columns.index("wall") if "wall" in columns else None
        self.hist_col = columns.index(LATENESS_COLUMN) if LATENESS_COLUMN in columns else None
        self.wall0 = None
        self.hist: list[np.ndarray] = []
        self.last = (0.0, 0)
        self.pending: list[np.ndarray] = []
        self.pending_rows = 0
        self.next_send = time.monotonic() + SEND_S

    def add(self, block: np.ndarray) -> None:
        self.pending.append(block)
        self.pending_rows += len(block)
        if self.hist_col is not None:
            self.hist.append(block[:, self.hist_col].astype(np.float32))
        self.last = (float(block[-1, self.t_col]), int(block[-1, self.seq_col]))

    def send_due(self, now: float, closed: bool) -> None:
        """Sends the pending rows if a block is full, its time has come, or the ring closed."""
        if self.pending and (self.pending_rows >= SEND_ROWS or now >= self.next_send or closed):
            self._send()
            self.next_send = now + SEND_S

    def _send(self) -> None:
        from hil.recording.rrd import send_block

        block = np.concatenate(self.pending)
        if self.wall0 is None and self.wall_col is not None:
            self.wall0 = block[0, self.wall_col]
        send_block(self.rec, self.series, block, self.t_col, self.seq_col, self.wall_col,
                   self.wall0 or 0.0)
        self.pending, self.pending_rows = [], 0


def _event_level(kind: str) -> str:
    return ("WARN" if kind in ("deadline_miss", "stale", "missing") else
            "ERROR" if kind in ("watchdog", "emcy", "own_timer") else "INFO")


def _follow(cfg: dict, ring: RingReader, events: _EventTail, rec, blocks: _Blocks) -> str | None:
    """Reads the ring and the events every ``POLL_S`` until the ring is closed or the node is
    gone (everything read then is sent), or the disk runs low: returns why it stopped then."""
    import rerun as rr

    node = cfg["node"]
    next_disk_check = math.inf  # from the first rows on: a recorder up before the loop (a
    while True:                 # lockstep node waits for its writer) has nothing to keep yet
        closed = ring.closed or os.getppid() != cfg["parent"]  # before reading: none missed
        block = ring.read()
        if len(block):
            blocks.add(block)
            next_disk_check = min(next_disk_check, time.monotonic())
        blocks.send_due(time.monotonic(), closed)
        for e in events.read():
            rec.set_time("sim_time", duration=e["t"])
            rec.set_time("cycle", sequence=int(e["cycle"]))
            rec.log(f"events/{node}", rr.TextLog(f"[{e['kind']}] {e['text']}",
                                                 level=_event_level(e["kind"])))
        if time.monotonic() >= next_disk_check:
            next_disk_check += DISK_CHECK_S
            if stopped := _low_disk(cfg):
                # the rows read so far were measured, and the reserve is room for them: up
                # to a block's worth (SEND_ROWS, SEND_S), all of them on a disk low from the start
                blocks.send_due(time.monotonic(), closed=True)
                return stopped
        if closed:
            return None
        time.sleep(POLL_S)


def _log_stopped(cfg: dict, rec, last: tuple[float, int], why: str) -> None:
    """Recording stopped for want of disk: said on stderr, in the recording at the last row,
    and in the node's events (``recording_stopped``)."""
    import rerun as rr

    node = cfg["node"]
    print(f"crane-hil recorder ({node}): {why}", file=sys.stderr, flush=True)
    rec.set_time("sim_time", duration=last[0])
    rec.set_time("cycle", sequence=last[1])
    rec.log(f"events/{node}", rr.TextLog(f"[recorder] {why}", level="ERROR"))
    log = EventLog(Path(cfg["events"]), truncate=False)
    log.append(last[0], last[1], "recording_stopped", why)
    log.close()


def _finish(cfg: dict, rec, last: tuple[float, int]) -> None:
    """Flushes and closes the file. A disk that refused Rerun's file writer (it filled faster
    than the checks of the reserve saw, all at once) ends the recording where the writes
    stopped: said as a stop for want of disk, not a failure (the recording gives way)."""
    try:
        rec.flush()
        rec.disconnect()
    except RuntimeError as exc:  # ("File-writer thread shut down prematurely")
        free = _low_disk(cfg)
        if free is None:
            raise
        why = f"{free}: the file ends at what was written before ({exc})"
        print(f"crane-hil recorder ({cfg['node']}): {why}", file=sys.stderr, flush=True)
        log = EventLog(Path(cfg["events"]), truncate=False)
        log.append(last[0], last[1], "recording_stopped", why)
        log.close()


def _serve(cfg: dict) -> None:
    consumer_priority()
    ring = RingReader(cfg["ring_fd"])
    events = _EventTail(Path(cfg["events"]))
    import rerun as rr

    from hil.recording.layout import (APP_ID, blueprint_series, default_blueprint,
                                      log_lateness_histogram, node_series)
    from hil.recording.rrd import log_series, warm_up

    warm_up()
    columns = tuple(cfg["columns"])
    node = cfg["node"]
    rec = rr.RecordingStream(APP_ID, recording_id=cfg["recording_id"])
    blueprint = default_blueprint(blueprint_series(node, columns)) if cfg["blueprint"] else None
    rec.save(cfg["path"], default_blueprint=blueprint)
    series = node_series(node, columns, cfg.get("labels", {}))
    log_series(rec, series)
    blocks = _Blocks(rec, series, columns)
    stopped = _follow(cfg, ring, events, rec, blocks)
    if stopped:
        _log_stopped(cfg, rec, blocks.last, stopped)
    if blocks.hist:
        log_lateness_histogram(rec, np.concatenate(blocks.hist))
    if ring.lost:
        rec.log(f"events/{node}", rr.TextLog(f"[recorder] {ring.lost} rows lost (ring "
                                             "overrun)", level="ERROR"))
    _finish(cfg, rec, blocks.last)
    if ring.lost:  # the run lost data: it must not end as if it had not (Recorder.close)
        log = EventLog(Path(cfg["events"]), truncate=False)
        log.append(blocks.last[0], blocks.last[1], "recording_lost",
                   f"the recorder lost {ring.lost} rows: the node overwrote them before it "
                   "read them (ring overrun)")
        log.close()
        raise SystemExit(LOST_ROWS)


if __name__ == "__main__":
    _serve(json.loads(sys.argv[1]))
