"""Benchmarks: each prints a table and writes JSON. Ratios in one run are what to compare;
absolute times drift on shared machines.

``mil``: MIL cost per cycle on the paper scenarios, next to the plant alone stepped through
our fast path and through fmpy's own ``simulate_fmu`` (same FMU, same 1 ms step, same run).
"""

from __future__ import annotations

import json
import platform
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PAPER = ("paper_fig3", "paper_fig4", "paper_fig5")


def _plant_alone_us(fmu, n: int = 10000) -> float:
    from hil.plant import CranePlant
    from hil.scenario import PlantParams

    with CranePlant(fmu, PlantParams().fmu_start_values(), 2.24) as plant:
        t0 = time.perf_counter()
        for k in range(n):
            plant.outputs()
            plant.step(1e-3, 1.0, 0.0, 0.0, 2.24)
        return (time.perf_counter() - t0) / n * 1e6


def _simulate_fmu_us(fmu, n: int = 10000) -> float:
    import fmpy

    t0 = time.perf_counter()
    fmpy.simulate_fmu(str(fmu), stop_time=n * 1e-3, step_size=1e-3, output_interval=1e-3,
                      output=["x", "phi", "x_dot", "phi_dot"])
    return (time.perf_counter() - t0) / n * 1e6


def bench_mil(out: Path, repeats: int = 3) -> dict:
    from hil.fmu_build import fmu_path
    from hil.mil import run_mil
    from hil.scenario import load_scenario

    fmu = fmu_path()
    rows = []
    for name in PAPER:
        s = load_scenario(ROOT / "configs" / f"{name}.yaml")
        best = min(run_mil(s, fmu).summary["run"]["us_per_cycle"] for _ in range(repeats))
        rows.append({"case": f"MIL {name} (AFSMC, best of {repeats})", "us_per_step": best})
    plant = min(_plant_alone_us(fmu) for _ in range(repeats))
    rows.append({"case": "plant alone, CranePlant fast path", "us_per_step": plant})
    sim = min(_simulate_fmu_us(fmu) for _ in range(repeats))
    rows.append({"case": "plant alone, fmpy.simulate_fmu", "us_per_step": sim})
    result = {
        "benchmark": "mil",
        "machine": platform.node(),
        "python": platform.python_version(),
        "target_us_per_cycle": 20.0,
        "rows": rows,
        "mil_max_us_per_cycle": max(r["us_per_step"] for r in rows[:len(PAPER)]),
        "simulate_fmu_us_per_step": sim,
    }
    print(f"{'case':<48} {'us/step':>9} {'x real time':>12}")
    for r in rows:
        print(f"{r['case']:<48} {r['us_per_step']:9.2f} {1000.0 / r['us_per_step']:12.1f}")
    print(f"MIL worst case {result['mil_max_us_per_cycle']:.2f} us/cycle (target <= 20 us); "
          f"fmpy.simulate_fmu {sim:.2f} us/step for the plant alone")
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(result, indent=2) + "\n")
    print(f"wrote {out}")
    return result


