"""Fault injection, unit level: the specs (YAML and ``--fault``), the bus wrapper on a fake
bus with a fake node time, and the process faults on a real child process."""

import math
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import can
import numpy as np
import pytest
import yaml

from hil.bus.faults import (FAULT_KINDS, RETRANSMISSION_S, Babble, Corrupt, Delay, Drop,
                            Duplicate, FaultyBus, Kill, Pause, Reorder, Silence, parse_fault,
                            with_faults)
from hil.bus.process_faults import ProcessFaults, cue_cycles
from hil.config.loader import dump_yaml, load_dataclass, load_yaml, variant_list
from hil.errors import ConfigError

from fakebus import FakeBus

TPDO, ENC, RPDO, SYNC = 0x181, 0x182, 0x201, 0x080


@dataclass(frozen=True)
class WithFaults:  # the scenario's ``faults:`` key, as the lead will add it
    faults: tuple = variant_list(FAULT_KINDS)


class Now:
    """The node's time, moved by the test."""

    def __init__(self):
        self.t = 0.0

    def __call__(self) -> float:
        return self.t


def frame(can_id: int, i: int = 0) -> can.Message:
    return can.Message(arbitration_id=can_id, data=i.to_bytes(2, "little"),
                       is_extended_id=False)


def index(msg: can.Message) -> int:
    return int.from_bytes(msg.data[:2], "little")


def drain(bus) -> list[can.Message]:
    out = []
    while (msg := bus.recv(0.0)) is not None:
        out.append(msg)
    return out


def wrapped(*faults, node="controller"):
    fake, now, events = FakeBus(), Now(), []
    bus = FaultyBus(fake, node, faults, now, lambda *e: events.append(e))
    return bus, fake, now, events


# -- specs ---------------------------------------------------------------------------------

YAML = """
faults:
  - {kind: drop, ids: [0x181], direction: rx, node: controller, probability: 0.01, burst: 2}
  - {kind: delay, ids: [0x181, 0x182], delay_s: 0.002, jitter_s: 0.001, keep_order: true}
  - {kind: duplicate, probability: 0.5, start_s: 1, end_s: 2}
  - {kind: reorder, ids: [0x201], direction: tx, node: controller}
  - {kind: corrupt, probability: 0.001, seed: 7}
  - {kind: silence, node: drive, start_s: 3, end_s: 3.5}
  - {kind: babble, id: 0x000, rate_hz: 2000, dlc: 2, data: [0xde, 0xad], end_s: 1}
  - {kind: kill, process: controller, at_s: 4}
  - {kind: pause, process: drive, at_s: 2, duration_s: 0.05}
"""

SAME_AS_CLI = [
    "drop:ids=0x181,direction=rx,node=controller,probability=0.01,burst=2",
    "delay:ids=0x181+386,delay_s=0.002,jitter_s=0.001,keep_order=true",
    "duplicate:probability=0.5,start_s=1,end_s=2",
    "reorder:ids=0x201,direction=tx,node=controller",
    "corrupt:probability=0.001,seed=7",
    "silence:node=drive,start_s=3,end_s=3.5",
    "babble:id=0x000,rate_hz=2000,dlc=2,data=0xde+0xad,end_s=1",
    "kill:process=controller,at_s=4",
    "pause:process=drive,at_s=2,duration_s=0.05",
]


def test_yaml_and_command_line_give_the_same_specs(tmp_path):
    loaded = load_dataclass(WithFaults, yaml.safe_load(YAML)).faults
    assert loaded == tuple(parse_fault(text) for text in SAME_AS_CLI)
    assert loaded[0] == Drop(ids=(0x181,), direction="rx", node="controller",
                             probability=0.01, burst=2)
    assert [type(f) for f in loaded] == list(FAULT_KINDS.values())
    dump_yaml(WithFaults(loaded), tmp_path / "faults.yaml")  # scenario.yaml of a run
    assert load_yaml(WithFaults, tmp_path / "faults.yaml").faults == loaded


def test_defaults():
    assert Drop() == Drop(ids=(), direction="rx", node="both", start_s=0.0, end_s=None,
                          seed=0, probability=1.0, burst=1)
    assert Silence().direction == "both"
    assert Corrupt().retransmission_s == RETRANSMISSION_S == pytest.approx(158e-6)
    assert parse_fault("silence") == Silence()


