"""Wire-timed delivery (hil/bus/timeline.py): the virtual bus timeline frame by frame on a
fake clock, then the wrapper on python-can's virtual bus with the real clock."""

import statistics
import time
from types import SimpleNamespace

import pytest

from hil.bus.timeline import BusTimeline, WireTimedBus
from hil.bus.wire import frame_bits
from hil.cycle import FakeClock

BITRATE = 1_000_000
US = 1e-6
T0 = 100.0  # the fake clock's start (a python-can timestamp of 0 means "not set")


def frame(ident, data=b"\x00", t=0.0):
    """A frame arriving ``t`` after T0."""
    return SimpleNamespace(arbitration_id=ident, data=bytearray(data), is_extended_id=False,
                           is_remote_frame=False, dlc=len(data), timestamp=T0 + t)


def bits(f):
    return frame_bits(f.arbitration_id, bytes(f.data))


class ScriptedBus:
    """A python-can-like bus on a FakeClock: each frame arrives at its timestamp."""

    def __init__(self, clock, frames):
        self.clock = clock
        self.pending = sorted(frames, key=lambda f: f.timestamp)
        self.sent = []

    def recv(self, timeout):
        if self.pending and self.pending[0].timestamp <= self.clock.now():
            return self.pending.pop(0)
        if timeout is None:
            timeout = float("inf")
        if self.pending and self.pending[0].timestamp <= self.clock.now() + timeout:
            self.clock.t = self.pending[0].timestamp
            return self.pending.pop(0)
        self.clock.advance(timeout)
        return None

    def send(self, msg):
        self.sent.append(msg)

    def shutdown(self):
        pass


def wired(frames, own=frozenset()):
    clock = FakeClock(T0)
    bus = WireTimedBus(ScriptedBus(clock, frames), BITRATE, own, clock=clock)
    return bus, clock


def end_of_frame(start, f):
    """The clock time of ``f``'s end of frame when it starts ``start`` after T0."""
    return T0 + start + (bits(f) - 3) / BITRATE


def test_a_frame_on_an_idle_bus_comes_at_its_end_of_frame():
    f = frame(0x181, bytes(range(8)), t=10 * US)
    bus, clock = wired([f])
    got = bus.recv(1.0)
    assert got is f
    assert clock.now() == pytest.approx(end_of_frame(10 * US, f), abs=1e-12)
    assert got.timestamp == pytest.approx(clock.now(), abs=1e-12)


def test_queued_frames_go_lowest_id_first_and_back_to_back():
    first = frame(0x300, bytes(8), t=0.0)
    enc = frame(0x182, bytes(5), t=5 * US)  # arrives first, while 0x300 is on the bus
    drive = frame(0x181, bytes(8), t=20 * US)  # arrives later, but before the bus frees
    bus, clock = wired([first, enc, drive])
    order = [bus.recv(1.0) for _ in range(3)]
    assert order == [first, drive, enc]
    t_free = bits(first) / BITRATE  # intermission included
    assert drive.timestamp == pytest.approx(end_of_frame(t_free, drive), abs=1e-12)
    assert enc.timestamp == pytest.approx(end_of_frame(t_free + bits(drive) / BITRATE, enc),
                                          abs=1e-12)


def test_on_an_idle_bus_the_first_to_arrive_goes_first():
    # the limit of the model: a frame that arrives 1 us late loses the slot to a higher ID
    enc = frame(0x182, bytes(5), t=0.0)
    drive = frame(0x181, bytes(8), t=1 * US)
    bus, _ = wired([enc, drive])
    assert [bus.recv(1.0), bus.recv(1.0)] == [enc, drive]


def test_own_frames_take_their_slot_and_are_dropped():
    sync = frame(0x080, b"\x05", t=0.0)
    tpdo = frame(0x181, bytes(8), t=10 * US)
    bus, clock = wired([sync, tpdo], own=frozenset({0x080}))
    assert bus.recv(1.0) is tpdo
    assert clock.now() == pytest.approx(end_of_frame(bits(sync) / BITRATE, tpdo), abs=1e-12)
    assert bus.recv(0.01) is None


