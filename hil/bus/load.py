"""Bus load: the wire time of one control cycle's frames against the period.

A cycle is what the master's SYNC starts: the frames from one SYNC up to the next. Its cost
is the sum of its frames' lengths in bit times (``wire.py``): exact for a frame whose bytes
are known (a CAN log), worst-case stuffing for one known only by its DLC (a frame table, a
DBC). At ``bitrate`` and ``period_s`` the load is ``bits / (bitrate * period_s)``; a bus
carries the cycle in no less than ``bits / bitrate`` (100 % load).

Frames are given as python-can ``Message``s (or anything with their attributes), as
``(arbitration_id, data: bytes)`` or as ``(arbitration_id, dlc: int)``; an identifier above
0x7FF is extended. ``check_bitrate`` is what ``crane-hil run`` asks before it starts
anything: a bitrate that cannot carry the cycle in its period is refused (``BusLoadError``),
above ``WARN_LOAD`` the run is warned that frames will queue.
"""

from __future__ import annotations

import statistics
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path

from hil.bus.wire import frame_bits, frame_bits_max, message_bits
from hil.errors import BusLoadError

SYNC_ID = 0x080  # CANopen SYNC: the start of a cycle
BITRATES = (125_000, 250_000, 500_000, 1_000_000)
WARN_LOAD = 0.70
CYCLE_MESSAGES = ("SYNC", "DRIVE_TPDO1", "ENCODER_TPDO1", "DRIVE_RPDO1")  # configs/crane.dbc


def _ident(frame) -> int:
    return frame[0] if isinstance(frame, tuple) else frame.arbitration_id


def bits_of(frame) -> int:
    """Bit times of one frame: exact from its bytes, worst case from a bare DLC."""
    if not isinstance(frame, tuple):
        return message_bits(frame).total
    ident, what = frame
    extended = ident > 0x7FF
    if isinstance(what, int):
        return frame_bits_max(what, extended=extended)
    return frame_bits(ident, bytes(what), extended=extended)


def cycle_bits(frames: Iterable) -> int:
    return sum(bits_of(f) for f in frames)


def split_cycles(frames: Iterable, sync_id: int = SYNC_ID) -> list[list]:
    """The frames from each SYNC up to the next one. What comes before the first SYNC (the
    start-up) and after the last one (the last cycle and the stop sequence, which no SYNC
    closes) is not a cycle."""
    cycles: list[list] = []
    current: list | None = None
    for f in frames:
        if _ident(f) == sync_id:
            if current is not None:
                cycles.append(current)
            current = [f]
        elif current is not None:
            current.append(f)
    return cycles


def _rate(bitrate: float) -> str:
    return f"{bitrate / 1e6:g} Mbit/s" if bitrate >= 1e6 else f"{bitrate / 1e3:g} kbit/s"


@dataclass(frozen=True)
class BusLoad:
    """Bits per cycle over ``cycles`` cycles of ``period_s``; loads at any bitrate."""

    period_s: float
    cycles: int
    bits_mean: float
    bits_max: int

    def load(self, bitrate: float) -> float:
        """The worst cycle's wire time over the period (1.0: the bus is full)."""
        return self.bits_max / (bitrate * self.period_s)

    def mean_load(self, bitrate: float) -> float:
        return self.bits_mean / (bitrate * self.period_s)

    def shortest_period_s(self, bitrate: float) -> float:
        """The shortest cycle ``bitrate`` carries: the worst cycle at 100 % load."""
        return self.bits_max / bitrate

    def rows(self, bitrates: Sequence[float] = BITRATES) -> list[dict]:
        return [{"bitrate": b, "load_mean": self.mean_load(b), "load_max": self.load(b),
                 "shortest_period_s": self.shortest_period_s(b)} for b in bitrates]

    def table(self, bitrates: Sequence[float] = BITRATES) -> str:
        lines = [f"{self.cycles} cycle(s) of {self.period_s * 1e3:g} ms: "
                 f"{self.bits_mean:.1f} bits mean, {self.bits_max} max",
                 f"{'bitrate':>12}  {'load mean':>9}  {'load max':>8}  {'shortest cycle':>14}"]
        lines += [f"{_rate(r['bitrate']):>12}  {100 * r['load_mean']:8.1f}%  "
                  f"{100 * r['load_max']:7.1f}%  {r['shortest_period_s'] * 1e6:11.0f} us"
                  for r in self.rows(bitrates)]
        return "\n".join(lines)


def bus_load(cycles: Sequence[Iterable], period_s: float) -> BusLoad:
    """The load of a list of cycles, each a list of frames."""
    if not cycles:
        raise ValueError("no complete cycle: a cycle is the frames from one SYNC to the next")
    if not period_s > 0:
        raise ValueError(f"period (={period_s}) must be > 0")
    bits = [cycle_bits(c) for c in cycles]
    return BusLoad(period_s, len(bits), statistics.fmean(bits), max(bits))


def log_load(path: str | Path, period_s: float, sync_id: int = SYNC_ID) -> BusLoad:
    """The load of a CAN log (BLF, as ``crane-hil run`` writes ``frames.blf``)."""
    from hil.bus.canlog import read_log  # python-can, only here

    return bus_load(split_cycles(read_log(path), sync_id), period_s)


def dbc_cycle_frames(codec=None, names: Sequence[str] = CYCLE_MESSAGES) -> list[tuple[int, int]]:
    """(arbitration_id, DLC) of the frames of one cycle, from the codec's DBC (default
    ``configs/crane.dbc``)."""
    if codec is None:
        from hil.bus.codec import FrameCodec

        codec = FrameCodec.from_dbc()
    return [(m.frame_id, m.dlc) for m in map(codec.message, names)]


def check_bitrate(frames_per_cycle: Iterable, period_s: float,
                  bitrate: float) -> tuple[float, str]:
    """(load, what to tell the user) of one cycle's frames at ``bitrate``; raises
    ``BusLoadError`` when the bus cannot carry them in ``period_s``. Above ``WARN_LOAD`` the
    text says so (frames queue behind each other and replies come late)."""
    frames = list(frames_per_cycle)
    bits = cycle_bits(frames)
    load = bits / (bitrate * period_s)
    worst = " (worst-case stuffing)" if any(isinstance(f, tuple) and isinstance(f[1], int)
                                             for f in frames) else ""
    text = (f"bus load {100 * load:.0f} % at {_rate(bitrate)}: {len(frames)} frames, "
            f"{bits} bits{worst} = {bits / bitrate * 1e6:.0f} us per "
            f"{period_s * 1e6:g} us cycle")
    if load > 1.0:
        raise BusLoadError(f"{text}: the bus cannot carry it; the shortest cycle at "
                           f"{_rate(bitrate)} is {bits / bitrate * 1e6:.0f} us (raise "
                           "bus.bitrate or controller.period_s)")
    if load > WARN_LOAD:
        text += (f", above {100 * WARN_LOAD:.0f} %: frames queue and TPDOs may miss "
                 "their deadline")
    return load, text
