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
from hil.rundir.fault_list import fault_lines
from hil.rundir.files import read_node
from hil.rundir.machine import machine_lines
from hil.rundir.metrics import control_metrics, honest_metrics, percentiles
from hil.rundir.outcome import run_outcome
from hil.rundir.schema import SIGNALS, Table

_FROM_DRIVE = ("t", "x", "phi", "x_dot", "phi_dot", "force_applied", "eta_x", "eta_phi",
               "payload_mass")
_FROM_CONTROLLER = ("x_ref", "force_cmd", "sigma")
# What the summary reads of each table (of the controller's 46 columns, 9): the end of a long
# run holds no more than that (tests/test_long_runs.py).
_TIMING_COLUMNS = ("sync_lateness_us", "sync_sent_us", "rtt_us", "compute_us", "slack_us")
SUMMARY_COLUMNS = {
    "drive": ("seq", "wall", *_FROM_DRIVE, "dt", "own_timer"),
    "controller": ("seq", *_FROM_CONTROLLER, *_TIMING_COLUMNS, "missing"),
}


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
    """The scenario's name and law; for the AFSMC also what its diagnostics need (``law``):
    the projection bounds of theta_f and theta_g (eq. 7) and mu / g_, the gain on sigma in the
    command (eq. 22), so that a report tells the time at the bounds from the run directory."""
    c = scenario.controller
    part = {"scenario": scenario.name, "controller": c.kind}
    if c.kind == "afsmc":
        a = c.adaptation
        part["law"] = {"theta_f_bounds": [a.theta_f_min, a.theta_f_max],
                       "theta_g_bounds": [a.theta_g_min, a.theta_g_max],
                       "sigma_gain_n": c.mu_per_s / c.g_lower}
    return part


def _cost(cycles: int, period: float, wall_s: float) -> dict:
    return {"cycles": cycles, "period_s": period, "sim_s": cycles * period, "wall_s": wall_s,
            "us_per_cycle": wall_s / cycles * 1e6 if cycles else math.nan}


def summary_metrics(scenario: Scenario, signals: Table, all_finite: bool = True) -> dict:
    """The ``control`` section of a summary: the control metrics and the honest ones (which
    replace ``diverged`` and ``all_finite`` by theirs, with the scenario's bounds), of the rows
    both sides recorded; ``{}`` when there are none."""
    if not len(signals):
        return {}
    period = scenario.controller.period_s
    return {**control_metrics(signals, period, scenario.run.settle_time_s,
                              all_finite=all_finite),
            **honest_metrics(signals, period, scenario.metrics, scenario.drive.force_limit_n,
                             all_finite)}


def mil_summary(scenario: Scenario, signals: Table, wall_s: float) -> dict:
    period = scenario.controller.period_s
    run = {"mode": "mil", "bus": "none", **_cost(len(signals), period, wall_s)}
    run["realtime_factor"] = run["sim_s"] / wall_s if wall_s > 0 else math.inf
    return {**_scenario_part(scenario), "control": summary_metrics(scenario, signals),
            "run": run}


def _finite(table: Table | None, columns: tuple[str, ...]) -> bool:
    if table is None or not len(table):
        return True
    return bool(all(np.all(np.isfinite(table[c])) for c in columns if c in table))


def hil_summary(out: Path, scenario: Scenario, *, mode: str, bus: str, wall_s: float,
                failures: list[str], interrupted: str = "") -> tuple[Table, dict]:
    """Reads the nodes' files in ``out``; returns (signals, summary). ``interrupted``: the
    signal that stopped the run, if one did."""
    drive, ctrl = (read_node(out, node, SUMMARY_COLUMNS[node]) for node in ("drive",
                                                                            "controller"))
    d, c = drive.table, ctrl.table
    period = scenario.controller.period_s
    expected = scenario.n_cycles
    finite = (_finite(d, ("x", "phi", "x_dot", "phi_dot", "force_applied"))
              and _finite(c, ("force_cmd",)))
    timing = _timing(drive, ctrl)
    cycles = len(c) if c is not None else 0
    faults = _faults(drive, ctrl, period)
    rows = {"drive_rows": len(d) if d is not None else 0, "loop_cycles_per_s": _loop_rate(d)}
    quality = cycle_quality(c, timing) if mode == "realtime" else None
    signals = join_signals(d, c)
    del d, c  # what follows reads the joined rows: the nodes' tables go first (a long run)
    drive.table = ctrl.table = None
    both = np.isfinite(signals["x"]) & np.isfinite(signals["force_cmd"])
    on_both = signals if both.all() else signals.where(both)  # no copy of a whole run
    control = summary_metrics(scenario, on_both, finite)
    del on_both
    outcome, reason = run_outcome(ctrl.counters, faults, failures, interrupted, cycles,
                                  expected, control, period, lockstep=mode == "lockstep")
    summary = {
        **_scenario_part(scenario),
        "control": control,
        "timing": timing,
        "faults": faults,
        "run": {
            "outcome": outcome,
            "reason": reason,
            "mode": mode,
            "bus": bus,
            **_cost(cycles, period, wall_s),
            "expected_cycles": expected,
            # the share of the scenario both sides recorded: what the control metrics cover
            "coverage": float(both.sum() / expected) if expected else 0.0,
            **rows,
            "realtime": {"controller": ctrl.counters.get("realtime", ""),
                         "drive": drive.counters.get("realtime", "")},
            "failures": failures,
        },
    }
    if quality is not None:
        summary["realtime"] = quality
    return signals, summary


