"""Outcome ``recovered`` (issue 17, item 8): a run under ``master.on_fault: recover`` that
recovered every fault and covered its scenario ends ``recovered``, exit code 5, not
``drive_fault`` (exit 3, as before, like a run that stopped at its fault) nor ``completed``
(exit 0, a clean run); one that did not recover every fault, or did not cover its scenario,
keeps its failing outcome."""

import struct

import can
import pytest

from hil.cli.run import _outcome_exit
from hil.control.supervisor import EXIT_CODES, OUTCOMES, Supervisor
from hil.rundir.outcome import run_outcome
from hil.rundir.summary import summary_table
from test_control_node import bench  # noqa: F401 (the fixture)

T = 1e-3
ENABLED, FAULT = 0x0237, 0x0218


def _recovered_once(on_fault="recover"):
    sup = Supervisor(on_fault, 10, T, lambda kind, text: None, verdict_cycles=300)
    for k in range(20):
        sup.cycle(k, False, ENABLED)
    sup.cycle(20, True, FAULT)
    sup.cycle(21, True, ENABLED)
    return sup


def test_recovered_has_its_own_exit_code_next_to_the_others():
    assert "recovered" in OUTCOMES and set(EXIT_CODES) == set(OUTCOMES)
    assert EXIT_CODES["recovered"] == 5 and len(set(EXIT_CODES.values())) == len(EXIT_CODES)


def test_every_fault_recovered_in_a_completed_run_is_recovered():
    sup = _recovered_once()
    outcome, reason = sup.outcome(True)
    assert outcome == "recovered" and "1 fault(s), 1 recovered" in reason


def test_a_fault_not_recovered_or_a_run_cut_short_keeps_drive_fault():
    sup = _recovered_once()
    assert sup.outcome(False)[0] == "drive_fault"  # the cycles did not run to their end
    for k in range(22, 40):  # a second fault, never recovered
        sup.cycle(k, True, FAULT)
    assert sup.drive_faults == 2 and sup.recoveries == 1
    assert sup.outcome(True)[0] == "drive_fault"


SUMMARY_FAULTS = {"watchdog_trips": 1, "drive_faults": 1,
                  "drive_events": [{"t": 0.5, "kind": "watchdog", "text": "no SYNC"}]}


def _judge(ctrl_outcome="recovered", cycles=2000, faults=SUMMARY_FAULTS, control=None,
           failures=()):
    ctrl = {"outcome": ctrl_outcome, "reason": "fault at 0.5 s; 1 fault(s), 1 recovered",
            "final": True}
    return run_outcome(ctrl, faults, list(failures), "", cycles, 2000, control or {}, T)


def test_the_summary_keeps_recovered_only_for_a_whole_run():
    assert _judge() == ("recovered", "fault at 0.5 s; 1 fault(s), 1 recovered")
    assert _judge(cycles=1500)[0] == "failed"          # did not cover its scenario
    assert _judge(control={"all_finite": False})[0] == "failed"
    assert _judge(control={"diverged": True})[0] == "failed"
    assert _judge(failures=["drive exited with code 1"])[0] == "failed"
    # a trip of the drive's watchdog the controller did not count as a fault
    unseen = {**SUMMARY_FAULTS, "watchdog_trips": 2}
    assert _judge(faults=unseen)[0] == "drive_fault"
    assert _judge("drive_fault")[0] == "drive_fault"


def test_the_table_and_the_exit_code_say_recovered(capsys):
    run = {"outcome": "recovered", "reason": "fault at 0.5 s; 1 fault(s), 1 recovered",
           "mode": "realtime", "bus": "udp_multicast"}
    assert "RECOVERED: fault at 0.5 s" in summary_table({"run": run})
    assert _outcome_exit(run) == 5
    err = capsys.readouterr().err
    assert err.startswith("recovered: fault at 0.5 s") and "error" not in err


def test_a_drive_that_applies_the_force_again_is_recovered(bench):
    """0x6060 := 0 by a foreign SDO mid-run, then := 10 again: under recover the run goes on,
    the force fault counted and recovered, and the run ends recovered."""
    plants = []

    def write(node, value):
        node.bus.put(plants[0].answer(can.Message(
            arbitration_id=0x601, data=struct.pack("<BHBi", 0x23, 0x6060, 0, value),
            is_extended_id=False)))

    def on_step(node, n):
        if n == 1:
            node.supervisor.on_fault = "recover"
        if n == 20:
            write(node, 0)
        if n == 80:
            write(node, 10)

    node, rep, plant, bus, rows = bench(script=plants.append, on_step=on_step,
                                        duration_s=0.2)
    assert (rep.outcome, rep.drive_faults, rep.recoveries) == ("recovered", 1, 1), rep.reason
    assert rep.cycles == 200 and 40 < rep.downtime_cycles < 60
    assert [e[2] for e in rep.events if e[2] in ("drive_fault", "recovered")] == [
        "drive_fault", "recovered"]


def test_the_docs_name_recovered_and_its_code():
    from pathlib import Path
    root = Path(__file__).resolve().parents[1]
    table = (root / "docs" / "outcomes.md").read_text()
    assert "| `recovered` | 5 |" in table
    assert "| 5 | HIL run, outcome `recovered`" in (root / "docs" / "commands.md").read_text()
