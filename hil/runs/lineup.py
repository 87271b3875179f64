"""The nodes of a HIL run, as processes or as threads: what differs between the two behind one
interface (``Lineup``), so that the orchestrator has one choreography for both.

- ``ProcessLineup``: each node a process (``python -m hil.cli NODE``), in the run's private
  network namespace when the bus has one; a node is ready when it says so on stdout;
- ``ThreadLineup``: the virtual bus, every node a thread of this process (the controller runs
  in the caller's), each on its own bus, all opened before any node starts so that none
  misses a frame another sends at its start.

Both count what the run itself injected into an ``Injected``: frames babbled, and the
signals sent to processes (``kill``, ``pause``: processes only), each at the cycle the
controller cues (``hil.bus.process_faults``).
"""

from __future__ import annotations

import json
import queue
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from contextlib import ExitStack
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Protocol

from hil.bus.babble import Babbler
from hil.bus.canlog import FrameLogger
from hil.bus.netns import PrivateNetns
from hil.bus.process_faults import ProcessFaults
from hil.bus.transport import BusConfig, open_bus
from hil.config.faults import PROCESS_FAULTS, Babble
from hil.config.loader import to_data
from hil.config.scenario import Scenario
from hil.errors import CraneHilError
from hil.plant.build import fmu_path
from hil.rundir.schema import RunDir
from hil.rundir.writer import READY_WAIT_S
from hil.runs.assembly import node_session
from hil.runs.children import Child, exit_text, node_command

Progress = Callable[[int, int], None] | None


# How long a node process may take to say "ready": its imports, its FMU, its bus (an emulated
# guest beside a CPU hog: tens of seconds). In lockstep a node also waits for its table
# writer before it says so (``hil.runs.assembly``), for up to READY_WAIT_S more.
NODE_READY_S = 60.0


def ready_timeout_s(mode: str) -> float:
    """How long the orchestrator waits for a node's "ready" in ``mode``."""
    return NODE_READY_S + (READY_WAIT_S if mode == "lockstep" else 0.0)


def note(text: str) -> None:
    """What the user should know while the run starts (scheduling got or refused)."""
    print(text, file=sys.stderr, flush=True)


def babbles(scenario: Scenario) -> list[Babble]:
    return [f for f in scenario.faults if isinstance(f, Babble)]


@dataclass
class Injected:
    """What the run itself injected, besides the nodes' buses: frames babbled (in all, and by
    each babbler in the scenario's order), the signals sent to processes, (process, signal
    name, cycle, run time [s]), and whether each process fault fired (by its place in the
    scenario's faults: ``hil.bus.process_faults.ProcessFaults.results``)."""

    babbled: int = 0
    signals: list = field(default_factory=list)
    babbled_by: list = field(default_factory=list)
    fired: dict = field(default_factory=dict)

    def into(self, scenario: Scenario, faults: dict) -> None:
        """Adds them to a summary's ``faults``: counted in ``injected`` (by process, kind),
        and each signal with its cycle and time in ``signals``."""
        injected = faults["injected"]
        if babbles(scenario):
            injected["babbler"] = {"babble": self.babbled}
        for process, name, _, _ in self.signals:
            kind = {"SIGKILL": "kill", "SIGSTOP": "pause"}.get(name)
            if kind:
                counts = injected.setdefault(process, {})
                counts[kind] = counts.get(kind, 0) + 1
        faults["signals"] = [{"process": p, "signal": n, "cycle": k, "t": t}
                             for p, n, k, t in self.signals]


class Lineup(Protocol):
    """The nodes of one run. Each ``start_*`` returns when its node is ready (raises
    ``StartInterrupted`` as soon as ``stopped`` is set, where a start can be waited for);
    ``failures`` collects what went wrong, one line each."""

    failures: list[str]

    def start_logger(self, stopped: threading.Event) -> None: ...

    def start_drive(self, stopped: threading.Event) -> None: ...

    def start_babbler(self, spec: Babble, stopped: threading.Event) -> None: ...

    def start_controller(self, stopped: threading.Event) -> None: ...

    def stop_controller(self) -> None:
        """Asks the controller for its stop sequence (called from a signal handler)."""

    def follow_controller(self) -> None:
        """Returns when the controller is done, its progress shown on the way."""

    def stop_babblers(self) -> None: ...

    def wait_drive(self, timeout_s: float) -> None:
        """Returns when the drive is done, or stops it after ``timeout_s``."""

    def stop(self) -> None:
        """Stops every node still running, the last started first (also after a failed
        start) and counts what they injected."""


