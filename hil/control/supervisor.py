"""What the controller makes of the drive, cycle by cycle: run the law, bring the drive back,
or end the run, and how the run ended (its outcome).

Outcomes: ``completed`` (every cycle ran, no fault), ``drive_fault`` (the drive left
OPERATION ENABLED: a fault, a quick stop of its own; or it stopped applying the commanded
force while enabled, ``hil.control.applied``; with ``master.on_fault: recover`` the run goes
on), ``recovered`` (``recover``: every cycle ran and every fault was recovered: the run is
whole, but it is not the clean run ``completed`` stands for), ``node_lost`` (a node's heartbeat stopped, or
the drive sent no valid TPDO for ``master.watchdog_cycles`` cycles and never again),
``interrupted`` (Ctrl-C, SIGTERM), ``failed`` (anything else). The exit code of a run says it
(``hil.cli``: 0 only for ``completed``, 5 for ``recovered``).

A drive that sends no valid TPDO for ``master.watchdog_cycles`` cycles may be gone, or only
cut off for a while (a silent bus, a stalled process): the master cannot tell at once. With
``stop`` and a heartbeat to judge by (``verdict_cycles``, its consumer time), it sends Quick
stop and waits: the heartbeat consumer ends the run with node_lost if the node is gone, and
a drive that answers again ends it with drive_fault (it reports its state: FAULT once its
own watchdog tripped). Without one (lockstep) the run ends at once, node_lost.
"""

from __future__ import annotations

from collections.abc import Callable

from hil.control.applied import ForceWatch
from hil.errors import StopRun
from hil.canopen.cia402 import (DISABLE_VOLTAGE, QUICK_STOP, State,
                              next_controlword_towards_operation_enabled, state_from_statusword)

_ENABLED = State.OPERATION_ENABLED
OUTCOMES = ("completed", "recovered", "drive_fault", "node_lost", "interrupted", "failed")
# the exit code of a run with each outcome (2 stays a configuration error, nothing run)
EXIT_CODES = {"completed": 0, "failed": 1, "drive_fault": 3, "node_lost": 4,
              "recovered": 5, "interrupted": 130}


