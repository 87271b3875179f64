"""Benchmark ``hil``: HIL over the private-namespace UDP bus: real-time runs at 1 kHz (deadline
misses, SYNC lateness) and lockstep runs (cycles per second), with and without recording.

A run that did not cover its scenario (a watchdog trip on a stalled machine ends it after
857 of 60,000 cycles, say) measured nothing of the length asked for: its row says how it
ended, no target is judged on it, and the command exits 1. Its figures stay in the JSON for
reading; ``bench hil --against`` leaves such a round out of its medians and says so.
"""

from __future__ import annotations

import json
import platform
import tempfile
from dataclasses import replace
from pathlib import Path

from hil.bus.transport import resolve_bus
from hil.config.scenario import load_scenario
from hil.paths import CONFIGS
from hil.runs.orchestrator import run_hil

COVERED = 0.999  # the share of its scenario's cycles a run must cover to be measured


def covered(row: dict) -> bool:
    """Whether a row's run ended ``completed`` and covered its scenario (a row without the
    keys, from a commit that did not record them, counts as covered)."""
    return row.get("outcome", "completed") == "completed" and row.get("coverage", 1.0) >= COVERED


def bench_hil(out: Path, realtime_s: float = 60.0, lockstep_s: float = 10.0) -> dict:
    """HIL over the private-namespace UDP bus: a real-time run of ``realtime_s`` at 1 kHz
    (deadline misses, SYNC lateness) and a lockstep run (cycles per second)."""
    base = load_scenario(CONFIGS / "paper_fig4.yaml")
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
            rows.append(_row(bus_name, mode, seconds, record, r.summary))
    result = {"benchmark": "hil", "machine": platform.node(), "rows": rows, **judge(rows)}
    _print_table(rows)
    print("targets:", ", ".join(f"{k} {'met' if v else 'NOT met'}"
                                for k, v in result["target_met"].items()))
    if not result["runs_completed"]:
        print("NOT every run covered its scenario: its figures are not a measurement")
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(result, indent=2, default=str) + "\n")
    print(f"wrote {out}")
    return result


def judge(rows: list[dict]) -> dict:
    """Whether every run covered its scenario, the targets and whether each is met (on the
    first real-time and the first lockstep row; a run that did not cover its scenario meets
    none)."""
    rt, ls = rows[0], rows[1]
    return {
        "runs_completed": all(covered(r) for r in rows),
        "targets": {
            "realtime_deadline_miss_pct_max": 0.1, "realtime_sync_lateness_p99_us_max": 50.0,
            "lockstep_cycles_per_s_min": 3000.0,
        },
        "target_met": {
            "realtime_deadline_misses": covered(rt) and rt["deadline_miss_pct"] <= 0.1,
            "realtime_sync_lateness_p99": covered(rt) and rt["sync_lateness_p99_us"] <= 50.0,
            "lockstep_cycles_per_s": covered(ls) and ls["loop_cycles_per_s"] >= 3000.0,
        },
    }


def _row(bus_name: str, mode: str, seconds: float, record: bool, summary: dict) -> dict:
    """One run's figures, from its summary."""
    t, run = summary["timing"], summary["run"]
    return {
        "bus": bus_name, "mode": mode, "recording": record, "sim_s": seconds,
        "outcome": run["outcome"], "reason": run["reason"],
        "cycles": run["cycles"], "expected_cycles": run["expected_cycles"],
        "coverage": run["coverage"],
        "loop_cycles_per_s": run["loop_cycles_per_s"],
        "deadline_misses": t["deadline_misses"],
        "deadline_miss_pct": 100.0 * t["deadline_misses"] / max(run["cycles"], 1),
        "sync_lateness_p99_us": t["sync_lateness_us"]["p99"],
        "sync_lateness_max_us": t["sync_lateness_us"]["max"],
        "sync_sent_p99_us": t["sync_sent_us"]["p99"],  # NaN in lockstep
        "rtt_p50_us": t["rtt_us"]["p50"], "rtt_p99_us": t["rtt_us"]["p99"],
        "compute_p99_us": t["compute_us"]["p99"],
        "missing_tpdos": t["missing_tpdos"], "stale_frames": t["stale_frames"],
        "skipped_ticks": t["skipped_ticks"],
        "realtime": run["realtime"]["controller"],
    }


def _print_table(rows: list[dict]) -> None:
    head = (f"{'bus':<14} {'mode':<9} {'rec':<4} {'cycles':>7} {'cyc/s':>8} {'miss %':>7} "
            f"{'late p99':>9} {'late max':>9} {'sent p99':>9} {'rtt p50':>8} {'rtt p99':>8} "
            f"{'stale':>6}  outcome")
    print(head)
    for r in rows:
        print(f"{r['bus']:<14} {r['mode']:<9} {'yes' if r['recording'] else 'no':<4} "
              f"{r['cycles']:>7} {r['loop_cycles_per_s']:>8.0f} "
              f"{r['deadline_miss_pct']:>7.3f} {r['sync_lateness_p99_us']:>9.1f} "
              f"{r['sync_lateness_max_us']:>9.1f} {r['sync_sent_p99_us']:>9.1f} "
              f"{r['rtt_p50_us']:>8.1f} "
              f"{r['rtt_p99_us']:>8.1f} {r['stale_frames']:>6}  {ended(r)}")


def ended(row: dict) -> str:
    """How a row's run ended, in words: ``completed``, or its outcome, reason and cycles."""
    if covered(row):
        return "completed"
    return (f"{row.get('outcome', '?')}: {row.get('reason', '')} ({row['cycles']:,} of "
            f"{row.get('expected_cycles', 0):,} cycles)")
