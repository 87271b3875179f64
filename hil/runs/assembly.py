"""Assembling a node: bus + codec + law + sink + clock, and finishing what it recorded.

``node_session`` is the one way a node is built and finished, used by the node processes
(``processes.py``) and by the threaded runs of the virtual bus (``orchestrator.py``) alike:

    with open_bus(cfg) as bus, node_session("drive", scenario, bus, mode, out) as node:
        node.run()

Every node records into a ``NodeSink`` (its ``recorder``): the rows go into a shared-memory
ring, which the node's data writer streams to ``NODE.arrow`` while the node runs, and the
events into ``NODE_events.jsonl`` as they happen. With a recording id, a Rerun recorder reads
the same ring. The space for the node's rows is reserved on disk before anything runs. On
leaving, the ring is closed, the writer and the recorder finish, and ``NODE.json`` gets the
final counters, also when the run failed.
"""

from __future__ import annotations

import uuid
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import fields
from pathlib import Path

from controller import make_law
from hil.bus.base import NodeBus
from hil.bus.faults import FaultyBus, with_faults
from hil.bus.process_faults import CueBus, cue_cycles
from hil.bus.run_clock import SyncClock
from hil.canopen.network import load_network
from hil.config.scenario import Scenario
from hil.control.node import ControllerNode
from hil.drive.node import DriveNode
from hil.plant.build import fmu_path
from hil.plant.roles import fmu_names
from hil.recording.layout import plant_labels
from hil.recording.recorder import Recorder
from hil.rundir.files import write_json
from hil.rundir.schema import CONTROLLER, DRIVE, RunDir
from hil.rundir.ring import DEFAULT_CAPACITY
from hil.rundir.sink import NodeSink

ROLES = ("drive", "controller")


def new_recording_id() -> str:
    return str(uuid.uuid4())


LOCKSTEP_RING_ROWS = 1 << 17  # 48 MB of shared memory for the controller's 46 columns


def expected_rows(scenario: Scenario) -> int:
    """The rows a node's table will have: one per cycle of the scenario, and some margin
    (the disk reservation; a longer run still gets every row, the file just grows)."""
    n = scenario.n_cycles
    return n + n // 20 + 100


def ring_rows(scenario: Scenario, mode: str) -> int:
    """The rows a node's ring holds (``hil.rundir.ring``): how far its writer and recorder
    may fall behind without a loss. Real time: ``DEFAULT_CAPACITY``, 16 s at 1 kHz.
    Lockstep runs as fast as the nodes go (about 5,000 cycles/s over UDP), where that is
    3 s, and its consumers get only what the nodes leave of the CPUs: there the ring holds
    the whole run, up to ``LOCKSTEP_RING_ROWS`` (a longer run needs consumers that keep up,
    and a loss fails it)."""
    if mode != "lockstep":
        return DEFAULT_CAPACITY
    return max(DEFAULT_CAPACITY, min(expected_rows(scenario), LOCKSTEP_RING_ROWS))


def open_sink(role: str, scenario: Scenario, out: Path, columns: tuple[str, ...], *,
              recording_id: str | None = None, realtime: str = "",
              mode: str = "realtime") -> NodeSink:
    """The sink of a node: ring, data writer (disk space reserved, or DiskSpaceError) and
    event log, and the Rerun recorder on the same ring when ``recording_id`` is given."""
    rd = RunDir(out)
    sink = NodeSink(out, role, columns, expected_rows(scenario), realtime=realtime,
                    capacity=ring_rows(scenario, mode))
    if recording_id:
        try:
            labels = (plant_labels(fmu_names(dict(scenario.plant.variables)))
                      if role == "drive" else None)
            sink.attach(Recorder(sink.ring, rd.node_recording(role), recording_id, role,
                                 rd.node_events(role), blueprint=role == "controller",
                                 labels=labels))
        except BaseException:
            sink.close()
            raise
    return sink


