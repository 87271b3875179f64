"""The wire-timed round trip of ``crane-hil bench``: a 1 kHz run on ``udp_multicast_1mbit``
against the model of what a CAN bus at 1 Mbit/s adds to the round trip of the host.

The round trip the controller measures (its SYNC out to the last TPDO of that SYNC in) is
made of, in order:

1. the SYNC on the wire, to its end of frame (``t_sync``), while the drive wakes for it
   (``drive_wakeup``: the host's transport and the drive's wake-up: the wire-timed bus
   hands the datagram over when it arrives and the node waits for the end of frame, so the
   two run side by side): ``max(t_sync, drive_wakeup)``;
2. the drive's work from the SYNC to its TPDO (``drive_work``), on no wire;
3. the drive's TPDO whole (with intermission) and the encoder's TPDO queued behind it, to
   its end of frame (``t_tpdos``), while the host carries the drive's two sends apart
   (``tpdo_gap``) and the controller wakes and reads (``controller_side``):
   ``max(t_tpdos, tpdo_gap + controller_side)``.

Each host part that overlaps a frame on the wire is counted once, as the longer of the two.
The parts come from the CAN logs (``host_split_us``): the unemulated 1 kHz row gives
``drive_response = drive_wakeup + drive_work``, ``tpdo_gap`` and, from its round trip,
``controller_side``; the wire-timed run gives ``drive_work`` (its drive, awake when the
SYNC's end of frame comes, only works; its work includes the timeline's own bookkeeping, so
on a loaded machine it can exceed the unemulated drive's whole response, and
``drive_wakeup`` then reads negative: the SYNC's frame is the longer of step 1). The sum of
wire time and unemulated round trip, which counts every overlap twice, is kept beside it as
``sum_model_rtt_us``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from hil.bench.realtime import realtime_row
from hil.bus.canlog import read_log
from hil.bus.load import split_cycles
from hil.bus.transport import resolve_bus
from hil.bus.wire import message_bits

SYNC, DRIVE, ENCODER = 0x080, 0x181, 0x182


def _cycles(logs: list[list]):
    """The cycles of every log holding a SYNC and both TPDOs, by identifier."""
    for frames in logs:
        for cycle in split_cycles(frames):
            by_id = {f.arbitration_id: f for f in cycle}
            if {SYNC, DRIVE, ENCODER} <= set(by_id):
                yield by_id


def _median(values: list[float]) -> float:
    return float(np.median(values)) if values else float("nan")


def frame_times_us(logs: list[list], bitrate: float) -> dict:
    """The wire time [us] of a cycle's frames, median over the cycles: the SYNC to its end of
    frame, the drive's TPDO whole, the encoder's to its end of frame; ``wire`` the sum of
    those three medians (the model adds the same three: a median of the cycles' sums could
    differ from it by the stuff bits of data that varies)."""
    sync, drive, enc = [], [], []
    for c in _cycles(logs):
        sync.append(message_bits(c[SYNC]).to_end_of_frame / bitrate * 1e6)
        drive.append(message_bits(c[DRIVE]).total / bitrate * 1e6)
        enc.append(message_bits(c[ENCODER]).to_end_of_frame / bitrate * 1e6)
    out = {"sync": _median(sync), "drive_tpdo": _median(drive), "encoder_tpdo": _median(enc)}
    out["wire"] = out["sync"] + out["drive_tpdo"] + out["encoder_tpdo"]
    return out


def host_split_us(logs: list[list], bitrate: float | None = None) -> dict:
    """Where the round trip goes on the host, from CAN logs' timestamps (median over the
    cycles): ``drive_response``, the SYNC to the start of the drive's TPDO (unemulated: the
    drive's wake-up and its work; wire-timed: its work alone, since the drive, already
    awake, gets the SYNC at its end of frame), and ``tpdo_gap``, the drive's TPDO to the
    encoder's. On a wire-timed log (``bitrate``) a timestamp is the end of frame, so the
    TPDO's start is its end of frame less its length."""
    response, gap = [], []
    for c in _cycles(logs):
        tpdo = c[DRIVE]
        start = tpdo.timestamp - (message_bits(tpdo).to_end_of_frame / bitrate if bitrate
                                  else 0.0)
        response.append((start - c[SYNC].timestamp) * 1e6)
        gap.append((c[ENCODER].timestamp - tpdo.timestamp) * 1e6)
    return {"drive_response": _median(response), "tpdo_gap": _median(gap)}


def rtt_model_us(frames: dict, plain: dict, timed: dict, unemulated_rtt_us: float) -> dict:
    """The round trip at the bitrate, each host part overlapping a frame counted once (the
    module's docstring: the three steps). ``frames``: ``frame_times_us`` of the wire-timed
    log; ``plain`` and ``timed``: ``host_split_us`` of the unemulated and the wire-timed
    logs; ``unemulated_rtt_us``: the unemulated row's round trip (p50)."""
    work = timed["drive_response"]
    wakeup = plain["drive_response"] - work
    controller = unemulated_rtt_us - plain["drive_response"] - plain["tpdo_gap"]
    t_tpdos = frames["drive_tpdo"] + frames["encoder_tpdo"]
    steps = {"sync": max(frames["sync"], wakeup), "drive_work": work,
             "tpdos": max(t_tpdos, plain["tpdo_gap"] + controller)}
    return {"rtt_us": sum(steps.values()), "steps_us": steps,
            "parts_us": {"t_sync": frames["sync"], "drive_wakeup": wakeup, "drive_work": work,
                         "t_tpdos": t_tpdos, "tpdo_gap": plain["tpdo_gap"],
                         "controller_side": controller}}


def _logs(tmp: Path, row: dict) -> list[list]:
    return [read_log(tmp / s["dir"] / "frames.blf") for s in row["segments"]]


def wire_section(tmp: Path, seconds: float, plain: dict) -> dict:
    """The 1 Mbit/s round trip against its model (``plain``: the unemulated 1 kHz row of the
    same suite, whose run directories are under ``tmp``)."""
    timed = realtime_row(tmp, seconds, 1e-3, pairs=0, bus_name="udp_multicast_1mbit")
    bitrate = resolve_bus("udp_multicast_1mbit").bitrate
    timed_logs = _logs(tmp, timed)
    frames = frame_times_us(timed_logs, bitrate)
    plain_split = host_split_us(_logs(tmp, plain))
    timed_split = host_split_us(timed_logs, bitrate)
    unemulated = plain["rtt_us"]["p50"]
    model = rtt_model_us(frames, plain_split, timed_split, unemulated)
    measured = timed["rtt_us"]["p50"]
    return {"bitrate": bitrate, "run": timed, "wire_us": frames["wire"], "frames_us": frames,
            "unemulated_rtt_p50_us": unemulated, "measured_rtt_p50_us": measured,
            "model": model, "model_rtt_us": model["rtt_us"],
            "ratio_to_model": measured / model["rtt_us"],
            "sum_model_rtt_us": frames["wire"] + unemulated,
            "ratio_to_sum_model": measured / (frames["wire"] + unemulated),
            "added_by_the_wire_us": measured - unemulated,
            "added_ratio_to_wire": (measured - unemulated) / frames["wire"],
            "host_split_us": {"unemulated": plain_split, "wire_timed": timed_split}}