def test_yaml_problems_name_their_path():
    bad = {"faults": [{"kind": "drop", "prob": 0.1}, {"kind": "delay"},
                      {"kind": "drop", "probability": 1.5, "ids": [0x800]},
                      {"kind": "silence", "start_s": 2, "end_s": 1},
                      {"kind": "babble", "dlc": 2, "data": [1, 2, 300]},
                      {"kind": "jam"}]}
    with pytest.raises(ConfigError) as info:
        load_dataclass(WithFaults, bad, "s.yaml")
    expected = ["faults[0].prob: unknown key (expected one of: ids, direction, node, start_s, "
                "end_s, seed, probability, burst)",
                "faults[1].delay_s or jitter_s must be > 0",
                "faults[2].ids (=0x800) must be standard 11-bit IDs",
                "faults[2].probability (=1.5) must be <= 1",
                "faults[3].end_s (=1.0) must be > start_s (=2.0)",
                "faults[4].data (3 bytes) must have dlc (=2) bytes",
                "faults[4].data (=[1, 2, 300]) must be bytes",
                "faults[5].kind (='jam') must be one of drop, delay"]
    problems = info.value.problems
    for e in expected:
        assert any(p.startswith(e) for p in problems), (e, problems)
    assert len(problems) == len(expected)


@pytest.mark.parametrize("text, message", [
    ("jam:ids=1", "unknown fault kind 'jam' (expected one of: drop, delay, duplicate, "
                  "reorder, corrupt, silence, babble, kill, pause)"),
    ("drop:prob=0.1", "unknown key 'prob' (expected one of: ids, direction, node, start_s, "
                      "end_s, seed, probability, burst)"),
    ("drop:probability=lots", "probability (='lots') must be a number"),
    ("drop:ids=0x181+x", "ids (='0x181+x') must be integers joined by + (hex 0x.. or decimal)"),
    ("drop:burst=2.5", "burst (='2.5') must be an integer (hex 0x.. or decimal)"),
    ("delay:delay_s=1,keep_order=maybe", "keep_order (='maybe') must be true or false"),
    ("drop:burst", "'burst' needs a value (burst=...)"),
    ("drop:burst=2,burst=3", "burst given twice"),
    ("drop:direction=up", "direction (='up') must be one of rx, tx, both"),
    ("pause:process=logger,duration_s=0", "duration_s (=0.0) must be > 0"),
])
def test_command_line_errors_are_one_line_naming_the_key(text, message):
    with pytest.raises(ConfigError) as info:
        parse_fault(text)
    assert str(info.value) == f"--fault {text!r}: {message}"
    assert "\n" not in str(info.value)


def test_command_line_numbers_are_hex_or_decimal():
    assert parse_fault("drop:ids=385+0x182+0X201").ids == (0x181, 0x182, 0x201)
    assert parse_fault("babble:id=0x7ff,data=none").data is None
    assert parse_fault("delay:delay_s=1e-3,end_s=none").end_s is None


# -- the wrapper ---------------------------------------------------------------------------


def test_no_fault_for_the_node_means_no_wrapper():
    bus = FakeBus()
    assert with_faults(bus, "controller", [], Now()) is bus
    others = [Drop(node="drive"), Babble(), Kill(), Pause()]
    assert with_faults(bus, "controller", others, Now()) is bus
    assert isinstance(with_faults(bus, "drive", others, Now()), FaultyBus)


def test_drop_selects_id_direction_node_and_window():
    bus, fake, now, events = wrapped(
        Drop(ids=(TPDO,), start_s=1.0, end_s=2.0),             # rx, both nodes
        Drop(ids=(RPDO,), direction="tx", node="controller"),
        Drop(ids=(SYNC,), node="drive", direction="both"))
    for t in (0.5, 1.0, 1.5, 2.0):
        now.t = t
        fake.inbox.extend([frame(TPDO), frame(ENC), frame(SYNC)])
        bus.send(frame(RPDO))
        bus.send(frame(SYNC))
        got = [m.arbitration_id for m in drain(bus)]
        assert got == ([ENC, SYNC] if 1.0 <= t < 2.0 else [TPDO, ENC, SYNC]), t
    assert [m.arbitration_id for m in fake.sent] == [SYNC] * 4
    assert bus.counts == {("drop", TPDO): 2, ("drop", RPDO): 4}
    assert bus.counts_by_kind() == {"drop": 6}
    assert len(events) == 6 and all(e[2] == "fault_drop" for e in events)
    wall, t, kind, text = events[0]
    assert (t, kind, text) == (0.5, "fault_drop", "0x201 (tx): dropped")
    assert isinstance(wall, float)


