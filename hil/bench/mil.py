"""Benchmark ``mil``: MIL cost per cycle on the paper scenarios, next to the plant alone
stepped through our fast path and through fmpy's own ``simulate_fmu`` (same FMU, same 1 ms
step, same run)."""

from __future__ import annotations

import json
import platform
import time
from pathlib import Path

from hil.config.scenario import PlantParams, load_scenario
from hil.paths import CONFIGS
from hil.plant.build import fmu_path
from hil.plant.fmu import CranePlant
from hil.runs.mil import run_mil

PAPER = ("paper_fig3", "paper_fig4", "paper_fig5")


def _plant_alone_us(fmu, n: int = 10000) -> float:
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
    fmu = fmu_path()
    rows = []
    for name in PAPER:
        s = load_scenario(CONFIGS / f"{name}.yaml")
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