class EchoBus(ScriptedBus):
    """A ScriptedBus that carries what the node sends: each frame comes back (to the node and
    in ``carried``, what every other node sees) stamped 1 us after it was sent (a transport's
    latency: a kernel stamp comes after the clock reading that decided to send)."""

    def __init__(self, clock, frames):
        super().__init__(clock, frames)
        self.carried = list(frames)

    def send_frame(self, cob_id, data):
        f = frame(cob_id, data, t=self.clock.now() + 1 * US - T0)
        self.carried.append(f)
        self.pending = sorted(self.pending + [f], key=lambda g: g.timestamp)


def test_a_node_s_frames_go_on_the_wire_in_the_order_it_sends_them():
    # A lockstep master sends its RPDO and at once the next SYNC while a heartbeat holds the
    # bus. On a CAN controller's first-in-first-out transmit queue the RPDO goes first; had
    # both been handed over at once, both would wait for the heartbeat and the SYNC (0x080)
    # would win over the RPDO (0x201): the drive would apply the force a cycle late.
    heartbeat = frame(0x701, b"\x05", t=0.0)
    clock = FakeClock(T0 + 10 * US)
    echo = EchoBus(clock, [heartbeat])
    master = WireTimedBus(echo, BITRATE, frozenset({0x080, 0x201}), clock=clock)
    master.send_frame(0x201, bytes(4))
    master.send_frame(0x080, b"\x01")
    assert master.unordered == 0
    # every other node lays the same frames, from their stamps, in this order
    seen = BusTimeline(BITRATE)
    for f in echo.carried:
        seen.add(f.timestamp, f.arbitration_id, bits(f), f.arbitration_id)
    seen.advance(T0 + 1.0)
    order = []
    while (done := seen.pop_delivered(T0 + 1.0)) is not None:
        order.append(done[1])
    assert order == [0x701, 0x201, 0x080]
    # the SYNC was handed over once the RPDO had won the bus, at the heartbeat's end
    assert echo.carried[-1].timestamp >= T0 + bits(heartbeat) / BITRATE - 1e-12
    assert master.recv(0.01) is heartbeat  # what the node drained while it waited is kept


def _order(frames, senders):
    """The delivery order of ``frames`` (arriving at their timestamps) on a timeline that
    knows the sender of each (``senders``: one per frame, None: not known)."""
    tl = BusTimeline(BITRATE)
    for f, sender in zip(frames, senders):
        tl.add(f.timestamp, f.arbitration_id, bits(f), f.arbitration_id, sender=sender)
    tl.advance(T0 + 1.0)
    order = []
    while (done := tl.pop_delivered(T0 + 1.0)) is not None:
        order.append(done[1])
    return order


def test_a_sender_s_frames_contend_one_at_a_time_in_the_order_they_arrived():
    # What the drive's timeline held when a lockstep run lost its bit-identity (a CI run on
    # a loaded host): a babbler's frame, which the master had not yet read when it decided
    # that its RPDO had won an idle bus, holds the bus; the RPDO and the SYNC the master sent
    # next both arrive while it does. By identifiers alone the SYNC wins, and the drive
    # applies the force a cycle late; from one sender's transmit queue the RPDO goes first.
    babble = frame(0x7FF, bytes(8), t=0.0)
    rpdo, sync = frame(0x201, bytes(4), t=10 * US), frame(0x080, b"\x01", t=40 * US)
    frames = [babble, rpdo, sync]
    assert _order(frames, [None, None, None]) == [0x7FF, 0x080, 0x201]
    assert _order(frames, [None, "master", "master"]) == [0x7FF, 0x201, 0x080]
    # another sender's frames still win by identifier against each of them in turn
    tpdo = frame(0x181, bytes(8), t=20 * US)
    assert _order(frames + [tpdo], [None, "master", "master", "drive"]) == [
        0x7FF, 0x181, 0x201, 0x080]
    # one sender's frames go in the order they arrived, whatever their identifiers
    heartbeat = frame(0x701, b"\x05", t=20 * US)
    assert _order(frames + [heartbeat], [None, "master", "master", "master"]) == [
        0x7FF, 0x201, 0x701, 0x080]


