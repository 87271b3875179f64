"""``crane-hil bench``: every benchmark of the bench in one run, one JSON, one targets table.

Sections (``SECTIONS``), each with its baseline from the same run:

- ``machine``: CPU, cores, kernel, Python, the scheduling each loop got, and what the
  machine stole meanwhile (``hil.runs.machine``, sampled over the whole suite);
- ``floor``: the empty loop of each node at its period, priority and CPU (``floor.py``), run
  before each segment of a real-time row (its lateness p50/p99/p99.9/max);
- ``mil``: MIL us per cycle / ``fmpy.simulate_fmu`` of the plant alone (``mil.py``);
- ``lockstep``: cycles/s per transport / the MIL run, with / without recording, and equal
  to MIL bit for bit (``runs.py``); over UDP / the hop floor, the same datagrams between two
  processes doing nothing else (``hops.py``);
- ``realtime``: 1 kHz and 2 kHz over UDP at SCHED_FIFO (``realtime.py``): lateness / floor
  (at 1 kHz the median of the ratios of 6 pairs floor, loop: ``pairs.py``), ticks on fresh,
  stale or missing data and skipped, TPDOs late or missing, control effect / lockstep; and
  1 kHz beside two CPU hogs at nice 19 (``hogs.py``): stale or missing, watchdog trips;
- ``recording``: the cost of a row on the loop / an empty call (``recording.py``);
- ``codec``: ours / cantools per message (``codec.py``);
- ``faults``: the fault wrapper per frame / bare (``faults.py``);
- ``bus_load``: bits per cycle from the lockstep run's CAN log and the worst case of the
  network file, load per bitrate; the wire-timed round trip at 1 Mbit/s / its model
  (``wire.py``: each host part that overlaps a frame on the wire counted once).

``--only mil,realtime,...`` runs the parts of ``RUNNABLE`` named (the real-time rows apart:
``realtime``, ``hogs``, ``wire``) and judges their targets only. ``--quick`` runs every
section with short durations and few repeats (a smoke test: the figures are noisy, only
their presence is checked). ``targets`` lists each target of the
bench with the figure it is judged on and whether it holds; the table ends the output.
"""

from __future__ import annotations

import json
import math
import os
import platform
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

from hil.bench.codec import bench_codec
from hil.bench.faults import bench_faults
from hil.bench.mil import bench_mil
from hil.bench.recording import bench_recording
from hil.bench.realtime import realtime_section
from hil.bench.runs import SCENARIO, lockstep_section, udp_usable
from hil.bench.tables import (heading, print_budget, print_lockstep, print_realtime,
                              print_targets, print_wire)
from hil.bench.targets import row_name, targets
from hil.bench.wire import wire_section
from hil.bus.load import BITRATES, dbc_cycle_frames, log_load, bus_load
from hil.errors import CraneHilError
from hil.runs.machine import MachineSampler, machine_summary

SECTIONS = ("machine", "floor", "mil", "lockstep", "realtime", "recording", "codec", "faults",
            "bus_load")
# what ``--only`` can select: the sections that run something, and the real-time rows apart
# (realtime: the 1 kHz row in pairs and the 2 kHz row; hogs: 1 kHz beside two CPU hogs;
# wire: the 1 Mbit/s round trip, which runs the 1 kHz row too, its unemulated baseline)
RUNNABLE = ("mil", "codec", "faults", "recording", "lockstep", "realtime", "hogs", "wire")


@dataclass(frozen=True)
class Plan:
    """Durations [s of simulated time] and repeats of one suite run."""

    lockstep_s: float
    realtime_1k_s: float
    realtime_1k_pairs: int  # floor, loop, floor, loop, ...: realtime_1k_s in this many runs
    realtime_2k_s: float
    hogs_s: float
    wire_s: float
    mil_repeats: int
    mil_s: float | None  # None: the scenarios' own 10 s
    codec_loops: int
    codec_repeats: int
    recording_cycles: int
    recording_settle_s: float
    fault_frames: int
    fault_repeats: int


FULL = Plan(lockstep_s=10.0, realtime_1k_s=30.0, realtime_1k_pairs=6, realtime_2k_s=15.0,
            hogs_s=15.0, wire_s=10.0,
            mil_repeats=5, mil_s=None, codec_loops=100_000, codec_repeats=5, recording_cycles=5000,
            recording_settle_s=1.0, fault_frames=20_000, fault_repeats=5)
QUICK = Plan(lockstep_s=0.5, realtime_1k_s=1.0, realtime_1k_pairs=2, realtime_2k_s=0.5,
             hogs_s=0.5, wire_s=0.5,
             mil_repeats=1, mil_s=2.0, codec_loops=2000, codec_repeats=2, recording_cycles=300,
             recording_settle_s=0.2, fault_frames=1000, fault_repeats=1)


