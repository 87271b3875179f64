"""Every fault of a scenario in the run's summary: whether and when it fired.

``summary["faults"]["list"]`` has one entry per fault, in the scenario's order: its
``--fault`` text, its kind, ``fired``, and when, on the run's clock (cycle k of the master's
SYNC since time zero, t = k * period_s): a frame fault's first and last frame and the frames
it took on both nodes' buses, a babble's frames sent, a process fault's cycle; or why it did
not fire (its window or time after the run's end, the run over before it, nothing it selects
passed, its process already gone).

A run with a fault that did not fire did not carry out its scenario: where the run would
otherwise be ``completed`` (or ``recovered``), ``judge`` makes it ``failed`` and says which
fault, so that such a run never reads as a clean run of that fault scenario.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

from hil.config.faults import FRAME_FAULTS, PROCESS_FAULTS, Babble, fault_text, kind_name
from hil.rundir.schema import RunDir


def taken_on_buses(out: Path) -> list[dict]:
    """What the frame faults took on each node's bus (``faults_taken`` of its counters)."""
    found = []
    for node in ("drive", "controller"):
        path = RunDir(out).node_counters(node)
        try:
            found.append(json.loads(path.read_text()).get("faults_taken", {}))
        except (OSError, ValueError):
            found.append({})  # a node killed before its final counters took nothing known
    return found


def _when(t: float, period_s: float) -> dict:
    return {"cycle": round(t / period_s), "t": t}


def _start_cycle(start_s: float, period_s: float) -> int:
    return math.ceil(start_s / period_s - 1e-9)


def _frames(index: int, buses: list[dict], period_s: float) -> dict:
    seen = [b[str(index)] for b in buses if b.get(str(index), {}).get("frames")]
    if not seen:
        return {"fired": False, "frames": 0}
    first = min(s["first_t"] for s in seen)
    last = max(s["last_t"] for s in seen)
    return {"fired": True, "frames": sum(s["frames"] for s in seen),
            "first": _when(first, period_s), "last": _when(last, period_s)}


def _not_fired_why(start_s: float, period_s: float, n_cycles: int, cycles_run: int) -> str:
    k = _start_cycle(start_s, period_s)
    if k >= n_cycles:
        return f"its window starts after the run's end (cycle {k}; the run has {n_cycles})"
    if k >= cycles_run:
        return f"the run ended at cycle {cycles_run}, before its window (cycle {k})"
    return "nothing it selects passed in its window"


def after_the_end(faults, period_s: float, n_cycles: int) -> list[str]:
    """A line for each fault scheduled after the run's last cycle (said before the run: it
    will not fire, and the run will be ``failed``)."""
    late = []
    for spec in faults:
        k = _start_cycle(getattr(spec, "at_s", getattr(spec, "start_s", 0.0)), period_s)
        if k >= n_cycles:
            late.append(f"{fault_text(spec)} is due at cycle {k}, after the run's end (it has "
                        f"{n_cycles} cycles): it will not fire")
    return late


def fault_list(faults, period_s: float, n_cycles: int, cycles_run: int, buses: list[dict],
               babbled_by: list[int], fired: dict[int, dict]) -> list[dict]:
    """The entries of ``summary["faults"]["list"]``. ``buses``: ``taken_on_buses``;
    ``babbled_by``: frames each babbler sent, in the scenario's order; ``fired``: the process
    faults' results by place (``hil.bus.process_faults.ProcessFaults.results``)."""
    out, babblers = [], iter(babbled_by)
    for index, spec in enumerate(faults):
        entry = {"fault": fault_text(spec), "kind": kind_name(spec)}
        if isinstance(spec, FRAME_FAULTS):
            entry |= _frames(index, buses, period_s)
        elif isinstance(spec, Babble):
            sent = next(babblers, 0)
            entry |= {"fired": sent > 0, "frames": sent}
        elif isinstance(spec, PROCESS_FAULTS):
            entry |= fired.get(index, {"fired": False, "reason": "no process was signalled"})
        if not entry.get("fired") and "reason" not in entry:
            entry["reason"] = _not_fired_why(spec.start_s, period_s, n_cycles, cycles_run)
        out.append(entry)
    return out


def judge(run: dict, listed: list[dict]) -> None:
    """A ``completed`` or ``recovered`` run with a fault that did not fire is ``failed``, the
    faults that did not named in its reason."""
    missed = [f"{e['fault']} ({e['reason']})" for e in listed if not e["fired"]]
    if missed and run["outcome"] in ("completed", "recovered"):
        run["outcome"] = "failed"
        run["reason"] = "; ".join(r for r in (run.get("reason"), "injected fault(s) did not "
                                              f"fire: {'; '.join(missed)}") if r)


def fault_lines(faults: dict) -> list[str]:
    """The summary table's line per fault of the scenario: when it fired, or why not."""
    lines = []
    for e in faults.get("list", []):
        if not e["fired"]:
            lines.append(f"  NOT FIRED: {e['fault']}: {e['reason']}")
        elif "first" in e:
            first, last = e["first"], e["last"]
            lines.append(f"  fault {e['fault']}: {e['frames']} frame(s), cycles "
                         f"{first['cycle']} to {last['cycle']} (t = {first['t']:.3f} to "
                         f"{last['t']:.3f} s)")
        elif "cycle" in e:
            lines.append(f"  fault {e['fault']}: fired at cycle {e['cycle']} "
                         f"(t = {e['t']:.3f} s)")
        else:
            lines.append(f"  fault {e['fault']}: {e['frames']} frame(s)")
    return lines
