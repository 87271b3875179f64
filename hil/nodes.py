"""The bench's processes: drive, controller (master) and bus logger, each runnable alone.

Each one opens the bus, prints JSON lines on stdout for whoever started it (``{"ready": ...}``
once the bus is open, ``{"progress": [k, n]}``, ``{"done": ...}``), and writes what it saw into
the run directory: ``NAME.npz`` (one row per cycle, ``columns`` listed inside),
``NAME_events.jsonl`` and ``NAME.json`` (counters). SIGTERM and SIGINT end a node cleanly.
"""

from __future__ import annotations

import json
import signal
import sys
import threading
from dataclasses import asdict, is_dataclass
from pathlib import Path

import numpy as np


def emit(**payload) -> None:
    sys.stdout.write(json.dumps(payload) + "\n")
    sys.stdout.flush()


def save_node_output(out: Path, name: str, columns: tuple, rows: list, events: list,
                     counters: dict, extra: dict | None = None) -> None:
    out.mkdir(parents=True, exist_ok=True)
    arrays = {"rows": np.array(rows, dtype=float).reshape(-1, len(columns)),
              "columns": np.array(columns)}
    arrays.update(extra or {})
    np.savez(out / f"{name}.npz", **arrays)
    with open(out / f"{name}_events.jsonl", "w") as f:
        for wall, t, kind, text in events:
            f.write(json.dumps({"wall": wall, "t": t, "kind": kind, "text": text}) + "\n")
    (out / f"{name}.json").write_text(json.dumps(counters, indent=2) + "\n")


def load_node_output(out: Path, name: str) -> tuple[dict[str, np.ndarray], list[dict], dict]:
    """(columns -> arrays, events, counters) of a node's files; empty if it wrote none."""
    path = out / f"{name}.npz"
    if not path.exists():
        return {}, [], {}
    with np.load(path) as z:
        rows, columns = z["rows"], [str(c) for c in z["columns"]]
        cols = {c: rows[:, i] for i, c in enumerate(columns)}
        for key in z.files:
            if key not in ("rows", "columns"):
                cols[key] = z[key]
    ev_path = out / f"{name}_events.jsonl"
    events = [json.loads(line) for line in ev_path.read_text().splitlines()] if ev_path.exists() else []
    cnt_path = out / f"{name}.json"
    counters = json.loads(cnt_path.read_text()) if cnt_path.exists() else {}
    return cols, events, counters


def _stop_on_signals(stop: threading.Event | None, callback=None) -> None:
    def handler(signum, frame):
        if stop is not None:
            stop.set()
        if callback is not None:
            callback()

    signal.signal(signal.SIGTERM, handler)
    signal.signal(signal.SIGINT, handler)


def _counters(report) -> dict:
    d = asdict(report) if is_dataclass(report) else dict(report)
    return {k: v for k, v in d.items() if not isinstance(v, list)}


def new_recording_id() -> str:
    import uuid

    return str(uuid.uuid4())


def drive_recorder(out: Path, recording_id: str):
    from hil.drive import DRIVE_COLUMNS
    from hil.recorder import Recorder
    from hil.recording import DRIVE_LAYOUT

    return Recorder(out / "drive.rrd", recording_id, DRIVE_COLUMNS, DRIVE_LAYOUT, node="drive")


def controller_recorder(out: Path, recording_id: str, with_theta: bool):
    from hil.master import MASTER_COLUMNS
    from hil.recorder import Recorder
    from hil.recording import MASTER_LAYOUT, THETAS

    columns = MASTER_COLUMNS + (tuple(THETAS) if with_theta else ())
    layout = [e for e in MASTER_LAYOUT if all(c in columns for c in e[1])]
    return Recorder(out / "controller.rrd", recording_id, columns, layout, node="controller",
                    blueprint=True, histogram_col="sync_lateness_us")


def drive_main(scenario, bus_cfg, mode: str, out: Path, exit_on_disable: bool = True,
               recording_id: str | None = None, record: bool = True) -> int:
    from hil.codec import FrameCodec
    from hil.cycle import try_realtime
    from hil.drive import DRIVE_COLUMNS, DriveNode
    from hil.fmu_build import fmu_path
    from hil.transport import NodeBus

    rt = try_realtime(priority=60, cpu=0) if mode == "realtime" else "not requested (lockstep)"
    codec = FrameCodec.from_dbc()
    fmu = fmu_path()
    node = None
    with NodeBus(bus_cfg) as bus:
        node = DriveNode(scenario, fmu, codec, bus, mode, exit_on_disable=exit_on_disable)
        bus.own_ids = node.own_ids
        if record:
            node.recorder = drive_recorder(out, recording_id or new_recording_id())
        _stop_on_signals(node.stop_event)
        emit(ready="drive", bus=bus_cfg.name, realtime=rt)
        try:
            rep = node.run()
        finally:
            if node.recorder is not None:
                node.recorder.close()
    counters = _counters(rep) | {"realtime": rt}
    save_node_output(out, "drive", DRIVE_COLUMNS, rep.rows, rep.events, counters)
    emit(done="drive", syncs=rep.syncs, watchdog_trips=rep.watchdog_trips)
    return 0


def controller_main(scenario, bus_cfg, mode: str, out: Path,
                    recording_id: str | None = None, record: bool = True) -> int:
    from hil.codec import FrameCodec
    from hil.cycle import try_realtime
    from hil.master import MASTER_COLUMNS, MasterNode
    from hil.transport import NodeBus

    rt = try_realtime(priority=70, cpu=1) if mode == "realtime" else "not requested (lockstep)"
    codec = FrameCodec.from_dbc()
    with NodeBus(bus_cfg) as bus:
        node = MasterNode(scenario, codec, bus, mode,
                          progress=lambda k, n: emit(progress=[k, n]))
        bus.own_ids = node.own_ids
        node.report.realtime = rt
        if record:
            node.recorder = controller_recorder(out, recording_id or new_recording_id(),
                                                hasattr(node.law, "theta_f"))
        emit(ready="controller", bus=bus_cfg.name, realtime=rt)
        try:
            rep = node.run()
        finally:
            if node.recorder is not None:
                node.recorder.close()
            r = node.report
            extra = {"thetas": np.array(r.thetas)} if r.thetas else {}
            save_node_output(out, "controller", MASTER_COLUMNS, r.rows, r.events,
                             _counters(r), extra)
    emit(done="controller", cycles=len(rep.rows))
    return 0


def logger_main(bus_cfg, path: Path) -> int:
    from hil.canlog import FrameLogger
    from hil.transport import NodeBus

    with NodeBus(bus_cfg) as bus:
        logger = FrameLogger(bus, path)
        _stop_on_signals(logger.stop)
        emit(ready="logger", bus=bus_cfg.name)
        n = logger.run()
    emit(done="logger", frames=n)
    return 0
