"""The real-time rows of ``crane-hil bench``: paper_fig4 over UDP at SCHED_FIFO, judged
against a floor measured in the same run, between its segments.

A row is ``pairs`` segments, each a floor (``floor.py``: the empty loop of each node, at
its period, priority and CPU, both at once) then a real-time run of the same length; the
row's lateness is judged on the median of the paired ratios (``pairs.py``: why). Each
segment is a whole run (``run_hil``: its processes started and stopped, its lockstep
reference computed): the nodes cannot pause their loop for a floor without the master
changing its cycle, and an empty loop beside the running one would share its CPU. A run
costs a few seconds of start-up beyond its length, that is the price of the pairing. The
ticks, TPDOs and faults of the segments add up; lateness, RTT and compute time are the
percentiles of all the segments' cycles together.

``pairs=0``: one run, no floor (the wire-timed run, the run beside the CPU hogs).
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from hil.bench.floor import POINTS, floors
from hil.bench.hogs import cpu_hogs, cpu_seconds, niceness
from hil.bench.pairs import median_finite, merge_counts, merge_quality, paired
from hil.bench.runs import scenario
from hil.bench.schedtrace import SchedTrace
from hil.bench.trips import attribute, trips
from hil.bus.transport import resolve_bus
from hil.rundir.files import read_node
from hil.rundir.metrics import percentiles
from hil.runs.orchestrator import run_hil
from hil.runs.processes import REALTIME

COLUMNS = ("sync_lateness_us", "rtt_us", "compute_us")


def run_dir_name(bus_name: str, period_s: float, segment: int, tag: str = "") -> str:
    return f"realtime-{bus_name}-{round(1 / period_s)}hz{tag}-{segment}"


def _segment(out: Path, seconds: float, period_s: float, bus_name: str) -> tuple[dict, dict]:
    """One real-time run into ``out``: its figures, and its controller's columns."""
    sc = scenario(seconds, period_s, "recover")
    s = run_hil(sc, resolve_bus(bus_name), "realtime", out).summary
    ctrl = read_node(out, "controller").table
    drive = read_node(out, "drive", ("seq", "wall"))
    cols = {c: np.asarray(ctrl[c], dtype=float) if ctrl is not None else np.array([])
            for c in COLUMNS}
    fig = {"dir": out.name, "outcome": s["run"]["outcome"], "reason": s["run"]["reason"],
           "cycles": s["run"]["cycles"], "coverage": s["run"]["coverage"],
           "scheduling": s["run"]["realtime"], "quality": s.get("realtime", {}),
           "skipped_ticks": s["timing"]["skipped_ticks"],
           "watchdog_trips": s["faults"]["watchdog_trips"],
           "trips": trips(drive.events, drive.table, ctrl, period_s, sc.drive.watchdog_cycles),
           "drive_faults": s["faults"]["drive_faults"],
           "recoveries": s["faults"]["recoveries"],
           "downtime_cycles": round(s["faults"]["downtime_s"] / period_s),
           "steal_pct": s["machine"]["steal_pct"], "longest_gaps": s["machine"]["gaps"],
           "span_s": _span(ctrl, period_s),
           "sync_lateness_us": percentiles(cols["sync_lateness_us"], POINTS)}
    return fig, cols


def _span(ctrl, period_s: float) -> list[float] | None:
    """[first SYNC, a period after the last] on the nodes' clock: the run's cycles."""
    if ctrl is None or not len(ctrl):
        return None
    wall = np.asarray(ctrl["wall"], dtype=float)
    return [float(wall[0]), float(wall[-1]) + period_s]


def realtime_row(tmp: Path, seconds: float, period_s: float, pairs: int = 1,
                 bus_name: str = "udp_multicast", tag: str = "") -> dict:
    """``seconds`` of real time at ``period_s`` in ``max(pairs, 1)`` segments, each after
    its floor (none when ``pairs`` is 0); ``tag`` names the run directories apart."""
    n = max(pairs, 1)
    part_s = seconds / n
    segments, cols, floor_list = [], [], []
    for k in range(n):
        if pairs:
            floor_list.append(floors(period_s, part_s, REALTIME))
        fig, c = _segment(tmp / run_dir_name(bus_name, period_s, k, tag), part_s, period_s,
                          bus_name)
        if pairs:
            fig["floor"] = floor_list[-1]
        segments.append(fig)
        cols.append(c)
    pooled = {c: np.concatenate([x[c] for x in cols]) for c in COLUMNS}
    row = {"bus": bus_name, "rate_hz": round(1 / period_s), "period_s": period_s,
           "sim_s": seconds, "pairs": pairs, "segment_s": part_s,
           **merge_counts(segments), "scheduling": segments[0]["scheduling"],
           "quality": merge_quality([s["quality"] for s in segments]),
           "sync_lateness_us": percentiles(pooled["sync_lateness_us"], POINTS),
           "rtt_us": percentiles(pooled["rtt_us"], POINTS),
           "compute_us": percentiles(pooled["compute_us"], POINTS), "segments": segments}
    if pairs:
        p = paired([s["sync_lateness_us"] for s in segments],
                   [f["controller"]["lateness_us"] for f in floor_list])
        for s, r in zip(segments, p["pairs"]):
            s["ratio_to_floor"] = r
        row["lateness_ratio_to_floor"] = p["median"]
        row["lateness_p99_ratio_pairs"] = [r["p99"] for r in p["pairs"]]
        row["floor"] = floor_list[0] if n == 1 else _floor_summary(floor_list)
        row["floor_skipped_ticks"] = sum(f["skipped_ticks"] for fl in floor_list
                                         for f in fl.values())
    return row


