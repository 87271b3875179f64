"""Writing and reading the files of a run directory (names in ``schema.RunDir``).

- ``signals.csv``: one row per cycle, full float precision (each number the shortest text
  that reads back as the same float64, ``1`` for 1.0), header = the column names;
- ``summary.json``: the summary; NaN and infinities are written as null (not measured);
- per node: ``NODE.arrow`` (its table, an Arrow IPC stream: ``stream.py``; the nodes of a
  HIL run stream it block by block, ``sink.py``), ``NODE_events.jsonl`` (one JSON object per
  event: wall, t, cycle, kind, text) and ``NODE.json`` (the node's counters). Run directories
  from before the Arrow files have ``NODE.npz`` (``rows`` and ``columns``): still read.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from hil.errors import RunDirError
from hil.rundir.schema import RunDir, Schema, Table
from hil.rundir.space import write_atomic
from hil.rundir.stream import read_stream, write_table


def write_run(out_dir: str | Path, signals: Table, summary: dict) -> Path:
    """Writes DIR/signals.csv and DIR/summary.json, each complete or not at all (a full disk
    raises DiskSpaceError, one line); returns DIR."""
    rd = RunDir(out_dir)
    rd.path.mkdir(parents=True, exist_ok=True)
    write_atomic(rd.signals, signals_csv(signals))
    write_json(rd.summary, summary)
    return rd.path


CSV_BLOCK_ROWS = 10_000


def signals_csv(signals: Table) -> Iterator[bytes]:
    """The text of ``signals.csv`` in pieces of ``CSV_BLOCK_ROWS`` rows (the whole text of an
    hour at 1 kHz is 0.7 GB): a header of the column names, one row per cycle. Each number is
    Python's ``repr``, the shortest text that reads back as the same float64, with ``1.0``
    written ``1``: 10 % smaller than ``%.17g`` (``0.2`` is ``0.20000000000000001`` there)."""
    yield (",".join(signals.columns) + "\n").encode()
    array = signals.array
    for start in range(0, len(array), CSV_BLOCK_ROWS):
        rows = array[start:start + CSV_BLOCK_ROWS].tolist()
        text = "\n".join(",".join(map(repr, row)) for row in rows) + "\n"
        # repr never writes ".0" but at the end of an integral number: ",1.0," is ",1,"
        yield text.replace(".0,", ",").replace(".0\n", "\n").encode()


def write_json(path: Path, value) -> None:
    """``value`` as JSON into ``path``, complete or not at all (``space.write_atomic``)."""
    write_atomic(Path(path), (json.dumps(_json_safe(value), indent=2) + "\n").encode())


def _json_safe(value):
    """NaN and infinities are not JSON: they become null (a figure that was not measured)."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _json_safe(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_json_safe(v) for v in value]
    return value


def read_signals(path: str | Path) -> Table:
    """A signals.csv back as a table (columns as its header names them)."""
    path = Path(path)
    try:
        header, _, rows = path.read_text().partition("\n")
    except OSError as exc:
        raise RunDirError(f"{path}: cannot read: {exc.strerror}") from exc
    columns = tuple(c.strip() for c in header.split(","))
    # no rows: a run stopped before time zero
    data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2) if rows.strip() else np.empty(0)
    return Table(Schema("signals", columns), data.reshape(-1, len(columns)))


def read_summary(path: str | Path) -> dict:
    path = Path(path)
    if not path.is_file():
        return {}
    try:
        return json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise RunDirError(f"{path}: invalid JSON: {exc}") from exc


@dataclass
class NodeOutput:
    """What one node wrote: its table (None if it wrote none), events and counters.

    ``complete``: the table's file was closed by its writer (False for a file cut short,
    read up to its last complete block); ``units``: the units its file gives."""

    table: Table | None = None
    events: list[dict] = field(default_factory=list)
    counters: dict = field(default_factory=dict)
    complete: bool = False
    units: dict[str, str] = field(default_factory=dict)


def write_node(out_dir: str | Path, node: str, table: Table, events: list,
               counters: dict) -> None:
    """A node's files from a whole table (a finished run's, a test's), in one go.
    ``events``: (wall, t, kind, text) tuples in the order they happened."""
    rd = RunDir(out_dir)
    rd.path.mkdir(parents=True, exist_ok=True)
    write_table(rd.node_table(node), node, table)
    with open(rd.node_events(node), "w") as f:
        for wall, t, kind, text in events:
            f.write(json.dumps({"wall": wall, "t": t, "kind": kind, "text": text}) + "\n")
    write_json(rd.node_counters(node), counters)


def read_node(out_dir: str | Path, node: str,
              columns: tuple[str, ...] | None = None) -> NodeOutput:
    """A node's files; each missing file gives an empty part (a node killed early), a table
    cut short (a crash) its rows up to the last complete block, an event line cut short
    nothing. ``columns``: only those of the table's columns (its Arrow file is read for them
    alone; an hour at 1 kHz is 1.3 GB of the controller's 46 columns)."""
    rd = RunDir(out_dir)
    out = NodeOutput()
    path, legacy = rd.node_table(node), rd.legacy_node_table(node)
    if path.is_file():
        content = read_stream(path, columns)
        out.table, out.complete, out.units = content.table, content.complete, content.units
    elif legacy.is_file():
        with np.load(legacy, allow_pickle=False) as z:
            if "rows" in z and "columns" in z:
                names = tuple(str(c) for c in z["columns"])  # all of them: an old, short run
                rows = np.asarray(z["rows"], dtype=float).reshape(-1, len(names))
                out.table, out.complete = Table(Schema(node, names), rows), True
    ev = rd.node_events(node)
    if ev.is_file():
        out.events = _events(ev)
    cnt = rd.node_counters(node)
    if cnt.is_file():
        try:
            out.counters = json.loads(cnt.read_text())
        except json.JSONDecodeError as exc:
            raise RunDirError(f"{cnt}: invalid JSON: {exc}") from exc
    return out


def _events(path: Path) -> list[dict]:
    lines = [line for line in path.read_text().splitlines() if line.strip()]
    events = []
    for i, line in enumerate(lines):
        try:
            events.append(json.loads(line))
        except json.JSONDecodeError as exc:
            if i < len(lines) - 1:
                raise RunDirError(f"{path}:{i + 1}: invalid JSON: {exc}") from exc
            # the last line of a file whose writer was killed mid-line: not an event
    return events
