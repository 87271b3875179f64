"""What each node counts during a run: its report, returned by ``run()`` and written into
the node's JSON file (``hil.rundir``), from which the summary is made."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field


def count_rejected(rejected: dict[str, int], kind: str, text: str,
                   event: Callable[[str, str], None]) -> None:
    """A frame rejected, counted by kind; the first ten of each kind are events too."""
    rejected[kind] = rejected.get(kind, 0) + 1
    if rejected[kind] <= 10:
        event("frame_rejected", f"{kind}: {text}")


@dataclass
class DriveReport:
    """The drive's counters and events."""

    events: list = field(default_factory=list)  # (wall, t, kind, text)
    cycles: int = 0   # rows recorded
    deadline_misses: int = 0
    watchdog_trips: int = 0
    syncs: int = 0
    lost_syncs: int = 0
    rejected_syncs: int = 0   # repeated, out of order, or too early: they step nothing
    frames_in: int = 0
    rejected_frames: dict = field(default_factory=dict)  # by kind
    sdo_requests: int = 0


@dataclass
class ControllerReport:
    """The controller's counters, events and the outcome it gives the run."""

    events: list = field(default_factory=list)  # (wall, t, kind, text)
    cycles: int = 0   # rows recorded
    stale_frames: int = 0
    late_tpdos: int = 0   # answers to an earlier SYNC that came after their deadline
    missing_tpdos: int = 0
    skipped_ticks: int = 0
    enable_cycles: int = 0
    emcy: int = 0
    drive_faults: int = 0
    recoveries: int = 0
    downtime_cycles: int = 0
    rejected_frames: dict = field(default_factory=dict)  # by kind
    outcome: str = ""     # hil.nodes.supervisor.OUTCOMES, and why
    reason: str = ""
