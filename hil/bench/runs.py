"""The HIL runs of ``crane-hil bench``: the scenario of every run, and lockstep per transport
(the real-time rows: ``realtime.py``; the wire-timed round trip: ``wire.py``).

Every run is paper_fig4 cut to the section's length, into a temporary run directory, as
``crane-hil run`` makes it (processes in a private namespace on the UDP bus; threads on the
virtual bus). Each figure comes with its baseline from the same ``crane-hil bench``:

- lockstep: cycles per second and us per cycle, as a ratio to the MIL run of the same
  scenario (the in-process loop: plant, law, bus effects); with recording against without;
  and whether the run equals that MIL run bit for bit (it must); over UDP also as a ratio
  to the hop floor (``hops.py``: the same datagrams between two processes doing nothing
  else), measured right after the run without recording, for as many cycles;
- real time: SYNC lateness (p50, p99, p99.9, max) as the median of its ratios to a floor
  (``floor.py``) measured between the run's segments (``realtime.py``, ``pairs.py``); the
  ticks on fresh data, on stale or missing data, skipped; the control effect against the
  lockstep reference;
- wire: the round trip at 1 Mbit/s against its model, each host part that overlaps a
  frame on the wire counted once (``wire.py``).
"""

from __future__ import annotations

import os
import shutil
from dataclasses import replace
from pathlib import Path

import numpy as np

from hil.bench.hops import hop_floor
from hil.bus.canlog import read_log
from hil.bus.transport import resolve_bus, vcan0_exists
from hil.config.scenario import load_scenario
from hil.paths import CONFIGS
from hil.plant.build import fmu_path
from hil.rundir.schema import SIGNALS
from hil.runs.mil import run_mil
from hil.runs.orchestrator import run_hil

SCENARIO = "paper_fig4"


def scenario(seconds: float, period_s: float = 1e-3, on_fault: str | None = None):
    """The benchmark's scenario; ``on_fault``: the master's fault policy, if not the
    scenario's (the real-time runs recover, so that a machine stall that trips a watchdog
    costs its downtime, which is counted, rather than the rest of the measurement)."""
    base = load_scenario(CONFIGS / f"{SCENARIO}.yaml")
    return replace(base, run=replace(base.run, duration_s=seconds,
                                     settle_time_s=min(base.run.settle_time_s, seconds / 2)),
                   controller=replace(base.controller, period_s=period_s),
                   master=replace(base.master, on_fault=on_fault or base.master.on_fault))


def udp_usable() -> bool:
    return os.geteuid() == 0 and shutil.which("ip") is not None


def lockstep_transports() -> list[str]:
    names = ["virtual"]
    if udp_usable():
        names.append("udp_multicast")
    if vcan0_exists():
        names.append("socketcan")
    return names


def _mil_us_per_cycle(sc, repeats: int = 3) -> tuple[float, object]:
    best, result = float("inf"), None
    for _ in range(repeats):
        result = run_mil(sc, fmu_path())
        best = min(best, result.summary["run"]["us_per_cycle"])
    return best, result


def _lockstep_row(sc, bus_name: str, out: Path, record: bool, mil, mil_us: float) -> dict:
    r = run_hil(sc, resolve_bus(bus_name), "lockstep", out, record=record)
    run, t = r.summary["run"], r.summary["timing"]
    rate = run["loop_cycles_per_s"]
    equal = (r.signals.array.shape == mil.signals.array.shape
             and all(np.array_equal(r.signals[c], mil.signals[c]) for c in SIGNALS.columns))
    us = 1e6 / rate if rate and rate > 0 else float("nan")
    return {"bus": bus_name, "recording": record, "outcome": run["outcome"],
            "cycles": run["cycles"], "cycles_per_s": rate, "us_per_cycle": us,
            "ratio_to_mil": us / mil_us, "rtt_us": t["rtt_us"], "equals_mil": bool(equal),
            "frames_logged": len(read_log(out / "frames.blf"))}


def lockstep_section(tmp: Path, seconds: float) -> dict:
    """Lockstep on every transport here (recorded), and on UDP also without recording, then
    the hop floor of that run (as many cycles)."""
    sc = scenario(seconds)
    mil_us, mil = _mil_us_per_cycle(sc)
    rows, section = [], {"sim_s": seconds, "mil_us_per_cycle": mil_us}
    for bus_name in lockstep_transports():
        rows.append(_lockstep_row(sc, bus_name, tmp / f"lockstep-{bus_name}", True, mil, mil_us))
        if bus_name == "udp_multicast":
            rows.append(_lockstep_row(sc, bus_name, tmp / f"lockstep-{bus_name}-norec", False,
                                      mil, mil_us))
            section["udp_hop_floor"] = hop_floor(rows[-1]["cycles"])
    section["rows"] = rows
    udp = {r["recording"]: r for r in rows if r["bus"] == "udp_multicast"}
    if len(udp) == 2:
        section["udp_cycles_per_s"] = udp[False]["cycles_per_s"]
        section["udp_recorded_cycles_per_s"] = udp[True]["cycles_per_s"]
        section["udp_recording_cost_ratio"] = udp[True]["us_per_cycle"] / udp[False]["us_per_cycle"]
        section["udp_ratio_to_hop_floor"] = (udp[False]["us_per_cycle"]
                                             / section["udp_hop_floor"]["us_per_cycle"])
    return section