def test_one_percent_drop_over_20000_frames_and_its_seed():
    def dropped(seed, node="controller"):
        bus, fake, _, _ = wrapped(Drop(ids=(TPDO,), probability=0.01, seed=seed), node=node)
        fake.inbox.extend(frame(TPDO, i % 65536) for i in range(20000))
        got = {index(m) for m in drain(bus)}
        assert bus.counts[("drop", TPDO)] == 20000 - len(got)
        return set(range(20000)) - got

    n, p = 20000, 0.01
    sigma = math.sqrt(n * p * (1 - p))  # 14.1
    first = dropped(0)
    assert abs(len(first) - n * p) < 4 * sigma, len(first)
    assert dropped(0) == first  # the same scenario, the same faults
    assert dropped(1) != first and dropped(0, node="drive") != first


def test_a_burst_drops_frames_in_a_row():
    bus, fake, _, _ = wrapped(Drop(probability=0.02, burst=4))
    fake.inbox.extend(frame(TPDO, i) for i in range(5000))
    lost = sorted(set(range(5000)) - {index(m) for m in drain(bus)})
    runs, start = [], lost[0]
    for a, b in zip(lost, lost[1:] + [None]):
        if b != a + 1:
            runs.append(a - start + 1)
            start = b
    assert len(runs) > 10 and all(r % 4 == 0 for r in runs[:-1]), runs


def test_delay_holds_a_frame_and_lets_the_others_pass():
    bus, fake, now, events = wrapped(Delay(ids=(TPDO,), delay_s=0.005, end_s=1.0))
    fake.inbox.extend([frame(TPDO, 1), frame(ENC, 2)])
    assert [index(m) for m in drain(bus)] == [2]
    now.t = 0.004
    assert drain(bus) == []
    now.t = 0.005
    assert [index(m) for m in drain(bus)] == [1]
    now.t = 1.0  # the window is over: the next frame passes, and the window's end is told
    fake.inbox.append(frame(TPDO, 3))
    assert [index(m) for m in drain(bus)] == [3]
    assert bus.counts == {("delay", TPDO): 1}
    assert [(e[1], e[3]) for e in events] == [
        (0.0, "delay starts on 0x181 (rx): 5 ms + up to 0 ms"),
        (1.0, "delay ends on 0x181 (rx): 1 frame(s)")]


def test_jitter_reorders_unless_keep_order():
    def order(keep_order):
        bus, fake, now, _ = wrapped(Delay(delay_s=0.001, jitter_s=0.004, keep_order=keep_order))
        out = []
        for i in range(200):
            now.t = i * 1e-3
            fake.inbox.append(frame(TPDO, i))
            out += [index(m) for m in drain(bus)]
        now.t = 1.0
        return out + [index(m) for m in drain(bus)]

    assert sorted(order(False)) == list(range(200)) and order(False) != list(range(200))
    assert order(True) == list(range(200))


def test_keep_order_blocks_frames_behind_a_delayed_one_after_the_window():
    bus, fake, now, _ = wrapped(Delay(ids=(TPDO,), delay_s=0.01, end_s=0.001, keep_order=True))
    fake.inbox.append(frame(TPDO, 1))
    assert drain(bus) == []
    now.t = 0.002  # after the window: not delayed itself, but not before frame 1 either
    fake.inbox.extend([frame(TPDO, 2), frame(ENC, 3)])
    assert [index(m) for m in drain(bus)] == [3]
    now.t = 0.01
    assert [index(m) for m in drain(bus)] == [1, 2]
    assert bus.counts == {("delay", TPDO): 1}


