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

Faults of the scenario (``faults:``), each on the run's clock (cycle k of the master's SYNC
since time zero, ``hil.bus.run_clock``): the frame faults act on each node's bus (the
assembly wraps it); a babbling node runs as a process (a thread on the virtual bus), started
before time zero and babbling in its window, whose edges the controller cues; ``kill`` and
``pause`` signal a process at the cycle the controller cues (``hil.bus.process_faults``; not
on the virtual bus, whose nodes are threads). The summary counts what they injected in
``faults.injected`` (``babbler``: frames sent; per process: kills, pauses), lists each signal
with its cycle and time in ``faults.signals``, and every fault of the scenario with whether
and when it fired in ``faults.list`` (``hil.rundir.fault_list``): a run with a fault that did
not fire is not ``completed``.

Ctrl-C or SIGTERM stop the run in order: the controller first (its stop sequence), then the
drive, the logger; every file is flushed and the summary says ``interrupted``. During the
start-up nothing more is started, and the drive is not enabled.

The run directory gets ``scenario.yaml`` and ``bus.yaml`` (exactly what ran), ``frames.blf``
(every frame), the nodes' files (``drive.arrow``, ``controller.arrow``, streamed while they
run, their events and counters), and at the end ``signals.csv`` and ``summary.json``, whose
``run.outcome`` says how the run ended.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from contextlib import nullcontext
from dataclasses import dataclass
from pathlib import Path

from hil.bus.load import WARN_LOAD, check_bitrate
from hil.bus.transport import BusConfig
from hil.canopen.dbc import cycle_frames
from hil.canopen.network import load_network
from hil.config.faults import PROCESS_FAULTS, kind_name
from hil.config.loader import dump_yaml
from hil.config.scenario import MIL_BYTES_PER_CYCLE, Scenario, hil_problems, memory_problems
from hil.errors import ConfigError, CraneHilError, RunError, StartInterrupted
from hil.plant.build import fmu_path
from hil.plant.fmu import check_scenario_plant
from hil.rundir.fault_list import after_the_end, fault_list, judge, taken_on_buses
from hil.rundir.files import write_json, write_run
from hil.rundir.machine import node_timing
from hil.rundir.schema import SIGNALS, RunDir, Table
from hil.rundir.space import Reservation
from hil.rundir.summary import control_effect, hil_summary
from hil.runs.assembly import new_recording_id
from hil.runs.children import Interrupts
from hil.runs.lineup import Injected, Lineup, ProcessLineup, ThreadLineup, babbles, note
from hil.runs.machine import MachineSampler, machine_summary
from hil.runs.mil import run_mil

MODES = ("lockstep", "realtime")
CSV_BYTES_PER_VALUE = 25  # "%.17g" and its comma: at most 24 characters and 1
SUMMARY_BYTES = 1 << 20   # about 20 kB today
# What the end of a run may hold for its lockstep reference: about 53 s at 1 kHz.
REFERENCE_LIMIT_BYTES = 160 * 10**6


@dataclass
class HilResult:
    signals: Table
    summary: dict
    out: Path

    @property
    def outcome(self) -> str:
        return self.summary["run"]["outcome"]


