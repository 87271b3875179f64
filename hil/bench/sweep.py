"""Benchmark ``sweep``: points per second of ``crane-hil sweep`` with 1 and with 2 workers on
one local Ray, and the overhead per point next to its MIL cost, in one run.

The points are ``configs/sweeps/bench.yaml`` (8 paper scenarios of 10 s). Outside the timed
part: Ray's start-up and the staging of the code it ships (``ray_session``), a first sweep on
both workers (a worker's first task imports the bench and writes the FMU it got from the
object store to a file: seconds, once per worker), the FMU's put into the object store and
the files of the sweep directory written before the points. The timed part is
``SweepRun.points_wall_s``: the first point's submission to the table's last write.

The rounds are interleaved, and within a round the order alternates (1 worker then 2, then 2
then 1), so that a load that comes and goes on a shared machine falls on both: the ratio of a
round is its two sweeps' ratio, and the verdict is on the median over the rounds. Next to
each sweep: what the machine's CPUs did meanwhile (``hil.bench.cpu_share``): the bench's own
CPUs (its workers', and the rest: the driver and Ray's own processes), the other processes',
the stolen ones, the load; and the bench's CPU seconds per point. A ratio measured while
others took CPUs is no verdict on the bench: a line says so. The CPU seconds per point are
less load-bound: the same with 1 and with 2 workers, the points parallelise, and what a
ratio lacks of 2 is CPUs the bench did not get.

The MIL cost of a point is what its worker spent on it (``wall_s`` of its row: reading the
scenario, the network, the FMU, the run, the summary), of which ``run_wall_s`` is the loop;
the overhead per point is a one-worker sweep's timed part per point, less that: Ray's
scheduling, the transfer of the point and its row, the driver's bookkeeping. Measured apart
to say where it goes: a no-op task with the same arguments and row (Ray's round trip), one
write of the table; and what every point repeats alike before its loop, part of the MIL cost
(``crane-hil mil`` pays it too): the network's EDS files read and checked, the disturbances
evaluated on the grid, the plant FMU extracted and opened.

Targets: 2 workers >= ``TARGET_SPEEDUP`` x one worker (a 2-core machine); the overhead per
point <= ``TARGET_OVERHEAD`` of a point's MIL cost.
"""

from __future__ import annotations

import json
import os
import platform
import statistics
import tempfile
import time
from dataclasses import asdict
from pathlib import Path

from hil.bench import cpu_share
from hil.errors import CraneHilError
from hil.paths import CONFIGS
from hil.rundir.schema import SWEEP_RESULTS
from hil.sweep.cluster import ray_session
from hil.sweep.results import read_results, write_results
from hil.sweep.runner import run_sweep
from hil.sweep.spec import load_sweep

POINTS = CONFIGS / "sweeps" / "bench.yaml"
TARGET_SPEEDUP = 1.8
TARGET_OVERHEAD = 0.05
# Other processes' CPUs during a sweep beyond which its ratio is no verdict on the bench.
QUIET_OTHERS_CPUS = 0.1
ECHOES = 16  # no-op tasks timed for Ray's round trip


def _timed(sweep, workers: int) -> dict:
    """One sweep of the points on ``workers``: its timed part, its rows, the CPUs meanwhile."""
    with tempfile.TemporaryDirectory(prefix="crane-hil-bench-sweep-") as out:
        before = cpu_share.sample()
        result = run_sweep(sweep, Path(out), workers=workers, progress=False)
        after = cpu_share.sample()
        rows = read_results(Path(out) / SWEEP_RESULTS)
    if result.errors:
        first = next(r["error"] for r in rows if r["outcome"] == "error")
        raise CraneHilError(f"{result.errors} point(s) of the bench sweep failed, the first: "
                            f"{first}")
    points, pids = len(rows), frozenset(r["worker_pid"] for r in rows)
    cpus = cpu_share.between(before, after, pids)
    return {"workers": workers, "wall_s": result.points_wall_s,
            "points_per_s": points / result.points_wall_s,
            "mil_s_per_point": statistics.fmean(r["wall_s"] for r in rows),
            "loop_s_per_point": statistics.fmean(r["run_wall_s"] for r in rows),
            "cpu_s_per_point": cpus["ours_cpus"] * (after.t_s - before.t_s) / points,
            "worker_pids": sorted(pids), "cpus": cpus, "rows": rows}


