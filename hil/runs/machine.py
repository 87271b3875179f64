"""The machine under a run: CPU time the hypervisor stole, load, CPUs, kernel.

On a shared VM the hypervisor runs other guests on our CPUs now and then (the ``steal``
column of ``/proc/stat``), and a process stalls for milliseconds. ``MachineSampler`` samples
``/proc/stat`` (aggregate and per CPU) every ~100 ms in a thread of the process that starts
the run, at normal priority, never on the real-time path; its result says how much was
stolen and when, so a stall of the machine can be told from a fault of the bench:

    with MachineSampler() as machine:
        ...  # the run
    summary["machine"] = machine_summary(machine.result(schedulers), gaps, t0_wall)

Times are CLOCK_MONOTONIC seconds (``time.monotonic``), the clock of the nodes' ``wall``
columns, so a gap of a node (``hil.rundir.metrics.longest_gaps``) is matched with the steal
of the windows it falls in. ``/proc/stat`` counts in 1/``SC_CLK_TCK`` s (10 ms on most kernels) per CPU:
a window's steal is a multiple of that.
"""

from __future__ import annotations

import os
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from hil.errors import MachineError

# The first eight columns of a cpu line of /proc/stat (guest time is already in user).
FIELDS = ("user", "nice", "system", "idle", "iowait", "irq", "softirq", "steal")
REPORTED = ("user", "system", "iowait", "idle", "steal")
AGGREGATE = "cpu"
# A watchdog trips a few cycles after the stall began: look that far back from an event.
EVENT_LOOKBACK_S = 0.01


def clock_ticks_per_s() -> int:
    return os.sysconf("SC_CLK_TCK")


def parse_proc_stat(text: str, ticks_per_s: float | None = None) -> dict[str, dict[str, float]]:
    """The cpu lines of a ``/proc/stat`` text: ``{"cpu": {...}, "cpu0": {...}, ...}``, each
    ``{field: seconds}`` for ``FIELDS``; columns an older kernel lacks are 0."""
    hz = ticks_per_s or clock_ticks_per_s()
    cpus = {}
    for line in text.splitlines():
        name, *values = line.split()
        if not name.startswith(AGGREGATE):
            continue
        jiffies = [int(v) for v in values[:len(FIELDS)]]
        jiffies += [0] * (len(FIELDS) - len(jiffies))
        cpus[name] = {f: j / hz for f, j in zip(FIELDS, jiffies)}
    if AGGREGATE not in cpus:
        raise MachineError("no aggregate 'cpu' line in /proc/stat")
    return cpus


def parse_loadavg(text: str) -> tuple[float, float, float]:
    """The 1, 5 and 15 minute load averages of a ``/proc/loadavg`` text."""
    one, five, fifteen = (float(v) for v in text.split()[:3])
    return one, five, fifteen


def cpu_model(cpuinfo: str) -> str:
    """The first ``model name`` of a ``/proc/cpuinfo`` text ('' when there is none)."""
    for line in cpuinfo.splitlines():
        key, _, value = line.partition(":")
        if key.strip() == "model name":
            return value.strip()
    return ""


