"""The bench's processes: drive, controller and bus logger, each runnable alone.

Each one opens the bus, prints JSON lines on stdout for whoever started it (``{"ready": ...}``
once the bus is open, ``{"progress": [k, n]}``, the controller's ``{"cue": k}`` before a cycle
a process fault is due at, ``{"done": ...}``), and writes what it saw into
the run directory (``hil.rundir.schema.RunDir``: its table, events and counters).

SIGTERM and SIGINT end each one cleanly: the controller runs its stop sequence (Quick stop,
Disable voltage) and ends with outcome ``interrupted``; the drive quick-stops if it is still
enabled; every file is flushed. A process started by the orchestrator gets SIGTERM when the
orchestrator dies (``PR_SET_PDEATHSIG``), so nothing is left running after a SIGKILL of it.
The controller's exit code is its outcome's (``hil.control.supervisor.EXIT_CODES``).
"""

from __future__ import annotations

import ctypes
import json
import os
import select
import signal
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path

from hil.bus.canlog import FrameLogger
from hil.bus.transport import BusConfig, kernel_drops, open_bus
from hil.config.scenario import Scenario
from hil.cycle import try_realtime
from hil.control.supervisor import EXIT_CODES
from hil.runs.assembly import new_recording_id, node_session

PARENT_ENV = "CRANE_HIL_PARENT"  # the orchestrator's pid, set for the processes it starts
CUE_WAIT_S = 10.0  # lockstep: how long the controller waits for a process fault's signal

# SCHED_FIFO priority and CPU of each node (both modes): the controller owns the clock.
REALTIME = {"controller": (70, 1), "drive": (60, 0)}


def emit(**payload) -> None:
    sys.stdout.write(json.dumps(payload) + "\n")
    sys.stdout.flush()


def stop_on_signals(stop: threading.Event) -> None:
    """SIGTERM and SIGINT set ``stop``, from a thread of its own: the handler runs in the
    main thread between two bytecodes, maybe inside a ``stop.wait()`` or inside the handler
    of the signal before (signals can come in a burst: the parent-death signal comes again
    each time a thread of the new parent ends), where ``stop.set()`` would wait for the
    event's lock forever. The handler only writes a byte, which takes no lock."""
    r, w = os.pipe()
    os.set_blocking(w, False)

    def setter() -> None:
        os.read(r, 1)
        stop.set()

    threading.Thread(target=setter, name="stop-on-signal", daemon=True).start()

    def handler(signum, frame):
        try:
            os.write(w, b"\0")
        except BlockingIOError:
            pass  # the pipe is full of signals already

    signal.signal(signal.SIGTERM, handler)
    signal.signal(signal.SIGINT, handler)


def die_with_parent() -> None:
    """A process the orchestrator started gets SIGTERM when the orchestrator dies, however
    it dies (Linux ``prctl(PR_SET_PDEATHSIG)``); if it is already gone, exit now."""
    parent = os.environ.get(PARENT_ENV)
    if not parent:
        return  # started by hand: it lives on its own
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, signal.SIGTERM, 0, 0, 0)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass
    if os.getppid() != int(parent):
        raise SystemExit(1)


def _realtime(role: str, mode: str, interface: str) -> str:
    """SCHED_FIFO and a CPU of its own for a node: in real time, and in lockstep over UDP.
    Lockstep needs no deadline, but its cycle is a ping-pong of the two nodes: with a CPU
    each it runs as fast as the hop floor allows; at SCHED_OTHER, whatever else ran (the bus
    logger, the table writers, a CPU hog at nice 19) pushed both nodes onto one CPU for the
    time (docs/design.md, "Lockstep's scheduling"). A lockstep node never spins: it blocks
    in its receive until the peer's frame comes, and its consumers run in those gaps, which
    is enough where the logger drains its socket in batches (UDP). Over SocketCAN the logger
    receives frame by frame through python-can: in an emulated guest it fell behind FIFO
    nodes and lost half the frames, so lockstep there runs as started."""
    if mode != "realtime" and interface != "udp_multicast":
        return "not requested (lockstep)"
    priority, cpu = REALTIME[role]
    return try_realtime(priority=priority, cpu=cpu)


def drive_main(scenario: Scenario, bus_cfg: BusConfig, mode: str, out: Path,
               exit_on_disable: bool = True, recording_id: str | None = None,
               record: bool = True) -> int:
    die_with_parent()
    rt = _realtime("drive", mode, bus_cfg.interface)
    rid = (recording_id or new_recording_id()) if record else None
    with open_bus(bus_cfg) as bus, node_session("drive", scenario, bus, mode, out,
                                               realtime=rt, recording_id=rid,
                                               exit_on_disable=exit_on_disable) as node:
        stop_on_signals(node.stop_event)
        emit(ready="drive", bus=bus_cfg.name, realtime=rt)
        rep = node.run()
    emit(done="drive", syncs=rep.syncs, watchdog_trips=rep.watchdog_trips)
    return 0


