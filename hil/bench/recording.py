"""Benchmark ``recording``: what recording costs the loop thread, call by call in a 1 kHz
loop (the recorder process sending blocks meanwhile), for both nodes' rows, next to an
empty call timed in the same loop (the floor)."""

from __future__ import annotations

import json
import platform
import tempfile
import time
from pathlib import Path

import numpy as np

from hil.cycle import CycleTimer
from hil.recording.recorder import Recorder
from hil.rundir.metrics import percentiles
from hil.rundir.schema import CONTROLLER, DRIVE


def _noop(row) -> None:
    return None


def _stats(us: np.ndarray) -> dict:
    p = percentiles(us)
    return {"p50_us": p["p50"], "p99_us": p["p99"], "max_us": p["max"],
            "mean_us": float(us.mean())}


def bench_recording(out: Path, cycles: int = 5000) -> dict:
    """Cost of recording on the loop thread: ``Recorder.record`` timed call by call in a
    1 kHz loop (the recorder process sending blocks meanwhile), for both nodes' rows."""
    from controller.afsmc import Afsmc

    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for node, columns in (("drive", DRIVE.columns),
                              ("controller", CONTROLLER.extended(Afsmc.adaptive_names).columns)):
            rec = Recorder(Path(tmp) / f"{node}.rrd", "bench", columns, node)
            timer = CycleTimer(1e-3)
            cost = np.empty(cycles)
            values = [0.0] * len(columns)
            for k in range(cycles):
                timer.wait()
                values[0], values[1] = k, k * 1e-3
                row = tuple(values)
                c0 = time.perf_counter()
                rec.record(row)
                cost[k] = time.perf_counter() - c0
            rec.close()
            base = np.empty(cycles)  # the same loop timing an empty call: the floor here
            for k in range(cycles):
                timer.wait()
                c0 = time.perf_counter()
                _noop(row)
                base[k] = time.perf_counter() - c0
            rows.append({"node": f"(empty call, {node} loop)", "columns": 0, "cycles": cycles,
                         **_stats(base * 1e6)})
            us = cost * 1e6
            rows.insert(len(rows) - 1, {"node": node, "columns": len(columns),
                                        "cycles": cycles, **_stats(us)})
    result = {"benchmark": "recording", "machine": platform.node(), "rows": rows,
              "target_us_per_cycle": 10.0,
              "target_met": all(r["p99_us"] <= 10.0 for r in rows if r["columns"])}
    print(f"{'node':<12} {'columns':>7} {'mean us':>8} {'p50 us':>8} {'p99 us':>8} {'max us':>8}")
    for r in rows:
        print(f"{r['node']:<12} {r['columns']:>7} {r['mean_us']:8.2f} {r['p50_us']:8.2f} "
              f"{r['p99_us']:8.2f} {r['max_us']:8.2f}")
    print(f"recording cost on the loop thread: target <= 10 us per cycle "
          f"({'met' if result['target_met'] else 'NOT met'} at p99)")
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(result, indent=2) + "\n")
    print(f"wrote {out}")
    return result
