"""Fault injection on a real python-can bus: two buses of ``open_bus`` on a private channel, a sender
at 1 kHz and a receiver whose bus has the faults; and a babbler on a bus of its own.

The tests run on the virtual bus, and once more on the UDP multicast bus inside a private
network namespace (as root): the last test runs this module there with
``$CRANE_HIL_FAULTS_TRANSPORT=udp_multicast``.
"""

import itertools
import os
import shutil
import subprocess
import sys
import threading
import time
from pathlib import Path

import can
import pytest

from hil.bus.babble import Babbler
from hil.bus.faults import (RETRANSMISSION_S, Babble, Corrupt, Delay, Drop, Duplicate,
                            FaultyBus, Reorder, Silence)
from hil.bus.transport import BusConfig, open_bus

TPDO, ENC = 0x181, 0x182
N = 300  # frames, one per ms: TPDO for even i, ENC for odd i
PERIOD_S = 1e-3
_channels = itertools.count()


TRANSPORT_ENV = "CRANE_HIL_FAULTS_TRANSPORT"
TRANSPORT = os.environ.get(TRANSPORT_ENV, "virtual")


def private_channel() -> BusConfig:
    n = next(_channels)
    if TRANSPORT == "udp_multicast":  # open_bus refuses to open it outside a private namespace
        return BusConfig(interface="udp_multicast", channel="239.74.163.2", port=43200 + n,
                         private_netns=True)
    return BusConfig(interface="virtual", channel=f"faults-{os.getpid()}-{n}")


def exchange(*faults):
    """Sends N frames at 1 kHz through a receiver with ``faults``; returns (the sender's
    time per index, [(arrival time, index, id)], the wrapper, its events), times in s of
    wall time from the receiver's time zero (the faults' windows are in that time)."""
    cfg, events = private_channel(), []
    with open_bus(cfg) as sender, open_bus(cfg) as inner:
        t0 = time.monotonic()
        bus = FaultyBus(inner, "controller", faults, lambda: time.monotonic() - t0,
                        lambda *e: events.append(e))
        got, done = [], threading.Event()

        def receive():
            while True:
                msg = bus.recv(0.05)
                if msg is not None:
                    got.append((time.monotonic() - t0, int.from_bytes(msg.data, "little"),
                                msg.arbitration_id))
                elif done.is_set():
                    return

        thread = threading.Thread(target=receive)
        thread.start()
        sent = []
        try:
            for i in range(N):
                while time.monotonic() < t0 + i * PERIOD_S:
                    time.sleep(50e-6)
                sent.append(time.monotonic() - t0)
                sender.send(can.Message(arbitration_id=TPDO if i % 2 == 0 else ENC,
                                        data=i.to_bytes(2, "little"), is_extended_id=False))
            time.sleep(0.05)
        finally:
            done.set()
            thread.join(timeout=5)
        bus.close()
    return sent, got, bus, events


def indices(got, can_id=None):
    return [i for _, i, c in got if can_id is None or c == can_id]


def test_drop():
    sent, got, bus, events = exchange(Drop(ids=(TPDO,), probability=0.2, seed=3))
    lost = set(range(N)) - set(indices(got))
    assert all(i % 2 == 0 for i in lost) and 10 <= len(lost) <= 60
    assert bus.counts == {("drop", TPDO): len(lost)} and len(events) == len(lost)
    assert indices(got) == sorted(set(range(N)) - lost)