@dataclass
class MachineResult:
    """What the sampler saw. ``windows``: one per pair of consecutive samples, with
    ``start``/``end`` (monotonic s) and ``steal`` per CPU name (s stolen in the window)."""

    start_wall: float
    end_wall: float
    cpus: list[str]  # per-CPU names, "cpu0", ...
    totals: dict[str, dict[str, float]]  # CPU name (and "cpu") -> field -> seconds in the run
    window_start: np.ndarray
    window_end: np.ndarray
    window_steal: dict[str, np.ndarray]
    load_start: tuple[float, float, float]
    load_end: tuple[float, float, float]
    kernel: str = ""
    cpu_model: str = ""
    interval_s: float = 0.1
    resolution_s: float = 0.01
    schedulers: dict[str, str] = field(default_factory=dict)

    @property
    def wall_s(self) -> float:
        return self.end_wall - self.start_wall

    def steal_pct(self, cpu: str = AGGREGATE) -> float:
        """Steal as a % of the CPU time the run's wall time offered (wall x CPUs for "cpu")."""
        offered = self.wall_s * (len(self.cpus) if cpu == AGGREGATE else 1)
        return 100.0 * self.totals[cpu]["steal"] / offered if offered > 0 else 0.0

    def longest_steal(self, cpu: str = AGGREGATE) -> dict | None:
        """The window with the most steal: {"wall_s", "window_ms", "steal_ms"}; None when
        nothing was stolen."""
        steal = self.window_steal[cpu]
        if not len(steal) or steal.max() <= 0:
            return None
        i = int(np.argmax(steal))
        return {"wall_s": float(self.window_start[i]),
                "window_ms": float((self.window_end[i] - self.window_start[i]) * 1e3),
                "steal_ms": float(steal[i] * 1e3)}

    def steal_during(self, start: float, end: float) -> dict:
        """The steal of the windows that overlap [start, end] (monotonic s): {"window_ms":
        their span, "steal_ms": aggregate, "steal_ms_per_cpu": {cpu: ms}}."""
        hit = (self.window_start < max(end, start + 1e-9)) & (self.window_end > start)
        if not hit.any():
            return {"window_ms": 0.0, "steal_ms": 0.0, "steal_ms_per_cpu": {}}
        span = self.window_end[hit].max() - self.window_start[hit].min()
        return {"window_ms": float(span * 1e3),
                "steal_ms": float(self.window_steal[AGGREGATE][hit].sum() * 1e3),
                "steal_ms_per_cpu": {c: float(self.window_steal[c][hit].sum() * 1e3)
                                     for c in self.cpus}}


def machine_result(samples: list[tuple[float, dict[str, dict[str, float]]]],
                   load_start: tuple[float, float, float], load_end: tuple[float, float, float],
                   **info) -> MachineResult:
    """The result of ``(monotonic s, parse_proc_stat(...))`` samples in time order (at least
    two). Counters that go backwards (a known kernel quirk of steal) count as 0."""
    if len(samples) < 2:
        raise MachineError(f"{len(samples)} sample(s) of /proc/stat: the run needs two")
    walls = np.array([w for w, _ in samples])
    first, last = samples[0][1], samples[-1][1]
    names = [AGGREGATE] + sorted((c for c in first if c != AGGREGATE and c in last),
                                 key=lambda c: int(c[3:]))
    # rounded to the ns: differences of large counters in seconds are not exact
    totals = {c: {f: round(max(0.0, last[c][f] - first[c][f]), 9) for f in FIELDS}
              for c in names}
    steal = {c: np.array([s[c]["steal"] if c in s else np.nan for _, s in samples])
             for c in names}
    window_steal = {c: np.clip(np.round(np.nan_to_num(np.diff(v)), 9), 0.0, None)
                    for c, v in steal.items()}
    return MachineResult(start_wall=float(walls[0]), end_wall=float(walls[-1]), cpus=names[1:],
                         totals=totals, window_start=walls[:-1], window_end=walls[1:],
                         window_steal=window_steal, load_start=load_start, load_end=load_end,
                         **info)


class PeriodicSampler:
    """Calls ``sample()`` on entering ``with``, every ``interval_s`` (on a fixed grid, never
    in a burst after a stall) from a background thread, and once more on leaving."""

    def __init__(self, interval_s: float, name: str):
        self.interval_s = interval_s
        self._name = name
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def sample(self) -> None:
        raise NotImplementedError

    def _loop(self) -> None:
        t0 = time.monotonic()
        k = 1
        while not self._stop.wait(max(0.0, t0 + k * self.interval_s - time.monotonic())):
            self.sample()
            k = max(k + 1, int((time.monotonic() - t0) / self.interval_s) + 1)

    def __enter__(self):
        self.sample()
        self._thread = threading.Thread(target=self._loop, name=self._name, daemon=True)
        self._thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join()
        self.sample()


