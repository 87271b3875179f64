"""The kernel's scheduler trace over a real-time run: when each CPU ran nothing of the
machine (the hypervisor had stopped it), and how long each real-time loop waited for its CPU
inside the machine. The row beside CPU hogs (``hil.bench.realtime.hog_row``) uses it to say
whose each watchdog trip was (``hil.bench.trips``).

Why a trace. A loop at SCHED_FIFO is never kept from its CPU by a task of the normal class,
whatever its nice level, inside the machine. On a virtual machine the host may still stop a
vCPU for milliseconds (steal: its CPU quota spent, another guest's turn; or its own work on
an exit of the vCPU), and a vCPU kept busy by CPU hogs invites it. ``/proc/stat`` counts
steal in 10 ms steps per CPU, too coarse to tell which stall of a 1 ms loop it was, and it
misses the host's own work. The trace tells.

How. An ftrace instance of its own (tracefs, root; the global trace is left alone) records
these events on every CPU, on the clock of the nodes' rows (CLOCK_MONOTONIC), and finds a
CPU stopped (``stopped``) by three kinds of evidence:

- the task clock (``sched_stat_runtime``, with ``sched_switch``): with paravirtual time
  accounting (``CONFIG_PARAVIRT_TIME_ACCOUNTING``, steal time offered by the hypervisor) it
  leaves out what the hypervisor counted as stolen; between a task's switch-in (or its last
  update) and an update, the wall time less the runtime is time its vCPU did not run. Where
  in the span: in its silences (each event is a moment the vCPU ran), at their ends
  (``place``);
- late timers (``hrtimer_start``, ``hrtimer_expire_entry``): a timer whose interrupt comes
  L after it expired is L in which the CPU took no interrupt. A running vCPU takes it within
  microseconds (interrupts stay off for microseconds in the kernel), so that is time it did
  not run. This catches what the task clock counts as runtime: the host's own work for the
  vCPU (measured here: a hog's span of 3.0 ms read 2.5 ms run by the task clock while a
  timer due in it came 2.8 ms late). A kernel keeping interrupts off for as long would read
  as stopped too; that would be a kernel defect, and the machine's own;
- a loop's silence (``Timeline.add_loop_silences``, given the loops and the run's span): a
  silence of a loop's CPU while the loop was on it, longer than a period, in which a timer
  came late, is its CPU stopped from a period after the silence began. A loop sleeps every
  cycle, and sends and receives (the softirqs are traced, as the other interrupts:
  ``local_timer_entry``, ``irq_handler_entry``, ``softirq_entry``); the late timer tells a
  stop from a loop computing for long (whose tick comes on time). This catches the start of
  a stop that both others miss: in one trace the controller was switched in to spin to its
  deadline, and its CPU showed nothing for 5.6 ms; the task clock counted 2.8 ms of it as
  run, and the tick due in it came 3.7 ms late, 2 ms after the silence began (its SYNC went
  5.4 ms late).

The loops' waits (from a real-time task's ``sched_wakeup``, or its ``sched_switch`` out while
still runnable, to its switch-in) are counted
less the time their CPU was stopped; for a wake-up from the other CPU also less the silence
of the loop's CPU until its next event (a running CPU takes the scheduler's IPI at once).
``local_timer_entry``, where the kernel has it (x86), adds moments the vCPU ran.

A 15 s row at 1 kHz with two hogs is about 2 x 10^5 events per CPU. The buffer is sized for
the run (``buffer_kb``); events the kernel overwrote are counted (``lost``) and say the trace
is short. Unavailable (not root, no tracefs): ``SchedTrace.unavailable`` says why, and the
row attributes nothing.
"""

from __future__ import annotations

import os
import re
import subprocess
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

TRACEFS = Path("/sys/kernel/tracing")
EVENTS = ("sched/sched_stat_runtime", "sched/sched_switch", "sched/sched_wakeup",
          "timer/hrtimer_start", "timer/hrtimer_expire_entry")
OPTIONAL_EVENTS = ("irq_vectors/local_timer_entry", "irq/irq_handler_entry",
                   "irq/softirq_entry")
WAKEUP_FILTER = "prio < 100"  # real-time tasks only (kernel prio 0..99)
MIN_STOLEN_S = 20e-6  # less, per span of the task clock, is the events' own cost
LATE_TIMER_S = 100e-6  # a timer this late or later: its CPU was stopped (normal: < 80 us)
SILENCE_S = 500e-6  # a real-time task's silences this long or longer are kept
_LINE = re.compile(r"^\s*.+?-(\d+)\s+\[(\d+)\]\s+\S+\s+(\d+\.\d+): (\w+): (.*)$")
_RUNTIME = re.compile(r"pid=(\d+) runtime=(\d+)")
_SWITCH = re.compile(r"prev_pid=(\d+) prev_prio=(\d+) prev_state=(\S+) ==> .*"
                     r"next_pid=(\d+) next_prio=(\d+)")
