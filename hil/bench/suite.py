"""``crane-hil bench``: every benchmark of the bench in one run, one JSON, one targets table.

Sections (``SECTIONS``), each with its baseline from the same run:

- ``machine``: CPU, cores, kernel, Python, the scheduling each loop got, and what the
  machine stole meanwhile (``hil.runs.machine``, sampled over the whole suite);
- ``floor``: the empty loop of each node at its period, priority and CPU (``floor.py``), run
  right before each real-time run (its lateness p50/p99/p99.9/max);
- ``mil``: MIL us per cycle / ``fmpy.simulate_fmu`` of the plant alone (``mil.py``);
- ``lockstep``: cycles/s per transport / the MIL run, with / without recording, and equal
  to MIL bit for bit (``runs.py``); over UDP / the hop floor, the same datagrams between two
  processes doing nothing else (``hops.py``);
- ``realtime``: 1 kHz and 2 kHz over UDP at SCHED_FIFO: lateness / floor, ticks on fresh,
  stale or missing data and skipped, TPDOs late or missing, control effect / lockstep;
- ``recording``: the cost of a row on the loop / an empty call (``recording.py``);
- ``codec``: ours / cantools per message (``codec.py``);
- ``faults``: the fault wrapper per frame / bare (``faults.py``);
- ``bus_load``: bits per cycle from the lockstep run's CAN log and the worst case of the
  network file, load per bitrate; the wire-timed round trip at 1 Mbit/s / its model.

``--quick`` runs every section with short durations and few repeats (a smoke test: the
figures are noisy, only their presence is checked). ``targets`` lists each target of the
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
from hil.bench.runs import (SCENARIO, lockstep_section, realtime_section, udp_usable,
                            wire_section)
from hil.bench.tables import (heading, print_budget, print_lockstep, print_realtime,
                              print_targets, print_wire)
from hil.bus.load import BITRATES, dbc_cycle_frames, log_load, bus_load
from hil.runs.machine import MachineSampler, machine_summary

SECTIONS = ("machine", "floor", "mil", "lockstep", "realtime", "recording", "codec", "faults",
            "bus_load")


@dataclass(frozen=True)
class Plan:
    """Durations [s of simulated time] and repeats of one suite run."""

    lockstep_s: float
    realtime_1k_s: float
    realtime_2k_s: float
    wire_s: float
    mil_repeats: int
    mil_s: float | None  # None: the scenarios' own 10 s
    codec_loops: int
    codec_repeats: int
    recording_cycles: int
    recording_settle_s: float
    fault_frames: int
    fault_repeats: int


FULL = Plan(lockstep_s=10.0, realtime_1k_s=30.0, realtime_2k_s=15.0, wire_s=10.0,
            mil_repeats=5, mil_s=None, codec_loops=100_000, codec_repeats=5, recording_cycles=5000,
            recording_settle_s=1.0, fault_frames=20_000, fault_repeats=5)
QUICK = Plan(lockstep_s=0.5, realtime_1k_s=1.0, realtime_2k_s=0.5, wire_s=0.5,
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


def _target(name: str, figure: str, value, limit: str, holds: bool | None,
            info: bool = False) -> dict:
    """A row of the targets table; ``info``: a figure quoted for reading, with no limit."""
    row = {"target": name, "figure": figure, "value": value, "limit": limit, "holds": holds}
    return {**row, "info": True} if info else row


def not_fresh_pct(row: dict) -> float | None:
    """% of a real-time run's ticks not run on fresh data: on stale or missing data, or with
    the drive down after a fault (the law not applied) until it was recovered. None for a
    run that did not cover its scenario (it ended early: its ticks are not the run's)."""
    q = row["quality"]
    if row.get("coverage", 0.0) < 0.999 or not q.get("ticks"):
        return None
    return 100.0 * (q["cycles_stale_or_missing"] + row.get("downtime_cycles", 0)) / q["ticks"]


def targets(r: dict) -> list[dict]:
    """Each target of the bench, judged on the figures of this run (None: not measured)."""
    out = []
    mil = r["mil"]
    out.append(_target("MIL cost", "MIL us/cycle / fmpy.simulate_fmu us/step (worst of 3)",
                       mil["mil_max_ratio_to_simulate_fmu"], "<= 1.5",
                       mil["mil_max_ratio_to_simulate_fmu"] <= 1.5))
    rate = r["lockstep"].get("udp_cycles_per_s")
    out.append(_target("lockstep over UDP", "cycles/s (private namespace, no recording)",
                       rate, ">= 5000", None if rate is None else rate >= 5000))
    floor = r["lockstep"].get("udp_hop_floor")
    out.append(_target("lockstep / hop floor", "UDP us/cycle / the same 4 hops alone (same run)",
                       r["lockstep"].get("udp_ratio_to_hop_floor"),
                       f"floor {floor['cycles_per_s']:.0f} cycles/s" if floor else "-",
                       None, info=True))
    equal = all(row["equals_mil"] for row in r["lockstep"]["rows"])
    out.append(_target("lockstep equals MIL", "every transport, every column, ==", equal,
                       "bit for bit", equal))
    for row in r["realtime"]["rows"]:
        hz = row["rate_hz"]
        old = not_fresh_pct(row)
        if hz == 1000:
            ratio = row["lateness_ratio_to_floor"]["p99"]
            out.append(_target("1 kHz SYNC lateness", "p99 / floor p99 (same run)", ratio,
                               "<= 2", ratio <= 2.0))
            out.append(_target("1 kHz stale or missing", "% of ticks, downtime too", old,
                               "<= 0.1 %", old is not None and old <= 0.1))
            skipped, floor_skipped = row["skipped_ticks"], row["floor_skipped_ticks"]
            out.append(_target("1 kHz skipped ticks", "skipped (floor skipped)",
                               f"{skipped} ({floor_skipped})", "0 unless the floor skips",
                               skipped == 0 or floor_skipped > 0))
        else:
            out.append(_target(f"{hz / 1000:g} kHz stale or missing", "% of ticks, downtime "
                               "too", old, "<= 1 %", old is not None and old <= 1.0))
    rec = r["recording"]
    out.append(_target("recording cost", "p99 us per row on the loop (worst row)",
                       rec["worst_p99_us"], "<= 10 us", rec["worst_p99_us"] <= 10.0))
    wire = r["bus_load"].get("wire_rtt")
    if wire:
        ratio = wire["ratio_to_model"]
        out.append(_target("RTT at 1 Mbit/s", "measured / (wire time + unemulated RTT)",
                           ratio, "0.9 .. 1.1", 0.9 <= ratio <= 1.1))
    codec = r["codec"]
    out.append(_target("codec", f"{codec['target_message']} us per encode+decode",
                       next(x["ours_us"] for x in codec["rows"]
                            if x["message"] == codec["target_message"]),
                       f"<= {codec['target_us']:g} us", codec["target_met"]))
    return out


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


def _bus_load(tmp: Path, lockstep: dict, period_s: float) -> dict:
    worst = bus_load([dbc_cycle_frames()], period_s)
    section = {"period_s": period_s, "dbc_worst_case": {"bits": worst.bits_max,
                                                        "rows": worst.rows(BITRATES)}}
    blf = next((tmp / f"lockstep-{row['bus']}" / "frames.blf" for row in lockstep["rows"]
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
    law = next((row["compute_us"]["p50"] for row in r["realtime"]["rows"]
                if row["rate_hz"] == 1000), None)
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
            schedulers[f"{node} ({row['rate_hz']} Hz)"] = text
        for node, f in row.get("floor", {}).items():
            schedulers[f"floor {node} ({row['rate_hz']} Hz)"] = f["scheduling"]
    m = machine_summary(sampler.result(schedulers))
    return {"python": platform.python_version(), "implementation": platform.python_implementation(),
            "platform": platform.platform(), "cores": os.cpu_count(),
            "affinity": sorted(os.sched_getaffinity(0)), **m}


def run_suite(out: Path, quick: bool = False) -> dict:
    """Runs every section (``SECTIONS``), prints each table and the targets, writes ``out``."""
    plan = QUICK if quick else FULL
    t0 = time.monotonic()
    r: dict = {"benchmark": "suite", "quick": quick, "scenario": SCENARIO,
               "plan": plan.__dict__}
    clock = _Clock()
    with tempfile.TemporaryDirectory(prefix="crane-hil-bench-") as tmp_name, \
            MachineSampler() as sampler:
        tmp = Path(tmp_name)
        clock.section("mil")
        r["mil"] = bench_mil(tmp / "mil.json", repeats=plan.mil_repeats,
                             duration_s=plan.mil_s)
        clock.section("codec")
        r["codec"] = _codec(tmp / "codec.json", plan)
        clock.section("faults")
        r["faults"] = _faults(tmp / "faults.json", plan)
        clock.section("recording")
        r["recording"] = _recording(tmp / "recording.json", plan)
        clock.section("lockstep")
        r["lockstep"] = lockstep_section(tmp, plan.lockstep_s)
        print_lockstep(r["lockstep"])
        if udp_usable():
            clock.section("realtime")
            r["realtime"] = realtime_section(tmp, plan.realtime_1k_s, plan.realtime_2k_s)
            print_realtime(r["realtime"])
        else:
            r["realtime"] = {"rows": [], "skipped": "needs root and iproute2"}
        clock.section("bus_load")
        r["bus_load"] = _bus_load(tmp, r["lockstep"], 1e-3)
        plain = next((row for row in r["realtime"]["rows"] if row["rate_hz"] == 1000), None)
        if plain is not None:
            r["bus_load"]["wire_rtt"] = wire_section(tmp, plan.wire_s, plain)
            print_wire(r["bus_load"]["wire_rtt"])
        clock.stop()
    r["floor"] = {f"{row['rate_hz']} Hz": row["floor"] for row in r["realtime"]["rows"]}
    r["machine"] = _machine(sampler, r)
    r["wall_s"] = time.monotonic() - t0
    r["section_wall_s"] = clock.times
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

    order = ("benchmark", "quick", "wall_s", "section_wall_s", "scenario", "plan", *SECTIONS,
             "cycle", "targets")
    return json.dumps(clean({k: r[k] for k in order}), indent=2, default=str) + "\n"