class MachineSampler(PeriodicSampler):
    """Samples /proc/stat every ``interval_s`` in a background thread while in ``with``."""

    def __init__(self, interval_s: float = 0.1, proc: str | Path = "/proc"):
        super().__init__(interval_s, "machine-sampler")
        self.proc = Path(proc)
        self.samples: list[tuple[float, dict[str, dict[str, float]]]] = []
        self._hz = clock_ticks_per_s()
        self._load_start = self._load_end = (0.0, 0.0, 0.0)

    def _read(self, name: str) -> str:
        try:
            return (self.proc / name).read_text()
        except OSError as exc:
            raise MachineError(f"cannot read {self.proc / name}: {exc.strerror}") from exc

    def sample(self) -> None:
        """One sample now (the thread calls it; so do start and stop)."""
        text = self._read("stat")
        self.samples.append((time.monotonic(), parse_proc_stat(text, self._hz)))

    def __enter__(self) -> MachineSampler:
        self._load_start = parse_loadavg(self._read("loadavg"))
        return super().__enter__()

    def __exit__(self, *exc) -> None:
        super().__exit__(*exc)
        self._load_end = parse_loadavg(self._read("loadavg"))

    def result(self, schedulers: dict[str, str] | None = None) -> MachineResult:
        """The result, once the ``with`` block has ended; ``schedulers``: what each node
        process reported it got (``run.realtime`` of a summary)."""
        try:
            model = cpu_model((self.proc / "cpuinfo").read_text())
        except OSError:
            model = ""
        return machine_result(self.samples, self._load_start, self._load_end,
                              kernel=os.uname().release, cpu_model=model,
                              interval_s=self.interval_s, resolution_s=1.0 / self._hz,
                              schedulers=dict(schedulers or {}))


def _steal_peak(result: MachineResult, cpu: str, t0: float) -> dict | None:
    peak = result.longest_steal(cpu)
    if peak is None:
        return None
    return {"t_s": peak["wall_s"] - t0, "window_ms": peak["window_ms"],
            "steal_ms": peak["steal_ms"]}


def machine_summary(result: MachineResult, gaps: dict[str, list[dict]] | None = None,
                    t0_wall: float | None = None, events: list[dict] | None = None) -> dict:
    """The ``machine`` section of summary.json (described in ``hil.rundir.machine``).

    ``gaps``: per node its ``longest_gaps``, each given the steal of the windows it falls
    in; ``events``: faults (``{node, wall, kind, text}``, e.g. the drive's watchdog events),
    each given the steal of the window it happened in and of the ``EVENT_LOOKBACK_S``
    before; ``t0_wall``: the monotonic time of the run's time zero (the first controller
    cycle), from which every ``t_s`` counts; the sampler's start when not given."""
    t0 = result.start_wall if t0_wall is None else t0_wall
    per_cpu = {c: {**{f"{f}_s": result.totals[c][f] for f in REPORTED},
                   "steal_pct": result.steal_pct(c),
                   "longest_steal": _steal_peak(result, c, t0)} for c in result.cpus}
    annotated = {}
    for node, node_gaps in (gaps or {}).items():
        annotated[node] = [
            {"cycle": g["cycle"], "t_s": g["wall_s"] - t0, "length_ms": g["length_ms"],
             **result.steal_during(g["wall_s"], g["wall_s"] + g["length_ms"] / 1e3)}
            for g in node_gaps]
    faults = [{"node": e["node"], "kind": e["kind"], "text": e["text"],
               "t_s": e["wall"] - t0, **result.steal_during(e["wall"] - EVENT_LOOKBACK_S,
                                                            e["wall"])}
              for e in events or ()]
    return {
        "cpus": len(result.cpus), "cpu_model": result.cpu_model, "kernel": result.kernel,
        "wall_s": result.wall_s, "samples": len(result.window_start) + 1,
        "interval_s": result.interval_s, "resolution_s": result.resolution_s,
        "steal_s": result.totals[AGGREGATE]["steal"], "steal_pct": result.steal_pct(),
        "longest_steal": _steal_peak(result, AGGREGATE, t0),
        "cpu_s": {f: result.totals[AGGREGATE][f] for f in REPORTED},
        "per_cpu": per_cpu,
        "load": {"start": list(result.load_start), "end": list(result.load_end)},
        "schedulers": dict(result.schedulers),
        "gaps": annotated,
        "events": faults,
    }
