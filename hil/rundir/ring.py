"""The row ring: a node's per-cycle rows in shared memory, read by consumer processes.

The loop writes each row with one ``struct.pack_into`` call (``Ring.record``, 1.5 us hot for
46 columns, 3-4 us at 1 kHz where the caches are cold) and never waits for anybody. Each
consumer (the data writer, the Rerun recorder) maps the same memory read-only, keeps its own
read position (``RingReader``) and counts the rows the node overwrote before it got to them
(an overrun): consumers never slow the node down, nor one another.

The memory is a ``memfd`` (no file in /dev/shm): a consumer gets its descriptor through
``pass_fds`` when the node side starts it, so nothing is left behind when every process of a
run is killed. Layout, all little-endian:

- header, ``HEADER_SLOTS`` int64: rows written, closed flag, columns, capacity, number of
  counters, then up to ``MAX_COUNTERS`` counter values;
- the counters' names, ``NAMES_BYTES`` of UTF-8 JSON (zero-padded);
- ``capacity`` rows of float64; row i is in slot i % capacity.

Row i is written before the count becomes i + 1 (x86 keeps stores in order), so a reader never
sees a row before it is complete. The node may overwrite row i once it starts on row
i + capacity; a reader validates what it copied against the count read after the copy.

The counters: the node side copies the scalar fields of the node's report (``watch``) into
the header every ``snapshot_rows`` rows and at each event, so the data writer can keep
``NODE.json`` current while the node runs, and after it is killed.
"""

from __future__ import annotations

import json
import mmap
import os
import struct

import numpy as np

COUNT, CLOSED, NCOLS, CAPACITY, NCOUNTERS = range(5)
COUNTERS = 8                 # first counter slot
MAX_COUNTERS = 24
HEADER_SLOTS = COUNTERS + MAX_COUNTERS
NAMES_BYTES = 1024
ROWS_OFFSET = HEADER_SLOTS * 8 + NAMES_BYTES
DEFAULT_CAPACITY = 16384     # 16 s at 1 kHz: a consumer may stall that long without a loss


class Ring:
    """The node side: ``record(row)`` on the loop thread, nothing else there."""

    def __init__(self, columns: tuple[str, ...], capacity: int = DEFAULT_CAPACITY,
                 name: str = "node", snapshot_rows: int = 1000):
        """``columns``: the node's table columns in row order; ``snapshot_rows``: how often
        (in rows) the watched counters are copied into the header."""
        self.columns = tuple(columns)
        self.capacity = capacity
        self.size = ROWS_OFFSET + capacity * len(self.columns) * 8
        self.fd = os.memfd_create(f"crane-hil-{name}-ring", os.MFD_CLOEXEC)
        os.ftruncate(self.fd, self.size)
        self._map = mmap.mmap(self.fd, self.size)
        # Touch every page now: a first-touch fault on the loop costs ~10-20 us.
        np.frombuffer(self._map, dtype=np.uint8)[:] = 0
        self._int = struct.Struct("<q").pack_into
        for slot, value in ((NCOLS, len(self.columns)), (CAPACITY, capacity)):
            self._int(self._map, 8 * slot, value)
        self._pack = struct.Struct(f"<{len(self.columns)}d").pack_into  # one C call per row
        self._row_bytes = 8 * len(self.columns)
        self._count = 0
        self._snapshot_rows = snapshot_rows
        self._next_snapshot = snapshot_rows
        self._watched: tuple[object, tuple[str, ...]] | None = None

    def record(self, row) -> None:
        """Copies one row (numbers in ``columns`` order) into the ring."""
        count = self._count
        self._pack(self._map, ROWS_OFFSET + (count % self.capacity) * self._row_bytes, *row)
        count += 1
        self._count = count
        self._int(self._map, 0, count)  # COUNT, after the row
        if count >= self._next_snapshot:
            self._next_snapshot = count + self._snapshot_rows
            self.snapshot()

    @property
    def count(self) -> int:
        return self._count

    def watch(self, report: object, names: tuple[str, ...]) -> None:
        """From now on the header carries ``report``'s integer fields ``names``."""
        names = tuple(names)[:MAX_COUNTERS]
        blob = json.dumps(names).encode()
        if len(blob) > NAMES_BYTES:
            raise ValueError(f"counter names take {len(blob)} bytes, more than {NAMES_BYTES}")
        self._map[8 * HEADER_SLOTS: 8 * HEADER_SLOTS + len(blob)] = blob
        self._watched = (report, names)
        self.snapshot()
        self._int(self._map, 8 * NCOUNTERS, len(names))

    def snapshot(self) -> None:
        """Copies the watched counters into the header (rare: not every row)."""
        if self._watched is None:
            return
        report, names = self._watched
        for i, name in enumerate(names):
            self._int(self._map, 8 * (COUNTERS + i), int(getattr(report, name)))

    def close(self) -> None:
        """No more rows: the consumers read what is left and finish."""
        self.snapshot()
        self._int(self._map, 8 * CLOSED, 1)

    def release(self) -> None:
        """Unmaps the ring (after the consumers are gone; theirs are their own mappings)."""
        self._map.close()
        os.close(self.fd)


class RingReader:
    """A consumer's view of a ring: its own read position, its own count of lost rows."""

    def __init__(self, fd: int):
        self._map = mmap.mmap(fd, 0, access=mmap.ACCESS_READ)
        self._header = np.frombuffer(self._map, dtype=np.int64, count=HEADER_SLOTS)
        self.ncols = int(self._header[NCOLS])
        self.capacity = int(self._header[CAPACITY])
        self._data = np.frombuffer(self._map, dtype=np.float64,
                                   count=self.capacity * self.ncols,
                                   offset=ROWS_OFFSET).reshape(self.capacity, self.ncols)
        self.done = 0   # rows consumed (read or lost)
        self.lost = 0   # rows the node overwrote before this reader got to them

    @property
    def count(self) -> int:
        return int(self._header[COUNT])

    @property
    def closed(self) -> bool:
        return bool(self._header[CLOSED])

    def counters(self) -> dict[str, int]:
        """The counters the node side last copied into the header ({} if it watches none)."""
        n = int(self._header[NCOUNTERS])
        if n == 0:
            return {}
        raw = self._map[8 * HEADER_SLOTS: 8 * HEADER_SLOTS + NAMES_BYTES].rstrip(b"\0")
        names = json.loads(raw)
        values = self._header[COUNTERS: COUNTERS + n]
        return {name: int(v) for name, v in zip(names, values)}

    def read(self, max_rows: int | None = None) -> np.ndarray:
        """A copy of the rows written since the last call (rows x columns, oldest first);
        rows already overwritten are skipped and counted in ``lost``."""
        count, cap = self.count, self.capacity
        start = max(self.done, count - cap)
        stop = count if max_rows is None else min(count, start + max_rows)
        if stop <= start:
            self.lost += start - self.done
            self.done = start
            return np.empty((0, self.ncols))
        a, b = start % cap, (stop - 1) % cap + 1
        block = (np.array(self._data[a:b]) if a < b else
                 np.concatenate([self._data[a:], self._data[:b]]))
        # the node may have started overwriting the oldest of these rows while we copied
        valid_from = min(stop, max(start, self.count - cap + 1))
        self.lost += valid_from - self.done
        self.done = stop
        return block[valid_from - start:]


def consumer_priority() -> None:
    """A consumer inherits SCHED_FIFO and the CPU pinning of a real-time node: drop both, so
    it only ever runs when the loops leave the CPU to it."""
    try:
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
        os.sched_setaffinity(0, range(os.cpu_count() or 1))
    except (OSError, AttributeError):
        pass
