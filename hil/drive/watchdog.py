"""The drive's communication watchdog: no SYNC, or no valid RPDO in time, for N cycles.

Pure bookkeeping; the drive asks it at every SYNC and whenever it wakes up without a frame.
"""

from __future__ import annotations


class Watchdog:
    """Trips when ``cycles`` SYNCs in a row came without a fresh RPDO, or when no SYNC came
    for ``sync_timeout_s``; once tripped it stays so until ``rearm`` (the drive re-arms it
    when it is enabled again after a fault reset)."""

    def __init__(self, cycles: int, sync_timeout_s: float):
        self.cycles = cycles
        self.sync_timeout_s = sync_timeout_s
        self.missed_in_a_row = 0
        self.tripped = False
        self.reason = ""

    def on_sync(self, rpdo_on_time: bool) -> bool:
        """Called at each SYNC after the first; True when this SYNC trips the watchdog."""
        self.missed_in_a_row = 0 if rpdo_on_time else self.missed_in_a_row + 1
        if not self.tripped and self.missed_in_a_row >= self.cycles:
            return self._trip(f"no valid RPDO for {self.missed_in_a_row} cycles")
        return False

    def on_idle(self, now: float, last_sync: float) -> bool:
        """Called when the drive wakes up without a SYNC; True when that trips it."""
        silent = now - last_sync
        if not self.tripped and silent >= self.sync_timeout_s:
            return self._trip(f"no SYNC for {silent * 1e3:.1f} ms")
        return False

    def rearm(self) -> None:
        self.tripped = False
        self.missed_in_a_row = 0
        self.reason = ""

    def _trip(self, reason: str) -> bool:
        self.tripped = True
        self.reason = reason
        return True
