"""Benchmark ``recording``: what recording a row costs the loop thread, call by call in a
1 kHz loop, for both nodes' rows, and where the cost comes from.

For each node the same loop times ``NodeSink.record`` (one ``struct.pack_into`` into the
shared-memory ring) three ways: with no consumer reading the ring, with the data writer
(what ``--no-recording`` runs), and with the data writer and the Rerun recorder (a recorded
run); and an empty call timed in the same loop (the floor). The loop runs as the controller
node does where permitted (SCHED_FIFO priority 70 on CPU 1), the consumers at normal
priority on any CPU. Next to the percentiles: the cost in a tight loop (warm caches), and the
page faults and involuntary context switches of the loop thread during the timed loop.
"""

from __future__ import annotations

import json
import os
import platform
import resource
import tempfile
import time
from pathlib import Path

import numpy as np

from hil.cycle import CycleTimer, try_realtime
from hil.recording.recorder import Recorder
from hil.rundir.metrics import percentiles
from hil.rundir.schema import CONTROLLER, DRIVE
from hil.rundir.ring import Ring
from hil.rundir.sink import NodeSink

CONSUMERS = ("none", "writer", "writer+recorder")


def _noop(row) -> None:
    return None


def _loop(fn, ncols: int, cycles: int) -> dict:
    """``fn(row)`` timed call by call at 1 kHz; with the loop thread's faults and switches."""
    timer = CycleTimer(1e-3)
    cost = np.empty(cycles)
    values = [0.0] * ncols
    r0 = resource.getrusage(resource.RUSAGE_THREAD)
    for k in range(cycles):
        timer.wait()
        values[0], values[1] = k, k * 1e-3
        row = tuple(values)
        c0 = time.perf_counter()
        fn(row)
        cost[k] = time.perf_counter() - c0
    r1 = resource.getrusage(resource.RUSAGE_THREAD)
    p = percentiles(cost * 1e6)
    return {"p50_us": p["p50"], "p99_us": p["p99"], "max_us": p["max"],
            "mean_us": float(cost.mean() * 1e6),
            "page_faults": (r1.ru_minflt - r0.ru_minflt) + (r1.ru_majflt - r0.ru_majflt),
            "involuntary_switches": r1.ru_nivcsw - r0.ru_nivcsw}


def _hot_us(fn, ncols: int, n: int = 5000) -> float:
    """Mean cost in a tight loop (warm caches); ``n`` stays below the ring's capacity, so
    the consumers lose nothing."""
    row = tuple([0.0] * ncols)
    c0 = time.perf_counter()
    for _ in range(n):
        fn(row)
    return (time.perf_counter() - c0) / n * 1e6


def _sink(tmp: Path, node: str, columns: tuple[str, ...], consumers: str, cycles: int):
    """What the loop records into: the ring alone, or a node's sink with its consumers."""
    if consumers == "none":
        return Ring(columns)
    d = tmp / consumers / node
    sink = NodeSink(d, node, columns, cycles + 20000)
    if consumers == "writer+recorder":
        sink.attach(Recorder(sink.ring, d / f"{node}.rrd", "bench", node,
                             d / f"{node}_events.jsonl"))
    return sink


def bench_recording(out: Path, cycles: int = 5000, realtime: bool = True,
                    settle_s: float = 1.0) -> dict:
    """Cost of ``NodeSink.record`` on the loop thread in a 1 kHz loop, for both nodes' rows,
    with each set of consumers (``CONSUMERS``) reading the ring meanwhile, once they had
    ``settle_s`` to start (Rerun imported)."""
    from controller.afsmc import Afsmc

    policy, affinity = os.sched_getscheduler(0), os.sched_getaffinity(0)
    scheduling = try_realtime(priority=70, cpu=1) if realtime else "SCHED_OTHER (asked)"
    rows = []
    try:
        with tempfile.TemporaryDirectory() as tmp:
            for node, columns in (("drive", DRIVE.columns),
                                  ("controller",
                                   CONTROLLER.extended(Afsmc.adaptive_names).columns)):
                for consumers in CONSUMERS:
                    sink = _sink(Path(tmp), node, columns, consumers, cycles)
                    try:
                        time.sleep(settle_s)  # the consumers are up and reading
                        stats = _loop(sink.record, len(columns), cycles)
                        hot = _hot_us(sink.record, len(columns))
                    finally:
                        if consumers == "none":
                            sink.release()
                        else:
                            sink.close()
                    rows.append({"node": node, "consumers": consumers,
                                 "columns": len(columns), "cycles": cycles, "hot_us": hot,
                                 **stats})
                rows.append({"node": node, "consumers": "(empty call)", "columns": 0,
                             "cycles": cycles, "hot_us": _hot_us(_noop, len(columns)),
                             **_loop(_noop, len(columns), cycles)})
    finally:
        try:
            os.sched_setscheduler(0, policy, os.sched_param(0))
            os.sched_setaffinity(0, affinity)
        except OSError:
            pass
    result = {"benchmark": "recording", "machine": platform.node(), "scheduling": scheduling,
              "rows": rows, "target_us_per_cycle": 10.0,
              "target_met": all(r["p99_us"] <= 10.0 for r in rows if r["columns"])}
    print(f"loop: {scheduling}")
    print(f"{'node':<11} {'consumers':<16} {'cols':>4} {'hot us':>7} {'p50 us':>7} "
          f"{'p99 us':>7} {'max us':>8} {'faults':>6} {'preempt':>7}")
    for r in rows:
        print(f"{r['node']:<11} {r['consumers']:<16} {r['columns']:>4} {r['hot_us']:7.2f} "
              f"{r['p50_us']:7.2f} {r['p99_us']:7.2f} {r['max_us']:8.1f} "
              f"{r['page_faults']:>6} {r['involuntary_switches']:>7}")
    print(f"recording cost on the loop thread: target <= 10 us per cycle "
          f"({'met' if result['target_met'] else 'NOT met'} at p99)")
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(result, indent=2) + "\n")
    print(f"wrote {out}")
    return result
