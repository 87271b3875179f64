"""Benchmark ``lockstep``: the suite's UDP lockstep row without recording, alone, next to
its hop floor (``hops.py``: the same datagrams between two processes doing nothing else),
run right after it for as many cycles, and its ratio to it: the row to profile and to
compare a change of the hot path on, in a minute instead of the suite's six. The figures
and the ratio are the suite's own (``runs.lockstep_section``); the run must equal the MIL
run of its scenario bit for bit, as every lockstep run."""

from __future__ import annotations

import json
import tempfile
from pathlib import Path

from hil.bench.hops import hop_floor
from hil.bench.runs import lockstep_row, mil_us_per_cycle, scenario, udp_usable
from hil.errors import CraneHilError

TARGET_CYCLES_PER_S = 5000.0  # issue 15: lockstep over UDP without recording


def bench_lockstep(out: Path, seconds: float = 10.0, rounds: int = 2) -> dict:
    """``rounds`` x (the lockstep run, then its hop floor), each ratio within its round."""
    if not udp_usable():
        raise CraneHilError("bench lockstep needs root and iproute2 (a private namespace)")
    sc = scenario(seconds)
    mil_us, mil = mil_us_per_cycle(sc, repeats=1)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(rounds):
            row = lockstep_row(sc, "udp_multicast", Path(tmp) / f"lockstep-{i}", False, mil,
                                mil_us)
            row["hop_floor"] = hop_floor(row["cycles"])
            row["ratio_to_hop_floor"] = row["us_per_cycle"] / row["hop_floor"]["us_per_cycle"]
            rows.append(row)
    best = max(rows, key=lambda r: r["cycles_per_s"])
    result = {"benchmark": "lockstep", "sim_s": seconds, "mil_us_per_cycle": mil_us,
              "rows": rows, "target_cycles_per_s": TARGET_CYCLES_PER_S,
              "target_met": best["cycles_per_s"] >= TARGET_CYCLES_PER_S}
    print(f"{'round':<6} {'cycles/s':>9} {'us/cycle':>9} {'floor c/s':>10} {'floor us':>9} "
          f"{'/ floor':>8} {'= MIL':>6}")
    for i, r in enumerate(rows):
        f = r["hop_floor"]
        print(f"{i:<6} {r['cycles_per_s']:9.0f} {r['us_per_cycle']:9.1f} "
              f"{f['cycles_per_s']:10.0f} {f['us_per_cycle']:9.1f} "
              f"{r['ratio_to_hop_floor']:7.2f}x {'yes' if r['equals_mil'] else 'NO':>6}")
    print(f"target >= {TARGET_CYCLES_PER_S:.0f} cycles/s: "
          f"{'met' if result['target_met'] else 'NOT met'} (best round)")
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(result, indent=2, default=str) + "\n")
    print(f"wrote {out}")
    return result
