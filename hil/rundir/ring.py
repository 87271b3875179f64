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

Back-pressure (lockstep): each consumer the node side starts gets a reader slot in the header
(``add_reader``) where it publishes how far it has read (``RingReader(fd, slot)``). A ring
with ``wait_for_readers`` set does not overwrite a row a live reader has not read: ``record``
waits for room. A reader that has not read the row in question within ``READER_WAIT_S`` ends
the back-pressure for the run, and the ring overwrites as before (a reader that hangs must not
hang the run; each reader counts its loss). A lockstep run has no deadline, so it goes
as fast as its slowest consumer instead of losing rows; real time never waits.

The counters: the node side copies the scalar fields of the node's report (``watch``) into
the header every ``snapshot_rows`` rows and at each event, so the data writer can keep
``NODE.json`` current while the node runs, and after it is killed.
"""

from __future__ import annotations

import json
import mmap
import os
import struct
import time

import numpy as np

COUNT, CLOSED, NCOLS, CAPACITY, NCOUNTERS = range(5)
READERS = (5, 6, 7)          # the slots where consumers publish their read position
WAITING = 8                  # 1 while the node waits for its readers (back-pressure)
COUNTERS = 9                 # first counter slot
MAX_COUNTERS = 23
HEADER_SLOTS = COUNTERS + MAX_COUNTERS
NAMES_BYTES = 1024
ROWS_OFFSET = HEADER_SLOTS * 8 + NAMES_BYTES
DEFAULT_CAPACITY = 16384     # 16 s at 1 kHz: a consumer may stall that long without a loss
READER_WAIT_S = 30.0         # back-pressure: the longest wait for a reader (then given up:
#   Rerun's import alone took 15 s in an emulated guest)
GONE = 1 << 62               # the position a reader publishes when it reads no more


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
        self._readers: list[int] = []  # the reader slots handed out
        self._read_int = struct.Struct("<q").unpack_from
        self._waits_for_readers = False  # lockstep: no row overwritten before it is read
        self.waits = 0  # rows that waited for a reader
        self.given_up = 0  # readers that ended the back-pressure (READER_WAIT_S behind)
        self._safe_until = capacity  # no reader can be overrun before this row

    @property
    def wait_for_readers(self) -> bool:
        return self._waits_for_readers

    @wait_for_readers.setter
    def wait_for_readers(self, on: bool) -> None:
        """Set (lockstep): ``record`` waits rather than overwrite a row a reader has not read;
        the readers see it in the header (a row they copy cannot change under them then)."""
        self._waits_for_readers = bool(on)
        self._int(self._map, 8 * WAITING, int(bool(on)))

    def add_reader(self) -> int:
        """A slot for one more consumer to publish its read position in (``RingReader``)."""
        taken = len(self._readers)
        if taken == len(READERS):
            raise ValueError(f"a ring has at most {len(READERS)} readers")
        slot = READERS[taken]
        self._readers.append(slot)
        return slot

    def _room(self, count: int) -> None:
        """Waits until every reader has read row ``count - capacity`` (the one row
        ``count`` overwrites); a reader that has not read it within ``READER_WAIT_S`` ends
        the back-pressure (``wait_for_readers`` off: each reader counts its own loss)."""
        cap, done = self.capacity, self._done
        behind = [s for s in self._readers if count - done(s) >= cap]
        if not behind:
            self._safe_until = min((done(s) for s in self._readers), default=GONE) + cap
            return
        self.waits += 1
        deadline = time.monotonic() + READER_WAIT_S
        while behind:
            time.sleep(200e-6)
            behind = [s for s in behind if count - done(s) >= cap]
            if behind and time.monotonic() >= deadline:  # no back-pressure any more: the
                self.given_up += len(behind)  # readers check their copies again
                self.wait_for_readers = False
                return
        self._safe_until = min((done(s) for s in self._readers), default=GONE) + cap

    def _done(self, slot: int) -> int:
        return self._read_int(self._map, 8 * slot)[0]

    def record(self, row) -> None:
        """Copies one row (numbers in ``columns`` order) into the ring."""
        count = self._count
        if self._waits_for_readers and count >= self._safe_until:
            self._room(count)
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
    """A consumer's view of a ring: its own read position, its own count of lost rows;
    ``slot``: the header slot it publishes its position in (``Ring.add_reader``), None for a
    reader the node does not wait for."""

    def __init__(self, fd: int, slot: int | None = None):
        self._slot = slot
        self._map = mmap.mmap(fd, 0, access=mmap.ACCESS_READ if slot is None
                              else mmap.ACCESS_WRITE)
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
            self._publish()
            return np.empty((0, self.ncols))
        a, b = start % cap, (stop - 1) % cap + 1
        block = (np.array(self._data[a:b]) if a < b else
                 np.concatenate([self._data[a:], self._data[:b]]))
        # the node may have started overwriting the oldest of these rows while we copied,
        # unless it waits for this reader (back-pressure: it writes row n only once this
        # reader is past row n - cap)
        waited = self._slot is not None and bool(self._header[WAITING])
        valid_from = min(stop, max(start, self.count - cap + (0 if waited else 1)))
        self.lost += valid_from - self.done
        self.done = stop
        self._publish()
        return block[valid_from - start:]

    def _publish(self, done: int | None = None) -> None:
        """How far this reader has read, for the node's back-pressure (its slot only)."""
        if self._slot is not None:
            struct.pack_into("<q", self._map, 8 * self._slot,
                             self.done if done is None else done)

    def detach(self) -> None:
        """This reader reads no more (it ended, or stopped early): the node waits no longer
        for it."""
        self._publish(GONE)


def consumer_priority() -> None:
    """A consumer inherits SCHED_FIFO and the CPU pinning of a real-time node: drop both, so
    it only ever runs when the loops leave the CPU to it."""
    try:
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
        os.sched_setaffinity(0, range(os.cpu_count() or 1))
    except (OSError, AttributeError):
        pass
