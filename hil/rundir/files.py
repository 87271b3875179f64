"""Writing and reading the files of a run directory (names in ``schema.RunDir``).

- ``signals.csv``: one row per cycle, full float precision, header = the column names;
- ``summary.json``: the summary; NaN and infinities are written as null (not measured);
- per node: ``NODE.npz`` (``rows`` and ``columns``), ``NODE_events.jsonl`` (one JSON object
  per event: wall, t, kind, text) and ``NODE.json`` (the node's counters).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from hil.errors import RunDirError
from hil.rundir.schema import RunDir, Schema, Table


def write_run(out_dir: str | Path, signals: Table, summary: dict) -> Path:
    """Writes DIR/signals.csv and DIR/summary.json; returns DIR."""
    rd = RunDir(out_dir)
    rd.path.mkdir(parents=True, exist_ok=True)
    np.savetxt(rd.signals, signals.array, delimiter=",", fmt="%.17g",
               header=",".join(signals.columns), comments="")
    write_json(rd.summary, summary)
    return rd.path


def write_json(path: Path, value) -> None:
    path.write_text(json.dumps(_json_safe(value), indent=2) + "\n")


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
        header = path.read_text().split("\n", 1)[0]
    except OSError as exc:
        raise RunDirError(f"{path}: cannot read: {exc.strerror}") from exc
    columns = tuple(c.strip() for c in header.split(","))
    data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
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
    """What one node wrote: its table (None if it wrote none), events and counters."""

    table: Table | None = None
    events: list[dict] = field(default_factory=list)
    counters: dict = field(default_factory=dict)


def write_node(out_dir: str | Path, node: str, table: Table, events: list,
               counters: dict) -> None:
    """``events``: (wall, t, kind, text) tuples in the order they happened."""
    rd = RunDir(out_dir)
    rd.path.mkdir(parents=True, exist_ok=True)
    np.savez(rd.node_table(node), rows=table.array, columns=np.array(table.columns))
    with open(rd.node_events(node), "w") as f:
        for wall, t, kind, text in events:
            f.write(json.dumps({"wall": wall, "t": t, "kind": kind, "text": text}) + "\n")
    write_json(rd.node_counters(node), counters)


def read_node(out_dir: str | Path, node: str) -> NodeOutput:
    """A node's files; each missing file gives an empty part (a node killed early)."""
    rd = RunDir(out_dir)
    out = NodeOutput()
    path = rd.node_table(node)
    if path.is_file():
        with np.load(path, allow_pickle=False) as z:
            if "rows" in z and "columns" in z:
                columns = tuple(str(c) for c in z["columns"])
                rows = np.asarray(z["rows"], dtype=float).reshape(-1, len(columns))
                out.table = Table(Schema(node, columns), rows)
    ev = rd.node_events(node)
    if ev.is_file():
        out.events = [json.loads(line) for line in ev.read_text().splitlines() if line]
    cnt = rd.node_counters(node)
    if cnt.is_file():
        out.counters = json.loads(cnt.read_text())
    return out
