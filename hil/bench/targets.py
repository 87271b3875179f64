"""The targets of ``crane-hil bench``: each judged on the figures of one suite run (the
table that ends its output, ``tables.print_targets``). A section that did not run (``crane-hil
bench --only ...``) judges none of its targets."""

from __future__ import annotations

STALE_MAX_PCT = {"1 kHz": 0.1, "2 kHz": 1.0, "1 kHz, 2 CPU hogs": 0.5}
LATENESS_RATIO_MAX = 2.0


def _target(name: str, figure: str, value, limit: str, holds: bool | None,
            info: bool = False) -> dict:
    """A row of the targets table; ``info``: a figure quoted for reading, with no limit."""
    row = {"target": name, "figure": figure, "value": value, "limit": limit, "holds": holds}
    return {**row, "info": True} if info else row


def row_name(row: dict) -> str:
    """A real-time row's name in the tables: its rate, and its load when it has one."""
    name = f"{row['rate_hz'] / 1000:g} kHz"
    return f"{name}, {len(row['hogs'])} CPU hogs" if row.get("hogs") else name


def not_fresh_pct(row: dict) -> float | None:
    """% of a real-time run's ticks not run on fresh data: on stale or missing data, or with
    the drive down after a fault (the law not applied) until it was recovered. None for a
    run that did not cover its scenario (it ended early: its ticks are not the run's)."""
    q = row["quality"]
    if row.get("coverage", 0.0) < 0.999 or not q.get("ticks"):
        return None
    return 100.0 * (q["cycles_stale_or_missing"] + row.get("downtime_cycles", 0)) / q["ticks"]


def _mil(mil: dict) -> list[dict]:
    ratio = mil["mil_max_ratio_to_simulate_fmu"]
    return [_target("MIL cost", "MIL us/cycle / fmpy.simulate_fmu us/step (worst of 3)",
                    ratio, "<= 1.5", ratio <= 1.5)]


def _lockstep(s: dict) -> list[dict]:
    rate = s.get("udp_cycles_per_s")
    floor = s.get("udp_hop_floor")
    equal = all(row["equals_mil"] for row in s["rows"])
    # the rate of a run that ended early (node_lost, ...) is not the scenario's
    completed = all(row["outcome"] == "completed" for row in s["rows"]
                    if row["bus"] == "udp_multicast" and not row["recording"])
    return [_target("lockstep over UDP", "cycles/s (private namespace, no recording)",
                    rate, ">= 5000", None if rate is None else completed and rate >= 5000),
            _target("lockstep / hop floor", "UDP us/cycle / the same 4 hops alone (same run)",
                    s.get("udp_ratio_to_hop_floor"),
                    f"floor {floor['cycles_per_s']:.0f} cycles/s" if floor else "-",
                    None, info=True),
            _target("lockstep equals MIL", "every transport, every column, ==", equal,
                    "bit for bit", equal)]


def _realtime(row: dict) -> list[dict]:
    name = row_name(row)
    old = not_fresh_pct(row)
    limit = STALE_MAX_PCT.get(name, 1.0)
    out = []
    if row.get("pairs") and name == "1 kHz":  # 2 kHz: one pair, the lateness for reading
        ratio = row["lateness_ratio_to_floor"]["p99"]
        out.append(_target(f"{name} SYNC lateness",
                           f"median of {row['pairs']} paired p99 / floor p99", ratio,
                           f"<= {LATENESS_RATIO_MAX:g}", ratio <= LATENESS_RATIO_MAX))
    out.append(_target(f"{name} stale or missing", "% of ticks, downtime too", old,
                       f"<= {limit:g} %", old is not None and old <= limit))
    if name == "1 kHz":
        skipped, floor_skipped = row["skipped_ticks"], row["floor_skipped_ticks"]
        out.append(_target("1 kHz skipped ticks", "skipped (floor skipped)",
                           f"{skipped} ({floor_skipped})", "0 unless the floor skips",
                           skipped == 0 or floor_skipped > 0))
    if row.get("hogs"):  # trips the host caused (hil.bench.trips) are shown, not judged
        own, trips = row["watchdog_trips_own"], row["watchdog_trips"]
        out.append(_target(f"{name} watchdog", "trips not the host's (of all trips)",
                           f"{own} (of {trips})", "0", own == 0))
        waits = row.get("trace", {}).get("loop_wait_us")
        if waits:
            worst = max(w["max"] for w in waits.values())
            out.append(_target(f"{name} loop wait", "longest wait of a loop for its CPU in the "
                               "run, us (its CPU stopped left out)", round(worst, 1), "", None,
                               info=True))
    return out


def _wire(wire: dict) -> list[dict]:
    ratio = wire["ratio_to_model"]
    return [_target("RTT at 1 Mbit/s", "measured / model (an overlap counted once)",
                    ratio, "0.9 .. 1.1", 0.9 <= ratio <= 1.1)]


def _recording(rec: dict) -> list[dict]:
    return [_target("recording cost", "p99 us per row on the loop (worst row)",
                    rec["worst_p99_us"], "<= 10 us", rec["worst_p99_us"] <= 10.0)]


def _codec(codec: dict) -> list[dict]:
    ours = next(x["ours_us"] for x in codec["rows"] if x["message"] == codec["target_message"])
    return [_target("codec", f"{codec['target_message']} us per encode+decode", ours,
                    f"<= {codec['target_us']:g} us", codec["target_met"])]


def targets(r: dict) -> list[dict]:
    """Each target of the bench whose section ran, judged on this run (None: not
    measured)."""
    out = []
    if "mil" in r:
        out += _mil(r["mil"])
    if "lockstep" in r:
        out += _lockstep(r["lockstep"])
    for row in r.get("realtime", {}).get("rows", []):
        out += _realtime(row)
    if "recording" in r:
        out += _recording(r["recording"])
    if r.get("bus_load", {}).get("wire_rtt"):
        out += _wire(r["bus_load"]["wire_rtt"])
    if "codec" in r:
        out += _codec(r["codec"])
    return out