def fault_cue(lockstep: bool) -> Callable[[int], None] | None:
    """What the controller does before the SYNC of a cycle a process fault is due at
    (``hil.bus.process_faults``): it says ``{"cue": k}``, and in lockstep waits for the
    orchestrator's line on stdin (the signal is out then), at most ``CUE_WAIT_S``; a
    controller the orchestrator did not start has no cue (no one would signal)."""
    if not os.environ.get(PARENT_ENV):
        return None

    def cue(k: int) -> None:
        emit(cue=k)
        if lockstep:
            ready, _, _ = select.select([sys.stdin], [], [], CUE_WAIT_S)
            if ready:
                os.read(sys.stdin.fileno(), 64)  # one short line per cue: the signal is out
    return cue


def controller_main(scenario: Scenario, bus_cfg: BusConfig, mode: str, out: Path,
                    recording_id: str | None = None, record: bool = True) -> int:
    die_with_parent()
    rt = _realtime("controller", mode, bus_cfg.interface)
    rid = (recording_id or new_recording_id()) if record else None
    with open_bus(bus_cfg) as bus, node_session("controller", scenario, bus, mode, out,
                                               realtime=rt, recording_id=rid,
                                               progress=lambda k, n: emit(progress=[k, n]),
                                               cue=fault_cue(mode == "lockstep")) as node:
        stop_on_signals(node.stop_requested)
        node.on_start = lambda: emit(started=time.monotonic())
        emit(ready="controller", bus=bus_cfg.name, realtime=rt)
        rep = node.run()
    emit(done="controller", cycles=rep.cycles, outcome=rep.outcome, reason=rep.reason)
    if rep.outcome not in ("completed", "recovered"):
        print(f"error: {rep.outcome}: {rep.reason}", file=sys.stderr, flush=True)
    return EXIT_CODES[rep.outcome]


def logger_main(bus_cfg: BusConfig, path: Path, priority: int | None = None) -> int:
    """The bus logger; ``priority``: SCHED_FIFO at that priority (``crane-hil log
    --priority``), else as started."""
    die_with_parent()
    scheduling = try_realtime(priority=priority) if priority is not None else "as started"
    # wire-timed: the log needs the frames' times, not a precise wake-up for each
    with open_bus(bus_cfg, precise_delivery=False) as bus:
        logger = FrameLogger(bus, path)
        stop_on_signals(logger.stop)
        emit(ready="logger", bus=bus_cfg.name, realtime=scheduling)
        n = logger.run()
        dropped = kernel_drops(bus)
    emit(done="logger", frames=n, dropped=dropped)
    return 0


def babble_main(bus_cfg: BusConfig, spec_json: str, t0: float | None) -> int:
    """A babbling node (a ``babble`` fault of the scenario). With ``t0`` (the controller's
    time zero on the system's monotonic clock, a babbler started by hand) its window counts
    in wall time from ``t0``. Without it: ready first, then the orchestrator's lines on stdin
    (it starts the babbler before time zero, so that a window from 0 s is not lost to the
    start-up of a process): the first at time zero, then the run's time at each cue of the
    controller (``hil.bus.process_faults``: a window's edges), so that the window is on the
    run's clock; the rate stays in wall Hz (a babbler loads the bus in real seconds)."""
    from hil.bus.babble import Babbler
    from hil.config.faults import Babble
    from hil.config.loader import load_dataclass

    die_with_parent()
    spec = load_dataclass(Babble, json.loads(spec_json), "babble")
    stop = threading.Event()
    stop_on_signals(stop)
    with open_bus(bus_cfg) as bus:
        emit(ready="babbler", bus=bus_cfg.name)
        if t0 is None:
            line = sys.stdin.readline()
            if not line.strip():  # the run ended (or never started) before its time zero
                emit(done="babbler", sent=0, skipped=0)
                return 0
            told = [0.0]  # the run's time, as the orchestrator last told it [s]
            threading.Thread(target=_read_run_times, args=(told,), daemon=True).start()
            babbler = Babbler(bus, spec, lambda: told[0])
        else:
            babbler = Babbler(bus, spec, lambda: time.monotonic() - t0)
        babbler.run(stop)
    emit(done="babbler", sent=babbler.sent, skipped=babbler.skipped)
    return 0


def _read_run_times(told: list[float]) -> None:
    """The run's times the orchestrator tells, one a line, into ``told[0]``."""
    for line in sys.stdin:
        try:
            told[0] = float(line)
        except ValueError:
            continue