def assemble(role: str, scenario: Scenario, bus, mode: str, out: Path, *,
             recording_id: str | None = None, clock=None,
             progress: Callable[[int, int], None] | None = None,
             exit_on_disable: bool = True, realtime: str = "",
             cue: Callable[[int], None] | None = None) -> DriveNode | ControllerNode:
    """A ready node of ``role`` on ``bus``, streaming its rows and events into ``out``; a
    Rerun recording too when ``recording_id`` is given (the two nodes of a run share one).
    ``cue``: the controller's, called before the SYNC of each cycle a process fault is due
    at (``hil.bus.process_faults.CueBus``). Nothing runs until ``node.run()``."""
    if role not in ROLES:
        raise ValueError(f"role must be one of {', '.join(ROLES)}, not {role!r}")
    network = load_network(scenario.network)
    law = make_law(scenario.controller) if role == "controller" else None
    schema = DRIVE if law is None else CONTROLLER.extended(law.adaptive_names)
    sink = open_sink(role, scenario, out, schema.columns, recording_id=recording_id,
                     realtime=realtime, mode=mode)
    time_of: dict = {"node": None}
    node_time, on_sync = run_clock(role, scenario, network, time_of)

    def fault_event(wall, t, kind, text) -> None:  # the run's cycle: the node's own t may stand
        if time_of["node"] is not None:
            time_of["node"].event(kind, f"{text} (run cycle {round(t / scenario.period_s)})")

    bus = with_faults(bus, role, scenario.faults, node_time, fault_event, on_sync)
    if cue is not None and role == "controller" and (
            cycles := cue_cycles(scenario.faults, scenario.period_s, scenario.n_cycles)):
        bus = CueBus(bus, cycles, master_cycle(time_of), cue)
    try:
        if role == "drive":
            node = DriveNode(scenario, fmu_path(), network, bus, mode, clock=clock,
                             exit_on_disable=exit_on_disable, recorder=sink)
        else:
            node = ControllerNode(scenario, network, bus, mode, clock=clock, progress=progress,
                                  law=law, recorder=sink)
    except BaseException:
        sink.close()
        raise
    time_of["node"] = node
    sink.watch(node.report, counter_names(node.report))
    if mode == "lockstep":  # its loop leaves the writer little CPU: it starts first
        sink.writer.wait_ready()
    return node


def run_clock(role: str, scenario: Scenario, network, time_of: dict):
    """The run's clock the faults on the node's bus act in (``hil.bus.run_clock``): (now, the
    SYNC hook of its bus). The controller's is its own SYNC tick since time zero (the master
    counts the run's cycles); the drive's counts the master's SYNCs as they come from the
    wire, before the faults (its own time stood still while a fault dropped them). -1 before
    the node's time zero: no fault acts on the start-up. ``time_of["node"]``: the node, once
    built."""
    period_s = scenario.period_s
    if role == "controller":
        cycle = master_cycle(time_of)

        def now() -> float:
            k = cycle()
            return -1.0 if k is None else k * period_s
        return now, None
    clock = SyncClock(period_s, network.master.sync_overflow,
                      lambda: time_of["node"].seq if time_of["node"] is not None
                      and time_of["node"].started else None)
    return clock.now, clock.saw


def master_cycle(time_of: dict) -> Callable[[], int | None]:
    """The controller's cycle since time zero, the run's clock: the tick of its last SYNC
    less the tick of cycle 0 (None before time zero)."""
    def cycle() -> int | None:
        node = time_of["node"]
        return node.x.tick - node.window.k0 if node is not None and node.started else None
    return cycle


def faulty(bus) -> FaultyBus | None:
    """The ``FaultyBus`` among a node's bus layers (under a ``CueBus``), if there is one."""
    while not isinstance(bus, FaultyBus) and isinstance(getattr(bus, "inner", None), NodeBus):
        bus = bus.inner
    return bus if isinstance(bus, FaultyBus) else None


def counter_names(report) -> tuple[str, ...]:
    """A node report's counters: its integer fields."""
    return tuple(f.name for f in fields(report) if isinstance(getattr(report, f.name), int))


def counters(node) -> dict:
    """A node report's counters as they are now: its integer fields, the counts by kind
    (dict fields, e.g. the frames it rejected), its outcome (text fields), and the faults
    injected on its bus."""
    rep = node.report
    out = {f.name: getattr(rep, f.name) for f in fields(rep)
           if isinstance(getattr(rep, f.name), int | dict | str)}
    if (bus := faulty(node.bus)) is not None:
        out["injected_faults"] = bus.counts_by_kind()
        out["faults_taken"] = {str(i): v for i, v in bus.by_fault().items()}
    return out


def finish(node, out: Path, realtime: str) -> None:
    """Closes the node's sink (the data writer and the recorder finish their files) and
    writes its final counters into ``out``; the counters are written even when a consumer
    failed (its error is raised after)."""
    try:
        if (bus := faulty(node.bus)) is not None:
            bus.close()  # held frames out, open fault windows logged as ended
        node.recorder.close()
    finally:
        write_json(RunDir(out).node_counters(node.role),
                   counters(node) | {"realtime": realtime, "final": True})


@contextmanager
def node_session(role: str, scenario: Scenario, bus, mode: str, out: Path, *,
                 realtime: str = "", **options) -> Iterator[DriveNode | ControllerNode]:
    """``assemble`` on entry, ``finish`` on exit (also after an exception)."""
    node = assemble(role, scenario, bus, mode, out, realtime=realtime, **options)
    try:
        yield node
    finally:
        finish(node, out, realtime)
