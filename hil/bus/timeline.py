"""Wire-timed delivery: an emulated bus (virtual, UDP multicast) delivers frames as a CAN bus
at a given bitrate would.

Every node sees every frame, its own included (the UDP multicast bus loops a sender's frames
back to it; the virtual bus is opened with ``receive_own_messages=True``), so each receiving
node keeps the same virtual bus timeline by itself, with no coordinator:

- a frame becomes ready when it arrives (its receive timestamp: the kernel's for UDP, the
  sender's clock for the virtual bus);
- the bus carries one frame at a time, for the frame's exact length in bits (``wire.py``,
  intermission included);
- when the bus frees, the lowest identifier among the frames ready by then wins
  arbitration; on an idle bus a frame starts when it arrives;
- a frame is delivered to the application at its virtual end of frame (the last EOF bit),
  with that time as its timestamp; the node's own frames take their slots and are dropped.

Limits of the model:
- the host transport's latency and jitter (arrival minus send: tens of microseconds over UDP
  loopback, more on a loaded machine) add to the wire time: an emulated round trip is the
  wire time plus what the unemulated bus measures;
- arbitration sees a frame only once it has arrived: a frame that a real node would have
  queued in time but that arrives late here loses a slot it would have won;
- each receiver lays its own timeline, from the same timestamps (UDP in one namespace: the
  kernel stamps a datagram once for all the sockets it reaches; the virtual bus: the
  sender's clock), so the nodes' timelines agree; they can differ only when a frame, stamped
  before a node's decision, reached its socket after it (microseconds of kernel or thread
  latency between stamping and queueing): two nodes may then order two nearly simultaneous
  frames differently (a real bus has one order);
- no error frames, no retransmissions, no bit timing inside a frame;
- a node's frames go on the wire in the order it sends them, as from a CAN controller's
  transmit queue (SocketCAN's is first in, first out). Twice over:
  - the sender: a node's next frame is handed to the transport only once its previous one
    has won arbitration on the node's own timeline (``WireTimedBus.send_frame`` waits for
    that, at most ``ECHO_TIMEOUT_S``). Without it, a lockstep master's RPDO and the next
    SYNC, sent back to back while a heartbeat held the bus, both waited for it, and the
    SYNC (0x080) won over the RPDO (0x201): the drive applied the force a cycle late;
  - every receiver, where the transport names a frame's sender (the UDP bus: ``UdpBus``
    tags a wire-timed node's datagrams): of one sender's frames only the first not yet
    laid contends (``BusTimeline.add``'s ``sender``). The sender's wait alone does not
    suffice: a frame stamped before the sender's decision but queued on the sender's socket
    after it (a loaded host defers the kernel's delivery) can hold the bus on the drive's
    timeline and not on the master's, so that the SYNC sent after the RPDO's slot still
    meets the RPDO waiting there and wins (a CI run's lockstep left MIL with 2 RPDOs
    counted forged);
- classical frames only: anything else (a CAN FD frame on the virtual bus) takes the slot of
  the longest classical frame.

``BusTimeline`` is the pure timeline (times in, decisions out, no clock); ``WireTimedBus``
(a ``hil.bus.base.NodeBus``) wraps the node's bus with it and a clock. No python-can import
here: the bus below is anything with ``recv(timeout)`` returning frames with python-can's
``Message`` attributes, opened without own identifiers (this layer needs the node's own
frames: they take their slots); sending goes straight to it.
"""

from __future__ import annotations

import heapq
import itertools
import math
import sys
from collections import deque

from hil.bus.base import NodeBus
from hil.bus.wire import INTERMISSION_BITS, MAX_DATA, frame_bits_max, message_bits
from hil.cycle import FrameClock


