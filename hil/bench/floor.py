"""The floor of real-time figures: an empty loop at a node's period, priority and CPU.

What a node's lateness can be at best on this machine, now: the cycle timer of the nodes
(``hil.cycle.CycleTimer``: sleep to the tick, spin the last 200 us) waking at every tick and
doing nothing else. ``crane-hil bench`` runs it for each node of a real-time run, as that
node runs (the controller at SCHED_FIFO 70 on CPU 1, the drive at 60 on CPU 0:
``hil.runs.processes.REALTIME``), both at once, in processes of their own, right before the
run it is the floor of, for as long as that run. The run's SYNC lateness is quoted as a ratio
to it; a skipped tick of the run is the machine's when the floor skipped too.

``python -m hil.bench.floor '{"period_s": 0.001, "cycles": 1000, "priority": 70, "cpu": 1}'``
prints one JSON line: the scheduling it got, lateness percentiles in us (p50, p99, p99.9,
max), skipped ticks, the longest gap between two ticks.
"""

from __future__ import annotations

import json
import subprocess
import sys
import time

import numpy as np

from hil.cycle import CycleTimer, try_realtime
from hil.rundir.metrics import percentiles

POINTS = (50, 99, 99.9)


def floor_loop(period_s: float, cycles: int, priority: int | None = None,
               cpu: int | None = None) -> dict:
    """``cycles`` ticks of an empty loop at ``period_s``; at SCHED_FIFO ``priority`` on
    ``cpu`` where permitted (None: as this process runs)."""
    scheduling = (try_realtime(priority, cpu) if priority is not None
                  else "as started (not asked)")
    timer = CycleTimer(period_s)
    late = np.empty(cycles)
    wall = np.empty(cycles)
    timer.start()
    for k in range(cycles):
        tick = timer.wait()
        late[k] = tick.lateness_s
        wall[k] = time.monotonic()
    gaps = np.diff(wall)
    return {"period_s": period_s, "cycles": cycles, "scheduling": scheduling,
            "lateness_us": percentiles(late * 1e6, POINTS), "skipped_ticks": timer.skipped,
            "longest_gap_ms": float(gaps.max() * 1e3) if len(gaps) else 0.0}


def start_floor(period_s: float, cycles: int, priority: int | None,
                cpu: int | None) -> subprocess.Popen:
    """The floor loop in a process of its own (SCHED_FIFO must not stay on the caller)."""
    spec = json.dumps({"period_s": period_s, "cycles": cycles, "priority": priority,
                       "cpu": cpu})
    return subprocess.Popen([sys.executable, "-m", "hil.bench.floor", spec],
                            stdout=subprocess.PIPE, text=True)


def finish_floor(proc: subprocess.Popen, timeout_s: float) -> dict:
    out, _ = proc.communicate(timeout=timeout_s)
    if proc.returncode != 0:
        raise RuntimeError(f"the floor loop failed (exit {proc.returncode})")
    return json.loads(out.strip().splitlines()[-1])


def floors(period_s: float, seconds: float, nodes: dict[str, tuple[int, int]]) -> dict:
    """The floor of each node (``{name: (priority, cpu)}``), all at once, for ``seconds``."""
    cycles = max(1, int(round(seconds / period_s)))
    procs = {name: start_floor(period_s, cycles, prio, cpu)
             for name, (prio, cpu) in nodes.items()}
    return {name: finish_floor(p, 60 + 2 * seconds) for name, p in procs.items()}


if __name__ == "__main__":
    spec = json.loads(sys.argv[1])
    print(json.dumps(floor_loop(spec["period_s"], spec["cycles"], spec.get("priority"),
                                spec.get("cpu"))), flush=True)