_WAKEUP = re.compile(r"pid=(\d+) prio=(\d+) target_cpu=(\d+)")
_TIMER_START = re.compile(r"hrtimer=(\w+) .*?expires=(\d+)")
_TIMER_EXPIRE = re.compile(r"hrtimer=(\w+) .*?now=(\d+)")


@dataclass
class Timeline:
    """What a trace says. ``stopped[cpu]``: sorted, disjoint (start, end) intervals in which
    the CPU ran nothing of the machine; ``waits``: (cpu, kernel prio, woken, ran, remote) of
    each real-time wake-up (remote: woken from another CPU); ``times[cpu]``: when each of the
    CPU's events came, sorted; ``events``: lines parsed; ``silences``: (cpu, kernel prio,
    start, end) of each silence of a CPU of ``SILENCE_S`` or longer while a real-time task
    was on it; ``late[cpu]``: (due, came) of each late timer."""

    stopped: dict[int, np.ndarray] = field(default_factory=dict)
    waits: list[tuple[int, int, float, float, bool]] = field(default_factory=list)
    times: dict[int, np.ndarray] = field(default_factory=dict)
    events: int = 0
    silences: list[tuple[int, int, float, float]] = field(default_factory=list)
    late: dict[int, np.ndarray] = field(default_factory=dict)

    def add_loop_silences(self, loops: dict[int, int], period_s: float,
                          spans: list[tuple[float, float]]) -> None:
        """Adds to ``stopped`` the silences of each loop's CPU longer than ``period_s``
        while the loop was on it, within ``spans`` (the run's, when the loop sleeps every
        cycle), in which a timer was due that came late: from a period after each began to
        its end. ``loops``: CPU -> the loop's kernel prio."""
        added: dict[int, list[tuple[float, float]]] = {}
        for cpu, prio, start, end in self.silences:
            late = self.late.get(cpu, np.empty((0, 2)))
            if (loops.get(cpu) == prio and end - start > period_s
                    and any(a <= start and end <= b for a, b in spans)
                    and np.any((late[:, 0] < end) & (late[:, 1] > start))):
                added.setdefault(cpu, []).append((start + period_s, end))
        for cpu, intervals in added.items():
            old = [(float(a), float(b)) for a, b in self.stopped.get(cpu, np.empty((0, 2)))]
            self.stopped[cpu] = union(old + intervals)

    def stopped_s(self, cpu: int, start: float, end: float) -> float:
        """Seconds ``cpu`` was stopped within [start, end]."""
        iv = self.stopped.get(cpu)
        if iv is None or not len(iv):
            return 0.0
        overlap = np.minimum(iv[:, 1], end) - np.maximum(iv[:, 0], start)
        return float(np.sum(np.clip(overlap, 0.0, None)))

    def total_stopped_s(self) -> dict[int, float]:
        return {cpu: float(np.sum(iv[:, 1] - iv[:, 0]))
                for cpu, iv in sorted(self.stopped.items())}

    def loop_waits_us(self, cpu: int, prio: int,
                      spans: list[tuple[float, float]] | None = None) -> np.ndarray:
        """Each wait of the real-time task of kernel ``prio`` on ``cpu`` for its CPU [us]
        (that began within ``spans``, if given), less the time the CPU was stopped
        meanwhile, or, for a wake-up from another CPU, the silence of ``cpu`` from the
        wake-up to its next event if longer."""
        ev = self.times.get(cpu, np.array([]))
        out = []
        for c, p, woken, ran, remote in self.waits:
            if c != cpu or p != prio:
                continue
            if spans is not None and not any(a <= woken <= b for a, b in spans):
                continue
            k = np.searchsorted(ev, woken, "right")
            silence = min(float(ev[k]), ran) - woken if remote and k < len(ev) else 0.0
            host = max(self.stopped_s(cpu, woken, ran), silence)
            out.append(max(0.0, ran - woken - host) * 1e6)
        return np.array(out)