def _echo(point: dict, fmu_bytes: bytes) -> dict:
    """A point's task with nothing run: its arguments in, a row of its size out."""
    from hil.sweep.point import error_row

    return error_row(point, "")


def _median_s(f, repeats: int = 5) -> float:
    """The median wall time of ``f()`` [s]."""
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        f()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def _costs(sweep, rows: list[dict]) -> dict:
    """Where a point's time goes besides its loop, each measured apart [s]: the sweep's own
    (Ray's round trip, a write of the table) and parts of the MIL cost that every point of a
    sweep repeats alike (what ``run_mil`` does before its loop)."""
    import ray

    from hil.canopen.network import load_network
    from hil.canopen.od import scaling_of
    from hil.config.loader import load_dataclass
    from hil.config.scenario import Scenario
    from hil.plant.build import fmu_path
    from hil.plant.fmu import open_plant

    echo, fmu = ray.remote(num_cpus=1, max_retries=0)(_echo), fmu_path()
    ref, point = ray.put(fmu.read_bytes()), asdict(sweep.points[0])
    ray.get(echo.remote(point, ref))  # exported to a worker before the timing
    with tempfile.TemporaryDirectory(prefix="crane-hil-bench-table-") as out:
        table_s = _median_s(lambda: write_results(Path(out) / SWEEP_RESULTS, rows, sweep.axes))
    scenario = load_dataclass(Scenario, point["scenario"], "bench")

    def on_grid():
        n, period = scenario.n_cycles, scenario.controller.period_s
        for signal in scenario.disturbance_signals():
            signal.on_grid(n)
        for k in range(n):
            scenario.payload(k * period)

    def plant():
        with open_plant(scenario, fmu):
            pass

    return {"ray_round_trip_s": _median_s(lambda: ray.get(echo.remote(point, ref)), ECHOES),
            "table_write_s": table_s,
            "network_s": _median_s(lambda: scaling_of(load_network(scenario.network))),
            "grid_s": _median_s(on_grid), "fmu_open_s": _median_s(plant)}


def sweep_rows(rounds: list[dict[int, dict]], points: int) -> dict:
    """The figures and verdicts of the interleaved rounds (each ``{workers: _timed(...)}``):
    medians over the rounds, and each round's own figures."""
    ratios = [r[2]["points_per_s"] / r[1]["points_per_s"] for r in rounds]
    overheads = [r[1]["wall_s"] / points - r[1]["mil_s_per_point"] for r in rounds]
    shares = [o / r[1]["mil_s_per_point"] for o, r in zip(overheads, rounds)]
    others = max(r[w]["cpus"]["others_cpus"] for r in rounds for w in r)
    speedup, share = statistics.median(ratios), statistics.median(shares)
    return {
        "points": points,
        "rounds": [{"speedup_2_over_1": ratio, "overhead_share": s,
                    **{f"workers_{w}": {k: v for k, v in r[w].items() if k != "rows"}
                       for w in sorted(r)}}
                   for ratio, s, r in zip(ratios, shares, rounds)],
        "speedup_2_over_1": speedup,
        "cpu_s_per_point_2_over_1": statistics.median(
            r[2]["cpu_s_per_point"] / r[1]["cpu_s_per_point"] for r in rounds),
        "mil_s_per_point": statistics.median(r[1]["mil_s_per_point"] for r in rounds),
        "loop_s_per_point": statistics.median(r[1]["loop_s_per_point"] for r in rounds),
        "overhead_s_per_point": statistics.median(overheads),
        "overhead_share": share,
        "others_cpus_max": others,
        "quiet": others <= QUIET_OTHERS_CPUS,
        "target_speedup": TARGET_SPEEDUP,
        "target_overhead_share": TARGET_OVERHEAD,
        "speedup_met": speedup >= TARGET_SPEEDUP,
        "overhead_met": share <= TARGET_OVERHEAD,
    }


