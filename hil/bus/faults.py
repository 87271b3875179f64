"""Fault injection on a node's bus: ``FaultyBus``, a ``hil.bus.base.NodeBus`` around one.

``with_faults(bus, node, faults, now, on_event)`` returns ``bus`` itself when no frame fault
applies to ``node`` (no cost at all), else a ``FaultyBus`` around it. The wrapper works the
same on every transport: it only sees frames the node receives (``rx``) and sends (``tx``).

Each frame that enters (from the bus in ``recv``, from the node in ``send``) goes once through
the faults that select its ID and direction, at the run's time ``now()``: first silence and
drop, which lose it, then the others in the order they are listed: delay and corrupt add to
its delay, duplicate makes two copies, reorder holds it until the next frame of that
direction has been delivered.

Time is the run's (``hil.bus.run_clock``: t = k * period_s of the master's SYNC k since time
zero): windows, delays and jitter are in units of ``now()``, so lockstep and real time select
the same cycles. A SYNC consumer's clock counts the SYNCs as they come from the wire, before
any fault acts (``on_sync``), so a window that loses SYNCs still closes. ``recv`` waits for a
held frame as many wall seconds as ``now()`` still has to go. A held received frame is
delivered by the node's next ``recv`` once due; a held sent frame by a thread of the wrapper
(started with the first one). In lockstep ``now()`` only moves with the SYNCs, so a node that
blocks for a frame delayed beyond its cycle waits until its own timeout.

Every injected fault is counted in ``counts[(kind, can_id)]`` and reported to ``on_event(wall,
t, kind, text)`` with kind ``fault_<kind>``: one event per dropped, duplicated, reordered or
corrupted frame; one when a delay or silence window starts acting and one when it ends.
``by_fault()`` says, per fault of the scenario, how many frames it took and when.
"""

from __future__ import annotations

import heapq
import itertools
import threading
import time
from collections import Counter, deque
from collections.abc import Callable, Sequence

from hil.bus.base import WrapperBus, classical_frame
from hil.bus.injector import Injector
from hil.bus.load import SYNC_ID
from hil.config.faults import (FAULT_KINDS, FRAME_FAULTS, PROCESS_FAULTS, RETRANSMISSION_S,
                               Babble, Corrupt, Delay, Drop, Duplicate, Kill, Pause, Reorder,
                               Silence, parse_fault)

__all__ = ["FAULT_KINDS", "FRAME_FAULTS", "PROCESS_FAULTS", "RETRANSMISSION_S", "Babble",
           "Corrupt", "Delay", "Drop", "Duplicate", "Kill", "Pause", "Reorder", "Silence",
           "parse_fault", "FaultyBus", "with_faults", "frame_faults_for"]

EventSink = Callable[[float, float, str, str], None]  # (wall, t, kind, text)
DIRECTIONS = ("rx", "tx")
LOSSES = ("silence", "drop")  # act first: a lost frame gets no other fault
MIN_WAIT_S = 10e-6  # shortest wait for a held frame (in lockstep now() stands still)


def frame_faults_for(node: str, faults: Sequence) -> list:
    """The frame faults among ``faults`` that act on ``node`` (babble and process faults are
    run by the orchestrator, not by a node's bus)."""
    return [f for f in faults if isinstance(f, FRAME_FAULTS) and f.node in (node, "both")]


def with_faults(bus, node: str, faults: Sequence, now: Callable[[], float],
                on_event: EventSink | None = None,
                on_sync: Callable[[bytes], None] | None = None):
    """``bus`` itself if no frame fault acts on ``node``, else a ``FaultyBus`` around it."""
    if not frame_faults_for(node, faults):
        return bus
    return FaultyBus(bus, node, faults, now, on_event, on_sync=on_sync)


