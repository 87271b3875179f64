"""What the controller counts during a run: its report, returned by
``ControllerNode.run()`` and written into the node's JSON file (``hil.rundir``), from which
the summary is made."""

from __future__ import annotations

from dataclasses import dataclass, field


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
    # the counter of the SYNC that was time zero (0: SYNCs without one; -1: none was): the
    # drive's own must be the same, or the two nodes' rows are of different slots
    zero_sync_counter: int = -1
    emcy: int = 0
    drive_faults: int = 0
    recoveries: int = 0
    downtime_cycles: int = 0
    rejected_frames: dict = field(default_factory=dict)  # by kind
    outcome: str = ""     # hil.control.supervisor.OUTCOMES, and why
    reason: str = ""