def test_duplicate_reorder_corrupt_and_silence_on_receive():
    bus, fake, now, events = wrapped(
        Duplicate(ids=(ENC,)), Reorder(ids=(TPDO,)), Corrupt(ids=(SYNC,)),
        Silence(start_s=1.0, end_s=2.0))
    fake.inbox.extend([frame(TPDO, 1), frame(ENC, 2), frame(SYNC, 3), frame(RPDO, 4)])
    # 2 comes twice, 1 is held behind it, 3 is 158 us late
    assert [index(m) for m in drain(bus)] == [2, 2, 1, 4]
    now.t = RETRANSMISSION_S
    assert [index(m) for m in drain(bus)] == [3]
    now.t = 1.5
    fake.inbox.extend([frame(TPDO, 5), frame(ENC, 6)])
    bus.send(frame(RPDO, 7))
    assert drain(bus) == [] and fake.sent == []
    now.t = 2.0
    bus.close()
    assert bus.counts == {("duplicate", ENC): 1, ("reorder", TPDO): 1, ("corrupt", SYNC): 1,
                          ("silence", TPDO): 1, ("silence", ENC): 1, ("silence", RPDO): 1}
    texts = [e[3] for e in events]
    assert "0x080 (rx): error frame, retransmitted 158 us later" in texts
    assert texts[-4:] == ["silence starts on every ID (tx): nothing passes",  # the send
                          "silence starts on every ID (rx): nothing passes",
                          "silence ends on every ID (rx): 2 frame(s)",  # told by close()
                          "silence ends on every ID (tx): 1 frame(s)"]


def test_a_held_frame_waits_across_recv_calls_for_the_next_frame():
    bus, fake, _, _ = wrapped(Reorder(ids=(TPDO,)))
    fake.inbox.append(frame(TPDO, 1))
    assert bus.recv(0.0) is None
    fake.inbox.append(frame(ENC, 2))
    assert [index(m) for m in drain(bus)] == [2, 1]


def test_a_due_send_goes_out_before_the_next_one():
    bus, fake, now, _ = wrapped(Delay(ids=(RPDO,), direction="tx", delay_s=1.0))
    try:
        bus.send(frame(RPDO, 1))
        now.t = 1.0  # the thread sleeps for a second of wall time: the send must see it
        bus.send(frame(SYNC, 2))
        assert [index(m) for m in fake.sent] == [1, 2]
    finally:
        bus.close()


def test_reorder_on_send_swaps_with_the_next_frame():
    bus, fake, _, _ = wrapped(Reorder(ids=(RPDO,), direction="tx"))
    bus.send(frame(RPDO, 1))
    assert fake.sent == []
    bus.send(frame(SYNC, 2))
    assert [index(m) for m in fake.sent] == [2, 1]


def test_a_delayed_send_goes_out_from_the_wrappers_thread():
    bus, fake, now, _ = wrapped(Delay(ids=(RPDO,), direction="tx", delay_s=0.002),
                                Duplicate(ids=(SYNC,), direction="tx"))
    try:
        bus.send(frame(RPDO, 1))
        bus.send(frame(SYNC, 2))
        assert [index(m) for m in fake.sent] == [2, 2]
        time.sleep(0.05)
        assert len(fake.sent) == 2  # the node's time has not moved
        now.t = 0.002  # the node does not call the bus again: the thread sends it
        deadline = time.monotonic() + 2.0
        while len(fake.sent) < 3 and time.monotonic() < deadline:
            time.sleep(0.001)
        assert [index(m) for m in fake.sent] == [2, 2, 1]
    finally:
        bus.close()
    assert not bus._tx_thread.is_alive()


