"""The drive's communication watchdog: no SYNC for N periods (SYNC loss), or N SYNCs in a
row without the synchronous RPDO (RPDO timeout).

It is armed while the drive is OPERATION ENABLED, in any mode (it watches the master, not
the mode: a drive enabled outside mode 10 whose master went away never tripped), from the
time it was enabled (``rearm(now)``: a master that enables before its first SYNC is not late).
N is a master's to set, by SDO, as on a real drive: 0x2002 (SYNC loss, SYNCs missed) and
0x2003 (RPDO timeout, SYNCs without an RPDO), manufacturer objects of the drive's EDS whose
defaults are the scenario's ``drive.watchdog_cycles`` (3); 0 switches that watch off. The
SYNC loss time follows the period the drive expects, its 0x1006. Each cause trips with the
EMCY code CiA 301/402 give it (``code``). Pure bookkeeping; the drive asks it at every SYNC
and whenever it wakes up without a frame.
"""

from __future__ import annotations

from hil.canopen.cia301 import EMCY_RPDO_TIMEOUT, EMCY_SYNC_LOST

SYNC_LOSS = "no SYNC for"  # how a SYNC loss's reason begins (the bench tells the causes apart)


def sync_loss_s(cycles: int, period_s: float) -> float:
    """The silence that is ``cycles`` SYNCs missed: none for N + 1/2 periods (a SYNC 2 ms
    late is not 3 lost)."""
    return (cycles + 0.5) * period_s


class Watchdog:
    """Trips when ``cycles`` SYNCs in a row came without a fresh RPDO, or when no SYNC came
    for ``sync_timeout_s``; once tripped it stays so until ``rearm`` (the drive re-arms it
    when it is enabled again after a fault reset). ``code``: the EMCY of the last trip."""

    def __init__(self, cycles: int, sync_timeout_s: float):
        self.cycles = cycles
        self.sync_timeout_s = sync_timeout_s
        self.missed_in_a_row = 0
        self.tripped = False
        self.reason = ""
        self.code = 0
        self.armed_s = 0.0  # when the drive was last enabled [s, its clock]

    def set_timing(self, period_s: float, sync_loss_cycles: int, rpdo_cycles: int,
                   untimed_s: float) -> None:
        """From the drive's objects: 0x1006 (``period_s``, 0: no period expected, so the
        no-SYNC time is ``untimed_s``, as in lockstep), 0x2002 and 0x2003 (0: off)."""
        self.cycles = rpdo_cycles
        if not sync_loss_cycles:
            self.sync_timeout_s = float("inf")
        elif period_s:
            self.sync_timeout_s = sync_loss_s(sync_loss_cycles, period_s)
        else:
            self.sync_timeout_s = untimed_s

    def on_sync(self, rpdo_on_time: bool) -> bool:
        """Called at each SYNC after the first; True when this SYNC trips the watchdog."""
        self.missed_in_a_row = 0 if rpdo_on_time else self.missed_in_a_row + 1
        if not self.tripped and self.cycles and self.missed_in_a_row >= self.cycles:
            return self._trip(EMCY_RPDO_TIMEOUT, f"no valid RPDO for {self.missed_in_a_row} "
                                                 "cycles")
        return False

    def on_idle(self, now: float, last_sync: float) -> bool:
        """Called when the drive wakes up without a SYNC; True when that trips it."""
        silent = now - max(last_sync, self.armed_s)
        if not self.tripped and silent >= self.sync_timeout_s:
            return self._trip(EMCY_SYNC_LOST, f"{SYNC_LOSS} {silent * 1e3:.1f} ms")
        return False

    def due(self, last_sync: float) -> float:
        """When no SYNC since ``last_sync`` trips it (inf: the SYNC loss watch is off)."""
        return max(last_sync, self.armed_s) + self.sync_timeout_s

    def rearm(self, now: float = 0.0) -> None:
        """The drive enabled at ``now`` (again, after a fault reset: no longer tripped)."""
        self.tripped = False
        self.missed_in_a_row = 0
        self.reason = ""
        self.armed_s = now

    def _trip(self, code: int, reason: str) -> bool:
        self.tripped = True
        self.code, self.reason = code, reason
        return True
