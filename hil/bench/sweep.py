"""Benchmark ``sweep``: points per second of ``crane-hil sweep`` with 1 and with 2 workers on
one local Ray, and the overhead per point next to its MIL cost, in one run.

The points are ``configs/sweeps/bench.yaml`` (8 paper scenarios of 10 s). Before timing, a
sweep on both workers starts them (a Ray worker's first task imports the bench: seconds, once
per worker). Each figure is the best of ``rounds``, the rounds interleaved (1 worker, then 2,
then again). The MIL cost of a point is what its worker spent on it (``wall_s`` of its row:
loading the scenario, the FMU, the run, the summary); the overhead per point is the sweep's
wall time on one worker per point, less that: Ray's scheduling, the transfer of the point and
its row, the driver's bookkeeping and table writes.

Targets: 2 workers >= ``TARGET_SPEEDUP`` x one worker (a 2-core machine); the overhead per
point <= ``TARGET_OVERHEAD`` of a point's MIL cost.
"""

from __future__ import annotations

import json
import platform
import statistics
import tempfile
from pathlib import Path

from hil.paths import CONFIGS
from hil.rundir.schema import SWEEP_RESULTS
from hil.sweep.cluster import ray_session
from hil.sweep.results import read_results
from hil.sweep.runner import run_sweep
from hil.sweep.spec import load_sweep

POINTS = CONFIGS / "sweeps" / "bench.yaml"
TARGET_SPEEDUP = 1.8
TARGET_OVERHEAD = 0.05


def _timed(sweep, workers: int) -> tuple[float, list[dict]]:
    with tempfile.TemporaryDirectory(prefix="crane-hil-bench-sweep-") as out:
        result = run_sweep(sweep, Path(out), workers=workers, progress=False)
        if result.errors:
            raise RuntimeError(f"{result.errors} point(s) of the bench sweep failed")
        return result.wall_s, read_results(Path(out) / SWEEP_RESULTS)


def sweep_rows(best_wall: dict[int, float], mil_s: float, points: int) -> dict:
    """The figures and verdicts from the best wall time per worker count and a point's MIL
    cost (both in seconds)."""
    pps = {w: points / best_wall[w] for w in best_wall}
    overhead = best_wall[1] / points - mil_s
    return {
        "points": points,
        "rows": [{"workers": w, "wall_s": best_wall[w], "points_per_s": pps[w]}
                 for w in sorted(best_wall)],
        "speedup_2_over_1": pps[2] / pps[1],
        "mil_s_per_point": mil_s,
        "overhead_s_per_point": overhead,
        "overhead_share": overhead / mil_s,
        "target_speedup": TARGET_SPEEDUP,
        "target_overhead_share": TARGET_OVERHEAD,
        "speedup_met": pps[2] / pps[1] >= TARGET_SPEEDUP,
        "overhead_met": overhead / mil_s <= TARGET_OVERHEAD,
    }


def print_sweep(r: dict) -> None:
    print(f"{'workers':>7} {'wall s':>8} {'points/s':>9}   ({r['points']} points of 10 s)")
    for row in r["rows"]:
        print(f"{row['workers']:>7} {row['wall_s']:8.3f} {row['points_per_s']:9.2f}")
    print(f"2 workers / 1 worker: {r['speedup_2_over_1']:.2f} x (target >= "
          f"{TARGET_SPEEDUP} x: {'met' if r['speedup_met'] else 'NOT met'})")
    print(f"overhead per point {r['overhead_s_per_point'] * 1e3:.1f} ms next to its MIL cost "
          f"{r['mil_s_per_point'] * 1e3:.1f} ms: {100 * r['overhead_share']:.1f} % (target <= "
          f"{100 * TARGET_OVERHEAD:.0f} %: {'met' if r['overhead_met'] else 'NOT met'})")


def bench_sweep(out: Path, rounds: int = 2) -> dict:
    sweep = load_sweep(POINTS)
    best: dict[int, float] = {}
    mil_s = 0.0  # of the round whose one-worker sweep was the quickest
    with ray_session(workers=2):
        _timed(sweep, 2)  # start both workers
        for _ in range(rounds):
            for workers in (1, 2):
                wall, rows = _timed(sweep, workers)
                if wall <= best.get(workers, wall):
                    best[workers] = wall
                    if workers == 1:
                        mil_s = statistics.fmean(r["wall_s"] for r in rows)
    result = {"benchmark": "sweep", "machine": platform.node(),
              "python": platform.python_version(), "rounds": rounds,
              **sweep_rows(best, mil_s, len(sweep.points))}
    print_sweep(result)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(result, indent=2) + "\n")
    print(f"wrote {out}")
    return result