def test_a_sender_s_frames_keep_their_order_on_a_wire_timed_bus_that_reads_senders():
    # the same through WireTimedBus: the bus below says each frame's sender in ``sender``
    babble = frame(0x7FF, bytes(8), t=0.0)
    rpdo, sync = frame(0x201, bytes(4), t=10 * US), frame(0x080, b"\x01", t=40 * US)
    senders = {id(babble): None, id(rpdo): -7.0, id(sync): -7.0}
    clock = FakeClock(T0 + 300 * US)  # (the drive reads all three at once)

    class Tagging(ScriptedBus):
        sender = None

        def recv(self, timeout):
            got = super().recv(timeout)
            self.sender = None if got is None else senders[id(got)]
            return got

    bus = WireTimedBus(Tagging(clock, [babble, rpdo, sync]), BITRATE, clock=clock)
    assert [bus.recv(1.0) for _ in range(3)] == [babble, rpdo, sync]
    assert bus.timeline.queued == 0


def test_a_frame_whose_predecessor_never_echoes_waits_a_bounded_time_and_is_counted():
    clock = FakeClock(T0)
    silent = ScriptedBus(clock, [])
    silent.send_frame = lambda cob_id, data: None  # a transport that returns no echo
    node = WireTimedBus(silent, BITRATE, frozenset({0x181, 0x182}), clock=clock)
    node.send_frame(0x181, bytes(8))
    node.send_frame(0x182, bytes(4))
    assert node.unordered == 1
    assert clock.now() == pytest.approx(T0 + WireTimedBus.ECHO_TIMEOUT_S, abs=1e-9)


def test_a_timeout_before_the_end_of_frame_returns_none_and_keeps_the_frame():
    f = frame(0x181, bytes(8), t=0.0)
    bus, clock = wired([f])
    assert bus.recv(50 * US) is None
    assert clock.now() == pytest.approx(T0 + 50 * US, abs=1e-12)
    assert bus.recv(1.0) is f
    assert clock.now() == pytest.approx(end_of_frame(0.0, f), abs=1e-12)


def test_frames_read_late_are_laid_on_the_bus_by_their_arrival_times():
    # the node reads nothing for 5 ms; the frames' timestamps still decide the timeline
    a = frame(0x200, bytes(8), t=0.0)
    b = frame(0x100, bytes(8), t=30 * US)  # arrives while a is on the bus: goes next
    c = frame(0x050, bytes(1), t=2000 * US)  # arrives on an idle bus long after
    bus, clock = wired([a, b, c])
    clock.t = T0 + 5e-3
    got = [bus.recv(0.0) for _ in range(3)]
    assert got == [a, b, c]
    assert b.timestamp == pytest.approx(end_of_frame(bits(a) / BITRATE, b), abs=1e-12)
    assert c.timestamp == pytest.approx(end_of_frame(2000 * US, c), abs=1e-12)


def test_a_frame_that_is_not_classical_takes_the_longest_classical_slot():
    fd = frame(0x181, bytes(64), t=0.0)  # a CAN FD payload on the virtual bus
    bus, clock = wired([fd])
    assert bus.recv(1.0) is fd
    assert clock.now() == pytest.approx(T0 + (135 - 3) / BITRATE, abs=1e-12)