class _Clock:
    """The wall time of each section of the suite (``section_wall_s``)."""

    def __init__(self):
        self.times: dict[str, float] = {}
        self._name, self._t = "", 0.0

    def section(self, name: str) -> None:
        self.stop()
        heading(name)
        self._name, self._t = name, time.monotonic()

    def stop(self) -> None:
        if self._name:
            self.times[self._name] = time.monotonic() - self._t
            self._name = ""


def _recording(out: Path, plan: Plan) -> dict:
    r = bench_recording(out, cycles=plan.recording_cycles, settle_s=plan.recording_settle_s)
    floors = {row["node"]: row for row in r["rows"] if row["consumers"] == "(empty call)"}
    for row in r["rows"]:
        row["p99_ratio_to_empty_call"] = row["p99_us"] / floors[row["node"]]["p99_us"]
    r["worst_p99_us"] = max(row["p99_us"] for row in r["rows"] if row["columns"])
    return r


def _codec(out: Path, plan: Plan) -> dict:
    r = bench_codec(out, loops=plan.codec_loops, repeats=plan.codec_repeats)
    for row in r["rows"]:
        row["ours_over_cantools"] = row["ours_us"] / row["cantools_us"]
    return r


def _faults(out: Path, plan: Plan) -> dict:
    r = bench_faults(out, frames=plan.fault_frames, repeats=plan.fault_repeats)
    bare = {row["setup"]: row for row in r["rows"] if row["case"] == "bare"}
    for row in r["rows"]:
        for col in ("rx_us", "tx_us"):
            row[f"{col[:2]}_ratio_to_bare"] = row[col] / bare[row["setup"]][col]
    return r


def _bus_load(tmp: Path, lockstep: dict | None, period_s: float) -> dict:
    worst = bus_load([dbc_cycle_frames()], period_s)
    section = {"period_s": period_s, "dbc_worst_case": {"bits": worst.bits_max,
                                                        "rows": worst.rows(BITRATES)}}
    blf = next((tmp / f"lockstep-{row['bus']}" / "frames.blf" for row in
                (lockstep or {}).get("rows", [])
                if row["bus"] == "udp_multicast" and row["recording"]), None)
    if blf is not None and blf.exists():
        load = log_load(blf, period_s)
        section["log"] = {"cycles": load.cycles, "bits_mean": load.bits_mean,
                          "bits_max": load.bits_max, "rows": load.rows(BITRATES),
                          "ratio_to_worst_case": load.bits_max / worst.bits_max}
    print(worst.table(BITRATES))
    return section


CYCLE_MESSAGES = ("SYNC", "DRIVE_TPDO1", "ENCODER_TPDO1", "DRIVE_RPDO1")


def cycle_budget(r: dict) -> dict:
    """Where the time of one lockstep cycle over UDP goes, from the figures of this run (us
    per cycle): the FMU step (the plant alone, our fast path), the codec (one encode and one
    decode of each of the cycle's four frames), the law (its compute time in the 1 kHz run,
    p50), recording (a row of each node into its ring, p50, with both consumers), and the
    rest of the cycle: the transport (a send and the receives of every frame, own echoes
    included, the waits and the wake-ups of both processes) and the nodes' own work."""
    plant = next(row["us_per_step"] for row in r["mil"]["rows"]
                 if row["case"].startswith("plant alone, CranePlant"))
    codec = {row["message"]: row["ours_us"] for row in r["codec"]["rows"]}
    law = next((row["compute_us"]["p50"] for row in r.get("realtime", {}).get("rows", [])
                if row_name(row) == "1 kHz"), None)
    rec = sum(row["p50_us"] for row in r["recording"]["rows"]
              if row["consumers"] == "writer+recorder")
    parts = {"fmu": plant, "codec": sum(codec.get(m, 0.0) for m in CYCLE_MESSAGES),
             "law": law if law is not None else r["mil"]["mil_max_us_per_cycle"] - plant,
             "recording": rec}
    out = {"parts_us": parts, "mil_us": r["lockstep"]["mil_us_per_cycle"]}
    for row in r["lockstep"]["rows"]:
        key = f"{row['bus']}{'' if row['recording'] else ' (no recording)'}"
        rest = row["us_per_cycle"] - sum(parts.values())
        out[key] = {"us_per_cycle": row["us_per_cycle"], "rest_us": rest,
                    "shares": {k: v / row["us_per_cycle"] for k, v in
                               {**parts, "transport and the rest": rest}.items()}}
    return out


def _machine(sampler: MachineSampler, r: dict) -> dict:
    schedulers = {}
    for row in r.get("realtime", {}).get("rows", []):
        for node, text in row["scheduling"].items():
            schedulers[f"{node} ({row_name(row)})"] = text
        for node, f in row.get("floor", {}).items():
            schedulers[f"floor {node} ({row_name(row)})"] = f["scheduling"]
    m = machine_summary(sampler.result(schedulers))
    return {"python": platform.python_version(), "implementation": platform.python_implementation(),
            "platform": platform.platform(), "cores": os.cpu_count(),
            "affinity": sorted(os.sched_getaffinity(0)), **m}