def test_the_sending_thread_wakes_for_a_frame_due_before_the_one_it_waits_for():
    # 3 is due 1.998 s before 2: it goes while 2 still waits (a wake-up that came that late
    # would be a stall of seconds, which the node's time shows: 3 sent before 2 was due)
    fake, t0 = FakeBus(), time.monotonic()
    sent_at = []  # (index, the node's time when the thread sent it)
    fake.send = lambda msg: sent_at.append((index(msg), time.monotonic() - t0))
    bus = FaultyBus(fake, "drive", [Delay(ids=(RPDO,), direction="tx", delay_s=2.0),
                                    Delay(ids=(SYNC,), direction="tx", delay_s=0.002)],
                    lambda: time.monotonic() - t0)

    def sent_within(n, seconds):
        deadline = time.monotonic() + seconds
        while len(sent_at) < n and time.monotonic() < deadline:
            time.sleep(0.001)
        return [i for i, _ in sent_at]

    try:
        bus.send(frame(SYNC, 1))
        assert sent_within(1, 10.0) == [1]  # the thread now waits for nothing
        due_2 = time.monotonic() - t0 + 2.0  # (2 is due this or a little later)
        bus.send(frame(RPDO, 2))
        bus.send(frame(SYNC, 3))  # due before 2, while the thread waits for 2
        assert sent_within(3, 20.0) == [1, 3, 2]
        assert sent_at[1][1] < due_2 <= sent_at[2][1], (sent_at, due_2)
    finally:
        bus.close()


def test_recv_waits_for_a_delayed_frame_in_real_time():
    fake, t0 = FakeBus(), time.monotonic()
    bus = FaultyBus(fake, "drive", [Delay(delay_s=0.02)], lambda: time.monotonic() - t0)
    fake.inbox.append(frame(RPDO, 1))
    assert bus.recv(0.0) is None
    msg = bus.recv(10.0)
    waited = time.monotonic() - t0
    assert index(msg) == 1 and 0.02 <= waited < 5.0  # the frame's time, not the timeout


def test_a_held_frame_not_yet_due_lets_the_timeout_come_first():
    # on a scripted clock: a real one, stalled past the frame's due time, delivers it (due)
    inbox = TimedInbox([(0.0, frame(RPDO, 2))])
    bus = FaultyBus(inbox, "drive", [Delay(delay_s=0.02)], inbox, wall=inbox)
    assert bus.recv(0.005) is None and inbox.t == pytest.approx(0.005)
    assert index(bus.recv(1.0)) == 2 and inbox.t == pytest.approx(0.02)


class TimedInbox:
    """A bus whose frames arrive at given times of a scripted wall clock: ``recv(timeout)``
    moves the clock to the next arrival or by the timeout, never sleeping."""

    def __init__(self, arrivals: list[tuple[float, can.Message]]):
        self.t = 0.0
        self.arrivals = sorted(arrivals, key=lambda a: a[0])

    def __call__(self) -> float:
        return self.t

    def recv(self, timeout):
        if self.arrivals and (timeout is None or self.arrivals[0][0] <= self.t + timeout):
            at, msg = self.arrivals.pop(0)
            self.t = max(self.t, at)
            return msg
        self.t += timeout
        return None

    def send(self, msg) -> None:
        raise AssertionError("nothing is sent here")


def test_a_lost_frame_does_not_extend_the_receive_timeout_on_a_scripted_clock():
    # a frame at 0.1 s into a 0.2 s recv is dropped: recv gives up at 0.2 s, not 0.1 + 0.2
    inbox = TimedInbox([(0.1, frame(TPDO, 1)), (0.25, frame(TPDO, 2))])
    bus = FaultyBus(inbox, "controller", [Drop(ids=(TPDO,), end_s=0.2)], inbox, wall=inbox)
    assert bus.recv(0.2) is None and inbox.t == pytest.approx(0.2)
    assert bus.counts == {("drop", TPDO): 1}
    assert index(bus.recv(1.0)) == 2 and inbox.t == pytest.approx(0.25)  # (after the window)


def test_the_wrapper_is_the_bus_for_everything_else():
    class Inner(FakeBus):
        cfg, own_ids, down = "virtual:x", frozenset({RPDO}), False

        def shutdown(self):
            self.down = True

    inner = Inner()
    with FaultyBus(inner, "drive", [Drop()], Now()) as bus:
        assert bus.cfg == "virtual:x" and bus.own_ids == {RPDO}
    assert inner.down


# -- process faults ------------------------------------------------------------------------


def _state(pid: int) -> str:
    return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]


def _seen(pid: int, states: str, until) -> bool:
    """Whether the process was seen in one of ``states`` before ``until()`` (polled)."""
    deadline = time.monotonic() + 30.0
    while not until() and time.monotonic() < deadline:
        if _state(pid) in states:
            return True
        time.sleep(0.005)
    return False