class BusTimeline:
    """The frames one node has seen, laid on a bus of ``bitrate`` [bit/s].

    ``add`` the frames as they arrive, ``advance(now)`` to decide every arbitration due by
    ``now``, then ``pop_delivered(now)`` the frames whose end of frame has passed. A decision
    at time t is final only once every frame that arrived by t has been added, so ``advance``
    never decides later than its ``now``, and the caller adds what it received before
    calling it."""

    def __init__(self, bitrate: float):
        if not bitrate > 0:
            raise ValueError(f"bitrate (={bitrate}) must be > 0")
        self.bit_s = 1.0 / bitrate
        self.busy_until = -math.inf  # end of the last frame laid on the bus (intermission)
        self._arrived: list = []  # heap (arrival, seq, id, bits, item, deliver, sender)
        self._ready: list = []  # heap (id, arrival, seq, bits, item, deliver, sender): contend
        self._behind: dict = {}  # sender -> deque of its arrived frames; the first contends
        self._delivered: deque = deque()  # (end of frame, item) in bus order, to deliver
        self._waiting = 0  # frames to deliver not yet laid (in _arrived, _ready, _behind)
        self._seq = itertools.count()
        self.frames = 0  # frames laid on the bus so far
        self.laid_silent: deque = deque(maxlen=64)  # items of deliver=False frames laid

    def add(self, arrival_s: float, arbitration_id: int, bits: int, item, *,
            deliver: bool = True, sender=None) -> None:
        """A frame that arrived at ``arrival_s`` and is ``bits`` bit times long (with the
        intermission). ``deliver=False``: it takes its slot but is never delivered.
        ``sender``: who sent it, where known (None: not known): a sender's frames contend one
        at a time, in the order they arrived, as from a transmit queue."""
        heapq.heappush(self._arrived, (arrival_s, next(self._seq), arbitration_id, bits, item,
                                       deliver, sender))
        self._waiting += deliver

    def next_decision(self) -> float | None:
        """When the next arbitration takes place (None: no frame is waiting)."""
        if self._ready:
            return self.busy_until
        if self._arrived:
            return max(self.busy_until, self._arrived[0][0])
        return None

    def advance(self, now: float) -> None:
        """Decides every arbitration due at or before ``now``, in bus order."""
        arrived, ready, behind, bit_s = self._arrived, self._ready, self._behind, self.bit_s
        while (t := self.next_decision()) is not None and t <= now:
            while arrived and arrived[0][0] <= t:
                arrival, seq, ident, bits, item, deliver, sender = heapq.heappop(arrived)
                entry = (ident, arrival, seq, bits, item, deliver, sender)
                if sender is None:
                    heapq.heappush(ready, entry)
                elif (queue := behind.get(sender)) is not None:
                    queue.append(entry)  # behind the sender's frame that contends
                else:
                    behind[sender] = deque()
                    heapq.heappush(ready, entry)
            _, _, _, bits, item, deliver, sender = heapq.heappop(ready)  # lowest ID wins
            if sender is not None:  # the sender's next frame contends from now
                if queue := behind[sender]:
                    heapq.heappush(ready, queue.popleft())
                else:
                    del behind[sender]
            end = t + bits * bit_s
            self.busy_until = end
            self.frames += 1
            if deliver:
                self._waiting -= 1
                self._delivered.append((end - INTERMISSION_BITS * bit_s, item))
            else:
                self.laid_silent.append(item)

    def pop_delivered(self, now: float):
        """(end of frame, item) of the next frame whose end of frame is at or before ``now``,
        or None."""
        if self._delivered and self._delivered[0][0] <= now:
            return self._delivered.popleft()
        return None

    def next_wake(self) -> float | None:
        """The earliest time a frame to deliver may be due: the end of frame of the first one
        laid on the bus, else the next arbitration if one waits; None when nothing can be
        delivered before another frame arrives."""
        if self._delivered:
            return self._delivered[0][0]
        if self._waiting:
            return self.next_decision()
        return None

    @property
    def queued(self) -> int:
        """Frames that have arrived and wait for the bus."""
        return (len(self._arrived) + len(self._ready)
                + sum(len(queue) for queue in self._behind.values()))


