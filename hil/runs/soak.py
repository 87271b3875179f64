"""``crane-hil soak``: a long real-time run, and the memory of every process of it.

The soak runs ``crane-hil run`` as a subprocess (what a user runs): the paper_fig4 scenario
for M minutes at 1 kHz, real time, over the default bus. Meanwhile a thread samples, every
second, the RSS (``VmRSS`` of ``/proc/PID/status``) of that process and of all its
descendants, found by their parent in ``/proc/*/stat``: the drive, the controller, the bus
logger and the two recorders (those started under ``ip netns exec`` too: ``ip`` execs the
command in the same process). A process once seen is followed while it lives, also when its
parent died before it. A ``MachineSampler`` runs alongside.

Each process's RSS "at start" is its first sample ``WARMUP_S`` after it appeared (imports
and set-up are over by then); the growth is its last sample before the control loop ended
(the nodes then write their files and free their rows) minus that one. The target: no
process grows by more than ``TARGET_MB`` per ``TARGET_WINDOW_S`` (a shorter soak is
extrapolated, and says so). MB are 10^6 bytes. Writes ``DIR/soak.json``, ``DIR/scenario.yaml``
and the run directory ``DIR/run``.

Two bounds for hour-long recorded runs, over the whole run, its end included (where the
files are closed and the summary computed): the peak RSS of every process, short-lived ones
too, at most ``PEAK_TARGET_MB``; and the run directory's disk use (allocated blocks) per hour
of the scenario's time, at most ``DISK_TARGET_GB_PER_HOUR`` (GB are 10^9 bytes).
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path


from hil.bus.transport import resolve_bus
from hil.config.loader import dump_yaml
from hil.config.scenario import Scenario, load_scenario
from hil.errors import ConfigError, MachineError
from hil.paths import CONFIGS
from hil.rundir.files import read_summary, write_json
from hil.rundir.machine import machine_lines, node_timing
from hil.rundir.schema import RunDir
from hil.runs.machine import MachineSampler, PeriodicSampler, machine_summary

WARMUP_S = 10.0
TARGET_MB = 20.0
TARGET_WINDOW_S = 600.0
PEAK_TARGET_MB = 300.0
DISK_TARGET_GB_PER_HOUR = 2.5
_HIL_ROLES = {"run": "crane-hil run", "log": "logger"}


def parse_stat(text: str) -> tuple[int, int, int]:
    """(pid, ppid, start time in clock ticks) of a ``/proc/PID/stat`` text; the command name
    between the parentheses may hold spaces and parentheses itself."""
    head, _, rest = text.rpartition(")")
    fields = rest.split()  # fields[0] is the state (field 3 of proc(5))
    return int(head.split("(", 1)[0]), int(fields[1]), int(fields[19])


def vm_rss_kb(status: str) -> int | None:
    """VmRSS of a ``/proc/PID/status`` text in kB (None for a zombie: no VmRSS line)."""
    for line in status.splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1])
    return None


def descendants(root: int, parents: dict[int, int]) -> set[int]:
    """``root`` and every process below it, from ``{pid: ppid}``."""
    children: dict[int, list[int]] = {}
    for pid, ppid in parents.items():
        children.setdefault(ppid, []).append(pid)
    found, todo = set(), [root]
    while todo:
        pid = todo.pop()
        if pid not in found:
            found.add(pid)
            todo += children.get(pid, [])
    return found


def process_label(argv: list[str]) -> str:
    """What a process of the bench is, from its command line: ``crane-hil run``, ``drive``,
    ``controller``, ``logger``, ``drive recorder``; else its program's name."""
    for i, arg in enumerate(argv[:3]):  # python -m hil.cli CMD, or the crane-hil script
        if arg == "hil.cli" or Path(arg).name == "crane-hil":
            sub = [a for a in argv[i + 1:] if not a.startswith("-")][:1] or ["?"]
            return _HIL_ROLES.get(sub[0], sub[0])
    if "hil.recording.recorder" in argv[:-1]:
        try:
            return f"{json.loads(argv[-1])['node']} recorder"
        except (ValueError, KeyError, TypeError):
            return "recorder"
    return Path(argv[0]).name if argv else "?"


