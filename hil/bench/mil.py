"""Benchmark ``mil``: MIL cost per cycle on the paper scenarios, next to the plant alone
stepped through our fast path (``hil.plant.binding``), through fmpy's public ``FMU2Slave``
calls (``setReal``, ``doStep``, ``getReal``: what the fast path would cost without its own
binding) and through fmpy's own ``simulate_fmu`` (same FMU, same 1 ms step, same run); the
same three for the FMI 3.0 crane (``FMU3Slave``). Every ratio is to the FMI 2.0
``simulate_fmu``.

Target: a MIL cycle (plant, law, bus effects, bookkeeping) costs at most
``TARGET_RATIO`` times a ``simulate_fmu`` step of the plant alone, both from this run. Each
figure is the best of ``repeats``, and the repeats are interleaved (all rows once, then all
again), so a slow phase of a shared machine does not land on one row only.
"""

from __future__ import annotations

import json
import platform
import time
from dataclasses import replace
from pathlib import Path

from hil.config.scenario import PlantParams, load_scenario
from hil.paths import CONFIGS
from hil.plant.build import fmu_path
from hil.plant.fmu import CranePlant
from hil.runs.mil import run_mil

PAPER = ("paper_fig3", "paper_fig4", "paper_fig5")
TARGET_RATIO = 1.5  # MIL us per cycle / fmpy.simulate_fmu us per step
PLANT = "plant alone, CranePlant fast path"
FMU2SLAVE = "plant alone, fmpy FMU2Slave public API"
SIMULATE_FMU = "plant alone, fmpy.simulate_fmu"
PLANT3 = "plant alone (FMI 3.0), CranePlant fast path"
FMU3SLAVE = "plant alone (FMI 3.0), fmpy FMU3Slave public API"
SIMULATE_FMU3 = "plant alone (FMI 3.0), fmpy.simulate_fmu"
PLANT_CASES = (PLANT, FMU2SLAVE, SIMULATE_FMU, PLANT3, FMU3SLAVE, SIMULATE_FMU3)


def _plant_alone_us(fmu, n: int = 10000) -> float:
    with CranePlant(fmu, PlantParams().fmu_start_values(), 2.24) as plant:
        t0 = time.perf_counter()
        for k in range(n):
            plant.outputs()
            plant.step(1e-3, 1.0, 0.0, 0.0, 2.24)
        return (time.perf_counter() - t0) / n * 1e6


def _fmpy_slave_us(fmu, n: int = 10000) -> float:
    """The loop of ``_plant_alone_us`` through fmpy's public calls (``FMU2Slave`` or
    ``FMU3Slave``) on the same kind of instance."""
    with CranePlant(fmu, PlantParams().fmu_start_values(), 2.24) as plant:
        slave, vr = plant.slave, plant.value_references()
        get, put = ((slave.getReal, slave.setReal) if plant.fmi_version == 2
                    else (slave.getFloat64, slave.setFloat64))
        inputs, outputs = vr[:4], vr[4:]
        t, h = 0.0, 1e-3
        t0 = time.perf_counter()
        for k in range(n):
            get(outputs)
            put(inputs, [1.0, 0.0, 0.0, 2.24])
            slave.doStep(t, h)
            t += h
        return (time.perf_counter() - t0) / n * 1e6


def _simulate_fmu_us(fmu, n: int = 10000) -> float:
    import fmpy

    t0 = time.perf_counter()
    fmpy.simulate_fmu(str(fmu), stop_time=n * 1e-3, step_size=1e-3, output_interval=1e-3,
                      output=["x", "phi", "x_dot", "phi_dot"])
    return (time.perf_counter() - t0) / n * 1e6


def mil_rows(best_us: dict[str, float], repeats: int) -> dict:
    """The result's rows and verdict from the best us per step of each case (the MIL cases
    named by scenario, the plant alone as ``PLANT_CASES``)."""
    sim = best_us[SIMULATE_FMU]
    rows = [{"case": f"MIL {name} (AFSMC, best of {repeats})", "scenario": name,
             "us_per_step": best_us[name], "ratio_to_simulate_fmu": best_us[name] / sim,
             "target_met": best_us[name] / sim <= TARGET_RATIO} for name in PAPER]
    rows += [{"case": case, "us_per_step": best_us[case],
              "ratio_to_simulate_fmu": best_us[case] / sim} for case in PLANT_CASES]
    worst = max(rows[:len(PAPER)], key=lambda r: r["ratio_to_simulate_fmu"])
    return {
        "rows": rows,
        "mil_max_us_per_cycle": max(r["us_per_step"] for r in rows[:len(PAPER)]),
        "simulate_fmu_us_per_step": sim,
        "target_ratio_to_simulate_fmu": TARGET_RATIO,
        "mil_max_ratio_to_simulate_fmu": worst["ratio_to_simulate_fmu"],
        "target_met": all(r["target_met"] for r in rows[:len(PAPER)]),
    }


def print_mil(result: dict) -> None:
    print(f"{'case':<48} {'us/step':>9} {'x real time':>12} {'/ simulate_fmu':>15}")
    for r in result["rows"]:
        verdict = "" if "target_met" not in r else "  ok" if r["target_met"] else "  OVER"
        print(f"{r['case']:<48} {r['us_per_step']:9.2f} {1000.0 / r['us_per_step']:12.1f} "
              f"{r['ratio_to_simulate_fmu']:14.2f}x{verdict}")
    met = "met" if result["target_met"] else "NOT met"
    print(f"MIL worst case {result['mil_max_us_per_cycle']:.2f} us/cycle = "
          f"{result['mil_max_ratio_to_simulate_fmu']:.2f} x fmpy.simulate_fmu "
          f"({result['simulate_fmu_us_per_step']:.2f} us/step, plant alone, same run): "
          f"target <= {TARGET_RATIO}x {met}")


def bench_mil(out: Path, repeats: int = 5, duration_s: float | None = None) -> dict:
    """``duration_s``: cut the scenarios (and the plant-alone loops) to this length (a smoke
    test); default their own 10 s."""
    fmu, fmu3 = fmu_path(), fmu_path(fmi_version=3)
    scenarios = {name: load_scenario(CONFIGS / f"{name}.yaml") for name in PAPER}
    if duration_s is not None:
        scenarios = {name: replace(s, run=replace(s.run, duration_s=duration_s,
                                                  settle_time_s=duration_s / 2))
                     for name, s in scenarios.items()}
    n = 10000 if duration_s is None else max(100, int(duration_s * 1000))
    best: dict[str, float] = {}

    def keep(case: str, us: float) -> None:
        best[case] = min(us, best.get(case, us))

    for _ in range(repeats):
        for name, s in scenarios.items():
            keep(name, run_mil(s, fmu).summary["run"]["us_per_cycle"])
        for crane, cases in ((fmu, (PLANT, FMU2SLAVE, SIMULATE_FMU)),
                             (fmu3, (PLANT3, FMU3SLAVE, SIMULATE_FMU3))):
            for case, measure in zip(cases, (_plant_alone_us, _fmpy_slave_us,
                                             _simulate_fmu_us)):
                keep(case, measure(crane, n))
    result = {
        "benchmark": "mil",
        "machine": platform.node(),
        "python": platform.python_version(),
        "repeats": repeats,
        **mil_rows(best, repeats),
    }
    print_mil(result)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(result, indent=2) + "\n")
    print(f"wrote {out}")
    return result