class FaultyBus(WrapperBus):
    """``recv``/``send`` of ``bus`` with the frame faults of ``faults`` that act on ``node``.

    node: ``drive`` or ``controller``; now: the run's time [s]; on_event: (wall, t, kind,
    text) per injected fault; wall: the clock of ``recv`` timeouts [s]; on_sync: called with
    the data of every SYNC received, before any fault acts (a SYNC consumer's run clock).
    ``shutdown()`` ends the windows still open and shuts ``bus`` down.
    """

    def __init__(self, bus, node: str, faults: Sequence, now: Callable[[], float],
                 on_event: EventSink | None = None,
                 wall: Callable[[], float] = time.monotonic,
                 on_sync: Callable[[bytes], None] | None = None):
        self.inner = bus
        self.on_sync = on_sync
        self.node = node
        self.now = now
        self.wall = wall
        self.on_event = on_event
        self.counts: Counter = Counter()
        self._injectors: dict[str, list[Injector]] = {d: [] for d in DIRECTIONS}
        for index, spec in enumerate(faults):
            if not isinstance(spec, FRAME_FAULTS) or spec.node not in (node, "both"):
                continue
            for d in DIRECTIONS:
                if spec.direction in (d, "both"):
                    self._injectors[d].append(Injector(spec, index,
                                                            f"{spec.seed}:{node}:{d}:{index}"))
        self._rx_chains: dict[int, tuple[Injector, ...]] = {}
        self._tx_chains: dict[int, tuple[Injector, ...]] = {}
        self._seq = itertools.count()
        self._rx_ready: deque = deque()
        self._rx_heap: list = []  # (due, seq, msg)
        self._rx_reordered: list = []  # (due, msg) held until the next delivery
        self._tx_heap: list = []
        self._tx_reordered: list = []
        self._tx_cond = threading.Condition()
        self._tx_thread: threading.Thread | None = None
        self._closed = False

    # -- the faults ------------------------------------------------------------------------
    def _chain(self, direction: str, can_id: int) -> tuple[Injector, ...]:
        chain = tuple(sorted((f for f in self._injectors[direction] if f.selects(can_id)),
                             key=lambda f: f.kind not in LOSSES))  # stable: else as listed
        (self._rx_chains if direction == "rx" else self._tx_chains)[can_id] = chain
        return chain

    def _event(self, t: float, kind: str, text: str) -> None:
        if self.on_event is not None:
            self.on_event(self.wall(), t, f"fault_{kind}", text)

    def _hit(self, f: Injector, msg, direction: str, t: float, text: str | None) -> None:
        self.counts[(f.kind, msg.arbitration_id)] += 1
        f.took(t)
        if f.window:
            f.hits += 1
            if not f.active:
                f.active = True
                self._event(t, f.kind, f"{f.kind} starts on {f.what(direction)}: "
                            f"{f.describe()}")
        else:
            self._event(t, f.kind, f"0x{msg.arbitration_id:03x} ({direction}): {text}")

    def _end_window(self, f: Injector, direction: str, t: float) -> None:
        f.active = False
        self._event(t, f.kind, f"{f.kind} ends on {f.what(direction)}: "
                    f"{f.hits} frame(s)")
        f.hits = 0

    def _enter(self, msg, direction: str, chain: tuple[Injector, ...], heap: list,
               reordered: list) -> int:
        """Runs ``msg`` through ``chain`` at the node's time: how many copies to deliver now
        (0 when it is lost or held); held copies go to ``heap`` (delayed) or ``reordered``."""
        t = self.now()
        copies, delay, hold, ordered = 1, 0.0, False, None
        for f in chain:
            if f.keep_order:  # order is kept also after the window, while frames are held
                ordered = [f] if ordered is None else [*ordered, f]
            if not f.start <= t < f.end:
                if f.active and t >= f.end:
                    self._end_window(f, direction, t)
                continue
            kind = f.kind
            if kind == "delay":
                spec = f.spec
                delay += spec.delay_s + (f.rng.random() * spec.jitter_s if spec.jitter_s
                                         else 0.0)
                self._hit(f, msg, direction, t, None)
                continue
            if kind == "silence":
                self._hit(f, msg, direction, t, None)
                return 0
            if kind == "drop" and f.burst_left > 0:
                f.burst_left -= 1
                self._hit(f, msg, direction, t, "dropped (burst)")
                return 0
            p = f.p
            if not (p >= 1.0 or (p > 0.0 and f.rng.random() < p)):
                continue
            if kind == "drop":
                f.burst_left = f.spec.burst - 1
                self._hit(f, msg, direction, t, "dropped")
                return 0
            if kind == "corrupt":
                delay += f.spec.retransmission_s
                self._hit(f, msg, direction, t, "error frame, retransmitted "
                          f"{f.spec.retransmission_s * 1e6:.0f} us later")
            elif kind == "duplicate":
                copies += 1
                self._hit(f, msg, direction, t, "duplicated")
            else:  # reorder
                hold = True
                self._hit(f, msg, direction, t, "held behind the next frame")
        due = t + delay
        if ordered is not None:
            due = max(due, *(f.last_due for f in ordered))
            for f in ordered:
                f.last_due = due
        if hold:
            reordered.extend([(due, msg)] * copies)
            return 0
        if due <= t:
            return copies
        for _ in range(copies):
            heapq.heappush(heap, (due, next(self._seq), msg))
        return 0

    # -- receiving -------------------------------------------------------------------------
    def recv(self, timeout: float | None = None):
        """The next frame for the node after the faults, or None after ``timeout`` s."""
        if self._rx_ready:
            return self._delivered_rx(self._rx_ready.popleft())
        if self._rx_heap:
            return self._recv_held(None if timeout is None else self.wall() + timeout)
        start = None if timeout is None else self.wall()
        msg = self.inner.recv(timeout)
        if msg is None:
            return None
        if msg.arbitration_id == SYNC_ID and self.on_sync is not None:
            self.on_sync(msg.data)  # the run's clock moves before any fault acts
        chain = self._rx_chains.get(msg.arbitration_id)
        if chain is None:
            chain = self._chain("rx", msg.arbitration_id)
        if chain:
            n = self._enter(msg, "rx", chain, self._rx_heap, self._rx_reordered)
            if not n:  # lost or held: wait on for the next one, to the same deadline
                return self._recv_held(None if start is None else start + timeout)
            if n > 1:
                self._rx_ready.extend([msg] * (n - 1))
        if self._rx_reordered:
            return self._delivered_rx(msg)
        return msg

    def _recv_held(self, deadline: float | None):
        """``recv`` while frames are held: the first that is due, or the bus's next frame,
        until ``deadline`` (wall time)."""
        ready, heap, wall = self._rx_ready, self._rx_heap, self.wall
        timed_out = False
        while True:
            if ready:
                return self._delivered_rx(ready.popleft())
            if heap:
                early = heap[0][0] - self.now()
                if early <= 0:
                    return self._delivered_rx(heapq.heappop(heap)[2])
            wait = None
            if deadline is not None:
                wait = deadline - wall()
                if wait <= 0:
                    if timed_out:
                        return None
                    wait = 0.0
            if heap:
                early = max(early, MIN_WAIT_S)
                wait = early if wait is None else min(wait, early)
            msg = self.inner.recv(wait)
            if msg is None:
                timed_out = True
                continue
            timed_out = False
            if msg.arbitration_id == SYNC_ID and self.on_sync is not None:
                self.on_sync(msg.data)
            chain = self._rx_chains.get(msg.arbitration_id)
            if chain is None:
                chain = self._chain("rx", msg.arbitration_id)
            n = self._enter(msg, "rx", chain, heap, self._rx_reordered) if chain else 1
            if n:
                ready.extend([msg] * (n - 1))
                return self._delivered_rx(msg)

    def _delivered_rx(self, msg):
        if self._rx_reordered:  # held frames come right after this one (and its duplicate)
            now = self.now()
            for due, held in self._rx_reordered:
                if due <= now:
                    self._rx_ready.append(held)
                else:
                    heapq.heappush(self._rx_heap, (due, next(self._seq), held))
            self._rx_reordered.clear()
        return msg

    # -- sending ---------------------------------------------------------------------------
    def send(self, msg, timeout: float | None = None) -> None:
        """Sends ``msg`` through the faults: now, later, twice, or not at all."""
        self._send(msg, self.inner.send)

    def send_frame(self, cob_id: int, data: bytes, more: bool = False) -> None:
        """``send`` of a classical data frame, at once (each frame meets the faults at its
        own time, so none is held for the next). ``more``: what the faults send now goes out
        ordered (``NodeBus.send_ordered``), so that the frame sent next cannot overtake it."""
        self._send(classical_frame(cob_id, data), self._send_ordered if more else self.inner.send)

    def _send_ordered(self, msg) -> None:
        self.inner.send_ordered(msg.arbitration_id, msg.data)

    def _send(self, msg, out: Callable) -> None:
        """``msg`` through the faults; ``out`` sends what goes now (held copies go later by
        ``inner.send``)."""
        chain = self._tx_chains.get(msg.arbitration_id)
        if chain is None:
            chain = self._chain("tx", msg.arbitration_id)
        with self._tx_cond:
            if self._tx_heap:
                self._release_tx_due()
            if not chain:
                out(msg)
                if self._tx_reordered:
                    self._release_reordered_tx()
                return
            n = self._enter(msg, "tx", chain, self._tx_heap, self._tx_reordered)
            if n:
                self._sent(msg, n, out)
            if self._tx_heap:
                self._tx_cond.notify()
                if self._tx_thread is None:
                    self._tx_thread = threading.Thread(target=self._tx_worker, daemon=True,
                                                       name=f"faults-tx-{self.node}")
                    self._tx_thread.start()

    def _sent(self, msg, copies: int = 1, out: Callable | None = None) -> None:
        out = self.inner.send if out is None else out
        for _ in range(copies):
            out(msg)
        if self._tx_reordered:
            self._release_reordered_tx()

    def _release_reordered_tx(self) -> None:
        """Held frames go right after the frame just sent (and its duplicate)."""
        held = self._tx_reordered[:]
        self._tx_reordered.clear()
        now = self.now()
        for due, h in held:
            if due <= now:
                self._sent(h)
            else:
                heapq.heappush(self._tx_heap, (due, next(self._seq), h))

    def _release_tx_due(self) -> float | None:
        """Sends the held frames that are due; returns how long until the next one."""
        heap = self._tx_heap
        while heap:
            early = heap[0][0] - self.now()
            if early > 0:
                return early
            self._sent(heapq.heappop(heap)[2])
        return None

    def _tx_worker(self) -> None:
        import can

        with self._tx_cond:
            while not self._closed:
                try:
                    early = self._release_tx_due()
                except (OSError, can.CanError):
                    return  # the bus went away under us: the node sees that on its own send
                self._tx_cond.wait(None if early is None else max(early, MIN_WAIT_S))

    # -- the end ---------------------------------------------------------------------------
    def counts_by_kind(self) -> dict[str, int]:
        """Injected faults per kind (corrupt: error frames)."""
        out: Counter = Counter()
        for (kind, _), n in self.counts.items():
            out[kind] += n
        return dict(out)

    def by_fault(self) -> dict[int, dict]:
        """Per fault of the scenario (its place in the list), the frames it took on this bus
        in both directions and the run's time of the first and the last [s]."""
        out: dict[int, dict] = {}
        for f in (*self._injectors["rx"], *self._injectors["tx"]):
            seen = out.setdefault(f.index, {"frames": 0, "first_t": None, "last_t": None})
            if f.taken:
                seen["frames"] += f.taken
                first, last = seen["first_t"], seen["last_t"]
                seen["first_t"] = f.first_t if first is None else min(first, f.first_t)
                seen["last_t"] = f.last_t if last is None else max(last, f.last_t)
        return out

    def close(self) -> None:
        """Stops the sending thread (held frames are dropped) and ends the open windows."""
        with self._tx_cond:
            self._closed = True
            self._tx_cond.notify()
        if self._tx_thread is not None:
            self._tx_thread.join(timeout=1.0)
        t = self.now()
        for d in DIRECTIONS:
            for f in self._injectors[d]:
                if f.active:
                    self._end_window(f, d, t)

    def shutdown(self) -> None:
        self.close()
        self.inner.shutdown()
