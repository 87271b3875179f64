"""Summaries: of a MIL run, of a HIL run (both nodes' rows joined), and the table printed.

A HIL run's rows are matched by the SYNC slot ``seq``: the drive's side gives time, plant
state, applied force, disturbances and payload; the controller's side the reference, the
command and sigma. A cycle one side did not record (a lost SYNC, or the drive on its own
timer after a fault) has NaN in the other's columns; the control metrics use the cycles both
sides recorded.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from hil.config.scenario import Scenario
from hil.rundir.files import read_node
from hil.rundir.metrics import control_metrics, percentiles
from hil.rundir.schema import SIGNALS, Table

_FROM_DRIVE = ("t", "x", "phi", "x_dot", "phi_dot", "force_applied", "eta_x", "eta_phi",
               "payload_mass")
_FROM_CONTROLLER = ("x_ref", "force_cmd", "sigma")


def join_signals(drive: Table | None, controller: Table | None) -> Table:
    """One row per SYNC slot that either side recorded, columns ``SIGNALS``."""
    empty = np.array([], dtype=int)
    d_seq = drive["seq"].astype(int) if drive is not None else empty
    c_seq = controller["seq"].astype(int) if controller is not None else empty
    seqs = np.union1d(d_seq, c_seq)
    out = np.full((len(seqs), len(SIGNALS.columns)), np.nan)
    for table, seq, names in ((drive, d_seq, _FROM_DRIVE),
                              (controller, c_seq, _FROM_CONTROLLER)):
        if table is None:
            continue  # a node killed before it wrote anything: its columns stay NaN
        rows = np.searchsorted(seqs, seq)
        for name in names:
            out[rows, SIGNALS.index(name)] = table[name]
    return Table(SIGNALS, out)


def _scenario_part(scenario: Scenario) -> dict:
    return {"scenario": scenario.name, "controller": scenario.controller.kind}


def _cost(cycles: int, period: float, wall_s: float) -> dict:
    return {"cycles": cycles, "period_s": period, "sim_s": cycles * period, "wall_s": wall_s,
            "us_per_cycle": wall_s / cycles * 1e6 if cycles else math.nan}


def mil_summary(scenario: Scenario, signals: Table, wall_s: float) -> dict:
    period = scenario.controller.period_s
    run = {"mode": "mil", "bus": "none", **_cost(len(signals), period, wall_s)}
    run["realtime_factor"] = run["sim_s"] / wall_s if wall_s > 0 else math.inf
    return {**_scenario_part(scenario),
            "control": control_metrics(signals, period, scenario.run.settle_time_s),
            "run": run}


def hil_summary(out: Path, scenario: Scenario, *, mode: str, bus: str, wall_s: float,
                failures: list[str]) -> tuple[Table, dict]:
    """Reads the nodes' files in ``out``; returns (signals, summary)."""
    drive, ctrl = read_node(out, "drive"), read_node(out, "controller")
    signals = join_signals(drive.table, ctrl.table)
    both = np.isfinite(signals["x"]) & np.isfinite(signals["force_cmd"])
    period = scenario.controller.period_s
    control = (control_metrics(signals.where(both), period, scenario.run.settle_time_s)
               if both.any() else {})
    d, c = drive.table, ctrl.table
    empty = np.array([])

    def col(table, name):
        return table[name] if table is not None else empty

    dt, own = col(d, "dt"), col(d, "own_timer")
    sync_period = dt[1:] * 1e6 if len(dt) > 1 else empty
    timing = {
        **{key: percentiles(col(c, key))
           for key in ("sync_lateness_us", "rtt_us", "compute_us", "slack_us")},
        "sync_period_at_drive_us": percentiles(sync_period[own[1:] == 0] if len(own) > 1
                                               else sync_period),
        "deadline_misses": int(drive.counters.get("deadline_misses", 0)),
        "stale_frames": int(ctrl.counters.get("stale_frames", 0)),
        "missing_tpdos": int(ctrl.counters.get("missing_tpdos", 0)),
        "skipped_ticks": int(ctrl.counters.get("skipped_ticks", 0)),
    }
    cycles = len(c) if c is not None else 0
    wall = col(d, "wall")
    loop_rate = ((len(wall) - 1) / (wall[-1] - wall[0])
                 if len(wall) > 1 and wall[-1] > wall[0] else math.nan)
    summary = {
        **_scenario_part(scenario),
        "control": control,
        "timing": timing,
        "faults": {
            "watchdog_trips": int(drive.counters.get("watchdog_trips", 0)),
            "drive_events": [e for e in drive.events if e["kind"] in ("watchdog", "own_timer")],
            "emcy": [e["text"] for e in ctrl.events if e["kind"] == "emcy"],
        },
        "run": {
            "mode": mode,
            "bus": bus,
            **_cost(cycles, period, wall_s),
            "drive_rows": len(d) if d is not None else 0,
            # SYNCs per second of wall time between the first and the last (the loop alone)
            "loop_cycles_per_s": float(loop_rate),
            "realtime": {"controller": ctrl.counters.get("realtime", ""),
                         "drive": drive.counters.get("realtime", "")},
            "failures": failures,
        },
    }
    return signals, summary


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
    for event in summary.get("faults", {}).get("drive_events", []):
        lines.append(f"  WARNING at t = {event['t']:.3f} s: {event['text']}")
    return "\n".join(lines)
