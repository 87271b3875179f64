"""The drive's watchdog trips in a real-time row: what each one was (from the drive's events
and rows), what the controller did in the cycles around it, and, with a scheduler trace of
the run (``schedtrace.py``), whose it was.

A trip's window is the silence that tripped it: for a SYNC loss, from the last SYNC the
drive took to the trip; for an RPDO timeout, the ``watchdog_cycles`` periods before it. Its
limit is what the drive allows: (N + 1/2) periods without a SYNC, N SYNCs without an RPDO.
A trip is the host's (``cause`` "host") when the time the CPU that had to act in the window
was stopped (the controller's for a SYNC loss, the controller's or the drive's for an RPDO
timeout; ``schedtrace``: the hypervisor ran nothing of the machine on it) leaves a silence
at least a period short of the limit: had the CPU run, the drive would not have tripped.
Any other trip is the machine's own ("guest"): a loop late inside it, which is what a CPU
hog at nice 19 must never cause. Without a trace a trip is "not traced", and counts as the
machine's. A SYNC loss is not excused by the drive's CPU stopped: a drive that runs again
finds the SYNCs that came meanwhile in its socket (``hil.bus.udp``), so its own stop does
not make the master's SYNCs late; both CPUs' stops are kept beside, to read.
"""

from __future__ import annotations

import numpy as np

from hil.bench.schedtrace import Timeline
from hil.drive.watchdog import SYNC_LOSS, sync_loss_s

# what a trip's record shows of the cycles up to it
CONTROLLER_COLUMNS = ("seq", "sync_lateness_us", "sync_sent_us", "rtt_us", "compute_us",
                      "stale", "missing")
CYCLES_SHOWN = 6  # up to the trip
CYCLES_AFTER = 2  # and after it (the SYNC that came late, if it came)


def trips(drive_events: list[dict], drive_table, ctrl_table, period_s: float,
          watchdog_cycles: int) -> list[dict]:
    """Each trip of the drive (an event of kind ``watchdog``): cycle, time, reason, window,
    limit, the deadline misses the drive counted in the ``CYCLES_SHOWN`` cycles up to it, and
    the controller's timing of those and the ``CYCLES_AFTER`` after it (was the SYNC late,
    the TPDO missing, the law slow?)."""
    out = []
    for e in drive_events:
        if e.get("kind") != "watchdog":
            continue
        cycle, wall = int(e.get("cycle", 0)), float(e.get("wall", np.nan))
        first = cycle - CYCLES_SHOWN + 1
        sync_loss = SYNC_LOSS in e.get("text", "")
        if sync_loss:
            limit = sync_loss_s(watchdog_cycles, period_s)
            start = _wall_at(drive_table, cycle, wall - limit)
        else:
            start, limit = wall - watchdog_cycles * period_s, watchdog_cycles * period_s
        misses = [int(m.get("cycle", 0)) for m in drive_events
                  if m.get("kind") == "deadline_miss" and first <= int(m.get("cycle", 0)) <= cycle]
        out.append({"cycle": cycle, "t_s": e.get("t"), "wall_s": wall,
                    "reason": e.get("text", ""),
                    "kind": "sync_loss" if sync_loss else "rpdo_timeout",
                    "window_s": [start, wall], "limit_s": limit, "deadline_misses": misses,
                    "controller": _rows(ctrl_table, first, cycle + CYCLES_AFTER)})
    return out


def attribute(trip_list: list[dict], timeline: Timeline | None, cpus: dict[str, int],
              period_s: float) -> int:
    """Sets each trip's ``cause``, ``stopped_ms`` (of the CPU that had to act) and
    ``stopped_ms_by_node`` (each loop's CPU, to read: a SYNC loss is judged on the
    controller's alone); returns how many are the machine's own (not the host's). ``cpus``:
    each node's CPU (a node not pinned is left out)."""
    own = 0
    for trip in trip_list:
        start, end = trip["window_s"]
        acting = ("controller",) if trip["kind"] == "sync_loss" else ("controller", "drive")
        watched = [cpus[n] for n in acting if n in cpus]
        if timeline is None or not watched:
            trip["cause"], trip["stopped_ms"] = "not traced", None
            own += 1
            continue
        stopped = max(timeline.stopped_s(cpu, start, end) for cpu in watched)
        trip["stopped_ms"] = round(stopped * 1e3, 3)
        trip["stopped_ms_by_node"] = {n: round(timeline.stopped_s(c, start, end) * 1e3, 3)
                                      for n, c in sorted(cpus.items())}
        host = (end - start) - stopped <= trip["limit_s"] - period_s
        trip["cause"] = "host" if host else "guest"
        own += not host
    return own


def _wall_at(table, cycle: int, default: float) -> float:
    """The drive's wall clock at the SYNC of ``cycle`` (its row), or ``default``."""
    if table is None or not len(table):
        return default
    hit = np.flatnonzero(np.asarray(table["seq"]) == cycle)
    return float(table["wall"][hit[-1]]) if len(hit) else default


def _rows(table, first: int, last: int) -> list[dict]:
    if table is None or not len(table):
        return []
    seq = np.asarray(table["seq"])
    pick = np.flatnonzero((seq >= first) & (seq <= last))
    rows = [{c: _plain(table[c][i]) for c in CONTROLLER_COLUMNS if c in table} for i in pick]
    for r in rows:
        r["seq"] = int(r["seq"])
    return rows


def _plain(v):
    v = v.item() if hasattr(v, "item") else v
    return round(v, 1) if isinstance(v, float) else v