def test_pause_stops_and_continues_then_kill_each_at_its_cycle():
    # seen stopped between SIGSTOP and SIGCONT, running between SIGCONT and SIGKILL: 1 s
    # windows, polled, so a loaded machine that wakes the test late does not miss them
    proc = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(30)"])
    events = []
    faults = [Pause(process="drive", at_s=0.1, duration_s=1.0), Kill(process="drive", at_s=2.1),
              Kill(process="controller", at_s=0.0), Kill(process="drive", at_s=9.0)]
    try:
        pf = ProcessFaults({"drive": proc}, faults, 0.001, 10000, lambda *e: events.append(e))
        pf.at_cycle(99)  # the controller's kill (cycle 0; no such process here)
        assert not pf.sent
        pf.at_cycle(100)  # the SIGSTOP
        assert _seen(proc.pid, "T", until=lambda: len(pf.sent) >= 2)
        assert _seen(proc.pid, "SR", until=lambda: False)  # SIGCONT 1 s of wall time later
        pf.at_cycle(2099)
        assert proc.poll() is None
        pf.at_cycle(2100)
        assert proc.wait(timeout=30) == -9
        pf.stop()
        assert [name for _, name, _, _ in pf.sent] == ["SIGSTOP", "SIGCONT", "SIGKILL"]
        (_, _, stop_k, stop_t), (_, _, cont_k, cont_t), (_, _, kill_k, _) = pf.sent
        assert (stop_k, stop_t, kill_k) == (100, 0.1, 2100)
        assert cont_t >= 1.1 and cont_k == round(cont_t / 0.001)  # 1 s of wall time later
        assert [e[2] for e in events] == ["fault_kill", "fault_pause", "fault_pause",
                                          "fault_kill"]  # (the first: not sent)
        assert pf.results() == {
            0: {"fired": True, "cycle": 100, "t": 0.1},
            1: {"fired": True, "cycle": 2100, "t": 2.1},
            2: {"fired": False, "reason": "no controller process running at cycle 99"},
            3: {"fired": False, "reason": "the run ended before cycle 9000"}}
        pf.n_cycles = 2000
        assert pf.results()[3]["reason"] == "after the run's end (cycle 9000; the run has 2000)"
    finally:
        proc.kill()
        proc.wait()


def test_stop_never_leaves_a_process_stopped():
    proc = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(30)"])
    try:
        pf = ProcessFaults({"logger": proc}, [Pause(process="logger", at_s=0.0, duration_s=60)],
                           0.001, 1000)
        pf.at_cycle(0)
        assert _seen(proc.pid, "T", until=lambda: False)  # (a stop takes effect when it runs)
        pf.stop()
        # not stopped: a SIGCONT resumes it before kill() returns; running, sleeping, or in an
        # uninterruptible wait (D: a page read back on a loaded machine, seen once in CI)
        assert _state(proc.pid) not in "Tt"
        assert [name for _, name, _, _ in pf.sent] == ["SIGSTOP", "SIGCONT"]
        assert not ProcessFaults({"drive": proc}, [Drop()], 0.001, 1000)
    finally:
        proc.kill()
        proc.wait()


def test_the_cues_of_a_run_are_the_cycles_its_process_faults_are_due_at():
    faults = [Kill(process="logger", at_s=1.0), Pause(at_s=0.0105), Drop(),
              Kill(process="drive", at_s=2.0)]
    assert cue_cycles(faults, 0.001, 2000) == [11, 1000]  # 2.0 s is past the last cycle


# -- the babbler (on a real bus: test_faults_bus.py; its rate: crane-hil bench faults) --------


class ScriptedWall:
    """The babbler's wall clock [s] and its stop event in one: ``wait(s)`` moves the clock
    by s at once (no sleep) and is never stopped, so the babble is the same on any machine;
    ``stall_at``: {frame index: s} the clock jumps by when that frame is sent (a machine
    stall)."""

    def __init__(self, stall_at: dict[int, float] | None = None):
        self.t = 0.0
        self.stall_at = stall_at or {}
        self.sent: list[tuple[float, can.Message]] = []  # (wall, frame)

    def __call__(self) -> float:
        return self.t

    def wait(self, seconds: float) -> bool:
        self.t += seconds
        return False

    def is_set(self) -> bool:
        return False

    def send(self, msg: can.Message) -> None:
        self.sent.append((self.t, msg))
        self.t += self.stall_at.get(len(self.sent) - 1, 0.0)