def print_sweep(r: dict) -> None:
    print(f"{'round':>5} {'workers':>7} {'wall s':>8} {'points/s':>9} {'CPU s/pt':>8} "
          f"{'ours':>5} {'workers':>7} {'others':>6} {'steal':>5} {'load':>5}   "
          f"({r['points']} points of 10 s; CPUs meanwhile)")
    print("timed: the points alone (Ray's start-up, the code's staging, the FMU's shipping "
          "and each worker's first task are before)")
    for i, rnd in enumerate(r["rounds"]):
        for w in (1, 2):
            row, c = rnd[f"workers_{w}"], rnd[f"workers_{w}"]["cpus"]
            print(f"{i + 1:>5} {w:>7} {row['wall_s']:8.3f} {row['points_per_s']:9.3f} "
                  f"{row['cpu_s_per_point']:8.3f} {c['ours_cpus']:5.2f} "
                  f"{c['workers_cpus']:7.2f} {c['others_cpus']:6.2f} {c['steal_cpus']:5.2f} "
                  f"{c['load_1min']:5.2f}")
        print(f"{'':>5} 2 workers / 1: {rnd['speedup_2_over_1']:.2f} x, overhead "
              f"{100 * rnd['overhead_share']:.1f} %")
    print(f"2 workers / 1 worker, median of {len(r['rounds'])} rounds: "
          f"{r['speedup_2_over_1']:.2f} x (target >= {TARGET_SPEEDUP} x: "
          f"{'met' if r['speedup_met'] else 'NOT met'}); the bench's CPU seconds per point, 2 "
          f"workers / 1: {r['cpu_s_per_point_2_over_1']:.2f}")
    print(f"overhead per point {r['overhead_s_per_point'] * 1e3:.1f} ms next to its MIL cost "
          f"{r['mil_s_per_point'] * 1e3:.1f} ms (the loop {r['loop_s_per_point'] * 1e3:.1f} "
          f"ms): {100 * r['overhead_share']:.1f} % (target <= {100 * TARGET_OVERHEAD:.0f} %: "
          f"{'met' if r['overhead_met'] else 'NOT met'})")
    c = {k: v * 1e3 for k, v in r["costs"].items()}
    print(f"measured apart: Ray's round trip of a point {c['ray_round_trip_s']:.1f} ms, a "
          f"write of the table {c['table_write_s']:.1f} ms (not in the workers' path); in the "
          f"MIL cost, before the loop: the network's EDS read and checked "
          f"{c['network_s']:.1f} ms, the disturbances on the grid {c['grid_s']:.1f} ms, the "
          f"plant FMU opened {c['fmu_open_s']:.1f} ms")
    if not r["quiet"]:
        print(f"other processes took up to {r['others_cpus_max']:.2f} CPUs during a sweep "
              f"(quiet: <= {QUIET_OTHERS_CPUS}): the figures are no verdict on the bench")


def bench_sweep(out: Path, rounds: int = 3) -> dict:
    sweep = load_sweep(POINTS)
    measured: list[dict[int, dict]] = []
    with ray_session(workers=2):
        _timed(sweep, 2)  # start both workers: imports, the FMU's file
        for i in range(rounds):
            order = (1, 2) if i % 2 == 0 else (2, 1)
            measured.append({w: _timed(sweep, w) for w in order})
        costs = _costs(sweep, measured[0][1]["rows"])
    result = {"benchmark": "sweep", "machine": platform.node(), "cpus": _cpus(),
              "python": platform.python_version(),
              **sweep_rows(measured, len(sweep.points)), "costs": costs}
    print_sweep(result)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(result, indent=2) + "\n")
    print(f"wrote {out}")
    return result


def _cpus() -> int:
    return len(os.sched_getaffinity(0))
