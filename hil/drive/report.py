"""What the drive counts during a run: its report, returned by ``DriveNode.run()`` and
written into the node's JSON file (``hil.rundir``), from which the summary is made."""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass
class DriveReport:
    """The drive's counters and events."""

    events: list = field(default_factory=list)  # (wall, t, kind, text)
    cycles: int = 0   # rows recorded
    deadline_misses: int = 0
    watchdog_trips: int = 0
    syncs: int = 0
    lost_syncs: int = 0
    # the counter of the SYNC that was time zero (0: a SYNC without one; -1: none was): the
    # master's own must be the same, or the two nodes' rows are of different slots
    zero_sync_counter: int = -1
    # slots the own timer stepped past the SYNC that ended it (its rows after are ahead)
    slots_off: int = 0
    rejected_syncs: int = 0   # repeated, old, or a second source's: they step nothing
    # how far the SYNCs taken in real time came from their slots (hil.drive.sync), whole us
    # (the node's counters are integers)
    sync_jitter_max_us: int = 0
    sync_jitter_rms_us: int = 0
    frames_in: int = 0
    rejected_frames: dict = field(default_factory=dict)  # by kind
    sdo_requests: int = 0
