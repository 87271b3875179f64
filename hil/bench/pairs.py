"""A real-time row made of segments: the paired ratio to the floor and the merged figures.

On this VM the wake-up of a SCHED_FIFO task takes one of two levels from one minute to the
next (SYNC lateness p99 about 2 us or 10 to 20 us, the floor too): a run of 30 s and a floor
of 30 s measured before it can fall on different levels, and their ratio then says more
about the machine than about the loop (9.35 x in one suite run, 1.11 x at 2 kHz in the
same suite). So the 1 kHz row alternates: floor, loop, floor, loop, ... (``pairs`` of a few
seconds each, ``hil.bench.realtime``), each loop's lateness is divided by the floor measured
right before it, and the row is judged on the median of these paired ratios: a pair that
straddles a change of level is one vote of several.

Pure arithmetic on the figures of the segments (dicts in, dicts out), no run here.
"""

from __future__ import annotations

import math
import statistics

KEYS = ("p50", "p99", "p99.9", "max")
# the counts of hil.rundir.summary.cycle_quality that add up over segments
QUALITY_COUNTS = ("ticks", "cycles_fresh", "cycles_stale_or_missing", "cycles_skipped",
                  "tpdos_expected", "tpdos_missing", "tpdos_late", "tpdos_stale",
                  "deadline_misses_at_drive")
# a row's outcome is its worst segment's: completed, then recovered, then any other
RANK = {"completed": 0, "recovered": 1}
SUMMED = ("cycles", "skipped_ticks", "watchdog_trips", "drive_faults", "recoveries",
          "downtime_cycles")


def ratio(loop: dict, floor: dict) -> dict:
    """Each percentile of a loop's lateness / the same of its floor (NaN where the floor's
    is 0 or not measured)."""
    return {k: loop[k] / floor[k] if floor.get(k) and k in loop else math.nan for k in KEYS}


def median_finite(values: list[float]) -> float:
    """The median of the finite values (NaN when none); of an even count, the mean of the
    two middle ones."""
    v = [x for x in values if isinstance(x, int | float) and math.isfinite(x)]
    return float(statistics.median(v)) if v else math.nan


def paired(loops: list[dict], floors: list[dict]) -> dict:
    """The paired ratios of a segmented row: ``loops[i]`` (the loop's lateness percentiles,
    us) over ``floors[i]`` (its floor's, measured right before it). ``pairs``: each pair's
    ratio per percentile; ``median``: per percentile, the median over the pairs."""
    if len(loops) != len(floors):
        raise ValueError(f"{len(loops)} loop segments for {len(floors)} floor segments")
    pairs = [ratio(loop, floor) for loop, floor in zip(loops, floors)]
    return {"pairs": pairs, "median": {k: median_finite([p[k] for p in pairs]) for k in KEYS}}


def merge_quality(qualities: list[dict]) -> dict:
    """What the ticks of all segments ran on: the counts summed, the % of the sum; the
    control effect per key as the median of the segments' real-time figures against the
    lockstep reference (the same scenario for the same length in every segment, so one
    reference: the first segment's)."""
    qs = [q for q in qualities if q]
    if not qs:
        return {}
    out = {k: sum(int(q.get(k, 0)) for q in qs) for k in QUALITY_COUNTS}
    ticks = out["ticks"]
    for k in ("cycles_fresh", "cycles_stale_or_missing", "cycles_skipped"):
        out[f"{k}_pct"] = 100.0 * out[k] / ticks if ticks else math.nan
    if "lockstep_reference" in qs[0]:
        out["lockstep_reference"] = qs[0]["lockstep_reference"]
    effect = {}
    for key, first in qs[0].get("control_effect", {}).items():
        rt = median_finite([q["control_effect"][key]["realtime"] for q in qs
                            if key in q.get("control_effect", {})])
        ref = first["lockstep"]
        effect[key] = {"realtime": rt, "lockstep": ref, "ratio": rt / ref if ref else math.nan}
    out["control_effect"] = effect
    return out


def merge_counts(segments: list[dict]) -> dict:
    """The figures of a row that add up over its segments, its outcome (the worst segment's,
    ``RANK``: the first of them, with its reason) and its coverage (the least of the
    segments': a segment that ended early leaves the row uncovered)."""
    out = {k: sum(int(s.get(k, 0)) for s in segments) for k in SUMMED}
    worst = max(segments, key=lambda s: RANK.get(s["outcome"], len(RANK)))
    out["outcome"] = worst["outcome"]
    out["reason"] = (f"segment {segments.index(worst) + 1} of {len(segments)}: "
                     f"{worst['reason']}" if worst["outcome"] != "completed"
                     and worst.get("reason") else "")
    out["coverage"] = min(s["coverage"] for s in segments)
    out["steal_pct"] = median_finite([s.get("steal_pct", math.nan) for s in segments])
    return out
