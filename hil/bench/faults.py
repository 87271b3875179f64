"""Benchmark ``faults``: what the fault wrapper (``hil.bus.faults.FaultyBus``) costs a frame.

Two set-ups, each figure the best of ``repeats`` loops of ``frames`` frames:

- ``null``: a bus that returns a frame at once and sends nothing, so the figures are the
  wrapper's own cost, in us per ``recv(0.0)`` and per ``send(msg)``;
- ``virtual``: two buses of ``open_bus`` on a private python-can virtual channel, in us per
  frame (one ``send`` and one ``recv(0.0)``), with the receiver wrapped (rx faults: column
  ``rx_us``) or the sender (tx faults: ``tx_us``).

Cases: bare (no wrapper), a fault on another ID, a 1 % drop on this ID, and 1 % drop +
1 % duplicate + 1 % reorder on it. Without faults a node's bus is not wrapped at all
(``with_faults`` returns the bus), so "bare" is also what a run without faults pays.
Absolute times drift on shared machines; compare the rows of one run. ``babbler``: the rate
a babble fault keeps in wall time, frames sent / due (``babble.py``).
"""

from __future__ import annotations

import json
import os
import platform
import time
from pathlib import Path

import can

from hil.bench.babble import bench_babbler
from hil.bus.faults import Drop, Duplicate, FaultyBus, Reorder
from hil.bus.transport import BusConfig, open_bus

CAN_ID = 0x181
MSG = can.Message(arbitration_id=CAN_ID, data=bytes(8), is_extended_id=False)


class _NullBus:
    def recv(self, timeout=None):
        return MSG

    def send(self, msg, timeout=None) -> None:
        pass

    def shutdown(self) -> None:
        pass


def _faults(case: str, direction: str) -> list:
    other = [Drop(ids=(0x7FF,), direction=direction, probability=0.01)]
    drop = [Drop(ids=(CAN_ID,), direction=direction, probability=0.01)]
    more = [Duplicate(ids=(CAN_ID,), direction=direction, probability=0.01),
            Reorder(ids=(CAN_ID,), direction=direction, probability=0.01)]
    return {"bare": [], "fault on another ID": other, "drop 1 %": drop,
            "drop + duplicate + reorder 1 %": drop + more}[case]


CASES = ("bare", "fault on another ID", "drop 1 %", "drop + duplicate + reorder 1 %")


def _wrap(bus, faults: list):
    if not faults:
        return bus
    t0 = time.monotonic()
    return FaultyBus(bus, "controller", faults, lambda: time.monotonic() - t0)


def _best_us(loop, frames: int, repeats: int) -> float:
    best = float("inf")
    for _ in range(repeats):
        start = time.perf_counter()
        loop(frames)
        best = min(best, time.perf_counter() - start)
    return best / frames * 1e6


def _null(case: str, frames: int, repeats: int) -> dict:
    recv = _wrap(_NullBus(), _faults(case, "rx")).recv
    send = _wrap(_NullBus(), _faults(case, "tx")).send

    def recv_loop(n):
        for _ in range(n):
            recv(0.0)

    def send_loop(n):
        for _ in range(n):
            send(MSG)

    return {"setup": "null", "case": case, "rx_us": _best_us(recv_loop, frames, repeats),
            "tx_us": _best_us(send_loop, frames, repeats)}


def _virtual(case: str, channel: str, frames: int, repeats: int) -> dict:
    row = {"setup": "virtual", "case": case}
    cfg = BusConfig(interface="virtual", channel=channel)
    for column, direction in (("rx_us", "rx"), ("tx_us", "tx")):
        with open_bus(cfg) as a, open_bus(cfg) as b:
            faults = _faults(case, direction)
            send = (_wrap(a, faults) if direction == "tx" else a).send
            recv = (_wrap(b, faults) if direction == "rx" else b).recv

            def loop(n):
                for _ in range(n):
                    send(MSG)
                    recv(0.0)
                while recv(0.0) is not None:  # duplicates and held frames
                    pass

            row[column] = _best_us(loop, frames, repeats)
    return row


def bench_faults(out: Path, *, frames: int = 20_000, repeats: int = 5,
                 babble_s: float = 1.0) -> dict:
    """Times the wrapper per frame and the babbler's rate for ``babble_s`` [s] each, prints
    the tables, writes JSON to ``out``."""
    rows = [_null(case, frames, repeats) for case in CASES]
    rows += [_virtual(case, f"bench-faults-{os.getpid()}-{i}", frames, repeats)
             for i, case in enumerate(CASES)]
    result = {
        "benchmark": "faults",
        "machine": platform.node(),
        "python": platform.python_version(),
        "python_can": can.__version__,
        "frames": frames,
        "repeats": repeats,
        "unit": "null: us per recv / send call; virtual: us per frame (send + recv)",
        "rows": rows,
    }
    print(f"{'setup':<8} {'case':<32} {'rx us':>7} {'tx us':>7}")
    for r in rows:
        print(f"{r['setup']:<8} {r['case']:<32} {r['rx_us']:7.2f} {r['tx_us']:7.2f}")
    result["babbler"] = bench_babbler(babble_s)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(result, indent=2) + "\n")
    print(f"wrote {out}")
    return result