def test_timeline_alone_decides_only_up_to_now():
    tl = BusTimeline(BITRATE)
    tl.add(0.0, 0x300, 100, "a")
    tl.add(10 * US, 0x200, 100, "b")
    tl.advance(50 * US)  # a is on the bus; the slot after it is decided at 100 us
    assert tl.pop_delivered(50 * US) is None and tl.queued == 1
    tl.add(60 * US, 0x100, 100, "c")  # arrives before the bus frees: it wins
    tl.advance(1.0)
    assert [tl.pop_delivered(1.0)[1] for _ in range(3)] == ["a", "c", "b"]
    assert tl.frames == 3 and tl.busy_until == pytest.approx(300 * US)


def test_bitrate_must_be_positive():
    with pytest.raises(ValueError):
        BusTimeline(0)


# --- the real clock, python-can's virtual bus ----------------------------------------------


def _virtual_pair(own_ids=frozenset({0x080})):
    import can

    channel = f"timeline-{time.monotonic_ns()}"
    tx = can.Bus(interface="virtual", channel=channel, receive_own_messages=True)
    rx = can.Bus(interface="virtual", channel=channel, receive_own_messages=True)
    return tx, WireTimedBus(rx, BITRATE, own_ids)


def test_delivery_and_timeouts_are_on_time_on_the_real_clock():
    import can

    tx, rx = _virtual_pair()
    late_us, timeout_late_us = [], []
    try:
        for k in range(60):
            msg = can.Message(arbitration_id=0x181, data=bytes([k] * 8), is_extended_id=False)
            t_send = time.monotonic()
            tx.send(msg)
            got = rx.recv(0.1)
            t_got = time.monotonic()
            assert got is not None and got.data == msg.data
            wire = (frame_bits(0x181, bytes([k] * 8)) - 3) / BITRATE
            # stamped at the sender's send, delivered at its end of frame on that clock
            sent = tx.recv(0.1)
            # (a float of epoch seconds resolves 0.24 us)
            assert got.timestamp == pytest.approx(sent.timestamp + wire, abs=0.5e-6)
            assert time.time() >= got.timestamp
            late_us.append((t_got - t_send - wire) * 1e6)
            t0 = time.monotonic()
            assert rx.recv(0.002) is None
            timeout_late_us.append((time.monotonic() - t0 - 0.002) * 1e6)
    finally:
        tx.shutdown()
        rx.shutdown()
    # Never early: no frame before its end of frame, no timeout before its time (1 us: two
    # clocks read apart). How late is the host's (about 50 us quiet, milliseconds on a loaded
    # machine): a benchmark figure (crane-hil bench: the wire-timed round trip), not a test's.
    assert min(late_us) >= -1, late_us
    assert min(timeout_late_us) >= -1, timeout_late_us


def test_two_receivers_lay_the_same_timeline_from_the_same_timestamps():
    # every node keeps its own timeline; with no clock offset of its own in the arrivals they
    # agree to the bit: same order, same end-of-frame timestamps (bursts that contend)
    import can

    channel = f"timeline-{time.monotonic_ns()}"
    tx = can.Bus(interface="virtual", channel=channel)
    rx = [WireTimedBus(can.Bus(interface="virtual", channel=channel), BITRATE)
          for _ in range(2)]
    seen = [[], []]
    try:
        for burst in range(20):
            for ident in (0x201, 0x080, 0x182, 0x181)[burst % 3:]:
                tx.send(can.Message(arbitration_id=ident, data=bytes([burst] * 8),
                                    is_extended_id=False))
            for got, bus in zip(seen, rx):
                while (msg := bus.recv(0.005)) is not None:
                    got.append((msg.arbitration_id, msg.data[0], msg.timestamp))
    finally:
        tx.shutdown()
        for bus in rx:
            bus.shutdown()
    assert len(seen[0]) == 20 * 4 - 7 * 1 - 6 * 2 and seen[0] == seen[1]