def test_delay_lets_the_frames_behind_pass():
    sent, got, bus, _ = exchange(Delay(ids=(TPDO,), delay_s=0.003))
    assert sorted(indices(got)) == list(range(N))
    late = {i: wall - sent[i] for wall, i, _ in got}
    assert all(late[i] >= 0.003 for i in range(0, N, 2))
    assert indices(got, ENC) == list(range(1, N, 2))
    # ENC i+1, sent 1 ms after TPDO i, arrives first: judged on the pairs the sender kept
    # within 1 ms (a loaded machine stalls the sender, and a pair 3 ms apart keeps its order;
    # a receiver stalled between the two may too, seldom)
    position = {i: k for k, i in enumerate(indices(got))}
    close = [i for i in range(0, N, 2) if sent[i + 1] - sent[i] <= PERIOD_S + 1e-4]
    overtaken = sum(position[i + 1] < position[i] for i in close)
    assert overtaken >= len(close) // 2 and overtaken > 0, (overtaken, len(close))
    assert bus.counts == {("delay", TPDO): N // 2}


def test_duplicate():
    sent, got, bus, _ = exchange(Duplicate(ids=(ENC,), probability=0.5, seed=1))
    twice = bus.counts[("duplicate", ENC)]
    assert 40 <= twice <= 110 and len(got) == N + twice
    seen = indices(got)
    assert sorted(set(seen)) == list(range(N))
    doubled = [i for i in range(N) if seen.count(i) == 2]
    assert len(doubled) == twice and all(i % 2 == 1 for i in doubled)


def test_reorder_swaps_each_tpdo_with_the_frame_after_it():
    sent, got, bus, _ = exchange(Reorder(ids=(TPDO,)))
    assert indices(got) == [j for i in range(0, N, 2) for j in (i + 1, i)]
    assert bus.counts == {("reorder", TPDO): N // 2}


def test_corrupt_is_a_retransmission():
    sent, got, bus, events = exchange(Corrupt(ids=(TPDO,), probability=0.5, seed=2))
    errors = bus.counts[("corrupt", TPDO)]
    assert 40 <= errors <= 110 and len(events) == errors
    assert sorted(indices(got)) == list(range(N))
    late = sum(wall - sent[i] >= RETRANSMISSION_S for wall, i, c in got if c == TPDO)
    assert late >= errors
    assert all("error frame" in e[3] for e in events)


def test_silence():
    sent, got, bus, events = exchange(Silence(start_s=0.1, end_s=0.2))
    lost = sorted(set(range(N)) - set(indices(got)))
    assert lost == list(range(lost[0], lost[-1] + 1)), "one block"
    # the window is the receiver's time: a frame is judged when it reaches the wrapper,
    # after it was sent and before it was delivered (how many fall in the window depends on
    # how the machine kept the sender's and the receiver's pace)
    assert sent[lost[-1]] < 0.2  # lost: reached the wrapper before 0.2 s
    inside = [i for wall, i, _ in got if sent[i] >= 0.1 and wall < 0.2]
    assert not inside, inside  # delivered, though it reached the wrapper inside the window
    assert sum(bus.counts.values()) == len(lost)
    assert [e[3].split(":")[0] for e in events] == ["silence starts on every ID (rx)",
                                                    "silence ends on every ID (rx)"]


def test_a_lost_frame_does_not_extend_the_receive_timeout():
    cfg = private_channel()
    with open_bus(cfg) as sender, open_bus(cfg) as inner:
        bus = FaultyBus(inner, "controller", [Drop()], time.monotonic)
        timer = threading.Timer(0.1, sender.send, [can.Message(arbitration_id=TPDO)])
        timer.start()
        start = time.monotonic()
        assert bus.recv(0.2) is None
        elapsed = time.monotonic() - start
        timer.join()
    # dropped, and recv waited its timeout for the next frame; that it did not wait longer
    # (0.1 + 0.2 s), on a scripted clock: tests/test_faults.py
    assert bus.counts == {("drop", TPDO): 1}
    assert 0.2 <= elapsed, elapsed


@pytest.mark.parametrize("rate_hz", [400.0, 1000.0])
def test_babbler_sends_for_its_window_and_no_more_than_its_rate(rate_hz):
    """Every frame sent arrives, no more than are due in the window (a babbler behind sends
    what it owes, never more), and the babbler ends by itself at the end of its window. How
    close it keeps to its rate in wall time on this machine: crane-hil bench faults
    (babbler); its schedule on a scripted clock: tests/test_faults.py."""
    cfg = private_channel()
    with open_bus(cfg) as own, open_bus(cfg) as victim:
        babbler = Babbler(own, Babble(id=0x000, rate_hz=rate_hz, dlc=8, end_s=0.5))
        thread = threading.Thread(target=babbler.run, daemon=True)
        thread.start()
        frames, deadline = [], time.monotonic() + 30.0
        while time.monotonic() < deadline:
            msg = victim.recv(0.1)
            if msg is None and not thread.is_alive():
                break
            if msg is not None:
                frames.append(msg)
        ended = not thread.is_alive()  # the window ended it, not stop()
        sent = babbler.stop()
    assert ended and sent == len(frames) > 0, (sent, len(frames))
    assert sent + babbler.skipped <= rate_hz * 0.5  # frame k is due at k / rate_hz of [0, 0.5)
    assert all(m.arbitration_id == 0 and m.dlc == 8 for m in frames)
    assert len({bytes(m.data) for m in frames}) > 0.9 * len(frames)  # random data


@pytest.mark.skipif(TRANSPORT != "virtual" or os.geteuid() != 0 or not shutil.which("ip"),
                    reason="needs root and iproute2 for the private network namespace")
def test_the_same_over_udp_multicast_in_a_private_namespace():
    from hil.bus.netns import PrivateNetns

    root = Path(__file__).resolve().parents[1]
    env = {**os.environ, TRANSPORT_ENV: "udp_multicast",
           "PYTHONPATH": os.pathsep.join([str(root), os.environ.get("PYTHONPATH", "")])}
    with PrivateNetns() as ns:
        out = subprocess.run([*ns.prefix, sys.executable, "-m", "pytest", "-q",
                              "-p", "no:cacheprovider", __file__], cwd=root, env=env,
                             capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stdout[-3000:] + out.stderr[-2000:]
    assert "1 skipped" in out.stdout and " passed" in out.stdout, out.stdout[-500:]