def _column(table: Table | None, name: str) -> np.ndarray:
    return table[name] if table is not None else np.array([])


def _timing(drive, ctrl) -> dict:
    """The ``timing`` section: the controller's lateness, RTT, compute and slack, the SYNC
    period and jitter the drive saw (while it followed SYNC), and the counters of late or missing
    frames and of missed deadlines and ticks."""
    d, c = drive.table, ctrl.table
    dt, own = _column(d, "dt"), _column(d, "own_timer")
    sync_period = dt[1:] * 1e6 if len(dt) > 1 else np.array([])
    return {
        **{key: percentiles(_column(c, key)) for key in _TIMING_COLUMNS},
        "sync_period_at_drive_us": percentiles(sync_period[own[1:] == 0] if len(own) > 1
                                               else sync_period),
        # how far each SYNC came from its slot at the drive (real time; hil.drive.sync)
        "sync_jitter_at_drive_us": {k: int(drive.counters.get(f"sync_jitter_{k}_us", 0))
                                    for k in ("max", "rms")},
        "deadline_misses": int(drive.counters.get("deadline_misses", 0)),
        "stale_frames": int(ctrl.counters.get("stale_frames", 0)),
        "late_tpdos": int(ctrl.counters.get("late_tpdos", 0)),
        "missing_tpdos": int(ctrl.counters.get("missing_tpdos", 0)),
        "skipped_ticks": int(ctrl.counters.get("skipped_ticks", 0)),
    }


def _faults(drive, ctrl, period_s: float) -> dict:
    """The ``faults`` section: what the drive tripped, what the master saw and recovered
    from, the frames each side rejected and the faults injected on its bus."""
    return {
        "watchdog_trips": int(drive.counters.get("watchdog_trips", 0)),
        "drive_events": [e for e in drive.events if e["kind"] in ("watchdog", "own_timer")],
        "emcy": [e["text"] for e in ctrl.events if e["kind"] == "emcy"],
        "drive_faults": int(ctrl.counters.get("drive_faults", 0)),
        "recoveries": int(ctrl.counters.get("recoveries", 0)),
        "downtime_s": int(ctrl.counters.get("downtime_cycles", 0)) * period_s,
        "lost_syncs": int(drive.counters.get("lost_syncs", 0)),
        # the counter of the SYNC each node took for time zero (-1: not reached or not known)
        "zero_sync_counters": {n: int(o.counters.get("zero_sync_counter", -1))
                               for n, o in (("drive", drive), ("controller", ctrl))},
        # slots the drive's own timer stepped past the SYNC that ended it (hil.drive.node)
        "slots_off": int(drive.counters.get("slots_off", 0)),
        "rejected_syncs": int(drive.counters.get("rejected_syncs", 0)),
        # lockstep slots a second source's SYNC took before the master's (hil.drive.sync)
        "sync_slots_taken": [e["t"] for e in drive.events if e["kind"] == "sync_slot_taken"],
        # when the drive had an RPDO beyond one per SYNC window (the first ten: hil.drive.servo)
        "rpdos_forged_at": [e["t"] for e in drive.events if e["kind"] == "frame_rejected"
                            and e["text"].startswith("rpdo_forged:")],
        "rejected_frames": {n: dict(o.counters.get("rejected_frames", {}))
                            for n, o in (("drive", drive), ("controller", ctrl))},
        "injected": {n: dict(o.counters.get("injected_faults", {}))
                     for n, o in (("drive", drive), ("controller", ctrl))},
    }