def test_node_bus_is_wire_timed_only_with_a_bitrate_on_an_emulated_bus():
    import can

    from hil.bus.base import CanBus
    from hil.bus.transport import BusConfig, open_bus
    from hil.config.loader import load_dataclass
    from hil.errors import ConfigError

    channel = f"nodebus-{time.monotonic_ns()}"
    plain = BusConfig(interface="virtual", channel=channel)
    timed = BusConfig(interface="virtual", channel=channel, bitrate=500_000)
    with open_bus(plain) as a, open_bus(timed, frozenset({0x080})) as b:
        assert type(a) is CanBus  # no cost without bitrate
        assert type(b) is WireTimedBus and type(b.bus) is CanBus and b.bus.own_ids == set()
        b.own_ids = frozenset({0x080, 0x201})  # as a node's assembly sets them
        assert b.own_ids == {0x080, 0x201} and b.bus.own_ids == set()
        t0 = time.monotonic()
        b.send(can.Message(arbitration_id=0x080, data=b"\x01", is_extended_id=False))
        a.send(can.Message(arbitration_id=0x181, data=bytes(8), is_extended_id=False))
        got = b.recv(0.5)
        # its own SYNC went first (sent first, lower ID), then the TPDO: both wire times
        wire = (frame_bits(0x080, b"\x01") + frame_bits(0x181, bytes(8)) - 3) / 500e3
        assert got.arbitration_id == 0x181 and time.monotonic() - t0 >= 0.9 * wire
        assert b.recv(0.01) is None  # its own frame was dropped
        assert a.recv(0.2).arbitration_id == 0x080  # the plain bus: at once, own frames kept
    assert not BusConfig(interface="socketcan", channel="can0", bitrate=1_000_000).wire_timed
    with pytest.raises(ConfigError, match="bitrate .*1000000"):
        load_dataclass(BusConfig, {"interface": "udp_multicast", "bitrate": 2_000_000})
    with pytest.raises(ConfigError, match="bitrate .*> 0"):
        load_dataclass(BusConfig, {"interface": "virtual", "bitrate": 0})


def test_frames_read_together_keep_the_order_and_gaps_of_their_timestamps():
    # a node preempted for 300 us reads an RPDO and the SYNC sent 5 us after it in one go:
    # the timeline lays them by their timestamps (the RPDO on an idle bus at once, the SYNC
    # behind it), not by when they were read; no other clock enters the arrivals
    rpdo, sync = frame(0x201, bytes(8), t=0.0), frame(0x080, b"\x01", t=5 * US)
    clock = FakeClock(T0 + 300 * US)
    bus = WireTimedBus(ScriptedBus(clock, [rpdo, sync]), BITRATE, clock=clock)
    first, second = bus.recv(1.0), bus.recv(1.0)
    assert (first, second) == (rpdo, sync)
    assert first.timestamp == pytest.approx(end_of_frame(0.0, rpdo), abs=1e-12)
    assert second.timestamp == pytest.approx(T0 + bits(rpdo) / BITRATE
                                             + (bits(sync) - 3) / BITRATE, abs=1e-12)


def test_a_frame_stamped_after_the_decision_time_waits_for_the_next_decision():
    # the time is read before the queue: a frame read then but stamped later (here: 1 us
    # after the time read) is not taken as ready at that time
    early = frame(0x300, bytes(8), t=0.0)
    late = frame(0x100, bytes(8), t=1 * US)
    clock = FakeClock(T0)
    rx = ScriptedBus(clock, [early, late])
    recv = rx.recv

    def recv_late(timeout):  # the second frame reaches the queue while the first is read
        got = recv(timeout)
        if got is early:
            clock.t = T0 + 1 * US
        return got

    rx.recv = recv_late
    bus = WireTimedBus(rx, BITRATE, clock=clock)
    assert [bus.recv(1.0), bus.recv(1.0)] == [early, late]  # 0x300 was alone at T0: it won
