"""Polling for the next frame (docs/design.md): in real time the drive polls its bus from
``drive.sync_poll_s`` before the next SYNC is due to that long after, and the controller polls
for ``master.rx_poll_s`` after its SYNC for the TPDOs, instead of sleeping in the receive
(a sleeper's wake-up added tens of microseconds to each hop of the round trip here).

The buses here run on a fake clock: a receive that waits moves the clock to the next frame
or the timeout, a receive that does not wait (a poll) moves it by ``POLL_COST_S``. So a frame
taken by a poll is taken within ``POLL_COST_S`` of its arrival, and the tests can tell which
kind of receive took each frame."""

import heapq
import itertools
from dataclasses import replace

import pytest

from fakebus import (NMT_START, frame, nmt, rpdo, sdo_download, sync)
from hil.canopen.cia402 import ENABLE_OPERATION, SHUTDOWN
from hil.canopen.network import load_network
from hil.config.scenario import RunParams, Scenario
from hil.control.cycles import ControlCycles
from hil.control.state import Window
from hil.cycle import FakeClock
from hil.drive.node import DriveNode
from hil.drive.phase import Phase

T = 1e-3
POLL_COST_S = 5e-6  # what one receive that does not wait takes on the fake clock


class ScheduledBus:
    """Frames that arrive at given times on ``clock``; ``taken``: (how, arrival, received)
    of each frame received, how being "poll" (a receive that does not wait) or "wait"."""

    own_ids = frozenset()

    def __init__(self, clock: FakeClock, on_empty=None):
        self.clock = clock
        self.on_empty = on_empty
        self._due: list = []
        self._seq = itertools.count()
        self.taken: list[tuple[str, float, float, int]] = []
        self.sent: list = []

    def at(self, t: float, msg) -> None:
        heapq.heappush(self._due, (t, next(self._seq), msg))

    def recv(self, timeout=None):
        clock, due = self.clock, self._due
        if not due and self.on_empty is not None:
            self.on_empty()
        if due and due[0][0] <= clock.now():
            return self._take("poll" if not timeout else "wait")
        if not timeout:
            clock.advance(POLL_COST_S)
            return None
        until = clock.now() + timeout
        if due and due[0][0] <= until:
            clock.t = due[0][0]
            return self._take("wait")
        clock.t = until
        return None

    def _take(self, how: str):
        t, _, msg = heapq.heappop(self._due)
        self.taken.append((how, t, self.clock.now(), msg.arbitration_id))
        return msg

    def send(self, msg) -> None:
        self.sent.append(msg)


# -- the drive -------------------------------------------------------------------------------

def _drive_run(crane_fmu, poll_s: float, cycles: int = 40):
    """The drive's ``run`` in real time on a scheduled bus: the master's configuration and
    NMT start, then SYNCs every period (counter 1..), each followed 300 us later by the RPDO
    (Shutdown, then Enable operation); the run stops once every frame was taken."""
    sc = Scenario(run=RunParams(duration_s=1.0, settle_time_s=0.0))
    sc = replace(sc, drive=replace(sc.drive, sync_poll_s=poll_s))
    clock = FakeClock(100.0)
    holder = {}
    bus = ScheduledBus(clock, on_empty=lambda: holder["node"].stop_event.set())
    node = holder["node"] = DriveNode(sc, crane_fmu, load_network(), bus, "realtime",
                                      clock=clock, exit_on_disable=False)
    _configure_and_sync(bus, cycles)
    node.run(startup_timeout_s=5.0)
    node.crane.plant.close()
    return node, [tk for tk in bus.taken if tk[3] == 0x080]


def _configure_and_sync(bus: ScheduledBus, cycles: int) -> None:
    """The master's configuration and NMT start at 100.0001 s, then SYNCs every period from
    100.01 s (counter 1..), each followed 300 us later by the RPDO (Shutdown, then Enable
    operation)."""
    t = 100.0001
    for node_id, index, sub, value, size in ((1, 0x6060, 0, 10, 1), (1, 0x1019, 0, 240, 1),
                                             (1, 0x1006, 0, round(T * 1e6), 4),
                                             (1, 0x1400, 2, 1, 1), (1, 0x1800, 2, 1, 1),
                                             (2, 0x1800, 2, 1, 1)):
        bus.at(t, sdo_download(node_id, index, sub, value, size))
    bus.at(t, nmt(NMT_START))
    t0 = 100.01
    for k in range(cycles):
        bus.at(t0 + k * T, sync(k % 240 + 1))
        bus.at(t0 + k * T + 300e-6, rpdo(SHUTDOWN if k == 0 else ENABLE_OPERATION, 0))


def test_the_drive_takes_each_sync_in_a_poll_the_moment_it_arrives(crane_fmu):
    node, syncs = _drive_run(crane_fmu, poll_s=200e-6)
    assert node.started and len(syncs) == 40
    running = syncs[5:]  # from the SYNC after time zero: a SYNC is due at a time
    assert all(how == "poll" for how, *_ in running), running
    assert all(got - arrived <= POLL_COST_S + 1e-9 for _, arrived, got, _ in running)


def test_without_a_poll_the_drive_sleeps_until_the_sync_wakes_it(crane_fmu):
    node, syncs = _drive_run(crane_fmu, poll_s=0.0)
    assert node.started and len(syncs) == 40
    assert all(how == "wait" for how, *_ in syncs[5:])


