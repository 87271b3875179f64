"""The ``machine`` section of a summary, and the lines the summary table prints of it.

The section (``hil.runs.machine.machine_summary`` makes it) says what the machine did
during the run, so that a stall of the machine can be told from a fault of the bench:

- ``cpus``, ``cpu_model``, ``kernel``; ``load.start``, ``load.end``: the 1, 5, 15 min loads;
- ``wall_s``, ``samples``, ``interval_s``: how long and how often /proc/stat was sampled;
  ``resolution_s``: its unit (1/SC_CLK_TCK per CPU, 10 ms on most kernels);
- ``steal_s``: CPU time the hypervisor stole, all CPUs; ``steal_pct``: of wall x CPUs;
  ``cpu_s``: user, system, iowait, idle and steal seconds, all CPUs;
- ``longest_steal``: the sampling window with the most steal, ``{t_s, window_ms, steal_ms}``
  (null when nothing was stolen);
- ``per_cpu.cpuN``: the same per CPU (``steal_pct`` of the wall time);
- ``schedulers``: what each node process got (SCHED_FIFO, CPU);
- ``gaps.NODE``: the node's longest intervals between consecutive cycles, each ``{cycle,
  t_s, length_ms, window_ms, steal_ms, steal_ms_per_cpu}``: the steal of the sampling
  windows the gap falls in;
- ``events``: faults of the run (the drive's watchdog), each ``{node, kind, text, t_s,
  window_ms, steal_ms, steal_ms_per_cpu}``: the steal of the window it happened in.

Every ``t_s`` counts from the run's time zero (the first controller cycle).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from hil.rundir.files import read_node
from hil.rundir.metrics import longest_gaps
from hil.rundir.schema import NODES


def _ms(value: float) -> str:
    return f"{value:.0f} ms"


def _steal_line(machine: dict) -> str:
    per_cpu = ", ".join(f"{c} {v['steal_pct']:.2g} %" for c, v in machine["per_cpu"].items())
    resolution = f"resolution {_ms(machine['resolution_s'] * 1e3)} per CPU"
    if machine["steal_s"] <= 0:
        return f"machine stole no CPU time ({resolution})"
    line = (f"machine stole {machine['steal_pct']:.2g} % of the CPU "
            f"({machine['steal_s']:.2f} s over {machine['cpus']} CPUs in "
            f"{machine['wall_s']:.1f} s; {per_cpu}")
    peak = machine["longest_steal"]
    if peak:
        line += (f"; longest {_ms(peak['steal_ms'])} in {_ms(peak['window_ms'])} "
                 f"at t = {peak['t_s']:.1f} s")
    return line + f"; {resolution})"


def _stolen(part: dict) -> str:
    """'the machine stole 20 ms of CPU in that 100 ms window (cpu0 0 ms, cpu1 20 ms)'"""
    where = ", ".join(f"{c} {_ms(v)}" for c, v in part["steal_ms_per_cpu"].items()
                      if part["steal_ms"] > 0)
    return (f"the machine stole {_ms(part['steal_ms'])} of CPU in that "
            f"{_ms(part['window_ms'])} window" + (f" ({where})" if where else ""))


def _gap_line(node: str, gap: dict) -> str:
    return (f"{node}'s longest gap {gap['length_ms']:.1f} ms at t = {gap['t_s']:.2f} s "
            f"(cycle {gap['cycle']}); " + _stolen(gap))


def _event_line(event: dict) -> str:
    return f"{event['node']} {event['kind']} at t = {event['t_s']:.3f} s: " + _stolen(event)


def machine_lines(machine: dict) -> list[str]:
    """The lines of the summary table for a ``machine`` section (above), e.g.
    ``machine stole 0.8 % of the CPU (... longest 10 ms in 100 ms at t = 3.1 s ...)``."""
    load = machine["load"]
    lines = [f"machine: {machine['cpus']} CPUs ({machine['cpu_model'] or 'unknown model'}), "
             f"kernel {machine['kernel']}, load {load['start'][0]:.2f} -> {load['end'][0]:.2f}",
             _steal_line(machine)]
    lines += [f"{node}: {text}" for node, text in machine["schedulers"].items() if text]
    lines += [_gap_line(node, gaps[0]) for node, gaps in machine["gaps"].items() if gaps]
    lines += [_event_line(event) for event in machine.get("events", [])]
    return lines


def node_timing(run_dir: Path) -> tuple[dict[str, list[dict]], tuple[float, float] | None,
                                         list[dict]]:
    """The nodes' longest gaps; the loop's wall times: its time zero (the first controller
    cycle) and its end (the last cycle of either node: after a fault the drive runs on to the
    end of the scenario by itself); the watchdog events."""
    gaps, starts, ends, events = {}, {}, [], []
    for node in NODES:
        output = read_node(run_dir, node, ("wall",))
        if output.table is not None and len(output.table):
            wall = output.table["wall"]
            gaps[node] = longest_gaps(wall)
            starts[node], ends = float(np.nanmin(wall)), ends + [float(np.nanmax(wall))]
        events += [{"node": node, **e} for e in output.events if e["kind"] == "watchdog"]
    loop = (starts.get("controller", min(starts.values())), max(ends)) if ends else None
    return gaps, loop, events