class ProcessLineup:
    """The nodes as processes; ``with`` it to have the private network namespace."""

    def __init__(self, scenario: Scenario, bus: BusConfig, mode: str, out: Path,
                 recording_id: str | None, progress: Progress, injected: Injected):
        fmu_path()  # build once here, not in the drive process while the clock runs
        rd = RunDir(out)
        self.scenario, self.bus, self.out, self.frames = scenario, bus, out, rd.frames
        self.progress, self.injected = progress, injected
        rec_args = ["--recording-id", recording_id] if recording_id else ["--no-recording"]
        self.node_args = (str(rd.scenario), "--bus", str(rd.bus), "--mode", mode, "--out",
                          str(out), *rec_args)
        self.bus_args = ("--bus", str(rd.bus))
        self.failures: list[str] = []
        self.children: dict[str, list[Child]] = {}  # by name, in the order they started
        self.faults: ProcessFaults | None = None
        self.lockstep = mode == "lockstep"
        self.ready_s = ready_timeout_s(mode)
        self.t0_wall: float | None = None  # the controller's time zero, when it says so
        self.prefix: list[str] = []
        self._stack = ExitStack()

    def __enter__(self) -> ProcessLineup:
        if self.bus.private_netns:
            netns = self._stack.enter_context(PrivateNetns())
            self.prefix = netns.prefix
            for name in netns.deleted:
                note(f"deleted the network namespace {name}, left by a run that was killed")
        return self

    def __exit__(self, *exc) -> None:
        self._stack.close()

    def _start(self, name: str, args: tuple, stopped: threading.Event,
               timeout_s: float = NODE_READY_S, stdin: bool = False) -> dict:
        child = Child(name, node_command(self.prefix, *args), self.out, stdin=stdin)
        self.children.setdefault(name, []).append(child)
        return child.wait_for("ready", timeout_s, stopped)

    def _one(self, name: str) -> Child:
        return self.children[name][0]

    def start_logger(self, stopped: threading.Event) -> None:
        self._start("logger", ("log", *self.bus_args, "--out", str(self.frames)), stopped, 30)

    def start_drive(self, stopped: threading.Event) -> None:
        ready = self._start("drive", ("drive", *self.node_args), stopped, self.ready_s)
        note(f"drive: {ready.get('realtime')}")

    def start_babbler(self, spec: Babble, stopped: threading.Event) -> None:
        self._start("babbler", ("babble", *self.bus_args, "--spec", json.dumps(to_data(spec))),
                    stopped, stdin=True)

    def start_controller(self, stopped: threading.Event) -> None:
        sc = self.scenario
        signalled = any(isinstance(f, PROCESS_FAULTS) for f in sc.faults)
        ready = self._start("controller", ("controller", *self.node_args), stopped,
                            self.ready_s, stdin=signalled or bool(babbles(sc)))  # (cues)
        note(f"controller: {ready.get('realtime')}")
        if signalled:
            self.faults = ProcessFaults({n: self._one(n).proc for n in
                                         ("drive", "controller", "logger")}, sc.faults,
                                        sc.period_s, sc.n_cycles)

    def _cue(self, k: int) -> None:
        """The controller is at cycle ``k``: the signals due, the babblers told the run's time
        (a window's edge), then (lockstep) on it goes."""
        if self.faults is not None:
            self.faults.at_cycle(k)
        for babbler in self.children.get("babbler", []):
            babbler.tell(repr(k * self.scenario.period_s))
        if self.lockstep:
            self._one("controller").tell("go")

    def stop_controller(self) -> None:
        self._one("controller").signal(signal.SIGTERM)

    def follow_controller(self) -> None:
        ctrl = self._one("controller")
        limit = time.monotonic() + 120 + 20 * self.scenario.run.duration_s
        while True:
            try:
                item = ctrl.lines.get(timeout=max(0.0, limit - time.monotonic()))
            except queue.Empty:
                self.failures.append("controller: no progress before the time limit")
                break
            if item is None or "done" in item:
                break
            if "started" in item and self.t0_wall is None:
                self._started(item["started"])
            if "cue" in item:
                self._cue(item["cue"])
            if "progress" in item and self.progress is not None:
                self.progress(*item["progress"])
        code = ctrl.proc.wait()
        if code != 0 and "outcome" not in ctrl.done:  # an outcome is not a failure
            self.failures.append(f"controller {exit_text(code)}: {ctrl.first_error()}")

    def _started(self, t0_wall: float) -> None:
        """Time zero: the babblers are told."""
        self.t0_wall = t0_wall
        for babbler in self.children.get("babbler", []):
            babbler.tell(repr(t0_wall))

    def wait_drive(self, timeout_s: float) -> None:
        drive = self._one("drive")
        try:
            code = drive.proc.wait(timeout_s)
            if code != 0:
                self.failures.append(f"drive {exit_text(code)}: {drive.first_error()}")
        except subprocess.TimeoutExpired:
            self.failures.append("drive did not finish: stopped")

    def stop_babblers(self) -> None:
        babblers = self.children.pop("babbler", [])
        for babbler in reversed(babblers):
            self._stop_child(babbler)
        if babblers:
            self.injected.babbled_by = [b.done.get("sent", 0) for b in babblers]

    def stop(self) -> None:
        if self.faults is not None:
            self.faults.stop()
            self.injected.signals += self.faults.sent
            self.injected.fired = self.faults.results()
            self.faults = None
        self.stop_babblers()
        for name in ("controller", "drive", "logger"):
            for child in self.children.pop(name, []):
                self._stop_child(child)

    def _stop_child(self, child: Child) -> None:
        code = child.stop()
        if child.name in ("logger", "babbler") and code not in (0, -15):
            self.failures.append(f"{child.name} {exit_text(code)}: {child.first_error()}")
        if child.name == "logger" and (dropped := child.done.get("dropped")):
            self.failures.append(f"logger: the kernel dropped {dropped} frame(s) it could not "
                                 "take in time (its receive buffer was full): frames.blf "
                                 "lacks them")
        if child.name == "babbler":
            self.injected.babbled += child.done.get("sent", 0)