class WireTimedBus(NodeBus):
    """``recv`` of ``bus`` as a CAN bus of ``bitrate`` would deliver it, for a
    node that sends ``own_ids`` (those take their slots, then are dropped).

    ``recv(timeout)`` returns the next frame at its virtual end of frame, or None at the
    timeout: it sleeps to the earlier of the two and spins the last ``spin_s`` (as
    ``hil.cycle.MonotonicClock`` does), so it returns within tens of microseconds of the
    time. ``spin_s=0`` for a node that needs no precise wake-up (the logger): frames then
    come late by a sleep's wake-up latency, in order and with their exact timestamps.
    ``clock``: ``now()`` and ``sleep_until()`` on the clock of the frames' timestamps
    (default: ``hil.cycle.FrameClock``, python-can's ``time.time``). The timeline runs on
    the timestamps themselves: no offset to another clock enters the arrivals, so nothing but
    the timestamps orders them (an offset re-measured between two frames 10 us apart, off by
    more than that, once laid a SYNC ahead of the RPDO sent before it)."""

    POLL_S = 10e-6  # how often the last ``spin_s`` before a timeout polls the bus
    # how long a node's next frame waits for its previous one's echo (a loaded VM stalls a
    # process for milliseconds; a bus that returns no echo at all costs this once per frame)
    ECHO_TIMEOUT_S = 0.02

    def __init__(self, bus, bitrate: float, own_ids: frozenset[int] = frozenset(), *,
                 spin_s: float = 200e-6, clock=None):
        super().__init__(own_ids)
        self.bus = bus
        self.cfg = getattr(bus, "cfg", None)
        self.python_can = getattr(bus, "python_can", bus)
        self.bitrate = bitrate
        self.timeline = BusTimeline(bitrate)
        self.clock = clock if clock is not None else FrameClock(spin_s)
        self.spin_s = spin_s
        self._in_flight: tuple[int, bytes] | None = None  # own frame not yet on the wire
        self.unordered = 0  # own frames sent without their predecessor's echo in time

    def send(self, msg, timeout: float | None = None) -> None:
        self._queue_behind(msg.arbitration_id, msg.data)
        self.bus.send(msg, timeout)

    def send_frame(self, cob_id: int, data: bytes, more: bool = False) -> None:
        """Each frame at once, behind the node's previous one (``_queue_behind``); ``more`` is
        not passed on: a frame held to go with the next would reach every timeline with the
        same stamp as it, and lose the arbitration to a lower identifier sent after it."""
        self._queue_behind(cob_id, data)
        self.bus.send_frame(cob_id, data)

    def _queue_behind(self, cob_id: int, data) -> None:
        """A CAN controller's transmit queue, first in, first out: an own frame waits until
        the node's previous own frame has won arbitration on this node's timeline (its echo
        added and its slot decided). The next frame's arrival is then after that slot's start
        on every timeline (they share the stamps), so it can never overtake it. A previous
        frame whose echo does not come within ``ECHO_TIMEOUT_S`` is given up (counted in
        ``unordered``): the order of the two is then the arbitration's."""
        if cob_id not in self._own_ids:
            return
        if self._in_flight is not None:
            self._wait_in_flight()
        self._in_flight = (cob_id, bytes(data))

    def _wait_in_flight(self) -> None:
        clock, timeline = self.clock, self.timeline
        deadline = clock.now() + self.ECHO_TIMEOUT_S
        while True:
            now = self._drain()
            timeline.advance(now)
            laid = timeline.laid_silent
            while laid and self._in_flight is not None:
                msg = laid.popleft()
                if (msg.arbitration_id, bytes(msg.data)) == self._in_flight:
                    self._in_flight = None
            if self._in_flight is None:
                return
            if now >= deadline:
                self.unordered += 1
                self._in_flight = None
                return
            due = timeline.next_decision()
            clock.sleep_until(min(deadline, due if due is not None and due > now
                                  else now + self.POLL_S))

    def _add(self, msg, now: float) -> None:
        """The frame ``self.bus.recv`` returned last; its sender is the bus's ``sender``
        (a transport that names none has no such attribute, or None)."""
        arrival = msg.timestamp or now
        try:
            bits = message_bits(msg).total
        except ValueError:  # not a classical frame (CAN FD, or DLC and data disagree)
            bits = frame_bits_max(MAX_DATA, extended=bool(msg.is_extended_id))
        self.timeline.add(arrival, msg.arbitration_id, bits, msg,
                          deliver=msg.arbitration_id not in self._own_ids,
                          sender=getattr(self.bus, "sender", None))

    def _drain(self) -> float:
        """Adds every frame already received; returns the time read before reading them, so
        that every frame stamped by then has been added (a frame stamped after it waits for
        the next decision)."""
        now = self.clock.now()
        recv = self.bus.recv
        while (msg := recv(0.0)) is not None:
            self._add(msg, now)
        return now

    def _wait_for_frame(self, deadline: float | None):
        """The next frame from the bus, or None at ``deadline``: a blocking wait, then polling
        for the last ``spin_s`` (a select timeout wakes late as a sleep does)."""
        if deadline is None:
            return self.bus.recv(None)
        remaining = deadline - self.clock.now() - self.spin_s
        if remaining > 0:
            msg = self.bus.recv(remaining)
            if msg is not None:
                return msg
        while (now := self.clock.now()) < deadline:
            msg = self.bus.recv(0.0)
            if msg is not None:
                return msg
            self.clock.sleep_until(min(deadline, now + self.POLL_S))
        return None

    def recv(self, timeout: float | None):
        """The next frame not sent by this node, delivered at its virtual end of frame, or
        None after ``timeout`` seconds."""
        clock, timeline = self.clock, self.timeline
        deadline = None if timeout is None else clock.now() + max(0.0, timeout)
        while True:
            now = self._drain()
            timeline.advance(now)
            done = timeline.pop_delivered(now)
            if done is not None:
                end_of_frame, msg = done
                msg.timestamp = end_of_frame
                return msg
            if deadline is not None and now >= deadline:
                return None
            wake = timeline.next_wake()
            if wake is None:  # nothing to deliver before another frame comes
                msg = self._wait_for_frame(deadline)
                if msg is not None:
                    self._add(msg, clock.now())
                continue
            clock.sleep_until(wake if deadline is None else min(wake, deadline))

    def shutdown(self) -> None:
        if self.unordered:
            print(f"wire-timed bus: {self.unordered} frame(s) sent before the echo of the "
                  f"node's previous frame came ({self.ECHO_TIMEOUT_S * 1e3:g} ms): their "
                  f"order on the wire was the arbitration's", file=sys.stderr)
        self.bus.shutdown()
