"""A HIL run on a wire-timed bus (``bus.bitrate`` on the virtual bus, lockstep): the frames
take their wire time, in the order arbitration gives, and the loop is still the MIL loop."""

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from test_hil import no_leaks, udp_usable  # noqa: F401 - the leak check, as in test_hil

from hil.bus.canlog import read_log
from hil.bus.load import split_cycles
from hil.bus.transport import resolve_bus
from hil.bus.wire import message_bits
from hil.config.faults import parse_fault
from hil.config.scenario import load_scenario
from hil.rundir.schema import SIGNALS
from hil.runs.orchestrator import run_hil

ROOT = Path(__file__).resolve().parents[1]
BITRATE = 1_000_000


def scenario(duration_s=1.0):
    s = load_scenario(ROOT / "configs" / "paper_fig4.yaml")
    return replace(s, run=replace(s.run, duration_s=duration_s, settle_time_s=duration_s / 2))


def model_rtt_wire_s(frames) -> float:
    """SYNC to its end of frame, the drive's TPDO whole, the encoder's TPDO (queued behind it)
    to its end of frame: the wire part of the round trip the controller measures, median over
    the cycles of the log."""
    per_cycle = []
    for cycle in split_cycles(frames):
        by_id = {f.arbitration_id: f for f in cycle}
        bits = (message_bits(by_id[0x080]).to_end_of_frame + message_bits(by_id[0x181]).total
                + message_bits(by_id[0x182]).to_end_of_frame)
        per_cycle.append(bits / BITRATE)
    return float(np.median(per_cycle))


def pdo_cycles(frames) -> list[list[int]]:
    """The SYNC and PDO IDs of each cycle (heartbeats, NMT and SDO left out)."""
    return [[f.arbitration_id for f in c if f.arbitration_id in (0x080, 0x181, 0x182, 0x201)]
            for c in split_cycles(frames)]


def test_wire_timed_lockstep_adds_the_wire_time_and_keeps_the_loop(tmp_path):
    sc = scenario()
    plain_bus = resolve_bus("virtual")
    timed_bus = replace(plain_bus, bitrate=BITRATE)
    plain = run_hil(sc, plain_bus, "lockstep", tmp_path / "plain", record=False)
    timed = run_hil(sc, timed_bus, "lockstep", tmp_path / "timed", record=False)

    # lockstep: the same loop, bit for bit, whatever the bus timing
    for name in SIGNALS.columns:
        assert np.array_equal(plain.signals[name], timed.signals[name]), name
    assert timed.summary["timing"]["missing_tpdos"] == 0

    frames = read_log(tmp_path / "timed" / "frames.blf")
    # every cycle in arbitration order: SYNC, drive TPDO, encoder TPDO, RPDO
    # (with the CiA 402 enable before time zero and the stop sequence after the last cycle)
    cycles = pdo_cycles(frames)
    n = int(round(sc.run.duration_s / sc.controller.period_s))
    assert sum(c == [0x080, 0x181, 0x182, 0x201] for c in cycles) >= n - 1
    # (the last cycle's RPDO and the Quick stop share a cycle; the stop sequence is last)
    assert all(c[:3] == [0x080, 0x181, 0x182] and c[3:] in ([], [0x201], [0x201, 0x201])
               for c in cycles[:-3])
    # one frame at a time: a frame ends at least its length after the previous one ended
    # (end-of-frame timestamps; BLF keeps them to the 10 ns, time.time() to ~0.5 us)
    ends = np.array([f.timestamp for f in frames])
    lengths = np.array([message_bits(f).total for f in frames]) / BITRATE
    assert np.all(np.diff(ends) >= lengths[1:] - 1e-6)

    # the wire time is in every round trip, by the timeline's own arithmetic: the drive sees
    # a SYNC at its end of frame, so its TPDOs start after it, one at a time, and the last
    # ends at least their bits after the SYNC's end (a busy host only adds to that)
    wire = model_rtt_wire_s(frames)
    assert 250e-6 < wire < 300e-6  # 55 + 120 + 90 bits or so at 1 Mbit/s
    for cycle in split_cycles(frames)[:-3]:
        by_id = {f.arbitration_id: f for f in cycle}
        bits = message_bits(by_id[0x181]).total + message_bits(by_id[0x182]).to_end_of_frame
        assert by_id[0x182].timestamp - by_id[0x080].timestamp >= bits / BITRATE - 1e-6
    # the controller gets the last TPDO at its end of frame: its round trip (SYNC sent ->
    # both TPDOs in) holds the wire time; how much more a run measures than the wire time
    # depends on the host (a wake-up hides under a frame): crane-hil bench, bus_load.wire_rtt
    assert timed.summary["timing"]["rtt_us"]["p50"] * 1e-6 > wire


@pytest.mark.skipif(not udp_usable(), reason="needs root and iproute2 for the private "
                    "network namespace")
def test_wire_timed_udp_bus_keeps_the_loop_and_lays_frames_one_at_a_time(tmp_path):
    # three processes in a private namespace, kernel receive timestamps: the same timeline.
    # A babbler of the lowest priority holds the bus most of the time, so that in most cycles
    # the lockstep master's RPDO and the next SYNC, sent back to back, find it busy: the SYNC
    # must not overtake the RPDO (a node's frames go in the order it sends them: timeline.py)
    sc = replace(scenario(0.5), faults=(parse_fault("babble:id=0x7ff,rate_hz=1500"),))
    run = run_hil(sc, resolve_bus("udp_multicast_1mbit"), "lockstep", tmp_path, record=False)
    plain = run_hil(sc, resolve_bus("virtual"), "lockstep", tmp_path / "plain", record=False)
    for name in SIGNALS.columns:
        assert np.array_equal(plain.signals[name], run.signals[name]), name
    frames = read_log(tmp_path / "frames.blf")
    # (the order is the arbitration's in the cycles; the stop sequence, last, is not cyclic)
    cycles = pdo_cycles(frames)
    odd = [(i, c) for i, c in enumerate(cycles[:-3])
           if not (c[:3] == [0x080, 0x181, 0x182] and c[3:] in ([], [0x201], [0x201, 0x201]))]
    assert not odd, (len(cycles), odd[:5])
    ends = np.array([f.timestamp for f in frames])
    lengths = np.array([message_bits(f).total for f in frames]) / BITRATE
    assert np.all(np.diff(ends) >= lengths[1:] - 1e-6)
    assert run.summary["timing"]["rtt_us"]["p50"] * 1e-6 > model_rtt_wire_s(frames)
