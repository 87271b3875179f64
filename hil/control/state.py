"""The controller node's state, named by concept instead of held in flags on the node.

- ``Phase``: where the node is in its life, and ``TRANSITIONS``, which phase may follow which
  (``PhaseLog.enter`` refuses any other step: a node that skipped its stop sequence, or
  enabled a drive twice, is a bug, not a run);
- ``Window``: the tick grid and how long a cycle waits for the plant's TPDOs, fixed for the
  run by the mode, the period and the scenario's faults (the grid's origin at time zero);
- ``Exchange``: one SYNC's exchange with the plant, rewritten in place every cycle by the
  receive step (what came), the decide step (what the law made of it) and read by the record
  step: a preallocated object with slots, so the 1 kHz loop allocates no tuple to hand the
  steps' results on.
"""

from __future__ import annotations

import math
import time
from enum import Enum

from hil.control.timing import lockstep_lost
from hil.errors import NodeError


class Phase(Enum):
    IDLE = "idle"                  # built, nothing sent
    BRINGING_UP = "bringing up"    # NMT reset, boot-ups, SDO configuration, NMT start
    ENABLING = "enabling"          # CiA 402 enable at SYNCs, before time zero
    RUNNING = "running"            # from time zero (cycle 0) on: the control cycles
    STOPPING = "stopping"          # Quick stop, Disable voltage, NMT pre-operational
    ENDED = "ended"                # run() returned or raised


# Which phases may follow each one. ENDED follows any phase: an error raised out of run()
# (a drive that cannot be configured or enabled: NodeError) ends it where it is, without the
# stop sequence, as does a stop requested before anything was sent.
TRANSITIONS: dict[Phase, frozenset[Phase]] = {
    Phase.IDLE: frozenset({Phase.BRINGING_UP, Phase.ENDED}),
    Phase.BRINGING_UP: frozenset({Phase.ENABLING, Phase.ENDED}),
    # STOPPING: a stop requested or a node lost (StopRun) before time zero
    Phase.ENABLING: frozenset({Phase.RUNNING, Phase.STOPPING, Phase.ENDED}),
    Phase.RUNNING: frozenset({Phase.STOPPING, Phase.ENDED}),
    Phase.STOPPING: frozenset({Phase.ENDED}),
    Phase.ENDED: frozenset(),
}


class PhaseLog:
    """The phases a node went through, in order; the last one is where it is."""

    def __init__(self):
        self.path: list[Phase] = [Phase.IDLE]
        self.now = Phase.IDLE
        self.started = False  # time zero was reached (read per frame by fault injection)

    def enter(self, phase: Phase) -> None:
        if phase not in TRANSITIONS[self.now]:
            raise NodeError(f"controller: phase {phase.name} cannot follow {self.now.name} "
                            f"(allowed: {', '.join(p.name for p in TRANSITIONS[self.now])})")
        self.path.append(phase)
        self.now = phase
        self.started = self.started or phase is Phase.RUNNING


class Window:
    """The tick grid and how a cycle waits for its TPDOs (see ``hil.control.node``)."""

    __slots__ = ("realtime", "period_s", "rx_deadline_s", "lockstep_timeout_s", "drains",
                 "poll_s", "poll_end", "wall", "t0", "k0", "end_tick", "lost_s", "lost_why")

    def __init__(self, realtime: bool, period_s: float, rx_deadline_s: float,
                 lockstep_timeout_s: float | None, drains: bool, poll_s: float = 0.0):
        self.realtime = realtime
        self.period_s = period_s
        self.rx_deadline_s = rx_deadline_s  # real time: after the tick's due time
        # lockstep with frame faults: wall time after the SYNC (None: ``lost_s``)
        self.lockstep_timeout_s = lockstep_timeout_s
        self.drains = drains  # lockstep with frame faults: drop what came after a give-up
        self.poll_s = poll_s  # after the SYNC, poll for its TPDOs this long, then sleep:
        self.poll_end = 0.0   # until then, in the current receive
        # the wall clock of the frames' timestamps, to tell a late TPDO (real time only);
        # lockstep: float() gives 0.0, and no TPDO is older than that
        self.wall = time.time if realtime else float
        self.t0 = 0.0  # the timer's start and the tick of cycle 0: tick k0 + k is due at
        self.k0 = 0    # t0 + (k0 + k) * period_s (the slack of a cycle's RPDO)
        self.end_tick = 0  # k0 + the scenario's cycles: the first tick with no SYNC
        # lockstep: no TPDO at all for this long ends the run node_lost, and why that long
        # (set at bring-up from the network file, ``hil.control.timing.lockstep_lost``)
        self.lost_s, self.lost_why = lockstep_lost(None)


class Exchange:
    """One SYNC's exchange: the tick and what its TPDOs said, then the command sent.

    Many attributes because the three steps of a cycle hand their results on through these
    21 slots, which nothing allocates per cycle; grouped into smaller objects they would
    cost an attribute lookup more per use on the 1 kHz path."""

    __slots__ = ("tick", "deadline", "lateness_s", "sent_late_s", "statusword", "x_m",
                 "phi_m", "got_pos", "got_ang", "missing", "stale", "late", "heard", "t_sync",
                 "t_rx", "ref", "u_n", "internals", "compute_s", "t_tx", "applied_n")

    def __init__(self):
        self.tick = -1           # the SYNC tick (k0 + k in the cycles)
        self.deadline: float | None = None  # when the receive gives up (None: lockstep)
        self.lateness_s = 0.0    # how late the timer woke for the tick
        self.sent_late_s = math.nan  # how late the SYNC was handed to the bus (real time)
        self.statusword = 0      # the last values received
        self.x_m = self.phi_m = 0.0
        self.applied_n = math.nan  # the force the drive reports applying (NaN: not reported)
        self.got_pos = self.got_ang = False  # this SYNC's drive / encoder TPDO came
        self.missing = 0         # of the two TPDOs, how many did not come
        self.stale = 0           # TPDOs not answering this SYNC (and drained before it)
        self.late = 0            # of those, answers to an earlier SYNC after its deadline
        self.heard = 0.0         # when the last fresh TPDO came
        self.t_sync = self.t_rx = self.t_tx = 0.0  # SYNC sent, receive done, RPDO sent
        self.ref: tuple = (0.0, 0.0, 0.0)  # the reference x_d, x_d_dot, x_d_ddot of the cycle
        self.u_n = 0.0           # the last command: held while the samples are missing
        self.internals: tuple = ()  # the law's internals logged with the row
        self.compute_s = 0.0
