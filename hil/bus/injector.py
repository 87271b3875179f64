"""One frame fault of a scenario in one direction of one node's bus: its window, its random
stream, and what it has taken (``hil.bus.faults.FaultyBus`` runs a frame through a chain of
them).

``taken``, ``first_t`` and ``last_t`` say whether and when (the run's time, ``t = k *
period_s`` of the master's SYNC k) the fault acted on a frame, so that the run's summary can
list every injected fault with when it fired, or that it never did.
"""

from __future__ import annotations

import math
import random

from hil.config.faults import Delay, Silence, kind_name


class Injector:
    """``spec``: the fault; ``index``: its place in the scenario's list; ``seed_text``: its
    random stream's seed (the fault's seed, node, direction and place)."""

    __slots__ = ("spec", "index", "kind", "ids", "start", "end", "rng", "p", "burst_left",
                 "keep_order", "last_due", "active", "hits", "window", "taken", "first_t",
                 "last_t")

    def __init__(self, spec, index: int, seed_text: str):
        self.spec = spec
        self.index = index
        self.kind = kind_name(spec)
        self.ids = frozenset(spec.ids)
        self.start = spec.start_s
        self.end = math.inf if spec.end_s is None else spec.end_s
        self.rng = random.Random(seed_text)
        self.p = getattr(spec, "probability", 1.0)
        self.burst_left = 0
        self.keep_order = isinstance(spec, Delay) and spec.keep_order
        self.last_due = -math.inf
        self.active = False  # delay and silence: the window has started acting
        self.hits = 0        # ... and frames it acted on since
        self.window = isinstance(spec, Delay | Silence)
        self.taken = 0       # frames it acted on in the whole run
        self.first_t = self.last_t = math.nan  # the run's time of the first and the last [s]

    def selects(self, can_id: int) -> bool:
        return not self.ids or can_id in self.ids

    def took(self, t: float) -> None:
        """It acted on a frame at the run's time ``t`` [s]."""
        if not self.taken:
            self.first_t = t
        self.taken += 1
        self.last_t = t

    def what(self, direction: str) -> str:
        ids = "+".join(f"0x{i:03x}" for i in sorted(self.ids)) if self.ids else "every ID"
        return f"{ids} ({direction})"

    def describe(self) -> str:
        spec = self.spec
        if isinstance(spec, Delay):
            return (f"{spec.delay_s * 1e3:g} ms + up to {spec.jitter_s * 1e3:g} ms"
                    + (", in order" if spec.keep_order else ""))
        return "nothing passes"
