"""``crane-hil probe`` on a bus with garbage (issue 17, item 6): answers canopen cannot parse
count as no answer and are reported, never a traceback (before: ``struct.error`` from
canopen's SDO client on an answer shorter than its header); its options are bounded."""

from __future__ import annotations

import os
import random
import threading

import can
import pytest

from hil.canopen.probe import probe, table
from hil.cli import main

GARBAGE_NODES = (3, 5)


def _garbage_answers(bus, stop: threading.Event, frame) -> None:
    """Answers every SDO request to GARBAGE_NODES on ``bus`` with ``frame(request, rng)``
    (the bus is opened before the thread starts: a virtual bus delivers only to the buses
    open when a frame is sent, and a thread slow to start would miss the scan)."""
    rng = random.Random(17)
    try:
        while not stop.is_set():
            msg = bus.recv(0.02)
            if msg is None or msg.arbitration_id - 0x600 not in GARBAGE_NODES:
                continue
            bus.send(can.Message(arbitration_id=msg.arbitration_id - 0x80,
                                 data=frame(msg.data, rng), is_extended_id=False))
    finally:
        bus.shutdown()


def _short(request: bytes, rng: random.Random) -> bytes:
    """0 to 3 random bytes: shorter than an SDO header."""
    return bytes(rng.randrange(256) for _ in range(rng.randrange(4)))


def _drive_of_wrong_sizes(request: bytes, rng: random.Random) -> bytes:
    """A CiA 402 drive's device type 0x1000, then 2-byte expedited answers to everything:
    the mode display 0x6061 (INTEGER8) comes of the wrong length."""
    if request[1:3] == b"\x00\x10":
        return bytes([0x43]) + request[1:4] + (0x00020192).to_bytes(4, "little")
    return bytes([0x4B]) + request[1:4] + bytes([rng.randrange(256), rng.randrange(256), 0, 0])


@pytest.mark.parametrize("frame", [_short, _drive_of_wrong_sizes], ids=lambda f: f.__name__)
def test_probe_of_a_bus_with_garbage_answers_reports_them(frame):
    channel = f"garbage-{os.getpid()}-{frame.__name__}"
    stop = threading.Event()
    answering = can.Bus(interface="virtual", channel=channel)
    responder = threading.Thread(target=_garbage_answers, args=(answering, stop, frame))
    responder.start()
    bus = can.Bus(interface="virtual", channel=channel)
    try:
        infos = probe(bus, listen_s=0.3)
    finally:
        stop.set()
        responder.join()
        bus.shutdown()
    text = table(infos, "virtual")
    if frame is _short:  # the scan's answers are garbage too: a node heard is still refused
        assert all(i.values["device type"] == "no SDO answer" for i in infos)
    else:
        assert [i.node_id for i in infos] == list(GARBAGE_NODES)
        assert all(i.values["device type"] == "0x00020192 (CiA 402 drive)" for i in infos)
        assert all("mode" not in i.values and i.malformed == 1 for i in infos)
        assert text.count("malformed        1 SDO answers could not be parsed") == 2


def test_probe_of_a_short_answer_to_one_node_counts_it():
    channel = f"garbage-one-{os.getpid()}"
    stop = threading.Event()
    answering = can.Bus(interface="virtual", channel=channel)
    responder = threading.Thread(target=_garbage_answers, args=(answering, stop, _short))
    responder.start()
    bus = can.Bus(interface="virtual", channel=channel)
    try:
        infos = probe(bus, only=3, listen_s=0.2)
    finally:
        stop.set()
        responder.join()
        bus.shutdown()
    assert [(i.node_id, i.values["device type"]) for i in infos] == [(3, "no SDO answer")]
    assert infos[0].malformed == 1


@pytest.mark.parametrize("argv, message", [
    (["--listen", "-1"], "argument --listen: -1 s must be > 0 and <= 600"),  # was ValueError
    (["--listen", "1e9"], "argument --listen: 1e+09 s must be > 0 and <= 600"),
    (["--node", "500"], "argument --node: 500 is not a node id (1..127)"),
    (["--node", "x"], "argument --node: 'x' is not an integer"),
])
def test_probe_options_are_bounded(argv, message, capsys):
    with pytest.raises(SystemExit) as exc:
        main(["probe", "--bus", "virtual", *argv])
    assert exc.value.code == 2
    assert capsys.readouterr().err.splitlines()[-1] == f"crane-hil probe: error: {message}"
