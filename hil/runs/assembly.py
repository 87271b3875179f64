"""Assembling a node: bus + codec + law + recorder + clock, and writing what it recorded.

``node_session`` is the one way a node is built and finished, used by the node processes
(``processes.py``) and by the threaded runs of the virtual bus (``orchestrator.py``) alike:

    with NodeBus(cfg) as bus, node_session("drive", scenario, bus, mode, out) as node:
        node.run()

On leaving, the node's recorder is closed and its files (``RunDir.node_table`` and the
others) are written, also when the run failed.
"""

from __future__ import annotations

import uuid
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import asdict
from pathlib import Path

from controller import make_law
from hil.bus.codec import FrameCodec
from hil.config.scenario import Scenario
from hil.nodes.controller import ControllerNode
from hil.nodes.drive import DriveNode
from hil.plant.build import fmu_path
from hil.recording.recorder import Recorder
from hil.rundir.files import write_node
from hil.rundir.schema import CONTROLLER, DRIVE, RunDir

ROLES = ("drive", "controller")


def new_recording_id() -> str:
    return str(uuid.uuid4())


def assemble(role: str, scenario: Scenario, bus, mode: str, out: Path, *,
             recording_id: str | None = None, clock=None,
             progress: Callable[[int, int], None] | None = None,
             exit_on_disable: bool = True) -> DriveNode | ControllerNode:
    """A ready node of ``role`` on ``bus``; it records into ``out`` when ``recording_id`` is
    given (the two nodes of a run share one). Nothing runs until ``node.run()``."""
    if role not in ROLES:
        raise ValueError(f"role must be one of {', '.join(ROLES)}, not {role!r}")
    codec = FrameCodec.from_dbc()
    rd = RunDir(out)
    law = make_law(scenario.controller) if role == "controller" else None
    schema = DRIVE if law is None else CONTROLLER.extended(law.adaptive_names)
    rec = (Recorder(rd.node_recording(role), recording_id, schema.columns, role,
                    blueprint=role == "controller") if recording_id else None)
    try:
        if role == "drive":
            node = DriveNode(scenario, fmu_path(), codec, bus, mode, clock=clock,
                             exit_on_disable=exit_on_disable, recorder=rec)
        else:
            node = ControllerNode(scenario, codec, bus, mode, clock=clock, progress=progress,
                                  law=law, recorder=rec)
    except BaseException:
        if rec is not None:
            rec.close()
        raise
    bus.own_ids = node.own_ids  # a node never reads its own frames back
    return node


def counters(node) -> dict:
    """A node report's counters (its scalar fields)."""
    return {k: v for k, v in asdict(node.report).items() if not isinstance(v, list)}


def finish(node, out: Path, realtime: str) -> None:
    """Closes the node's recorder and writes its table, events and counters into ``out``;
    the files are written even when the recorder failed (its error is raised after)."""
    try:
        if node.recorder is not None:
            node.recorder.close()
    finally:
        rep = node.report
        write_node(out, node.role, node.schema.table(rep.rows), rep.events,
                   counters(node) | {"realtime": realtime})


@contextmanager
def node_session(role: str, scenario: Scenario, bus, mode: str, out: Path, *,
                 realtime: str = "", **options) -> Iterator[DriveNode | ControllerNode]:
    """``assemble`` on entry, ``finish`` on exit (also after an exception)."""
    node = assemble(role, scenario, bus, mode, out, **options)
    try:
        yield node
    finally:
        finish(node, out, realtime)