class Supervisor:
    """``cycle(k, got_drive_tpdo, statusword)`` returns None (run the law) or a controlword
    to send with no force (bringing the drive back), or raises ``StopRun``."""

    def __init__(self, on_fault: str, watchdog_cycles: int, period_s: float,
                 event: Callable[[str, str], None], last_emcy: Callable[[], str] = lambda: "",
                 verdict_cycles: int = 0, force: ForceWatch | None = None,
                 lateness_s: Callable[[], float] = lambda: 0.0):
        self.on_fault = on_fault
        self.watchdog_cycles = watchdog_cycles
        self.watchdog_why = "master.watchdog_cycles"  # where its value came from (the reason)
        self.verdict_cycles = verdict_cycles  # stop: how long a silent drive may answer again
        self.period_s = period_s
        self._event = event
        self._last_emcy = last_emcy
        # how late the master's own timer woke for this cycle's SYNC [s]; its maximum over a
        # silence (read in silent cycles only, off the usual cycle's path) goes into the
        # reason: a master that stalled is told apart from a drive that did
        self._lateness_s = lateness_s
        self.silent_late_s = 0.0
        self.silent = 0           # cycles in a row without a valid drive TPDO
        self.down = False         # the drive is not enabled: the law is not applied
        self.drive_faults = 0
        self.downtime_cycles = 0
        self.recoveries = 0
        self.resumed = False      # set for the cycle in which the drive is enabled again
        self._controlword = DISABLE_VOLTAGE
        self._sw, self._state = None, None
        self.first_fault = ""
        self.force = force        # is the enabled drive applying the force? (None: not judged)

    def _state_of(self, statusword: int) -> State:
        if statusword != self._sw:
            self._sw, self._state = statusword, state_from_statusword(statusword)
        return self._state

    def cycle(self, k: int, got_drive: bool, statusword: int) -> int | None:
        if (got_drive and statusword == self._sw and self._state is _ENABLED and not self.silent
                and not self.down):  # the usual cycle, what the rest would conclude: run the law
            self.resumed = False
            return None
        self.resumed = False
        was_silent = self.silent >= self.watchdog_cycles
        self.silent = 0 if got_drive else self.silent + 1
        if not got_drive:
            late_s = self._lateness_s()
            self.silent_late_s = late_s if self.silent == 1 else max(self.silent_late_s, late_s)
        stop = self.on_fault == "stop"
        if self.silent == self.watchdog_cycles:
            reason = (f"the drive sent no valid TPDO for {self.silent} cycles from t = "
                      f"{(k - self.silent + 1) * self.period_s:.3f} s ({self.watchdog_why}; "
                      f"the master's SYNCs meanwhile up to {self.silent_late_s * 1e3:.1f} ms "
                      "late)")
            self._event("master_watchdog", reason)
            if stop and not self.verdict_cycles:
                raise StopRun("node_lost", reason)
            self.first_fault = self.first_fault or reason
            self.drive_faults += 1
        state = self._state_of(statusword)
        silent = self.silent >= self.watchdog_cycles
        if stop and was_silent and not silent:  # it was there: it says what became of it
            emcy = self._last_emcy()
            raise StopRun("drive_fault", f"{self.first_fault}; it answered again at t = "
                          f"{k * self.period_s:.3f} s: {state.name}"
                          + (f" ({emcy})" if emcy else ""))
        if stop and silent:  # Quick stop, until the heartbeat consumer or the drive tells
            if self.silent >= self.watchdog_cycles + self.verdict_cycles:
                raise StopRun("node_lost", f"{self.first_fault}, nor in the "
                              f"{self.verdict_cycles * self.period_s * 1e3:.0f} ms after")
            self.down = True
            self.downtime_cycles += 1
            return QUICK_STOP
        if state is State.OPERATION_ENABLED and not silent:
            if self.down:
                self.down = False
                self.recoveries += 1
                self.resumed = True
                self._event("recovered", f"the drive is enabled again at t = "
                                         f"{k * self.period_s:.3f} s: control resumes")
            return None
        if not self.down and not silent:
            self.drive_faults += 1
            emcy = self._last_emcy()
            reason = (f"the drive left OPERATION_ENABLED at t = {k * self.period_s:.3f} s: "
                      f"now {state.name}" + (f" ({emcy})" if emcy else ""))
            self._event("drive_fault", reason)
            self.first_fault = self.first_fault or reason
            if self.on_fault == "stop":
                raise StopRun("drive_fault", reason)
        self.down = True
        self.downtime_cycles += 1
        self._controlword = next_controlword_towards_operation_enabled(state, self._controlword)
        return self._controlword

    def applied(self, k: int, applied_n: float, command_n: float) -> None:
        """Cycle ``k`` of an enabled drive, after the law: does it apply the force
        (``hil.control.applied``)? Not: a fault (``stop``: ``StopRun``), counted as downtime
        until it applies the force again, which ``recover`` counts as a recovery."""
        force = self.force
        if force is None:
            return
        if self.resumed:  # enabled again: nothing from before the gap is judged
            force.rest()
        was = force.failing
        if force.cycle(applied_n, command_n):
            self.drive_faults += 1
            start_s = (k - force.cycles + 1) * self.period_s
            reason = (f"the drive applies no force while OPERATION_ENABLED from t = "
                      f"{start_s:.3f} s: {force.text()}")
            self._event("drive_fault", reason)
            self.first_fault = self.first_fault or reason
            if self.on_fault == "stop":
                raise StopRun("drive_fault", reason)
        if force.failing:
            self.downtime_cycles += 1
        elif was:
            self.recoveries += 1
            self._event("recovered", f"the drive applies the force again at t = "
                                     f"{k * self.period_s:.3f} s")

    def outcome(self, completed: bool) -> tuple[str, str]:
        """The outcome of cycles that ran to their end (``completed``) or not: ``recovered``
        only when they did, under ``recover``, every fault recovered and the drive up at the
        end."""
        if self.drive_faults:
            down_s = self.downtime_cycles * self.period_s
            whole = (completed and self.on_fault == "recover" and not self.down
                     and not (self.force is not None and self.force.failing)
                     and self.recoveries >= self.drive_faults)
            return "recovered" if whole else "drive_fault", (
                f"{self.first_fault}; {self.drive_faults} fault(s), {self.recoveries} "
                f"recovered, {down_s * 1e3:.0f} ms down" + ("; the run completed"
                                                            if completed else ""))
        return "completed", ""
