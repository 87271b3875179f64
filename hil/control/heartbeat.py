"""The master's own heartbeat: CiA 301 (7.2.8.3.2) COB-ID 0x700 + the master's node id, one
byte, its NMT state (OPERATIONAL, 0x05), every ``master.heartbeat_producer`` ms of the
network file; a node with ``heartbeat_consumer: true`` watches it through the 0x1016 entry
the master wrote at bring-up (``hil.canopen.master``) and reacts when it stops (the bench's
drive: 0x6007, EMCY 0x8130).

It goes from the controller's own loop on the bus the loop already uses, after a cycle's
RPDO, in the cycle's slack: nothing is sent between a SYNC and its TPDOs, and no thread
of its own competes with the 1 kHz loop. It is due on the node's clock (wall time), in
lockstep too: a consumer judges it on wall time whatever the mode. In lockstep it is held
with the RPDO for the next SYNC (one system call for the three frames, ``hil.bus.base``);
no device steps on it, so lockstep stays equal to MIL.
"""

from __future__ import annotations

from hil.canopen.cia301 import OPERATIONAL

HEARTBEAT_BASE = 0x700


class MasterHeartbeat:
    """When the master's next heartbeat is due (``due``, inf when it sends none), and the
    frame."""

    __slots__ = ("cob_id", "data", "period_s", "due", "sent")

    def __init__(self, node_id: int, producer_ms: int, now: float):
        self.cob_id = HEARTBEAT_BASE + node_id
        self.data = bytes((OPERATIONAL,))
        self.period_s = producer_ms / 1000.0
        self.due = now if producer_ms else float("inf")  # the first at the first chance
        self.sent = 0

    def sent_at(self, now: float) -> None:
        """One was sent at ``now``: the next is due a period after the last due time (the
        cadence kept), or a period from now when the loop was more than a period late (a
        stall: no burst of heartbeats to catch up)."""
        self.sent += 1
        self.due += self.period_s
        if self.due <= now:
            self.due = now + self.period_s