class ThreadLineup:
    """The virtual bus: every node a thread of this process; ``with`` it to have the buses
    open (a channel of this run's own) and the nodes' sessions finished at the end."""

    REALTIME = "threads (virtual bus)"

    def __init__(self, scenario: Scenario, bus: BusConfig, mode: str, out: Path,
                 recording_id: str | None, progress: Progress, injected: Injected):
        self.scenario, self.mode, self.out = scenario, mode, out
        self.recording_id, self.progress, self.injected = recording_id, progress, injected
        self.bus = replace(bus, channel=f"{bus.channel}-{id(out)}-{time.monotonic_ns()}")
        self.failures: list[str] = []
        self.threads: dict[str, threading.Thread] = {}
        self.babblers: list[tuple[Babbler, threading.Thread]] = []
        self.stop_babble = threading.Event()
        self.logger: FrameLogger | None = None
        self.drive = self.ctrl = None  # the nodes, once their sessions are open
        self._stack = ExitStack()

    def __enter__(self) -> ThreadLineup:
        self.b_log = self._stack.enter_context(open_bus(self.bus, precise_delivery=False))
        self.b_drive, self.b_ctrl = (self._stack.enter_context(open_bus(self.bus))
                                     for _ in range(2))
        return self

    def __exit__(self, *exc) -> None:
        self._stack.close()

    def _guarded(self, name: str, fn: Callable[[], None]) -> None:
        try:
            fn()
        except Exception as exc:  # noqa: BLE001 - reported as a failure of that node
            self.failures.append(f"{name}: {exc.__class__.__name__}: {exc}")

    def _thread(self, name: str, fn: Callable[[], None]) -> None:
        self.threads[name] = threading.Thread(target=self._guarded, args=(name, fn), daemon=True)
        self.threads[name].start()

    def _session(self, role: str, bus, **options):
        """The node's session, whose end (its files closed) is a failure of that node if it
        raises (a disk that filled), as a node process's would be."""
        self._stack.push(lambda *exc: self._ended(role, exc[1]))  # exits after the session
        return self._stack.enter_context(node_session(
            role, self.scenario, bus, self.mode, self.out, realtime=self.REALTIME,
            recording_id=self.recording_id, **options))

    def _ended(self, role: str, exc: BaseException | None) -> bool:
        if isinstance(exc, CraneHilError):
            self.failures.append(f"{role}: {exc}")
            return True  # reported: the other nodes' sessions still end
        return False

    def start_logger(self, stopped: threading.Event) -> None:
        self.logger = FrameLogger(self.b_log, RunDir(self.out).frames)
        self._thread("logger", self.logger.run)

    def start_drive(self, stopped: threading.Event) -> None:
        self.drive = self._session("drive", self.b_drive)
        self._thread("drive", self.drive.run)

    def start_babbler(self, spec: Babble, stopped: threading.Event) -> None:
        babbler = Babbler(self._stack.enter_context(open_bus(self.bus)), spec, self._run_time)
        thread = threading.Thread(target=babbler.run, args=(self.stop_babble,), daemon=True)
        thread.start()
        self.babblers.append((babbler, thread))

    def start_controller(self, stopped: threading.Event) -> None:
        self.ctrl = self._session("controller", self.b_ctrl, progress=self.progress)

    def _run_time(self) -> float:
        return self.ctrl.t if self.ctrl is not None and self.ctrl.started else -1.0

    def stop_controller(self) -> None:
        self.ctrl.stop_requested.set()

    def follow_controller(self) -> None:
        self._guarded("controller", self.ctrl.run)

    def wait_drive(self, timeout_s: float) -> None:
        self._join("drive", timeout_s)

    def _join(self, name: str, timeout_s: float) -> None:
        """Joins the node's thread; one still running after ``timeout_s`` is stopped."""
        thread = self.threads.pop(name, None)
        if thread is None:
            return
        thread.join(timeout_s)
        if thread.is_alive():
            (self.drive.stop_event if name == "drive" else self.logger.stop).set()
            thread.join(5)

    def stop_babblers(self) -> None:
        self.stop_babble.set()
        for _, thread in self.babblers:
            thread.join(2.0)
        self.injected.babbled = sum(b.sent for b, _ in self.babblers)
        self.injected.babbled_by = [b.sent for b, _ in self.babblers]

    def stop(self) -> None:
        self.stop_babblers()
        self._join("drive", 0)
        self._join("logger", 0)