def bench_hil(out: Path, realtime_s: float = 60.0, lockstep_s: float = 10.0) -> dict:
    """HIL over the private-namespace UDP bus: a real-time run of ``realtime_s`` at 1 kHz
    (deadline misses, SYNC lateness) and a lockstep run (cycles per second)."""
    import tempfile
    from dataclasses import replace

    from hil.orchestrator import run_hil
    from hil.scenario import load_scenario
    from hil.transport import resolve_bus

    base = load_scenario(ROOT / "configs" / "paper_fig4.yaml")
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for bus_name, mode, seconds, record in (
                ("udp_multicast", "realtime", realtime_s, True),
                ("udp_multicast", "lockstep", lockstep_s, True),
                ("udp_multicast", "realtime", realtime_s / 4, False),
                ("udp_multicast", "lockstep", lockstep_s, False),
                ("virtual", "lockstep", lockstep_s, True)):
            sc = replace(base, run=replace(base.run, duration_s=seconds,
                                           settle_time_s=min(6.0, seconds / 2)))
            r = run_hil(sc, resolve_bus(bus_name), mode,
                        Path(tmp) / f"{bus_name}-{mode}-{record}", record=record)
            t, run = r.summary["timing"], r.summary["run"]
            rows.append({
                "bus": bus_name, "mode": mode, "recording": record, "sim_s": seconds,
                "cycles": run["cycles"],
                "loop_cycles_per_s": run["loop_cycles_per_s"],
                "deadline_misses": t["deadline_misses"],
                "deadline_miss_pct": 100.0 * t["deadline_misses"] / max(run["cycles"], 1),
                "sync_lateness_p99_us": t["sync_lateness_us"]["p99"],
                "sync_lateness_max_us": t["sync_lateness_us"]["max"],
                "rtt_p50_us": t["rtt_us"]["p50"], "rtt_p99_us": t["rtt_us"]["p99"],
                "compute_p99_us": t["compute_us"]["p99"],
                "missing_tpdos": t["missing_tpdos"], "stale_frames": t["stale_frames"],
                "skipped_ticks": t["skipped_ticks"],
                "realtime": run["realtime"]["controller"],
            })
    rt, ls = rows[0], rows[1]
    result = {
        "benchmark": "hil",
        "machine": platform.node(),
        "rows": rows,
        "targets": {
            "realtime_deadline_miss_pct_max": 0.1, "realtime_sync_lateness_p99_us_max": 50.0,
            "lockstep_cycles_per_s_min": 3000.0,
        },
        "target_met": {
            "realtime_deadline_misses": rt["deadline_miss_pct"] <= 0.1,
            "realtime_sync_lateness_p99": rt["sync_lateness_p99_us"] <= 50.0,
            "lockstep_cycles_per_s": ls["loop_cycles_per_s"] >= 3000.0,
        },
    }
    head = (f"{'bus':<14} {'mode':<9} {'rec':<4} {'cycles':>7} {'cyc/s':>8} {'miss %':>7} "
            f"{'late p99':>9} {'late max':>9} {'rtt p50':>8} {'rtt p99':>8} {'stale':>6}")
    print(head)
    for r in rows:
        print(f"{r['bus']:<14} {r['mode']:<9} {'yes' if r['recording'] else 'no':<4} "
              f"{r['cycles']:>7} {r['loop_cycles_per_s']:>8.0f} "
              f"{r['deadline_miss_pct']:>7.3f} {r['sync_lateness_p99_us']:>9.1f} "
              f"{r['sync_lateness_max_us']:>9.1f} {r['rtt_p50_us']:>8.1f} "
              f"{r['rtt_p99_us']:>8.1f} {r['stale_frames']:>6}")
    print("targets:", ", ".join(f"{k} {'met' if v else 'NOT met'}"
                                for k, v in result["target_met"].items()))
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(result, indent=2, default=str) + "\n")
    print(f"wrote {out}")
    return result


def _noop(row) -> None:
    return None


def _stats(us) -> dict:
    import numpy as np

    return {"p50_us": float(np.percentile(us, 50)), "p99_us": float(np.percentile(us, 99)),
            "max_us": float(us.max()), "mean_us": float(us.mean())}


def bench_recording(out: Path, cycles: int = 5000) -> dict:
    """Cost of recording on the loop thread: ``Recorder.record`` timed call by call in a
    1 kHz loop (the recorder process sending blocks meanwhile), for both nodes' rows."""
    import tempfile

    import numpy as np

    from hil.cycle import CycleTimer
    from hil.drive import DRIVE_COLUMNS
    from hil.master import MASTER_COLUMNS
    from hil.recorder import Recorder
    from hil.recording import DRIVE_LAYOUT, MASTER_LAYOUT, THETAS

    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for node, columns, layout in (("drive", DRIVE_COLUMNS, DRIVE_LAYOUT),
                                      ("controller", MASTER_COLUMNS + tuple(THETAS),
                                       MASTER_LAYOUT)):
            rec = Recorder(Path(tmp) / f"{node}.rrd", "bench", columns, layout, node=node)
            timer = CycleTimer(1e-3)
            cost = np.empty(cycles)
            values = [0.0] * len(columns)
            for k in range(cycles):
                tick = timer.wait()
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
