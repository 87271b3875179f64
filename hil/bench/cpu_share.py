"""What the machine's CPUs did while a benchmark timed something: its own share, the other
processes' share, and what the hypervisor stole.

A speed-up of 2 workers over 1 is a property of the bench only on CPUs that the bench has to
itself. On a shared machine the figure has to be read next to what else ran: ``/proc/stat``
gives every CPU's busy and stolen time, and the bench's own time is that of this process and
every process below it (a local Ray's GCS, raylet and workers are all started from the
driver), read from ``/proc/PID/stat``. The rest of the busy time is the other processes'.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass
from pathlib import Path

from hil.runs.machine import AGGREGATE, clock_ticks_per_s, parse_loadavg, parse_proc_stat

_PROC = Path("/proc")


def _tree_cpu_s(root_pid: int) -> dict[int, float]:
    """User + system CPU seconds of ``root_pid`` and of every live process below it, each
    with what its children already ended had (cutime, cstime), by pid."""
    parents, cpu = {}, {}
    for entry in _PROC.iterdir():
        if not entry.name.isdigit():
            continue
        try:
            text = (entry / "stat").read_text()
        except OSError:
            continue  # ended while read
        fields = text[text.rindex(")") + 2:].split()  # after "pid (comm) "
        pid = int(entry.name)
        parents[pid] = int(fields[1])
        cpu[pid] = sum(int(v) for v in fields[11:15])  # utime stime cutime cstime
    ours, frontier = {root_pid}, [root_pid]
    children: dict[int, list[int]] = {}
    for pid, ppid in parents.items():
        children.setdefault(ppid, []).append(pid)
    while frontier:
        for child in children.get(frontier.pop(), []):
            if child not in ours:
                ours.add(child)
                frontier.append(child)
    hz = clock_ticks_per_s()
    return {pid: cpu[pid] / hz for pid in ours if pid in cpu}


@dataclass
class Sample:
    t_s: float
    cpu: dict[str, float]  # /proc/stat's aggregate line, seconds over all CPUs
    ours: dict[int, float]  # CPU seconds of this process and each below it, by pid
    load_1min: float

    @property
    def ours_s(self) -> float:
        return sum(self.ours.values())


def sample() -> Sample:
    """The counters now (a few milliseconds of reading /proc: take it outside a timed part)."""
    return Sample(time.perf_counter(), parse_proc_stat(Path("/proc/stat").read_text())[AGGREGATE],
                  _tree_cpu_s(os.getpid()), parse_loadavg(Path("/proc/loadavg").read_text())[0])


def between(a: Sample, b: Sample, workers: frozenset[int] = frozenset()) -> dict:
    """The CPUs over [a, b], in CPUs (1.0: one CPU busy all the time): ``busy_cpus``,
    ``ours_cpus`` (this process and below), of which ``workers_cpus`` (the pids
    ``workers``: the rest is the driver and Ray's own processes), ``others_cpus`` (the rest
    of the busy time), ``steal_cpus``; ``load_1min`` at the end."""
    wall = max(b.t_s - a.t_s, 1e-9)
    d = {k: b.cpu[k] - a.cpu[k] for k in b.cpu}
    busy = sum(d.values()) - d["idle"] - d["iowait"] - d["steal"]
    used = {pid: s - a.ours.get(pid, 0.0) for pid, s in b.ours.items()}
    ours = sum(used.values())
    return {"busy_cpus": busy / wall, "ours_cpus": ours / wall,
            "workers_cpus": sum(used.get(pid, 0.0) for pid in workers) / wall,
            "others_cpus": max(busy - ours, 0.0) / wall, "steal_cpus": d["steal"] / wall,
            "load_1min": b.load_1min}
