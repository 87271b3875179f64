"""Joins what the drive and the controller recorded into signals.csv and summary.json.

Rows are matched by the SYNC sequence number (the tick index, carried by the SYNC counter):
the drive's side gives time, plant state, applied force, disturbances and payload; the
controller's side the reference, the command and sigma. A cycle one side did not record
(a lost SYNC, or the drive on its own timer after a fault) has NaN in the other's columns;
the control metrics use the cycles both sides recorded.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from hil.metrics import control_metrics
from hil.mil import SIGNAL_COLUMNS
from hil.nodes import load_node_output
from hil.scenario import Scenario

_FROM_DRIVE = ("t", "x", "phi", "x_dot", "phi_dot", "force_applied", "eta_x", "eta_phi",
               "payload_mass")
_FROM_MASTER = {"x_ref": "x_ref", "force_cmd": "force_cmd", "sigma": "sigma"}


def percentiles(values: np.ndarray) -> dict[str, float]:
    v = values[np.isfinite(values)]
    if len(v) == 0:
        return {"p50": math.nan, "p99": math.nan, "max": math.nan, "n": 0}
    return {"p50": float(np.percentile(v, 50)), "p99": float(np.percentile(v, 99)),
            "max": float(v.max()), "n": int(len(v))}


def join_signals(drive: dict, master: dict) -> np.ndarray:
    """One row per SYNC slot, columns SIGNAL_COLUMNS."""
    d_seq = drive.get("seq", np.array([])).astype(int)
    m_seq = master.get("seq", np.array([])).astype(int)
    seqs = np.union1d(d_seq, m_seq)
    out = np.full((len(seqs), len(SIGNAL_COLUMNS)), np.nan)
    d_idx = np.searchsorted(seqs, d_seq)
    m_idx = np.searchsorted(seqs, m_seq)
    for name in _FROM_DRIVE:
        if name in drive:
            out[d_idx, SIGNAL_COLUMNS.index(name)] = drive[name]
    for name, src in _FROM_MASTER.items():
        if src in master:  # a killed controller wrote nothing: its columns stay NaN
            out[m_idx, SIGNAL_COLUMNS.index(name)] = master[src]
    return out


def collect(out: Path, scenario: Scenario, *, mode: str, bus: str, wall_s: float,
            failures: list[str]) -> tuple[np.ndarray, dict]:
    """Reads the nodes' files in ``out``; returns (signals, summary)."""
    drive, drive_events, drive_cnt = load_node_output(out, "drive")
    master, master_events, master_cnt = load_node_output(out, "controller")
    signals = join_signals(drive, master)
    col = {n: signals[:, i] for i, n in enumerate(SIGNAL_COLUMNS)}
    both = np.isfinite(col["x"]) & np.isfinite(col["force_cmd"])
    period = scenario.controller.period_s
    if both.any():
        control = control_metrics(*(col[n][both] for n in ("t", "x", "phi", "x_dot", "x_ref",
                                                            "force_cmd", "force_applied")),
                                  period, scenario.run.settle_time_s)
    else:
        control = {}
    empty = np.array([])
    sync_period = drive.get("dt", empty)[1:] * 1e6 if len(drive.get("dt", empty)) > 1 else empty
    own = drive.get("own_timer", empty)
    timing = {
        "sync_lateness_us": percentiles(master.get("sync_lateness_us", empty)),
        "rtt_us": percentiles(master.get("rtt_us", empty)),
        "compute_us": percentiles(master.get("compute_us", empty)),
        "slack_us": percentiles(master.get("slack_us", empty)),
        "sync_period_at_drive_us": percentiles(sync_period[own[1:] == 0] if len(own) > 1
                                               else sync_period),
        "deadline_misses": int(drive_cnt.get("deadline_misses", 0)),
        "stale_frames": int(master_cnt.get("stale_frames", 0)),
        "missing_tpdos": int(master_cnt.get("missing_tpdos", 0)),
        "skipped_ticks": int(master_cnt.get("skipped_ticks", 0)),
    }
    cycles = int(len(master.get("seq", empty)))
    wall = drive.get("wall", empty)
    loop_rate = (len(wall) - 1) / (wall[-1] - wall[0]) if len(wall) > 1 and wall[-1] > wall[0] else math.nan
    summary = {
        "scenario": scenario.name,
        "controller": scenario.controller.kind,
        "control": control,
        "timing": timing,
        "faults": {
            "watchdog_trips": int(drive_cnt.get("watchdog_trips", 0)),
            "drive_events": [e for e in drive_events if e["kind"] in ("watchdog", "own_timer")],
            "emcy": [e["text"] for e in master_events if e["kind"] == "emcy"],
        },
        "run": {
            "mode": mode,
            "bus": bus,
            "cycles": cycles,
            "drive_rows": int(len(drive.get("seq", empty))),
            "period_s": period,
            "sim_s": cycles * period,
            "wall_s": wall_s,
            "us_per_cycle": wall_s / cycles * 1e6 if cycles else math.nan,
            # SYNCs per second of wall time between the first and the last one (the loop alone)
            "loop_cycles_per_s": float(loop_rate),
            "realtime": {"controller": master_cnt.get("realtime", ""),
                         "drive": drive_cnt.get("realtime", "")},
            "failures": failures,
        },
    }
    return signals, summary