def place(span_start: float, span_end: float, stolen: float,
          events: np.ndarray) -> list[tuple[float, float]]:
    """Where in a task's span its ``stolen`` seconds fell: in its silences (no event on the
    CPU: each event is a moment the vCPU ran), the longest first, each at its end. A stopped
    vCPU records nothing, and its first event when it runs again is what piled up meanwhile
    (the timer, the scheduler's IPI), so a silence that holds a stop ends with the stop."""
    inner = events[np.searchsorted(events, span_start, "right"):
                   np.searchsorted(events, span_end, "left")]  # (events: sorted)
    edges = np.concatenate(([span_start], inner, [span_end]))
    gaps = np.diff(edges)
    out, left = [], stolen
    for k in np.argsort(gaps)[::-1]:
        if left <= 0.0:
            break
        take = min(left, float(gaps[k]))
        out.append((float(edges[k + 1]) - take, float(edges[k + 1])))
        left -= take
    return sorted(out)


def union(intervals: list[tuple[float, float]]) -> np.ndarray:
    """Sorted, disjoint intervals covering the same time as ``intervals``."""
    out: list[list[float]] = []
    for a, b in sorted(intervals):
        if out and a <= out[-1][1]:
            out[-1][1] = max(out[-1][1], b)
        else:
            out.append([a, b])
    return np.array(out, dtype=float).reshape(-1, 2)


def parse(lines) -> Timeline:
    """A Timeline from the text of an ftrace ``trace`` file (``EVENTS``)."""
    reader = _Reader()
    for line in lines:
        m = _LINE.match(line)
        if m is not None:
            _, cpu, t, name, rest = m.groups()
            reader.event(int(cpu), float(t), name, rest)
    return reader.timeline()


class _Reader:
    """The state ``parse`` keeps between events, one method per event it reads."""

    def __init__(self):
        self.since: dict[int, tuple[int, float]] = {}  # cpu -> (pid, when its span began)
        self.spans: dict[int, list[tuple[float, float, float]]] = {}  # (start, end, stolen)
        self.late: dict[int, list[tuple[float, float]]] = {}
        self.expires: dict[str, int] = {}  # a timer's address -> its expiry [ns, its clock]
        self.times: dict[int, list[float]] = {}
        self.woken: dict[int, tuple[int, int, float, bool]] = {}  # pid -> (cpu, prio, t, remote)
        self.waits: list[tuple[int, int, float, float, bool]] = []
        self.on_cpu: dict[int, int] = {}  # cpu -> the kernel prio of the task on it
        self.silences: list[tuple[int, int, float, float]] = []
        self.n = 0
        self.handlers = {"sched_switch": self.sched_switch,
                         "sched_stat_runtime": self.sched_stat_runtime,
                         "sched_wakeup": self.sched_wakeup, "hrtimer_start": self.hrtimer_start,
                         "hrtimer_expire_entry": self.hrtimer_expire_entry}

    def event(self, cpu: int, t: float, name: str, rest: str) -> None:
        self.n += 1
        times = self.times.setdefault(cpu, [])
        if times and t - times[-1] >= SILENCE_S and self.on_cpu.get(cpu, 120) < 100:
            self.silences.append((cpu, self.on_cpu[cpu], times[-1], t))
        times.append(t)
        if (handler := self.handlers.get(name)) is not None:
            handler(cpu, t, rest)

    def sched_switch(self, cpu: int, t: float, rest: str) -> None:
        if (sw := _SWITCH.search(rest)) is None:
            return
        prev, prev_prio, state = int(sw.group(1)), int(sw.group(2)), sw.group(3)
        # a real-time task switched out runnable (preempted) waits for its CPU from now; one
        # that sleeps waits for nothing (a wake-up it had while still on its CPU, on its way
        # to sleep, must not pair with a later switch-in)
        self.woken.pop(prev, None)
        if prev_prio < 100 and state.startswith("R"):
            self.woken[prev] = (cpu, prev_prio, t, False)
        pid = int(sw.group(4))
        self.since[cpu] = (pid, t)
        self.on_cpu[cpu] = int(sw.group(5))
        if pid in self.woken:
            wcpu, prio, when, remote = self.woken.pop(pid)
            if wcpu == cpu:
                self.waits.append((cpu, prio, when, t, remote))

    def sched_stat_runtime(self, cpu: int, t: float, rest: str) -> None:
        if (rt := _RUNTIME.search(rest)) is None:
            return
        pid, runtime = int(rt.group(1)), int(rt.group(2)) * 1e-9
        cur = self.since.get(cpu)
        if cur is not None and cur[0] == pid and (t - cur[1]) - runtime > MIN_STOLEN_S:
            self.spans.setdefault(cpu, []).append((cur[1], t, (t - cur[1]) - runtime))
        self.since[cpu] = (pid, t)

    def sched_wakeup(self, cpu: int, t: float, rest: str) -> None:
        w = _WAKEUP.search(rest)
        if w is not None and int(w.group(2)) < 100:
            target = int(w.group(3))
            self.woken[int(w.group(1))] = (target, int(w.group(2)), t, target != cpu)

    def hrtimer_start(self, cpu: int, t: float, rest: str) -> None:
        if (ts := _TIMER_START.search(rest)) is not None:
            self.expires[ts.group(1)] = int(ts.group(2))

    def hrtimer_expire_entry(self, cpu: int, t: float, rest: str) -> None:
        te = _TIMER_EXPIRE.search(rest)
        due = self.expires.pop(te.group(1), None) if te is not None else None
        if due is not None:  # (now on the timer's own clock: the lateness holds on any)
            lateness = (int(te.group(2)) - due) * 1e-9
            if LATE_TIMER_S <= lateness < 1.0:
                self.late.setdefault(cpu, []).append((t - lateness, t))

    def timeline(self) -> Timeline:
        events = {cpu: np.asarray(ts) for cpu, ts in self.times.items()}
        stopped = {}
        for cpu in set(self.spans) | set(self.late):
            placed = [iv for a, b, lost in self.spans.get(cpu, [])
                      for iv in place(a, b, lost, events[cpu])]
            stopped[cpu] = union(placed + self.late.get(cpu, []))
        late = {cpu: np.array(iv, dtype=float).reshape(-1, 2) for cpu, iv in self.late.items()}
        return Timeline(stopped, self.waits, events, self.n, self.silences, late)


