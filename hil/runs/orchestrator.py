"""``crane-hil run``: sets up the bus, starts the drive, the controller and the bus logger,
shows progress, and collects both sides into the run directory.

- ``virtual`` bus: the three nodes are threads of this process (fast tests);
- ``udp_multicast`` with ``private_netns``: a network namespace is created for the run and
  the three processes run inside it (``ip netns exec``), so the multicast stays there; a
  namespace that a killed run left behind is deleted first;
- ``socketcan``: three processes on the interface (vcan0, or a real can0).

With ``bus.bitrate`` set, the frames of one cycle (as the network file defines them,
worst-case stuffing) are first checked against the period (``hil.bus.load``): a bitrate that
cannot carry them stops the run before anything starts; above 70 % load the run is warned.

Faults of the scenario (``faults:``): the frame faults act on each node's bus (the
assembly wraps it); a babbling node runs as a process (a thread on the virtual bus), started
before time zero and babbling in its window of the controller's time; ``kill`` and ``pause``
signal a process at their time (not on the virtual bus, whose nodes are threads). The
summary counts what they injected in ``faults.injected`` (``babbler``: frames sent; per
process: kills, pauses) and lists each signal with its time in ``faults.signals``.

Ctrl-C or SIGTERM stop the run in order: the controller first (its stop sequence), then the
drive, the logger; every file is flushed and the summary says ``interrupted``. During the
start-up nothing more is started, and the drive is not enabled.

The run directory gets ``scenario.yaml`` and ``bus.yaml`` (exactly what ran), ``frames.blf``
(every frame), the nodes' files (``drive.arrow``, ``controller.arrow``, streamed while they
run, their events and counters), and at the end ``signals.csv`` and ``summary.json``, whose
``run.outcome`` says how the run ended.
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

from hil.bus.babble import Babbler
from hil.bus.canlog import FrameLogger
from hil.bus.load import WARN_LOAD, check_bitrate
from hil.bus.netns import PrivateNetns
from hil.bus.process_faults import ProcessFaults
from hil.bus.transport import BusConfig, open_bus
from hil.canopen.dbc import cycle_frames
from hil.canopen.network import load_network
from hil.config.faults import PROCESS_FAULTS, Babble, kind_name
from hil.config.loader import dump_yaml, to_data
from hil.config.scenario import Scenario, hil_problems, memory_problems
from hil.errors import ConfigError, RecordingError, RunError, StartInterrupted
from hil.plant.build import fmu_path
from hil.recording.rrd import merge_recordings
from hil.rundir.files import write_run
from hil.rundir.machine import node_timing
from hil.rundir.schema import NODES, RunDir, Table
from hil.rundir.summary import control_effect, hil_summary
from hil.runs.assembly import new_recording_id, node_session
from hil.runs.children import Child, Interrupts, exit_text, node_command
from hil.runs.machine import MachineSampler, machine_summary
from hil.runs.mil import run_mil

MODES = ("lockstep", "realtime")


@dataclass
class HilResult:
    signals: Table
    summary: dict
    out: Path

    @property
    def outcome(self) -> str:
        return self.summary["run"]["outcome"]


def _note(text: str) -> None:
    """What the user should know while the run starts (scheduling got or refused)."""
    print(text, file=sys.stderr, flush=True)


def _babbles(scenario: Scenario) -> list[Babble]:
    return [f for f in scenario.faults if isinstance(f, Babble)]


@dataclass
class Injected:
    """What the run itself injected, besides the nodes' buses: frames babbled, and the
    signals sent to processes, (process, signal name, run time [s])."""

    babbled: int = 0
    signals: list = field(default_factory=list)

    def into(self, scenario: Scenario, faults: dict) -> None:
        """Adds them to a summary's ``faults``: counted in ``injected`` (by process, kind),
        and each signal with its time in ``signals``."""
        injected = faults["injected"]
        if _babbles(scenario):
            injected["babbler"] = {"babble": self.babbled}
        for process, name, _ in self.signals:
            kind = {"SIGKILL": "kill", "SIGSTOP": "pause"}.get(name)
            if kind:
                counts = injected.setdefault(process, {})
                counts[kind] = counts.get(kind, 0) + 1
        faults["signals"] = [{"process": p, "signal": n, "t": t} for p, n, t in self.signals]


def _run_processes(scenario: Scenario, bus: BusConfig, mode: str, out: Path,
                   progress: Callable[[int, int], None] | None,
                   recording_id: str | None, interrupts: Interrupts,
                   injected: Injected) -> list[str]:
    fmu_path()  # build once here, not in the drive process while the clock runs
    failures = []
    rd = RunDir(out)
    scen, busf = str(rd.scenario), str(rd.bus)
    rec_args = ["--recording-id", recording_id] if recording_id else ["--no-recording"]
    duration = scenario.run.duration_s
    with ExitStack() as stack:
        prefix = []
        if bus.private_netns:
            netns = stack.enter_context(PrivateNetns())
            prefix = netns.prefix
            for name in netns.deleted:
                _note(f"deleted the network namespace {name}, left by a run that was killed")
        children: list[Child] = []
        faults: list[ProcessFaults] = []
        t0 = {"wall": None}  # the controller's time zero, when it says so

        def run_time() -> float:
            return time.monotonic() - t0["wall"] if t0["wall"] is not None else -1.0

        stopped = interrupts.requested  # a stop during the start-up starts nothing more
        try:
            logger = Child("logger", node_command(prefix, "log", "--bus", busf, "--out",
                                                  str(rd.frames)), out)
            children.append(logger)
            logger.wait_for("ready", 30, stopped)
            drive = Child("drive", node_command(prefix, "drive", scen, "--bus", busf, "--mode",
                                                mode, "--out", str(out), *rec_args), out)
            children.append(drive)
            _note(f"drive: {drive.wait_for('ready', 60, stopped).get('realtime')}")
            # ready before the controller starts, so that a window from 0 s loses nothing
            babblers = [Child("babbler", node_command(prefix, "babble", "--bus", busf,
                                                      "--spec", json.dumps(to_data(spec))),
                              out, stdin=True) for spec in _babbles(scenario)]
            children.extend(babblers)
            for babbler in babblers:
                babbler.wait_for("ready", 60, stopped)
            ctrl = Child("controller", node_command(prefix, "controller", scen, "--bus", busf,
                                                    "--mode", mode, "--out", str(out),
                                                    *rec_args), out)
            children.append(ctrl)
            _note(f"controller: {ctrl.wait_for('ready', 60, stopped).get('realtime')}")
            interrupts.on_stop(lambda: ctrl.signal(signal.SIGTERM))
            for child in (drive, ctrl, logger):
                pf = ProcessFaults(child.name, child.proc, scenario.faults, run_time)
                if pf:
                    faults.append(pf)
            limit = time.monotonic() + 120 + 20 * duration
            while True:
                try:
                    item = ctrl.lines.get(timeout=max(0.0, limit - time.monotonic()))
                except queue.Empty:
                    failures.append("controller: no progress before the time limit")
                    break
                if item is None or "done" in item:
                    break
                if "started" in item and t0["wall"] is None:
                    t0["wall"] = item["started"]
                    for pf in faults:
                        pf.start()
                    for babbler in babblers:
                        babbler.tell(repr(t0["wall"]))
                if "progress" in item and progress is not None:
                    progress(*item["progress"])
            code = ctrl.proc.wait()
            if code != 0 and "outcome" not in ctrl.done:  # an outcome is not a failure
                failures.append(f"controller {exit_text(code)}: {ctrl.last_error()}")
            try:
                code = drive.proc.wait(10 + duration)
                if code != 0:
                    failures.append(f"drive {exit_text(code)}: {drive.last_error()}")
            except subprocess.TimeoutExpired:
                failures.append("drive did not finish: stopped")
        except StartInterrupted:
            pass  # what started is stopped below; the summary says interrupted
        finally:
            for pf in faults:
                pf.stop()
                injected.signals += [(pf.process, name, t) for t, name in pf.sent]
            for child in reversed(children):
                code = child.stop()
                if child.name in ("logger", "babbler") and code not in (0, -15):
                    failures.append(f"{child.name} {exit_text(code)}: {child.last_error()}")
                if child.name == "babbler":
                    injected.babbled += child.done.get("sent", 0)
    return failures


def _run_threads(scenario: Scenario, bus: BusConfig, mode: str, out: Path,
                 progress: Callable[[int, int], None] | None,
                 recording_id: str | None, interrupts: Interrupts,
                 injected: Injected) -> list[str]:
    """The virtual bus: all three nodes in this process, one thread each."""
    rd = RunDir(out)
    bus = replace(bus, channel=f"{bus.channel}-{id(out)}-{time.monotonic_ns()}")
    failures: list[str] = []
    realtime = "threads (virtual bus)"
    with ExitStack() as stack:
        b_log = stack.enter_context(open_bus(bus, precise_delivery=False))
        b_drive, b_ctrl = (stack.enter_context(open_bus(bus)) for _ in range(2))
        logger = FrameLogger(b_log, rd.frames)
        drive = stack.enter_context(node_session("drive", scenario, b_drive, mode, out,
                                                 realtime=realtime,
                                                 recording_id=recording_id))
        ctrl = stack.enter_context(node_session("controller", scenario, b_ctrl, mode, out,
                                                realtime=realtime, recording_id=recording_id,
                                                progress=progress))
        interrupts.on_stop(ctrl.stop_requested.set)
        stop_babble = threading.Event()
        babblers = [Babbler(stack.enter_context(open_bus(bus)), spec,
                            lambda: ctrl.t if ctrl.started else -1.0)
                    for spec in _babbles(scenario)]
        babble_threads = [threading.Thread(target=b.run, args=(stop_babble,), daemon=True)
                          for b in babblers]
        for th in babble_threads:
            th.start()

        def guarded(name, fn):
            try:
                fn()
            except Exception as exc:  # noqa: BLE001 - reported as a failure of that node
                failures.append(f"{name}: {exc.__class__.__name__}: {exc}")

        threads = [threading.Thread(target=guarded, args=(n, f), daemon=True)
                   for n, f in (("logger", logger.run), ("drive", drive.run))]
        for th in threads:
            th.start()
        guarded("controller", ctrl.run)
        stop_babble.set()
        for th in babble_threads:
            th.join(2.0)
        injected.babbled = sum(b.sent for b in babblers)
        threads[1].join(10 + scenario.run.duration_s)
        if threads[1].is_alive():
            drive.stop_event.set()
            threads[1].join(5)
        logger.stop.set()
        threads[0].join(5)
    return failures


def check_run(scenario: Scenario, bus: BusConfig) -> tuple[float, str] | None:
    """What must hold before anything runs: a scenario a HIL run can carry out, faults the bus
    can inject (raise ``ConfigError``), and a bitrate that carries a cycle (``BusLoadError``).
    Returns the load of one cycle's frames at ``bus.bitrate`` and its one-line description
    (None for a bus without a bitrate). ``crane-hil run`` calls it before it touches the run
    directory."""
    if problems := hil_problems(scenario):
        raise ConfigError("scenario", problems)
    signalled = [kind_name(f) for f in scenario.faults if isinstance(f, PROCESS_FAULTS)]
    if signalled and bus.interface == "virtual":  # its nodes are threads of this process
        raise ConfigError("faults", [f"process faults ({', '.join(sorted(set(signalled)))}) "
                                     "signal the nodes' processes: not on the virtual bus, "
                                     "whose nodes are threads"])
    if bus.bitrate is None:  # a real bus has one; an emulated bus only when wire-timed
        return None
    frames = cycle_frames(load_network(scenario.network))
    return check_bitrate(frames, scenario.controller.period_s, bus.bitrate)


def lockstep_reference(scenario: Scenario, control: dict) -> dict:
    """The control effect of real time: the run's control metrics next to the lockstep run's
    of the same scenario. A lockstep run equals the MIL run bit for bit, so the in-process MIL
    run (about 20 us a cycle) stands in for it; one that would not fit in memory is left out
    and says so."""
    problems = memory_problems(scenario, mil=True)
    if problems:
        return {"lockstep_reference": {"source": "none", "reason": problems[0]}}
    t0 = time.perf_counter()
    reference = run_mil(scenario, fmu_path()).summary["control"]
    return {"lockstep_reference": {"source": "MIL run of the same scenario (a lockstep run "
                                             "equals it bit for bit)",
                                   "wall_s": time.perf_counter() - t0, "control": reference},
            "control_effect": control_effect(control, reference) if control else {}}


def run_hil(scenario: Scenario, bus: BusConfig, mode: str, out: Path,
            progress: Callable[[int, int], None] | None = None,
            record: bool = True) -> HilResult:
    """Runs the scenario over CAN and writes the run directory; ``summary["run"]["outcome"]``
    says how it ended (``completed`` only if nothing went wrong). Raises ``BusLoadError``,
    before anything runs, when ``bus.bitrate`` cannot carry a cycle, and ``RunError`` when
    the run could not start."""
    if mode not in MODES:
        raise RunError(f"mode must be one of {', '.join(MODES)}, not {mode!r}")
    if (checked := check_run(scenario, bus)) is not None:
        load, text = checked
        _note(f"{'warning: ' if load > WARN_LOAD else ''}{bus.name}: {text}")
    rd = RunDir(out)
    out = rd.path
    out.mkdir(parents=True, exist_ok=True)
    for stale in rd.results():
        stale.unlink(missing_ok=True)
    dump_yaml(scenario, rd.scenario)
    dump_yaml(bus, rd.bus)
    wall0 = time.monotonic()
    runner = _run_threads if bus.interface == "virtual" else _run_processes
    injected = Injected()
    with Interrupts() as interrupts:
        with MachineSampler() as machine:
            failures = runner(scenario, bus, mode, out, progress,
                              new_recording_id() if record else None, interrupts, injected)
        wall = time.monotonic() - wall0
        parts = [rd.node_recording(n) for n in NODES]
        recorded = any(p.exists() and p.stat().st_size for p in parts)
        if record and (recorded or not interrupts.signal_name):  # else stopped before any
            try:  # one recording of both sides; also repairs a file cut short by SIGKILL
                merge_recordings(parts, rd.recording)
            except RecordingError as exc:
                failures.append(f"recording: cannot merge the nodes' recordings: {exc}")
        signals, summary = hil_summary(out, scenario, mode=mode, bus=bus.name, wall_s=wall,
                                       failures=failures,
                                       interrupted=interrupts.signal_name)
        injected.into(scenario, summary["faults"])
        gaps, loop, events = node_timing(out)
        summary["machine"] = machine_summary(machine.result(summary["run"].get("realtime")),
                                             gaps, loop[0] if loop else None, events)
        if "realtime" in summary:
            summary["realtime"].update(lockstep_reference(scenario, summary["control"]))
        write_run(out, signals, summary)
    return HilResult(signals, summary, out)
