"""How a HIL run ended: ``run_outcome`` decides the outcome of ``hil.control.supervisor``'s
``OUTCOMES`` and its reason from what the controller said of itself, what the drive counted
and what the orchestrator saw of the processes (``hil.rundir.summary`` reads them; the exit
codes and what each outcome means: docs/outcomes.md).

The order of the checks is the order of precedence: an interruption before the controller
ended its run, a controller's own outcome other than completed or recovered, a process that
was killed or failed, a watchdog trip the controller did not recover, a lockstep slot taken
by a second source's SYNC, a lockstep SYNC window with more than the master's RPDO, a time
zero the two nodes took at different SYNCs, an own timer of the drive that ran past the
SYNC that ended it, a run stopped early, a value that was not finite, a loop that diverged;
else completed, or recovered.
"""

from __future__ import annotations

import math


def run_outcome(ctrl: dict, faults: dict, failures: list[str], interrupted: str,
                cycles: int, expected: int, control: dict, period: float, *,
                lockstep: bool = False) -> tuple[str, str]:
    """How a HIL run ended (``hil.control.supervisor.OUTCOMES``) and why, from what the
    controller said of itself (its final counters), what the drive counted, and what the
    orchestrator saw of the processes. In ``lockstep`` each SYNC window holds the master's
    one RPDO: a window with more (the drive counts ``rpdo_forged``) is no reproduction."""
    said = ctrl.get("outcome") if ctrl.get("final", True) else None
    # a signal after the controller had ended its run on its own changed nothing of it
    if interrupted and said in (None, "", "interrupted"):
        when = (f"after {cycles * period:.3f} s" if cycles
                else "during the start-up, before time zero")
        return "interrupted", f"stopped by {interrupted} {when}"
    if said and said not in ("completed", "recovered"):  # a crashed one: failed, no reason
        return said, ctrl.get("reason") or "; ".join(failures)
    killed = [f for f in failures if "was killed by" in f]
    if killed:
        return "node_lost", killed[0]
    if failures:
        return "failed", "; ".join(failures)
    if said is None:
        return "failed", "the controller left no outcome (it did not finish)"
    # recovered: every fault the controller saw was recovered; a trip it did not see was not
    if faults["watchdog_trips"] > (faults["drive_faults"] if said == "recovered" else 0):
        first = next((e["text"] for e in faults["drive_events"] if e["kind"] == "watchdog"),
                     "")
        return "drive_fault", f"the drive's watchdog tripped at t = " \
            f"{faults['drive_events'][0]['t']:.3f} s: {first}" if faults["drive_events"] \
            else "the drive's watchdog tripped"
    if taken := faults.get("sync_slots_taken"):
        return "failed", (f"a second source's SYNC took {len(taken)} lockstep slot(s) of the "
                          f"master's, the first at t = {taken[0]:.3f} s: the plant stepped "
                          "them on the force before, no reproduction of the scenario")
    forged = faults.get("rejected_frames", {}).get("drive", {}).get("rpdo_forged", 0)
    if lockstep and forged:
        at = faults.get("rpdos_forged_at") or [math.nan]
        return "failed", (f"the drive had {forged} RPDO(s) beyond one per SYNC window, the "
                          f"first at t = {at[0]:.3f} s (out of the master's order, or a "
                          "second source's): it acted on the last one of each window, no "
                          "reproduction of the scenario")
    if apart := slots_apart(faults):
        return "failed", apart
    # a tick the controller skipped (it was more than a period late) is counted, not run
    if cycles + int(ctrl.get("skipped_ticks", 0)) < expected:
        return "failed", f"the run stopped early: {cycles} of {expected} cycles"
    if control and not control.get("all_finite", True):
        return "failed", "a value became NaN or infinite"
    if control and control.get("diverged"):
        return "failed", "the loop diverged (tracking error or sway beyond their limits)"
    if said == "recovered":  # the scenario covered, every fault recovered
        return said, ctrl.get("reason", "")
    return "completed", ""


def slots_apart(faults: dict) -> str:
    """Why the drive's rows and the master's cycles are of different SYNC slots, which
    signals.csv pairs by number, or "": a time zero taken at different SYNCs, or an own
    timer of the drive that ran past the SYNC that ended it."""
    zero = faults.get("zero_sync_counters", {})
    at_drive, at_master = zero.get("drive", -1), zero.get("controller", -1)
    if min(at_drive, at_master) >= 0 and at_drive != at_master:
        return (f"time zero was the SYNC with counter {at_drive} at the drive and the one "
                f"with counter {at_master} at the master: each cycle of the master is paired "
                "with another slot's row of the drive (the drive's answer to its first SYNC "
                "enabled did not reach the master in time)")
    if off := faults.get("slots_off", 0):
        return (f"the drive's own timer had stepped {off} slot(s) past the SYNC that ended "
                "it: the drive's rows after it are paired with the master's cycles that many "
                "slots before")
    return ""