def buffer_kb(seconds: float) -> int:
    """Per CPU, for ``seconds``: 1 MB a second (a CPU of the 1 kHz row beside a hog writes
    about 13,000 of these events a second, some 500 KB), at least 8 MB, at most 256 MB."""
    return int(min(max(8192, 1024 * seconds), 262144))


class SchedTrace:
    """An ftrace instance recording ``EVENTS`` while its block runs (``with``): afterwards
    ``timeline`` (None when unavailable), ``lost`` (events the kernel overwrote) and
    ``unavailable`` (why there is no trace, or '')."""

    def __init__(self, seconds: float, root: Path = TRACEFS):
        self.root, self.kb = root, buffer_kb(seconds)
        self.dir = root / "instances" / f"crane-hil-{os.getpid()}"
        self.timeline: Timeline | None = None
        self.lost = 0
        self.unavailable = ""
        self._mounted = False  # tracefs mounted here for the trace (unmounted after it)

    def __enter__(self) -> SchedTrace:
        self.unavailable = self._start()
        return self

    def __exit__(self, *exc) -> None:
        if self.unavailable:
            return
        try:
            (self.dir / "tracing_on").write_text("0")
            with open(self.dir / "trace") as f:
                self.timeline = parse(f)
            self.lost = sum(_overrun(p) for p in (self.dir / "per_cpu").glob("cpu*/stats"))
        except OSError as exc:
            self.unavailable = f"the trace could not be read ({exc})"
        finally:
            self._remove()

    def _start(self) -> str:
        if os.geteuid() != 0:
            return "not root (tracefs is root's)"
        if not (self.root / "instances").is_dir():
            if not _mount(self.root):
                return f"no tracefs at {self.root}"
            self._mounted = True
        try:
            self.dir.mkdir()
            (self.dir / "trace_clock").write_text("mono")
            (self.dir / "buffer_size_kb").write_text(str(self.kb))
            (self.dir / "events" / "sched" / "sched_wakeup" / "filter").write_text(WAKEUP_FILTER)
            for event in EVENTS + OPTIONAL_EVENTS:
                enable = self.dir / "events" / event / "enable"
                if event in EVENTS or enable.exists():
                    enable.write_text("1")
            (self.dir / "tracing_on").write_text("1")
        except OSError as exc:
            self._remove()
            return f"tracefs refused the instance ({exc})"
        return ""

    def _remove(self) -> None:
        try:
            self.dir.rmdir()  # (an instance's directory goes with its buffer)
        except OSError:
            pass
        if self._mounted:
            subprocess.run(["umount", str(self.root)], capture_output=True)
            self._mounted = False


def _overrun(stats: Path) -> int:
    for line in stats.read_text().splitlines():
        if line.startswith("overrun:"):
            return int(line.split()[1])
    return 0


def _mount(root: Path) -> bool:
    """tracefs mounted at ``root`` (as ``perf`` does when it is missing)."""
    if not root.is_dir():
        return False
    done = subprocess.run(["mount", "-t", "tracefs", "nodev", str(root)], capture_output=True)
    return done.returncode == 0 and (root / "instances").is_dir()
