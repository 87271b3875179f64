"""The HIL runs of ``crane-hil bench``: lockstep per transport, real time at 1 and 2 kHz next
to their floor, and the wire-timed round trip at 1 Mbit/s next to its model.

Every run is paper_fig4 cut to the section's length, into a temporary run directory, as
``crane-hil run`` makes it (processes in a private namespace on the UDP bus; threads on the
virtual bus). Each figure comes with its baseline from the same ``crane-hil bench``:

- lockstep: cycles per second and us per cycle, as a ratio to the MIL run of the same
  scenario (the in-process loop: plant, law, bus effects); with recording against without;
  and whether the run equals that MIL run bit for bit (it must); over UDP also as a ratio
  to the hop floor (``hops.py``: the same datagrams between two processes doing nothing
  else), measured right after the run without recording, for as many cycles;
- real time: SYNC lateness (p50, p99, p99.9, max) as a ratio to the floor (``floor.py``) run
  right before it for as long, at the nodes' priorities and CPUs; the ticks on fresh data,
  on stale or missing data, skipped (``hil.rundir.summary.cycle_quality``); the control
  effect against the lockstep reference (the run's summary carries it);
- wire: the round trip at 1 Mbit/s against the wire time of its frames (from the run's CAN
  log, ``wire_rtt_s``) plus the unemulated round trip of the 1 kHz run.
"""

from __future__ import annotations

import os
import shutil
from dataclasses import replace
from pathlib import Path

import numpy as np

from hil.bench.floor import POINTS, floors
from hil.bench.hops import hop_floor
from hil.bus.canlog import read_log
from hil.bus.load import split_cycles
from hil.bus.transport import resolve_bus, vcan0_exists
from hil.bus.wire import message_bits
from hil.config.scenario import load_scenario
from hil.paths import CONFIGS
from hil.plant.build import fmu_path
from hil.rundir.files import read_node
from hil.rundir.metrics import percentiles
from hil.rundir.schema import SIGNALS
from hil.runs.mil import run_mil
from hil.runs.orchestrator import run_hil
from hil.runs.processes import REALTIME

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


def mil_us_per_cycle(sc, repeats: int = 3) -> tuple[float, object]:
    """The best of ``repeats`` MIL runs of ``sc``: (us per cycle, its result)."""
    best, result = float("inf"), None
    for _ in range(repeats):
        result = run_mil(sc, fmu_path())
        best = min(best, result.summary["run"]["us_per_cycle"])
    return best, result


