"""The bench's processes: drive, controller and bus logger, each runnable alone.

Each one opens the bus, prints JSON lines on stdout for whoever started it (``{"ready": ...}``
once the bus is open, ``{"progress": [k, n]}``, ``{"done": ...}``), and writes what it saw into
the run directory (``hil.rundir.schema.RunDir``: its table, events and counters). SIGTERM and
SIGINT end the drive and the logger cleanly.
"""

from __future__ import annotations

import json
import signal
import sys
import threading
from pathlib import Path

from hil.bus.canlog import FrameLogger
from hil.bus.transport import BusConfig, NodeBus
from hil.config.scenario import Scenario
from hil.cycle import try_realtime
from hil.runs.assembly import new_recording_id, node_session

# SCHED_FIFO priority and CPU of each node in real time: the controller owns the clock.
REALTIME = {"controller": (70, 1), "drive": (60, 0)}


def emit(**payload) -> None:
    sys.stdout.write(json.dumps(payload) + "\n")
    sys.stdout.flush()


def stop_on_signals(stop: threading.Event) -> None:
    def handler(signum, frame):
        stop.set()

    signal.signal(signal.SIGTERM, handler)
    signal.signal(signal.SIGINT, handler)


def _realtime(role: str, mode: str) -> str:
    if mode != "realtime":
        return "not requested (lockstep)"
    priority, cpu = REALTIME[role]
    return try_realtime(priority=priority, cpu=cpu)


def drive_main(scenario: Scenario, bus_cfg: BusConfig, mode: str, out: Path,
               exit_on_disable: bool = True, recording_id: str | None = None,
               record: bool = True) -> int:
    rt = _realtime("drive", mode)
    rid = (recording_id or new_recording_id()) if record else None
    with NodeBus(bus_cfg) as bus, node_session("drive", scenario, bus, mode, out,
                                               realtime=rt, recording_id=rid,
                                               exit_on_disable=exit_on_disable) as node:
        stop_on_signals(node.stop_event)
        emit(ready="drive", bus=bus_cfg.name, realtime=rt)
        rep = node.run()
    emit(done="drive", syncs=rep.syncs, watchdog_trips=rep.watchdog_trips)
    return 0


def controller_main(scenario: Scenario, bus_cfg: BusConfig, mode: str, out: Path,
                    recording_id: str | None = None, record: bool = True) -> int:
    rt = _realtime("controller", mode)
    rid = (recording_id or new_recording_id()) if record else None
    with NodeBus(bus_cfg) as bus, node_session("controller", scenario, bus, mode, out,
                                               realtime=rt, recording_id=rid,
                                               progress=lambda k, n: emit(progress=[k, n])
                                               ) as node:
        emit(ready="controller", bus=bus_cfg.name, realtime=rt)
        rep = node.run()
    emit(done="controller", cycles=rep.cycles)
    return 0


def logger_main(bus_cfg: BusConfig, path: Path) -> int:
    # wire-timed: the log needs the frames' times, not a precise wake-up for each
    with NodeBus(bus_cfg, precise_delivery=False) as bus:
        logger = FrameLogger(bus, path)
        stop_on_signals(logger.stop)
        emit(ready="logger", bus=bus_cfg.name)
        n = logger.run()
    emit(done="logger", frames=n)
    return 0