def _choreograph(lineup: Lineup, scenario: Scenario, interrupts: Interrupts,
                 results_room: Reservation) -> list[str]:
    """One run, whatever its nodes are: the logger, the drive, the babblers and the controller
    start in that order, each ready before the next (the babblers before the controller, so
    that a window from 0 s loses nothing); the controller is followed to its end, the
    babblers stop with it (they babble in its time), the drive is waited for, and whatever
    still runs is stopped, the last started first. A stop during the start-up starts nothing
    more. The room of the run's results is held once the drive has its own (a disk too small
    for the run names the drive's data first) and before anything moves. Returns the
    failures, one line each."""
    stopped = interrupts.requested
    try:
        lineup.start_logger(stopped)
        lineup.start_drive(stopped)
        results_room.hold()
        for spec in babbles(scenario):
            lineup.start_babbler(spec, stopped)
        lineup.start_controller(stopped)
        interrupts.on_stop(lineup.stop_controller)
        lineup.follow_controller()
        lineup.stop_babblers()
        lineup.wait_drive(10 + scenario.run.duration_s)
    except StartInterrupted:
        pass  # what started is stopped below; the summary says interrupted
    finally:
        lineup.stop()
    return lineup.failures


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
    run (about 20 us a cycle) stands in for it. It holds every cycle in memory
    (``MIL_BYTES_PER_CYCLE``), in this process: one over ``REFERENCE_LIMIT_BYTES`` is left out
    and says so, so that the end of a long run stays within the orchestrator's bound (a
    10-minute run's reference would take 1.8 GB; a 1-minute one took 120 MB here)."""
    problems = memory_problems(scenario, mil=True)
    need = scenario.n_cycles * MIL_BYTES_PER_CYCLE
    if not problems and need > REFERENCE_LIMIT_BYTES:
        problems = [f"a MIL run of {scenario.n_cycles} cycles would take {need / 1e6:.0f} MB "
                    f"in the orchestrator, over the {REFERENCE_LIMIT_BYTES / 1e6:.0f} MB it "
                    "keeps for a reference (run `crane-hil mil` on the scenario instead)"]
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
            record: bool = True, interrupts: Interrupts | None = None) -> HilResult:
    """Runs the scenario over CAN and writes the run directory; ``summary["run"]["outcome"]``
    says how it ended (``completed`` only if nothing went wrong). Raises ``BusLoadError``,
    before anything runs, when ``bus.bitrate`` cannot carry a cycle, and ``RunError`` when
    the run could not start. ``interrupts``: the caller's, entered already (a stop it noted
    before the run stops the run's start-up); else the run handles the signals itself."""
    if mode not in MODES:
        raise RunError(f"mode must be one of {', '.join(MODES)}, not {mode!r}")
    check_scenario_plant(scenario)
    if (checked := check_run(scenario, bus)) is not None:
        load, text = checked
        note(f"{'warning: ' if load > WARN_LOAD else ''}{bus.name}: {text}")
    for text in after_the_end(scenario.faults, scenario.period_s, scenario.n_cycles):
        note(f"warning: {text}")
    rd = RunDir(out)
    out = rd.path
    out.mkdir(parents=True, exist_ok=True)
    for stale in rd.results():
        stale.unlink(missing_ok=True)
    dump_yaml(scenario, rd.scenario)
    dump_yaml(bus, rd.bus)
    results_bytes = SUMMARY_BYTES + CSV_BYTES_PER_VALUE * len(SIGNALS.columns) * (
        scenario.n_cycles + 1)
    wall0 = time.monotonic()
    lineup_of = ThreadLineup if bus.interface == "virtual" else ProcessLineup
    injected = Injected()
    signals = Interrupts() if interrupts is None else nullcontext(interrupts)
    with Reservation(out, "results", results_bytes, "signals and summary",
                     held=False) as results_room, signals as interrupts:
        with MachineSampler() as machine, lineup_of(
                scenario, bus, mode, out, new_recording_id() if record else None, progress,
                injected) as lineup:
            failures = _choreograph(lineup, scenario, interrupts, results_room)
        wall = time.monotonic() - wall0
        signals, summary = hil_summary(out, scenario, mode=mode, bus=bus.name, wall_s=wall,
                                       failures=failures,
                                       interrupted=interrupts.signal_name)
        injected.into(scenario, summary["faults"])
        summary["faults"]["list"] = listed = fault_list(
            scenario.faults, scenario.period_s, scenario.n_cycles, summary["run"]["cycles"],
            taken_on_buses(out), injected.babbled_by, injected.fired)
        judge(summary["run"], listed)
        gaps, loop, events = node_timing(out)
        summary["machine"] = machine_summary(machine.result(summary["run"].get("realtime")),
                                             gaps, loop[0] if loop else None, events)
        if "realtime" in summary:
            summary["realtime"].update(lockstep_reference(scenario, summary["control"]))
        results_room.release()
        write_results(out, signals, summary)
    return HilResult(signals, summary, out)


def write_results(out: Path, signals: Table, summary: dict) -> None:
    """``signals.csv`` and ``summary.json`` into their held room; should the disk still refuse
    ``signals.csv``, the summary says so (outcome ``failed``, the cause in one line) and is
    written alone; one that cannot be written raises its one-line error."""
    try:
        write_run(out, signals, summary)
    except CraneHilError as exc:
        if RunDir(out).signals.exists() and not RunDir(out).summary.exists():
            raise  # the signals were written, the summary was not: nothing can say so
        run = summary["run"]
        run["reason"] = "; ".join(r for r in (run.get("reason"), str(exc)) if r)
        run["outcome"] = "failed"
        write_json(RunDir(out).summary, summary)