def test_a_late_sync_after_the_poll_is_waited_for_not_polled_for(crane_fmu):
    """The poll ends ``sync_poll_s`` after the due time: a SYNC later than that (a master's
    stall) wakes a drive that sleeps, it does not spin until it comes."""
    sc = Scenario(run=RunParams(duration_s=1.0, settle_time_s=0.0))
    clock = FakeClock(100.0)
    node = DriveNode(sc, crane_fmu, load_network(), ScheduledBus(clock), "realtime",
                     clock=clock)
    try:
        node.sync.period_s = T
        node.sync.last_wall, node.sync._taken = 100.0, True
        node.phase = Phase.RUNNING
        poll = sc.drive.sync_poll_s
        assert not node._polls(100.0 + T - poll - 1e-6)
        assert node._polls(100.0 + T - poll) and node._polls(100.0 + T + poll - 1e-6)
        assert not node._polls(100.0 + T + poll)
    finally:
        node.crane.plant.close()


def test_a_drive_stopped_after_its_wait_ends_takes_the_syncs_of_the_stop(crane_fmu):
    """As the hog row's trips that were the machine's own: the host stopped the drive's CPU
    for 3.8 ms just as its wait for the poll's start ended empty; the SYNCs came meanwhile,
    and the drive, reading its clock after the stop, judged "no SYNC for 4.7 ms" without
    looking at its bus again. It looks again: no trip, every SYNC taken."""

    class StoppedAfterAWait(ScheduledBus):
        stop_at, stop_s, stopped = 100.03, 3.8e-3, False

        def recv(self, timeout=None):
            msg = super().recv(timeout)
            if msg is not None:
                self.clock.advance(POLL_COST_S)  # (the queued SYNCs: one read each)
            elif timeout and not self.stopped and self.clock.now() > self.stop_at:
                self.stopped = True
                self.clock.advance(self.stop_s)  # the CPU stopped between wait and clock
            return msg

    sc = Scenario(run=RunParams(duration_s=1.0, settle_time_s=0.0))
    clock = FakeClock(100.0)
    holder = {}
    bus = StoppedAfterAWait(clock, on_empty=lambda: holder["node"].stop_event.set())
    node = holder["node"] = DriveNode(sc, crane_fmu, load_network(), bus, "realtime",
                                      clock=clock, exit_on_disable=False)
    _configure_and_sync(bus, cycles=40)
    node.run(startup_timeout_s=5.0)
    node.crane.plant.close()
    assert bus.stopped
    assert node.report.watchdog_trips == 0, [e for e in node.report.events if e[2] == "watchdog"]
    assert len([tk for tk in bus.taken if tk[3] == 0x080]) == 40


# -- the controller -------------------------------------------------------------------------

class _Receiver(ControlCycles):
    """The controller's ``_frame`` alone: its window, bus and clock."""

    def __init__(self, clock, bus, poll_s):
        self.clock, self.bus = clock, bus
        self.window = Window(True, T, 0.6 * T, None, False, poll_s)


@pytest.mark.parametrize("arrives_after_s, how", [(150e-6, "poll"), (500e-6, "wait")])
def test_the_controller_polls_for_the_tpdos_then_sleeps(arrives_after_s, how):
    """A TPDO within ``rx_poll_s`` of the SYNC is taken by a poll the moment it arrives; a
    later one by a receive that waits (for the time left to the deadline)."""
    clock = FakeClock(10.0)
    bus = ScheduledBus(clock)
    bus.at(10.0 + arrives_after_s, frame(0x181, bytes(8)))
    r = _Receiver(clock, bus, poll_s=400e-6)
    r.window.poll_end = clock.now() + r.window.poll_s
    msg = r._frame(10.0 + 0.6 * T)
    assert msg is not None and msg.arbitration_id == 0x181
    (taken_how, arrived, got, _), = bus.taken
    assert taken_how == how and got - arrived <= POLL_COST_S + 1e-9


def test_the_controller_without_a_poll_sleeps_in_the_receive():
    clock = FakeClock(10.0)
    bus = ScheduledBus(clock)
    bus.at(10.0 + 150e-6, frame(0x181, bytes(8)))
    r = _Receiver(clock, bus, poll_s=0.0)
    r.window.poll_end = clock.now()
    assert r._frame(10.0 + 0.6 * T) is not None and bus.taken[0][0] == "wait"


def test_a_clock_that_stands_still_ends_the_poll():
    """A test's clock that no receive moves: the poll cannot time itself, so the receive
    waits instead of polling for ever."""

    class StillBus(ScheduledBus):
        def recv(self, timeout=None):
            self.taken.append(("poll" if not timeout else "wait", 0.0, 0.0, 0))
            return None

    clock = FakeClock(10.0)
    bus = StillBus(clock)
    r = _Receiver(clock, bus, poll_s=400e-6)
    r.window.poll_end = clock.now() + r.window.poll_s
    assert r._frame(10.0 + 0.6 * T) is None
    assert [how for how, *_ in bus.taken] == ["poll", "wait"]


def test_the_polls_are_configured_and_bounded():
    sc = Scenario()
    assert sc.drive.sync_poll_s == 200e-6 and sc.master.rx_poll_s == 400e-6
    assert replace(sc.drive, sync_poll_s=0.02).check()
    assert replace(sc.master, rx_poll_s=0.02).check()
    assert not replace(sc.master, rx_poll_s=0.0).check()
