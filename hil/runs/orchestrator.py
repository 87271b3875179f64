"""``crane-hil run``: sets up the bus, starts the drive, the controller and the bus logger,
shows progress, and collects both sides into the run directory.

- ``virtual`` bus: the three nodes are threads of this process (fast tests);
- ``udp_multicast`` with ``private_netns``: a network namespace is created for the run and
  the three processes run inside it (``ip netns exec``), so the multicast stays there;
- ``socketcan``: three processes on the interface (vcan0, or a real can0).

With ``bus.bitrate`` set, the frames of one cycle (as ``configs/crane.dbc`` defines them,
worst-case stuffing) are first checked against the period (``hil.bus.load``): a bitrate that
cannot carry them stops the run before anything starts; above 70 % load the run is warned.

The run directory gets ``scenario.yaml`` and ``bus.yaml`` (exactly what ran), ``frames.blf``
(every frame), the nodes' files (``drive.arrow``, ``controller.arrow``, streamed while they
run, their events and counters), and at the end ``signals.csv`` and ``summary.json``.
"""

from __future__ import annotations

import json
import queue
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from contextlib import ExitStack
from dataclasses import dataclass, replace
from pathlib import Path

from hil.bus.canlog import FrameLogger
from hil.bus.load import WARN_LOAD, check_bitrate
from hil.canopen.dbc import cycle_frames
from hil.canopen.network import load_network
from hil.bus.netns import PrivateNetns
from hil.bus.transport import BusConfig, NodeBus
from hil.config.loader import dump_yaml
from hil.config.scenario import Scenario
from hil.errors import RecordingError, RunError
from hil.plant.build import fmu_path
from hil.recording.rrd import merge_recordings
from hil.rundir.files import write_run
from hil.rundir.schema import NODES, RunDir, Table
from hil.rundir.summary import hil_summary
from hil.runs.assembly import new_recording_id, node_session

MODES = ("lockstep", "realtime")


@dataclass
class HilResult:
    signals: Table
    summary: dict
    out: Path


class _Child:
    """A node process whose JSON-line stdout is read by a thread into a queue."""

    def __init__(self, name: str, cmd: list[str], out: Path):
        self.name = name
        self.lines: queue.Queue = queue.Queue()
        self.stderr_path = RunDir(out).stderr(name)
        self._stderr = open(self.stderr_path, "w")
        self.proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=self._stderr,
                                     stdin=subprocess.DEVNULL, text=True, bufsize=1)
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        for line in self.proc.stdout:
            try:
                self.lines.put(json.loads(line))
            except json.JSONDecodeError:
                self.lines.put({"text": line.rstrip()})
        self.lines.put(None)

    def wait_for(self, key: str, timeout_s: float) -> dict:
        deadline = time.monotonic() + timeout_s
        while (remaining := deadline - time.monotonic()) > 0:
            try:
                item = self.lines.get(timeout=remaining)
            except queue.Empty:
                break
            if item is None:
                break
            if key in item:
                return item
        raise RunError(f"the {self.name} process did not report {key!r} "
                       f"(exit code {self.proc.poll()}): {self.last_error()}")

    def last_error(self) -> str:
        if not self._stderr.closed:
            self._stderr.flush()
        lines = [ln for ln in self.stderr_path.read_text().splitlines() if ln.strip()]
        return lines[-1].removeprefix("error: ") if lines else "no message"

    def stop(self, timeout_s: float = 5.0) -> int:
        if self.proc.poll() is None:
            self.proc.terminate()
        try:
            code = self.proc.wait(timeout_s)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            code = self.proc.wait()
        self._reader.join(1.0)
        self._stderr.close()
        return code


def _note(text: str) -> None:
    """What the user should know while the run starts (scheduling got or refused)."""
    print(text, file=sys.stderr, flush=True)


def _node_cmd(prefix: list[str], *args: str) -> list[str]:
    return [*prefix, sys.executable, "-m", "hil.cli", *args]