def lockstep_row(sc, bus_name: str, out: Path, record: bool, mil, mil_us: float) -> dict:
    """One lockstep run of ``sc`` on ``bus_name`` into ``out``: its speed, its ratio to the
    MIL run ``mil`` (``mil_us`` a cycle) and whether it equals that run bit for bit."""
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
    mil_us, mil = mil_us_per_cycle(sc)
    rows, section = [], {"sim_s": seconds, "mil_us_per_cycle": mil_us}
    for bus_name in lockstep_transports():
        rows.append(lockstep_row(sc, bus_name, tmp / f"lockstep-{bus_name}", True, mil, mil_us))
        if bus_name == "udp_multicast":
            rows.append(lockstep_row(sc, bus_name, tmp / f"lockstep-{bus_name}-norec", False,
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


def _ratios(run: dict, floor: dict) -> dict:
    return {k: run[k] / floor[k] if floor.get(k) else float("nan")
            for k in (*(f"p{p:g}" for p in POINTS), "max")}


def realtime_run(tmp: Path, seconds: float, period_s: float, bus_name: str = "udp_multicast",
                 with_floor: bool = True) -> dict:
    """One real-time run; first the floor of each node, for as long, when ``with_floor``."""
    floor = floors(period_s, seconds, REALTIME) if with_floor else {}
    out = tmp / f"realtime-{bus_name}-{round(1 / period_s)}hz"
    r = run_hil(scenario(seconds, period_s, "recover"), resolve_bus(bus_name), "realtime",
                out)
    s = r.summary
    ctrl = read_node(out, "controller").table
    late = percentiles(ctrl["sync_lateness_us"], POINTS) if ctrl is not None else {}
    row = {"bus": bus_name, "rate_hz": round(1 / period_s), "period_s": period_s,
           "sim_s": seconds, "outcome": s["run"]["outcome"], "cycles": s["run"]["cycles"],
           "scheduling": s["run"]["realtime"], "sync_lateness_us": late,
           "rtt_us": percentiles(ctrl["rtt_us"], POINTS) if ctrl is not None else {},
           "compute_us": s["timing"]["compute_us"], "quality": s.get("realtime", {}),
           "skipped_ticks": s["timing"]["skipped_ticks"],
           "coverage": s["run"]["coverage"], "reason": s["run"]["reason"],
           "watchdog_trips": s["faults"]["watchdog_trips"],
           "drive_faults": s["faults"]["drive_faults"],
           "recoveries": s["faults"]["recoveries"],
           "downtime_cycles": round(s["faults"]["downtime_s"] / period_s),
           "steal_pct": s["machine"]["steal_pct"],
           "longest_gaps": s["machine"]["gaps"]}
    if floor:
        row["floor"] = floor
        row["lateness_ratio_to_floor"] = _ratios(late, floor["controller"]["lateness_us"])
        row["floor_skipped_ticks"] = sum(f["skipped_ticks"] for f in floor.values())
    return row


def realtime_section(tmp: Path, seconds_1k: float, seconds_2k: float) -> dict:
    return {"rows": [realtime_run(tmp, seconds_1k, 1e-3), realtime_run(tmp, seconds_2k, 5e-4)]}


def wire_rtt_s(frames, bitrate: float) -> float:
    """The wire part of the round trip the controller measures, median over the cycles of a
    log: the SYNC to its end of frame, the drive's TPDO whole (with intermission), the
    encoder's TPDO, queued behind it, to its end of frame."""
    per_cycle = []
    for cycle in split_cycles(frames):
        by_id = {f.arbitration_id: f for f in cycle}
        if not {0x080, 0x181, 0x182} <= set(by_id):
            continue
        bits = (message_bits(by_id[0x080]).to_end_of_frame + message_bits(by_id[0x181]).total
                + message_bits(by_id[0x182]).to_end_of_frame)
        per_cycle.append(bits / bitrate)
    return float(np.median(per_cycle)) if per_cycle else float("nan")


def host_split_us(frames, bitrate: float | None = None) -> dict:
    """Where the round trip goes on the host, from a CAN log's timestamps (median over the
    cycles): ``drive_response``, the SYNC to the start of the drive's TPDO (unemulated: the
    drive's wake-up and its work; wire-timed: its work alone, since the drive, already
    awake, gets the SYNC at its end of frame), and ``tpdo_gap``, the drive's TPDO to the
    encoder's. On a wire-timed log (``bitrate``) a timestamp is the end of frame, so the
    TPDO's start is its end of frame less its length."""
    response, gap = [], []
    for cycle in split_cycles(frames):
        by_id = {f.arbitration_id: f for f in cycle}
        if not {0x080, 0x181, 0x182} <= set(by_id):
            continue
        sync, tpdo, enc = by_id[0x080], by_id[0x181], by_id[0x182]
        start = tpdo.timestamp - (message_bits(tpdo).to_end_of_frame / bitrate if bitrate
                                  else 0.0)
        response.append(start - sync.timestamp)
        gap.append(enc.timestamp - tpdo.timestamp)
    return {"drive_response": float(np.median(response)) * 1e6 if response else float("nan"),
            "tpdo_gap": float(np.median(gap)) * 1e6 if gap else float("nan")}


def wire_section(tmp: Path, seconds: float, plain: dict) -> dict:
    """The 1 Mbit/s round trip against the model: its frames' wire time plus the unemulated
    round trip (``plain``: the 1 kHz real-time row over the same transport, same run)."""
    timed = realtime_run(tmp, seconds, 1e-3, "udp_multicast_1mbit", with_floor=False)
    bitrate = resolve_bus("udp_multicast_1mbit").bitrate
    out = tmp / "realtime-udp_multicast_1mbit-1000hz"
    wire_us = wire_rtt_s(read_log(out / "frames.blf"), bitrate) * 1e6
    unemulated = plain["rtt_us"]["p50"]
    model = wire_us + unemulated
    measured = timed["rtt_us"]["p50"]
    plain_split = host_split_us(read_log(tmp / "realtime-udp_multicast-1000hz" / "frames.blf"))
    timed_split = host_split_us(read_log(out / "frames.blf"), bitrate)
    # the unemulated round trip = drive_response + tpdo_gap + the controller's side (its
    # wake-up for the last TPDO and its reading it); the wire-timed one hides what overlaps
    # the wire time: the drive's wake-up (during the SYNC's frame), the gap between the
    # TPDOs (during the drive TPDO's frame) and the controller's wake-up (the same)
    controller_side = unemulated - plain_split["drive_response"] - plain_split["tpdo_gap"]
    drive_wakeup = plain_split["drive_response"] - timed_split["drive_response"]
    return {"bitrate": bitrate, "run": timed, "wire_us": wire_us,
            "unemulated_rtt_p50_us": unemulated, "model_rtt_us": model,
            "measured_rtt_p50_us": measured, "ratio_to_model": measured / model,
            "added_by_the_wire_us": measured - unemulated,
            "added_ratio_to_wire": (measured - unemulated) / wire_us,
            "host_split_us": {"unemulated": {**plain_split, "controller_side": controller_side},
                              "wire_timed": timed_split,
                              "drive_wakeup_hidden": drive_wakeup,
                              "hidden_total": drive_wakeup + plain_split["tpdo_gap"]
                              + controller_side,
                              "model_less_hidden_us": model - drive_wakeup
                              - plain_split["tpdo_gap"] - controller_side}}