def babble_on(wall: ScriptedWall, spec: Babble, on_event=None):
    """Runs a babbler of ``spec`` on ``wall``'s clock and bus; returns it."""
    from hil.bus.babble import Babbler

    babbler = Babbler(wall, spec, on_event=on_event, wall=wall)
    babbler.run(wall)
    return babbler


def test_babbler_keeps_to_its_window_with_fixed_or_seeded_data():
    def babble(**kw):
        wall, events = ScriptedWall(), []
        n = babble_on(wall, Babble(rate_hz=1000, dlc=2, start_s=0.05, end_s=0.15, **kw),
                      on_event=lambda *e: events.append(e)).sent
        # one frame each ms of [0.05, 0.15): the one due at 0.15 s is outside
        times = [t for t, _ in wall.sent]
        assert n == len(times) == 100 and times == pytest.approx(0.05 + np.arange(100) * 1e-3)
        assert [e[2] for e in events] == ["fault_babble", "fault_babble"]
        assert events[0][1] >= 0.05 and events[1][1] >= 0.15
        return [bytes(m.data) for _, m in wall.sent]

    assert set(babble(data=(0xde, 0xad))) == {b"\xde\xad"}
    a, b = babble(seed=5), babble(seed=5)
    assert a == b and len(set(a)) > 50 and babble(seed=6) != a


def test_a_stalled_babbler_sends_what_it_owes_back_to_back_or_skips_a_long_stall():
    # 20 ms stalled after frame 10 of 100 at 1 kHz: frames 11..30 go at once, none is lost
    wall = ScriptedWall(stall_at={10: 0.02})
    babbler = babble_on(wall, Babble(rate_hz=1000, dlc=1, end_s=0.1))
    times = np.array([t for t, _ in wall.sent])
    assert (babbler.sent, babbler.skipped) == (100, 0)
    assert np.all(times[11:31] == times[11]) and times[11] == pytest.approx(0.03)
    assert times[31:] == pytest.approx(np.arange(31, 100) * 1e-3)
    # beyond CATCH_UP_S: the babbler skips to the present and counts what it skipped
    from hil.bus.babble import CATCH_UP_S

    stall = CATCH_UP_S + 0.5
    wall = ScriptedWall(stall_at={10: stall})
    babbler = babble_on(wall, Babble(rate_hz=100, dlc=1, end_s=3.0))
    # frame 11 (due at 0.11 s) comes at 1.6 s: the 149 frames due before 1.6 s are skipped
    assert babbler.skipped == round((stall - 0.01) * 100) == 149
    assert babbler.sent + babbler.skipped == 300


def test_babbler_sends_extended_and_remote_frames_and_their_rules():
    def frames(text):
        wall = ScriptedWall()
        assert babble_on(wall, parse_fault(f"{text},rate_hz=1000,end_s=0.02")).sent == 20
        return [m for _, m in wall.sent]

    ext = frames("babble:id=0x181,extended=true,dlc=2,data=0x37+0x02")
    assert all(m.is_extended_id and not m.is_remote_frame and m.arbitration_id == 0x181
               and bytes(m.data) == b"\x37\x02" for m in ext)
    rtr = frames("babble:id=0x181,remote=true,dlc=8")
    assert all(m.is_remote_frame and not m.is_extended_id and m.dlc == 8 and not m.data
               for m in rtr)
    assert frames("babble:id=0x1abcdef,extended=true,dlc=0")[0].arbitration_id == 0x1abcdef
    for text, message in (("babble:id=0x800", "id (=0x800) must be an 11-bit ID (<= 0x7ff); "
                                              "extended: true for more"),
                          ("babble:id=0x20000000,extended=true",
                           "id (=0x20000000) must be a 29-bit ID (<= 0x1fffffff)"),
                          ("babble:remote=true,dlc=1,data=0x01",
                           "data must not be given for remote frames (they carry none)")):
        with pytest.raises(ConfigError) as info:
            parse_fault(text)
        assert str(info.value) == f"--fault {text!r}: {message}"
