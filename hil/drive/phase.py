"""The drive node's life as one phase, and the moves between phases as data (as
``hil.canopen.cia402`` keeps the CiA 402 tables): what the node does with a SYNC, an idle
wake-up and the end of its loop follows from the phase alone.

   WAITING    -> RUNNING     time zero: the first SYNC after which the drive is enabled in
                             cyclic synchronous torque (before it: the crane at rest, no row)
   RUNNING    -> OVER        the scenario's last cycle passed: the crane stays where it is,
                             SYNCs are still answered
   RUNNING    -> OWN_TIMER   no SYNC for the watchdog's time (or the watchdog tripped): the
                             drive steps the crane on its own timer
   OWN_TIMER  -> RUNNING     a SYNC came back and the drive is enabled again
   RUNNING, OVER, OWN_TIMER -> ENDED   the master's stop sequence switched the drive off,
                             or the own timer reached the scenario's end

A stop from outside (``DriveNode.stop_event``) ends the loop in any phase; in WAITING, so
does a SYNC loss while the drive is enabled outside mode 10 (its master is gone, and no
run started: ``DriveNode.on_idle``).
"""

from __future__ import annotations

import enum

from hil.errors import NodeError


class Phase(enum.Enum):
    WAITING = "waiting for time zero"
    RUNNING = "stepping the crane on SYNC"
    OVER = "scenario over, SYNCs answered"
    OWN_TIMER = "stepping the crane on its own timer"
    ENDED = "run ended"


P = Phase
MOVES: dict[Phase, frozenset[Phase]] = {
    P.WAITING: frozenset({P.RUNNING}),
    P.RUNNING: frozenset({P.OVER, P.OWN_TIMER, P.ENDED}),
    P.OVER: frozenset({P.ENDED}),
    P.OWN_TIMER: frozenset({P.RUNNING, P.ENDED}),
    P.ENDED: frozenset(),
}

STARTED = frozenset({P.RUNNING, P.OVER, P.OWN_TIMER, P.ENDED})  # time zero has passed


def check_move(old: Phase, new: Phase) -> None:
    """A move outside ``MOVES`` is a defect of the node (no frame can cause it): it stops
    the run with the move named rather than letting the drive go on in a state no one
    designed."""
    if new not in MOVES[old]:
        raise NodeError(f"drive: no move {old.name} -> {new.name} (hil.drive.phase.MOVES)")