class RssSampler(PeriodicSampler):
    """Samples the RSS of ``root_pid`` and its descendants every ``interval_s`` while in
    ``with``. ``series``: ``{(pid, start ticks): (label, [(s since start, MB), ...])}``."""

    def __init__(self, root_pid: int, interval_s: float = 1.0, proc: str | Path = "/proc"):
        super().__init__(interval_s, "rss-sampler")
        self.root = root_pid
        self.proc = Path(proc)
        self.series: dict[tuple[int, int], tuple[str, list[tuple[float, float]]]] = {}
        self.t0 = time.monotonic()  # the series' time 0

    def _stat(self, pid: int) -> tuple[int, int, int] | None:
        try:
            return parse_stat((self.proc / str(pid) / "stat").read_text())
        except (OSError, ValueError, IndexError):
            return None  # gone meanwhile

    def sample(self) -> None:
        """One sample now of every process of the tree, and of those seen before."""
        now = time.monotonic() - self.t0
        with os.scandir(self.proc) as entries:
            pids = [int(e.name) for e in entries if e.name.isdigit()]
        stats = {st[0]: st for st in map(self._stat, pids) if st is not None}
        tree = descendants(self.root, {pid: st[1] for pid, st in stats.items()})
        for pid, (_, _, started) in stats.items():
            if pid not in tree and (pid, started) not in self.series:
                continue  # not of the run (a pid seen before may now be another process)
            base = self.proc / str(pid)
            try:
                kb = vm_rss_kb((base / "status").read_text())
                argv = (base / "cmdline").read_bytes().decode(errors="replace").split("\0")
            except OSError:
                continue
            if kb is None:
                continue
            label = process_label([a for a in argv if a])  # `ip netns exec` becomes python
            _, points = self.series.get((pid, started), (label, []))
            points.append((now, kb * 1024 / 1e6))
            self.series[(pid, started)] = (label, points)

    def __enter__(self) -> RssSampler:
        self.t0 = time.monotonic()
        return super().__enter__()


def rss_rows(series: dict, warmup_s: float = WARMUP_S, judged_span_s: float = 0.0,
             until_s: float = math.inf) -> tuple[list[dict], list[str]]:
    """(one row per process with two samples between its warm-up and ``until_s``, the
    labels of the others).

    A row: process, pid, start_mb (the first sample ``warmup_s`` after the process appeared),
    end_mb (the last sample up to ``until_s``: the end of the control loop, before the nodes
    write their files and free their rows), max_mb (over the process's life), growth_mb,
    mb_per_hour, span_s (start to end sample); judged: the span is at least
    ``judged_span_s`` (a process that lives only briefly says nothing about a leak); ok: the
    growth is within the target, extrapolated to ``TARGET_WINDOW_S``."""
    rows, short = [], []
    for (pid, _), (label, points) in sorted(series.items(), key=lambda kv: kv[1][1][0][0]):
        after = [p for p in points if points[0][0] + warmup_s <= p[0] <= until_s]
        if len(after) < 2:
            short.append(label)
            continue
        (t_start, start), (t_end, end) = after[0], after[-1]
        growth, span = end - start, t_end - t_start
        rate = growth / span * 3600.0
        rows.append({"process": label, "pid": pid, "start_mb": start, "end_mb": end,
                     "max_mb": max(mb for _, mb in points), "growth_mb": growth,
                     "mb_per_hour": rate, "span_s": span, "judged": span >= judged_span_s,
                     "ok": rate * TARGET_WINDOW_S / 3600.0 <= TARGET_MB})
    return rows, short


def rss_table(rows: list[dict]) -> str:
    head = (f"{'process':<22} {'pid':>7} {'start MB':>9} {'end MB':>9} {'max MB':>9} "
            f"{'growth MB':>10} {'MB/hour':>9}  target")
    lines = [head, "-" * len(head)]
    for r in rows:
        target = ("ok" if r["ok"] else "FAIL") if r["judged"] else "-"
        lines.append(f"{r['process']:<22} {r['pid']:>7} {r['start_mb']:>9.1f} "
                     f"{r['end_mb']:>9.1f} {r['max_mb']:>9.1f} {r['growth_mb']:>+10.1f} "
                     f"{r['mb_per_hour']:>+9.0f}  {target}")
    return "\n".join(lines)


def verdict(rows: list[dict]) -> str:
    """"pass", "fail", or "not judged" (no process lived long enough)."""
    judged = [r["ok"] for r in rows if r["judged"]]
    return "not judged" if not judged else "pass" if all(judged) else "fail"