def _run_processes(scenario: Scenario, bus: BusConfig, mode: str, out: Path,
                   progress: Callable[[int, int], None] | None,
                   recording_id: str | None) -> list[str]:
    fmu_path()  # build once here, not in the drive process while the clock runs
    failures = []
    rd = RunDir(out)
    scen, busf = str(rd.scenario), str(rd.bus)
    rec_args = ["--recording-id", recording_id] if recording_id else ["--no-recording"]
    duration = scenario.run.duration_s
    with ExitStack() as stack:
        prefix = stack.enter_context(PrivateNetns()).prefix if bus.private_netns else []
        children = []
        try:
            logger = _Child("logger", _node_cmd(prefix, "log", "--bus", busf, "--out",
                                                str(rd.frames)), out)
            children.append(logger)
            logger.wait_for("ready", 30)
            drive = _Child("drive", _node_cmd(prefix, "drive", scen, "--bus", busf, "--mode",
                                              mode, "--out", str(out), *rec_args), out)
            children.append(drive)
            ready = drive.wait_for("ready", 60)
            _note(f"drive: {ready.get('realtime')}")
            ctrl = _Child("controller", _node_cmd(prefix, "controller", scen, "--bus", busf,
                                                  "--mode", mode, "--out", str(out),
                                                  *rec_args), out)
            children.append(ctrl)
            ready = ctrl.wait_for("ready", 60)
            _note(f"controller: {ready.get('realtime')}")
            limit = time.monotonic() + 120 + 20 * duration
            while True:
                try:
                    item = ctrl.lines.get(timeout=max(0.0, limit - time.monotonic()))
                except queue.Empty:
                    failures.append("controller: no progress before the time limit")
                    break
                if item is None or "done" in item:
                    break
                if "progress" in item and progress is not None:
                    progress(*item["progress"])
            code = ctrl.proc.wait()
            if code != 0:
                failures.append(f"controller exited with {code}: {ctrl.last_error()}")
            try:
                code = drive.proc.wait(10 + duration)
                if code != 0:
                    failures.append(f"drive exited with {code}: {drive.last_error()}")
            except subprocess.TimeoutExpired:
                failures.append("drive did not finish: stopped")
        finally:
            for child in reversed(children):
                code = child.stop()
                if child.name == "logger" and code not in (0, -15):
                    failures.append(f"logger exited with {code}: {child.last_error()}")
    return failures


def _run_threads(scenario: Scenario, bus: BusConfig, mode: str, out: Path,
                 progress: Callable[[int, int], None] | None,
                 recording_id: str | None) -> list[str]:
    """The virtual bus: all three nodes in this process, one thread each."""
    rd = RunDir(out)
    bus = replace(bus, channel=f"{bus.channel}-{id(out)}-{time.monotonic_ns()}")
    failures: list[str] = []
    realtime = "threads (virtual bus)"
    with ExitStack() as stack:
        b_log = stack.enter_context(NodeBus(bus, precise_delivery=False))
        b_drive, b_ctrl = (stack.enter_context(NodeBus(bus)) for _ in range(2))
        logger = FrameLogger(b_log, rd.frames)
        drive = stack.enter_context(node_session("drive", scenario, b_drive, mode, out,
                                                 realtime=realtime,
                                                 recording_id=recording_id))
        ctrl = stack.enter_context(node_session("controller", scenario, b_ctrl, mode, out,
                                                realtime=realtime, recording_id=recording_id,
                                                progress=progress))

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
        threads[1].join(10 + scenario.run.duration_s)
        if threads[1].is_alive():
            drive.stop_event.set()
            threads[1].join(5)
        logger.stop.set()
        threads[0].join(5)
    return failures


def run_hil(scenario: Scenario, bus: BusConfig, mode: str, out: Path,
            progress: Callable[[int, int], None] | None = None,
            record: bool = True) -> HilResult:
    """Runs the scenario over CAN; raises RunError (after writing what it has) on failure,
    and BusLoadError, before anything runs, when ``bus.bitrate`` cannot carry a cycle."""
    if mode not in MODES:
        raise RunError(f"mode must be one of {', '.join(MODES)}, not {mode!r}")
    if bus.bitrate is not None:  # a real bus, or an emulated one that is wire-timed
        frames = cycle_frames(load_network(scenario.network))
        load, text = check_bitrate(frames, scenario.controller.period_s, bus.bitrate)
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
    failures = runner(scenario, bus, mode, out, progress,
                      new_recording_id() if record else None)
    wall = time.monotonic() - wall0
    if record:
        try:  # one recording of both sides; also repairs a file cut short by SIGKILL
            merge_recordings([rd.node_recording(n) for n in NODES], rd.recording)
        except RecordingError as exc:
            failures.append(f"recording: cannot merge the nodes' recordings: {exc}")
    signals, summary = hil_summary(out, scenario, mode=mode, bus=bus.name, wall_s=wall,
                                   failures=failures)
    write_run(out, signals, summary)
    if failures:
        raise RunError("; ".join(failures) + f" (partial results in {out})")
    return HilResult(signals, summary, out)