def _loop_rate(d: Table | None) -> float:
    """SYNCs per second of wall time between the first and the last (the loop alone)."""
    wall = _column(d, "wall")
    return float((len(wall) - 1) / (wall[-1] - wall[0])
                 if len(wall) > 1 and wall[-1] > wall[0] else math.nan)


# The control metrics a real-time run is compared on with the lockstep run of its scenario.
EFFECT_KEYS = ("rms_error_m", "final_error_m", "max_abs_error_after_settle_m",
               "max_abs_sway_after_settle_rad", "peak_force_n", "chattering_n_per_s",
               "energy_j")


def cycle_quality(controller: Table | None, timing: dict) -> dict:
    """What the ticks of a real-time run ran on (the ``realtime`` section of its summary).

    Every tick due is one of three: a cycle on complete and fresh measurements (both TPDOs
    of its own SYNC by the receive deadline), a cycle on stale or missing data (the law ran
    on the last values it had), or a tick skipped (more than a period late: no SYNC, the
    drive held the force). The three add up to ``ticks``; each is also a % of it. The TPDO
    counts: ``missing`` (not there by the deadline), ``late`` (an answer to an earlier SYNC
    that came after its deadline), ``stale`` (not of this SYNC: late, or a counter echo
    that differs), of ``tpdos_expected`` (two per cycle run)."""
    missing = controller["missing"] if controller is not None else np.array([])
    cycles = len(missing)
    on_old = int(np.count_nonzero(missing))
    skipped = int(timing["skipped_ticks"])
    ticks = cycles + skipped

    def pct(n: int) -> float:
        return 100.0 * n / ticks if ticks else math.nan

    return {
        "ticks": ticks,
        "cycles_fresh": cycles - on_old, "cycles_fresh_pct": pct(cycles - on_old),
        "cycles_stale_or_missing": on_old, "cycles_stale_or_missing_pct": pct(on_old),
        "cycles_skipped": skipped, "cycles_skipped_pct": pct(skipped),
        "tpdos_expected": 2 * cycles, "tpdos_missing": int(timing["missing_tpdos"]),
        "tpdos_late": int(timing["late_tpdos"]), "tpdos_stale": int(timing["stale_frames"]),
        "deadline_misses_at_drive": int(timing["deadline_misses"]),
    }


def control_effect(control: dict, reference: dict) -> dict:
    """Each of ``EFFECT_KEYS`` of a real-time run next to the lockstep run's (``reference``:
    the control metrics of the same scenario in lockstep, or of its MIL run, which a lockstep
    run equals bit for bit): ``{key: {realtime, lockstep, ratio}}``."""
    out = {}
    for key in EFFECT_KEYS:
        if key in control and key in reference:
            a, b = float(control[key]), float(reference[key])
            out[key] = {"realtime": a, "lockstep": b, "ratio": a / b if b else math.nan}
    return out


_ROWS = (
    ("tracking RMS error", "control", "rms_error_m", "mm", 1e3),
    ("final error", "control", "final_error_m", "mm", 1e3),
    ("max error after settle", "control", "max_abs_error_after_settle_m", "mm", 1e3),
    ("max sway after settle", "control", "max_abs_sway_after_settle_rad", "mrad", 1e3),
    ("peak force (applied)", "control", "peak_force_n", "N", 1.0),
    ("peak force (command)", "control", "peak_command_n", "N", 1.0),
    ("peak force after start-up", "control", "peak_force_after_startup_n", "N", 1.0),
    ("commands beyond the limit", "control", "command_beyond_limit_share", "%", 100.0),
    ("chattering", "control", "chattering_n_per_s", "N/s", 1.0),
    ("chattering after start-up", "control", "chattering_after_startup_n_per_s", "N/s", 1.0),
    ("settling time (position)", "control", "settling_time_position_s", "s", 1.0),
    ("settling time (sway)", "control", "settling_time_sway_s", "s", 1.0),
    ("drive energy", "control", "energy_j", "J", 1.0),
    ("cycles", "run", "cycles", "", 1.0),
    ("wall time", "run", "wall_s", "s", 1.0),
    ("cost per cycle", "run", "us_per_cycle", "us", 1.0),
    ("real-time factor", "run", "realtime_factor", "x", 1.0),
)
_TIMING = (
    ("SYNC lateness", "sync_lateness_us"),
    ("SYNC sent", "sync_sent_us"),
    ("TPDO round trip", "rtt_us"),
    ("law compute time", "compute_us"),
)
_COUNTS = (
    ("deadline misses", "timing", "deadline_misses"),
    ("stale TPDOs", "timing", "stale_frames"),
    ("late TPDOs (of them)", "timing", "late_tpdos"),
    ("missing TPDOs", "timing", "missing_tpdos"),
    ("skipped ticks", "timing", "skipped_ticks"),
    ("watchdog trips", "faults", "watchdog_trips"),
)


