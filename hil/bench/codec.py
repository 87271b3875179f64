"""Benchmark ``codec``: one encode + one decode per message, our compiled codec against cantools.

Ours is ``m.decode(m.encode(*values))`` on ``FrameCodec.message(name)``; cantools' is
``db.decode_message(frame_id, db.encode_message(name, values))`` (scaling and strict on, its
defaults). Each figure is the best of ``repeats`` loops of ``loops`` calls, in us per
encode+decode pair. Ratios in one run are what to compare; absolute times drift on shared
machines. Target: DRIVE_TPDO1 (4 signals) <= 5 us.
"""

from __future__ import annotations

import json
import platform
import timeit
from pathlib import Path

from hil.bus.codec import DEFAULT_DBC, FrameCodec, SignalLayout
from hil.errors import FrameError

TARGET_MESSAGE = "DRIVE_TPDO1"
TARGET_US = 5.0


def _sample(s: SignalLayout) -> int | float:
    """A representative in-range value: a third of the way from the middle to the maximum,
    on the signal's grid (so both codecs see the same number)."""
    raw = (s.raw_min + s.raw_max) // 2 + (s.raw_max - s.raw_min) // 6
    return raw * s.factor + s.offset


def _best_us(stmt: str, namespace: dict, loops: int, repeats: int) -> float:
    timer = timeit.Timer(stmt, globals=namespace)
    return min(timer.repeat(repeat=repeats, number=loops)) / loops * 1e6


def bench_codec(out: Path, *, dbc: Path = DEFAULT_DBC, loops: int = 100_000,
                repeats: int = 5) -> dict:
    """Time encode+decode of every message of ``dbc``, print a table, write JSON to ``out``.

    loops: calls per timing loop; repeats: loops per figure (the best is kept).
    """
    import cantools

    codec = FrameCodec.from_dbc(dbc)
    db = cantools.database.load_file(str(dbc), database_format="dbc")
    rows = []
    for name in codec.names:
        m = codec.message(name)
        values = tuple(_sample(s) for s in m.layout.signals)
        named = dict(zip(m.signal_names, values))
        if db.encode_message(name, named) != m.encode(*values):
            raise FrameError(f"{name}: our encoding of {named} differs from cantools'",
                             message_name=name)
        ours = _best_us("dec(enc(*values))",
                        {"dec": m.decode, "enc": m.encode, "values": values}, loops, repeats)
        theirs = _best_us("db.decode_message(frame_id, db.encode_message(name, named))",
                          {"db": db, "frame_id": m.frame_id, "name": name, "named": named},
                          loops, repeats)
        rows.append({"message": name, "frame_id": f"0x{m.frame_id:03X}",
                     "signals": len(m.signal_names),
                     "path": "struct" if m.layout.struct_format else "bit-pack",
                     "ours_us": ours, "cantools_us": theirs, "ratio": theirs / ours})
    target = next(r["ours_us"] for r in rows if r["message"] == TARGET_MESSAGE) \
        if TARGET_MESSAGE in codec.names else None
    result = {
        "benchmark": "codec",
        "machine": platform.node(),
        "python": platform.python_version(),
        "cantools": cantools.__version__,
        "dbc": str(dbc),
        "loops": loops,
        "repeats": repeats,
        "unit": "us per encode+decode",
        "target_message": TARGET_MESSAGE,
        "target_us": TARGET_US,
        "target_met": target is not None and target <= TARGET_US,
        "rows": rows,
    }
    print(f"{'message':<16} {'id':>5} {'sig':>3} {'path':<8} {'ours us':>8} "
          f"{'cantools us':>11} {'ratio':>6}")
    for r in rows:
        print(f"{r['message']:<16} {r['frame_id']:>5} {r['signals']:>3} {r['path']:<8} "
              f"{r['ours_us']:8.2f} {r['cantools_us']:11.2f} {r['ratio']:6.1f}")
    if target is not None:
        print(f"{TARGET_MESSAGE} encode+decode {target:.2f} us (target <= {TARGET_US:g} us)")
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(result, indent=2) + "\n")
    print(f"wrote {out}")
    return result
