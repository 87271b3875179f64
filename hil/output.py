"""Writing a run directory: summary.json, signals.csv, and the summary table on the terminal."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from hil.mil import SIGNAL_COLUMNS


def write_run(out_dir: str | Path, signals: np.ndarray, summary: dict) -> Path:
    """Writes DIR/signals.csv (full float precision) and DIR/summary.json; returns DIR."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    np.savetxt(out / "signals.csv", signals, delimiter=",", fmt="%.17g",
               header=",".join(SIGNAL_COLUMNS), comments="")
    (out / "summary.json").write_text(json.dumps(_json_safe(summary), indent=2) + "\n")
    return out


def _json_safe(value):
    """NaN and infinities are not JSON: they become null (a figure that was not measured)."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _json_safe(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_json_safe(v) for v in value]
    return value


def read_signals(path: str | Path) -> dict[str, np.ndarray]:
    """signals.csv back as {column: array}."""
    data = np.genfromtxt(path, delimiter=",", names=True)
    return {name: np.asarray(data[name]) for name in data.dtype.names}


_ROWS = (
    ("tracking RMS error", "control", "rms_error_m", "mm", 1e3),
    ("final error", "control", "final_error_m", "mm", 1e3),
    ("max error after settle", "control", "max_abs_error_after_settle_m", "mm", 1e3),
    ("max sway after settle", "control", "max_abs_sway_after_settle_rad", "mrad", 1e3),
    ("peak force (applied)", "control", "peak_force_n", "N", 1.0),
    ("peak force (command)", "control", "peak_command_n", "N", 1.0),
    ("chattering", "control", "chattering_n_per_s", "N/s", 1.0),
    ("drive energy", "control", "energy_j", "J", 1.0),
    ("cycles", "run", "cycles", "", 1.0),
    ("wall time", "run", "wall_s", "s", 1.0),
    ("cost per cycle", "run", "us_per_cycle", "us", 1.0),
    ("real-time factor", "run", "realtime_factor", "x", 1.0),
)


_TIMING = (
    ("SYNC lateness", "sync_lateness_us"),
    ("TPDO round trip", "rtt_us"),
    ("law compute time", "compute_us"),
)
_COUNTS = (
    ("deadline misses", "timing", "deadline_misses"),
    ("stale TPDOs", "timing", "stale_frames"),
    ("missing TPDOs", "timing", "missing_tpdos"),
    ("skipped ticks", "timing", "skipped_ticks"),
    ("watchdog trips", "faults", "watchdog_trips"),
)


def summary_table(summary: dict) -> str:
    """A short human-readable table: tracking, sway, effort, cost; for HIL runs also the
    timing percentiles, misses and faults, and a warning line when the drive faulted."""
    head = (f"{summary.get('scenario', '?')}  controller={summary.get('controller', '?')}  "
            f"mode={summary['run']['mode']}  bus={summary['run']['bus']}")
    lines = [head, "-" * len(head)]
    for label, section, key, unit, scale in _ROWS:
        if key not in summary.get(section, {}):
            continue
        v = summary[section][key]
        text = f"{v:d}" if isinstance(v, int) else f"{v * scale:.4g}"
        lines.append(f"  {label:<26} {text:>12} {unit}")
    timing = summary.get("timing")
    if timing:
        for label, key in _TIMING:
            p = timing[key]
            if p["n"]:
                lines.append(f"  {label + ' p50/p99/max':<26} {p['p50']:6.0f} /{p['p99']:6.0f} "
                             f"/{p['max']:7.0f} us")
        for label, section, key in _COUNTS:
            lines.append(f"  {label:<26} {summary[section][key]:>12d}")
    faults = summary.get("faults", {})
    for event in faults.get("drive_events", []):
        lines.append(f"  WARNING at t = {event['t']:.3f} s: {event['text']}")
    return "\n".join(lines)