def _num(value, spec: str) -> str:
    """A figure of a summary, also one read back from JSON (where NaN is null)."""
    return format(math.nan if value is None else value, spec)


def _realtime_lines(rt: dict | None) -> list[str]:
    if not rt:
        return []
    lines = [f"  {'ticks: fresh / old / skip':<26} {_num(rt['cycles_fresh_pct'], '7.3f')} % / "
             f"{_num(rt['cycles_stale_or_missing_pct'], '.3f')} % / "
             f"{_num(rt['cycles_skipped_pct'], '.3f')} % of {rt['ticks']}"]
    for key, effect in rt.get("control_effect", {}).items():
        if key in ("rms_error_m", "max_abs_error_after_settle_m",
                   "max_abs_sway_after_settle_rad"):
            lines.append(f"  {key + ' / lockstep':<26} {_num(effect['ratio'], '12.3f')} x "
                         f"({_num(effect['realtime'], '.4g')} vs "
                         f"{_num(effect['lockstep'], '.4g')})")
    return lines


def summary_table(summary: dict) -> str:
    """A short human-readable table: how the run ended, tracking, sway, effort, cost; for HIL
    runs also the timing percentiles, misses and faults, and a warning line per fault."""
    run = summary["run"]
    head = (f"{summary.get('scenario', '?')}  controller={summary.get('controller', '?')}  "
            f"mode={run['mode']}  bus={run['bus']}")
    lines = [head, "-" * len(head)]
    if "outcome" in run:
        text = run["outcome"].upper() if run["outcome"] != "completed" else "completed"
        lines.append(f"  {'outcome':<26} {text}" + (f": {run['reason']}" if run["reason"]
                                                   else ""))
        if run.get("coverage", 1.0) < 1.0:
            lines.append(f"  {'metrics cover':<26} {100 * run['coverage']:11.1f} % of the "
                         "scenario")
    end_s = run.get("expected_cycles", 0) * run.get("period_s", 0.0)
    last_s = summary.get("control", {}).get("last_t_s", end_s)
    for label, section, key, unit, scale in _ROWS:
        if key not in summary.get(section, {}):
            continue
        if key == "final_error_m" and last_s < end_s - 1.5 * run["period_s"]:
            label = f"error at t = {last_s:.3f} s"  # where the data end, not the scenario
        v = summary[section][key]  # NaN (never settled, no data after settle) is null in JSON
        text = f"{v:d}" if isinstance(v, int) else _num(None if v is None else v * scale, ".4g")
        lines.append(f"  {label:<26} {text:>12} {unit}")
    timing = summary.get("timing")
    if timing:
        for label, key in _TIMING:
            p = timing[key]
            if p["n"]:
                lines.append(f"  {label + ' p50/p99/max':<26} {p['p50']:6.0f} /{p['p99']:6.0f} "
                             f"/{p['max']:7.0f} us")
        for label, section, key in _COUNTS:
            if key in summary[section]:
                lines.append(f"  {label:<26} {summary[section][key]:>12d}")
    lines += _realtime_lines(summary.get("realtime"))
    faults = summary.get("faults", {})
    for label, key in (("drive faults", "drive_faults"), ("lost SYNC slots", "lost_syncs"),
                       ("SYNCs ignored", "rejected_syncs")):
        if faults.get(key):
            lines.append(f"  {label:<26} {faults[key]:>12d}")
    for title, key in (("frames rejected", "rejected_frames"), ("faults injected", "injected")):
        for node, counts in faults.get(key, {}).items():
            if counts:
                text = ", ".join(f"{k} {v}" for k, v in sorted(counts.items()))
                lines.append(f"  {title + ' (' + node + ')':<26} {text}")
    for event in faults.get("drive_events", []):
        lines.append(f"  WARNING at t = {event['t']:.3f} s: {event['text']}")
    lines += fault_lines(faults)
    if "machine" in summary:
        lines += [f"  {line}" for line in machine_lines(summary["machine"])]
    return "\n".join(lines)
