"""The drive's answer to the last SYNC it took, while it waits: in real time the TPDOs go
out once no other frame is queued (``DriveNode._answer`` says why), and the rest of that
SYNC's step 4 (the inputs until the next SYNC, the row) follows them, so it stays out of the
master's round trip. One object instead of four flags: whether answers wait at all, since
when one waits, and the row it finishes."""

from __future__ import annotations


class PendingAnswer:
    """``deferred``: answers wait for the queue (the real-time loop), else they go at once;
    ``since``: the wall time [s] since which the TPDOs wait (0.0: none wait); ``row``: the
    SYNC's (x, phi, x_dot, phi_dot, dt, on_time, wall) to finish once its TPDOs are out or
    another frame comes (None: nothing to finish)."""

    __slots__ = ("deferred", "since", "row")

    def __init__(self, deferred: bool = False):
        self.deferred = deferred
        self.since = 0.0
        self.row: tuple | None = None