def _floor_summary(floor_list: list[dict]) -> dict:
    """Each node's floor over the segments: the median of each lateness percentile, the
    skipped ticks summed (the pairs keep each segment's floor)."""
    out = {}
    for node in floor_list[0]:
        fs = [fl[node] for fl in floor_list]
        out[node] = {"scheduling": fs[0]["scheduling"], "segments": len(fs),
                     "period_s": fs[0]["period_s"], "cycles": sum(f["cycles"] for f in fs),
                     "lateness_us": {k: median_finite([f["lateness_us"][k] for f in fs])
                                     for k in fs[0]["lateness_us"]},
                     "skipped_ticks": sum(f["skipped_ticks"] for f in fs),
                     "longest_gap_ms": max(f["longest_gap_ms"] for f in fs)}
    return out


def hog_row(tmp: Path, seconds: float, hogs: int = 2) -> dict:
    """1 kHz for ``seconds`` with ``hogs`` busy loops at nice 19 (``hogs.py``), started
    before the run and killed after it, by an exception too. The row says what the hogs got
    (their niceness, CPU and CPU seconds) and, from the scheduler's trace of the run
    (``schedtrace.py``), what the host took from each CPU, how long each loop waited for
    its CPU, and whose each watchdog trip was (``trips.py``)."""
    period_s = 1e-3
    with cpu_hogs(hogs) as procs, SchedTrace(seconds + 30.0) as trace:
        before = [cpu_seconds(p.pid) for p in procs]
        nice = [niceness(p.pid) for p in procs]
        row = realtime_row(tmp, seconds, period_s, pairs=0, tag="-hogs")
        used = [cpu_seconds(p.pid) - b for p, b in zip(procs, before)]
    row["hogs"] = [{"nice": n, "cpu_s": u} for n, u in zip(nice, used)]
    cpus = pinned_cpus(row["scheduling"])
    prios = {node: 99 - REALTIME[node][0] for node in cpus}  # (the kernel's prio)
    spans = [seg["span_s"] for seg in row["segments"] if seg.get("span_s")] or None
    tl = trace.timeline
    if tl is not None and spans:
        tl.add_loop_silences({cpu: prios[node] for node, cpu in cpus.items()}, period_s, spans)
    row["trace"] = {"unavailable": trace.unavailable} if tl is None else {
        "events": tl.events, "lost": trace.lost,
        "stopped_ms": {f"cpu{c}": round(v * 1e3, 3) for c, v in tl.total_stopped_s().items()},
        "loop_wait_us": {node: percentiles(tl.loop_waits_us(cpu, prios[node], spans), POINTS)
                         for node, cpu in cpus.items()}}
    row["watchdog_trips_own"] = sum(attribute(seg["trips"], tl, cpus, period_s)
                                    for seg in row["segments"])
    return row


def pinned_cpus(scheduling: dict[str, str]) -> dict[str, int]:
    """Each node's CPU, from what it got (``hil.cycle.try_realtime``'s words), if pinned."""
    out = {}
    for node, words in scheduling.items():
        m = re.search(r"pinned to CPU (\d+)", words or "")
        if m and node in REALTIME:
            out[node] = int(m.group(1))
    return out


def realtime_section(tmp: Path, seconds_1k: float, pairs_1k: int, seconds_2k: float,
                     hogs_s: float | None) -> dict:
    """The 1 kHz row in ``pairs_1k`` pairs, the 2 kHz row after its floor, and the 1 kHz row
    beside two CPU hogs (``hogs_s``: None leaves it out)."""
    rows = []
    if seconds_1k:
        rows.append(realtime_row(tmp, seconds_1k, 1e-3, pairs_1k))
    if seconds_2k:
        rows.append(realtime_row(tmp, seconds_2k, 5e-4, 1))
    if hogs_s:
        rows.append(hog_row(tmp, hogs_s))
    return {"rows": rows}