def verdict_line(rows: list[dict]) -> str:
    """PASS or FAIL against the target, naming the processes that grew too fast."""
    target = (f"RSS target (growth of every process <= {TARGET_MB:g} MB per "
              f"{TARGET_WINDOW_S / 60:g} min)")
    judged = [r for r in rows if r["judged"]]
    if not judged:
        return f"{target}: not judged, no process lived long enough past its warm-up"
    bad = [f"{r['process']} {r['mb_per_hour'] * TARGET_WINDOW_S / 3600:+.1f} MB"
           for r in judged if not r["ok"]]
    span = min(r["span_s"] for r in judged)
    measured = f"{span:.0f} s" if span < 120 else f"{span / 60:.1f} min"
    extrapolated = f" (extrapolated from {measured})" if span < TARGET_WINDOW_S else ""
    return f"{target}: " + ("PASS" if not bad else "FAIL: " + ", ".join(bad)) + extrapolated


def peaks(series: dict) -> list[dict]:
    """The highest RSS of every process sampled, over its whole life: process, pid, max_mb,
    at_s (s since the series' time 0), ok (within ``PEAK_TARGET_MB``); highest first."""
    rows = []
    for (pid, _), (label, points) in series.items():
        at_s, mb = max(points, key=lambda p: p[1])
        rows.append({"process": label, "pid": pid, "max_mb": mb, "at_s": at_s,
                     "ok": mb <= PEAK_TARGET_MB})
    return sorted(rows, key=lambda r: -r["max_mb"])


def peak_line(rows: list[dict]) -> str:
    """PASS or FAIL against the peak target, naming the highest process either way."""
    target = f"peak RSS target (every process, the run's end included, <= {PEAK_TARGET_MB:g} MB)"
    if not rows:
        return f"{target}: not judged, no process sampled"
    bad = [f"{r['process']} {r['max_mb']:.0f} MB at {r['at_s']:.0f} s" for r in rows
           if not r["ok"]]
    top = rows[0]
    return f"{target}: " + ("FAIL: " + ", ".join(bad) if bad else
                            f"PASS (highest: {top['process']} {top['max_mb']:.0f} MB)")


def disk_use(run_dir: Path, recorded_s: float) -> dict:
    """The run directory's disk use: bytes allocated (st_blocks, so a reservation not given
    back counts) in all and by file, and per hour of ``recorded_s`` (the scenario time the
    run covered), against ``DISK_TARGET_GB_PER_HOUR``."""
    by_file = {p.name: p.stat().st_blocks * 512 for p in sorted(Path(run_dir).iterdir())
               if p.is_file()}
    total = sum(by_file.values())
    per_hour = total / recorded_s * 3600.0 / 1e9 if recorded_s > 0 else math.nan
    return {"bytes": total, "recorded_s": recorded_s, "gb_per_hour": per_hour,
            "target_gb_per_hour": DISK_TARGET_GB_PER_HOUR,
            "ok": per_hour <= DISK_TARGET_GB_PER_HOUR, "by_file": by_file}


def recorded_s(summary: dict) -> float:
    """The scenario time a run's files cover: its cycles, or the drive's rows where it ran on
    alone after losing its master (s)."""
    run = summary.get("run", {})
    return max(run.get("sim_s", 0.0), run.get("drive_rows", 0) * run.get("period_s", 0.0))


def disk_line(disk: dict) -> str:
    per_file = sorted(disk["by_file"].items(), key=lambda kv: -kv[1])[:4]
    return (f"disk per recorded hour (target <= {DISK_TARGET_GB_PER_HOUR:g} GB): "
            f"{disk['gb_per_hour']:.2f} GB, {'PASS' if disk['ok'] else 'FAIL'} "
            f"({disk['bytes'] / 1e6:.0f} MB for {disk['recorded_s']:.0f} s; largest: "
            + ", ".join(f"{n} {b / 1e6:.0f} MB" for n, b in per_file) + ")")


