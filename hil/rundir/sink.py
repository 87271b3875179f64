"""What a node records into: its rows into the ring, its events into ``NODE_events.jsonl``.

``NodeSink`` is the ``recorder`` a node gets (``record(row)``, ``event(t, cycle, kind,
text)``). It owns the ring and the data writer, which is always there; other consumers of
the ring (the Rerun recorder) are attached to it and closed with it. No consumer can slow
the loop down or lose the node's data for another: the loop only writes shared memory, and
each event is one ``write`` to the events file, which is on disk (in the page cache) as soon
as the call returns, whatever happens to any process afterwards.
"""

from __future__ import annotations

import json
import os
import time
from pathlib import Path

from hil.errors import CraneHilError
from hil.rundir.ring import DEFAULT_CAPACITY, Ring
from hil.rundir.schema import RunDir
from hil.rundir.writer import DataWriter


class EventLog:
    """``NODE_events.jsonl``: one JSON object per event (wall, t, cycle, kind, text), each
    written with one unbuffered append as it happens. Readers may tail the file."""

    def __init__(self, path: Path, *, truncate: bool = True):
        """``truncate``: start a new file (the node); False: append to it (another writer
        of the same run, such as the recorder saying it stopped)."""
        self.path = Path(path)
        flags = os.O_WRONLY | os.O_CREAT | os.O_APPEND | (os.O_TRUNC if truncate else 0)
        self._fd = os.open(self.path, flags, 0o644)

    def append(self, t: float, cycle: int, kind: str, text: str) -> None:
        line = json.dumps({"wall": time.monotonic(), "t": t, "cycle": cycle, "kind": kind,
                           "text": text})
        os.write(self._fd, (line + "\n").encode())

    def close(self) -> None:
        if self._fd >= 0:
            os.close(self._fd)
            self._fd = -1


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
        try:
            self.writer = DataWriter(self.ring, rd.node_table(node), rd.node_counters(node),
                                     node, expected_rows, realtime=realtime)
        except BaseException:
            self.ring.release()
            raise
        self.events = EventLog(rd.node_events(node))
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
        (the data writer's before the recorder's) once all are closed. Returns the data
        writer's ``{"rows", "lost"}``."""
        if self._closed:
            return self.writer.result
        self._closed = True
        self.ring.close()
        self.events.close()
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