def _only(only: tuple[str, ...] | None) -> set[str]:
    """The selection of ``--only`` (None: everything), checked."""
    if only is None:
        return set(RUNNABLE)
    unknown = sorted(set(only) - set(RUNNABLE))
    if unknown or not only:
        raise CraneHilError(f"--only takes a comma-separated list of {', '.join(RUNNABLE)}"
                            + (f" (not {', '.join(unknown)})" if unknown else ""))
    return set(only)


def _small_sections(r: dict, tmp: Path, plan: Plan, chosen: set[str], clock: _Clock) -> None:
    if "mil" in chosen:
        clock.section("mil")
        r["mil"] = bench_mil(tmp / "mil.json", repeats=plan.mil_repeats, duration_s=plan.mil_s)
    if "codec" in chosen:
        clock.section("codec")
        r["codec"] = _codec(tmp / "codec.json", plan)
    if "faults" in chosen:
        clock.section("faults")
        r["faults"] = _faults(tmp / "faults.json", plan)
    if "recording" in chosen:
        clock.section("recording")
        r["recording"] = _recording(tmp / "recording.json", plan)
    if "lockstep" in chosen:
        clock.section("lockstep")
        r["lockstep"] = lockstep_section(tmp, plan.lockstep_s)
        print_lockstep(r["lockstep"])


def _realtime_sections(r: dict, tmp: Path, plan: Plan, chosen: set[str],
                       clock: _Clock) -> None:
    if not chosen & {"realtime", "hogs", "wire"}:
        return
    if not udp_usable():
        r["realtime"] = {"rows": [], "skipped": "needs root and iproute2"}
        return
    clock.section("realtime")
    one_k = "realtime" in chosen or "wire" in chosen
    r["realtime"] = realtime_section(
        tmp, plan.realtime_1k_s if one_k else 0.0, plan.realtime_1k_pairs,
        plan.realtime_2k_s if "realtime" in chosen else 0.0,
        plan.hogs_s if "hogs" in chosen else None)
    print_realtime(r["realtime"])


def run_suite(out: Path, quick: bool = False, only: tuple[str, ...] | None = None) -> dict:
    """Runs every section (``SECTIONS``; ``only``: those of ``RUNNABLE`` named), prints each
    table and the targets, writes ``out``."""
    plan = QUICK if quick else FULL
    chosen = _only(only)
    t0 = time.monotonic()
    r: dict = {"benchmark": "suite", "quick": quick, "scenario": SCENARIO,
               "plan": plan.__dict__, "only": sorted(chosen) if only else None}
    clock = _Clock()
    with tempfile.TemporaryDirectory(prefix="crane-hil-bench-") as tmp_name, \
            MachineSampler() as sampler:
        tmp = Path(tmp_name)
        _small_sections(r, tmp, plan, chosen, clock)
        _realtime_sections(r, tmp, plan, chosen, clock)
        clock.section("bus_load")
        r["bus_load"] = _bus_load(tmp, r.get("lockstep"), 1e-3)
        plain = next((row for row in r.get("realtime", {}).get("rows", [])
                      if row_name(row) == "1 kHz"), None)
        if "wire" in chosen and plain is not None:
            r["bus_load"]["wire_rtt"] = wire_section(tmp, plan.wire_s, plain)
            print_wire(r["bus_load"]["wire_rtt"])
        clock.stop()
    r["floor"] = {row_name(row): row["floor"] for row in r.get("realtime", {}).get("rows", [])
                  if "floor" in row}
    r["machine"] = _machine(sampler, r)
    r["wall_s"] = time.monotonic() - t0
    r["section_wall_s"] = clock.times
    if {"mil", "codec", "lockstep", "recording"} <= set(r):
        heading("cycle")
        r["cycle"] = cycle_budget(r)
        print_budget(r["cycle"])
    r["targets"] = targets(r)
    print_targets(r["targets"])
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(_json_nan_free(r))
    print(f"wrote {out} ({r['wall_s']:.0f} s)", file=sys.stderr)
    return r


def _json_nan_free(r: dict) -> str:
    """The JSON with NaN and infinities as null (a figure that was not measured)."""

    def clean(v):
        if isinstance(v, float) and not math.isfinite(v):
            return None
        if isinstance(v, dict):
            return {k: clean(x) for k, x in v.items()}
        if isinstance(v, list | tuple):
            return [clean(x) for x in v]
        return v

    order = ("benchmark", "quick", "only", "wall_s", "section_wall_s", "scenario", "plan",
             *SECTIONS, "cycle", "targets")
    return json.dumps(clean({k: r[k] for k in order if k in r}), indent=2, default=str) + "\n"