def soak_scenario(minutes: float) -> Scenario:
    """paper_fig4 for ``minutes``: the 4 s move, then the crane at rest under disturbances.
    With ``master.on_fault: recover``: a stall of the machine that trips the drive's watchdog
    is counted (the run's outcome is then recovered, exit code 5, if every such fault was
    recovered) but does not end the soak."""
    if not minutes > 0:
        raise ConfigError("crane-hil soak", [f"--minutes (={minutes}) must be > 0"])
    base = load_scenario(CONFIGS / "paper_fig4.yaml")
    duration = 60.0 * minutes
    return replace(base, name=f"soak_{minutes:g}min",
                   run=replace(base.run, duration_s=duration,
                               settle_time_s=min(5.0, duration / 2)),
                   master=replace(base.master, on_fault="recover"))


def run_soak(minutes: float, bus: str | None = None, out: str | Path = "runs/soak") -> dict:
    """The soak above; returns what it writes to ``out/soak.json`` and prints the table."""
    scenario = soak_scenario(minutes)
    bus_name = resolve_bus(bus).name  # checked before anything runs
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    dump_yaml(scenario, out / "scenario.yaml")
    run_dir = out / "run"
    cmd = [sys.executable, "-m", "hil.cli", "run", str(out / "scenario.yaml"), "--out",
           str(run_dir), "--mode", "realtime", *(["--bus", bus] if bus else [])]
    with MachineSampler() as machine:
        proc = subprocess.Popen(cmd, stdin=subprocess.DEVNULL)
        try:
            with RssSampler(proc.pid) as rss:
                code = proc.wait()
        finally:
            if proc.poll() is None:  # interrupted: end the run (it ends its children)
                proc.terminate()
                proc.wait()
    rd = RunDir(run_dir)
    summary = read_summary(rd.summary) if rd.summary.is_file() else {}
    gaps, loop, events = node_timing(run_dir)
    realtime = summary.get("run", {}).get("realtime", {})
    machine_part = machine_summary(machine.result(realtime), gaps, loop[0] if loop else None,
                                   events)
    rows, short = rss_rows(rss.series, judged_span_s=scenario.run.duration_s / 2,
                           until_s=loop[1] - rss.t0 if loop else math.inf)
    if not rss.series:
        raise MachineError(f"no process of the run could be sampled (exit code {code})")
    peak_rows = peaks(rss.series)
    disk = disk_use(run_dir, recorded_s(summary))
    timing, faults = summary.get("timing", {}), summary.get("faults", {})
    result = {
        "soak": {"minutes": minutes, "bus": bus_name, "run_dir": str(run_dir),
                 "run_exit_code": code, "warmup_s": WARMUP_S,
                 "rss_t0_wall": rss.t0,  # monotonic s of time 0 of the rss_mb series
                 "deadline_misses": timing.get("deadline_misses"),
                 "skipped_ticks": timing.get("skipped_ticks"),
                 "watchdog_trips": faults.get("watchdog_trips"),
                 "recoveries": faults.get("recoveries"), "downtime_s": faults.get("downtime_s"),
                 "run_outcome": summary.get("run", {}).get("outcome")},
        "target": {"max_growth_mb": TARGET_MB, "window_s": TARGET_WINDOW_S},
        "processes": rows,
        "short_lived": short,
        "verdict": verdict(rows),
        "peaks": peak_rows,
        "peak_verdict": "pass" if all(r["ok"] for r in peak_rows) else "fail",
        "disk": disk,
        "machine": machine_part,
        "rss_mb": {f"{label} ({pid})": points for (pid, _), (label, points)
                   in rss.series.items()},
    }
    write_json(out / "soak.json", result)
    _print_result(result, summary, run_dir)
    print(f"wrote {out / 'soak.json'}")
    return result


def _print_result(result: dict, summary: dict, run_dir: Path) -> None:
    """The tables and verdict lines of a soak, and why its run did not complete."""
    print(rss_table(result["processes"]))
    print(verdict_line(result["processes"]))
    print(peak_line(result["peaks"]))
    print(disk_line(result["disk"]))
    print("\n".join(machine_lines(result["machine"])))
    code, faults = result["soak"]["run_exit_code"], summary.get("faults", {})
    if code != 0:
        outcome = summary.get("run", {}).get("outcome", "no summary")
        recovered = faults.get("recoveries") or 0
        print(f"the run {'recovered' if outcome == 'recovered' else 'did not complete'}: "
              f"{outcome} (exit code {code})"
              + (f", {recovered} recoveries, {faults.get('downtime_s', 0):.3f} s down"
                 if recovered else "") + f": see {run_dir}")
