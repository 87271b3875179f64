"""End to end, in real time: what a run does when the bus goes silent, the drive stalls or
dies (the lockstep cases: tests/test_outcomes.py; a killed controller: tests/test_hil.py).

The machine is shared: a stall of a few milliseconds trips a 3-cycle watchdog by itself. A
run that the machine disturbed before the fault under test (a watchdog or a drive fault
before it) is run again, up to three times; the cases that need no clean start run with
``master.on_fault: recover``, so that such a stall is recovered and the run goes on to the
fault.
"""

import numpy as np
import pytest

from hil.rundir.files import read_node
from hil.rundir.summary import summary_table
from test_hil import no_leaks  # noqa: F401 (autouse)
from test_outcomes import Run, crane_hil_run, needs_udp

T = 1e-3
THREE_S = "name: e2e\nrun: {duration_s: 3.0, settle_time_s: 1.5}\n"
RECOVER = "master: {on_fault: recover}\n"
FAULT_STATES = (0x08, 0x0F)  # statusword & 0x4F: FAULT, FAULT REACTION ACTIVE


def disturbed(run: Run, before_s: float) -> str:
    """A watchdog or drive fault event before ``before_s``: what the machine did, or ''."""
    for node, kinds in (("drive", ("watchdog",)),
                        ("controller", ("master_watchdog", "drive_fault"))):
        for e in run.events(node):
            # (the fault's own trip has the time of the last slot before it: not before)
            if e["kind"] in kinds and e["t"] < before_s - 2 * T:
                return f"{node} at {e['t']:.3f} s: {e['text']}"
    return ""


def realtime_run(tmp_path, name: str, *faults: str, scenario: str, fault_at_s: float) -> Run:
    seen = []
    for attempt in range(3):
        run = crane_hil_run(tmp_path, f"{name}{attempt}", *faults, scenario=scenario,
                            mode="realtime")
        if not (why := disturbed(run, fault_at_s)):
            return run
        seen.append(why)
    pytest.skip(f"the machine disturbed each run before the fault: {seen}")


@needs_udp
def test_a_50_ms_silence_trips_the_drive_and_ends_the_run_as_a_drive_fault(tmp_path):
    """The drive's watchdog trips within its 3 cycles; the master, which hears nothing for
    10 cycles, quick-stops the drive and waits for it: it answers FAULT after the silence.
    The run used to end as node_lost (exit 4), as if the drive were gone."""
    run = realtime_run(tmp_path, "silence", "silence:start_s=1.0,end_s=1.05",
                       scenario=THREE_S, fault_at_s=1.0)
    assert run.code == 3, run.stderr[-2000:]
    outcome = run.summary["run"]
    assert outcome["outcome"] == "drive_fault"
    assert "it answered again at t = 1.05" in outcome["reason"]
    assert outcome["reason"].endswith(": FAULT")
    trip = run.events("drive", "watchdog")[0]
    silent_ms = float(trip["text"].split("no SYNC for ")[1].split(" ms")[0])
    drive = run.table("drive")
    last_sync = drive["wall"][(drive["own_timer"] == 0) & (drive["t"] < 1.01)][-1]
    reaction = (trip["wall"] - last_sync) / T
    print(f"the drive's watchdog tripped {reaction:.2f} cycles after its last SYNC "
          f"(no SYNC for {silent_ms} ms)")
    assert 3.5 <= silent_ms <= 3.5 + 2.0 and reaction <= 3.5 + 2.0
    # from there on the drive is in its fault reaction: F = 0 (zero_force), on its own timer
    after = (drive["t"] > trip["t"] + T / 2) & (drive["t"] < 1.05)
    assert after.sum() >= 40 and np.all(drive["own_timer"][after] == 1)
    assert np.all(np.isin(drive["statusword"][after].astype(int) & 0x4F, FAULT_STATES))
    assert np.all(drive["force_applied"][after] == 0.0)
    # the controller: the law off from its watchdog on (Quick stop, no force)
    ctrl = run.table("controller")
    down = (ctrl["t"] >= 1.0 + 10 * T) & (ctrl["t"] < 1.045)
    assert down.sum() >= 25 and np.all(ctrl["force_cmd"][down] == 0.0)
    # the silence, on the run's clock: the controller sends nothing for 50 ms (a SYNC and an
    # RPDO each cycle it ran: a tick the machine skipped sends neither; and the few heartbeats
    # either way); the drive's clock counts the master's SYNCs at the wire, which the
    # controller's silence keeps from it: its bus takes nothing (on the drive's own time it
    # took the window's edges)
    injected = run.faults["injected"]
    ran = int(np.count_nonzero((ctrl["t"] >= 1.0 - T / 2) & (ctrl["t"] < 1.05 - T / 2)))
    assert ran >= 40 and 2 * ran <= injected["controller"]["silence"] <= 2 * ran + 4, ran
    assert injected["drive"] == {}
    (silence,) = run.faults["list"]
    assert silence["fired"] and silence["frames"] == injected["controller"]["silence"]
    assert 1000 <= silence["first"]["cycle"] <= silence["last"]["cycle"] < 1050
    assert any(e["text"] == "stop: drive reports FAULT" for e in run.events("controller"))


@needs_udp
def test_with_on_fault_recover_the_run_goes_on_after_the_silence(tmp_path, crane_fmu):
    run = realtime_run(tmp_path, "recover", "silence:start_s=1.0,end_s=1.05",
                       scenario=THREE_S + RECOVER, fault_at_s=1.0)
    assert run.code == 5, run.stderr[-2000:]  # every fault recovered, the scenario covered
    s = run.summary
    assert s["run"]["outcome"] == "recovered" and s["run"]["reason"].endswith(
        "the run completed")
    assert s["run"]["cycles"] + s["timing"]["skipped_ticks"] == 3000
    faults = s["faults"]
    print(f"recoveries {faults['recoveries']}, down {faults['downtime_s'] * 1e3:.0f} ms, "
          f"drive faults {faults['drive_faults']}")
    assert faults["recoveries"] >= 1 and faults["drive_faults"] >= 1
    assert 0.03 <= faults["downtime_s"] <= 0.2  # 50 ms silent, 10 of them before the master
    # the trolley recovers: one second later it tracks as the MIL run of the scenario does
    from hil.config.scenario import load_scenario
    from hil.runs.mil import run_mil

    mil = run_mil(load_scenario(run.out / "scenario.yaml"), crane_fmu).signals
    sig = run.signals
    # from 2 s on, or from a second after a later fault, if the machine stalled the loop
    # again (recovered too: a disturbance of its own, which the trolley recovers from in turn)
    again = [e["t"] for e in run.events("controller")
             if e["kind"] in ("master_watchdog", "drive_fault") and e["t"] > 1.2]
    start = max([2.0] + [t + 1.0 for t in again])
    if start > 2.7:
        pytest.skip(f"the machine stalled the loop again at t = {max(again):.3f} s")
    error, mil_error = (np.abs(x["x"] - x["x_ref"])[x["t"] >= start] for x in (sig, mil))
    seen = np.isfinite(error)  # (a stall leaves rows without a sample: NaN)
    print(f"max error from {start:.3f} s: {np.max(error[seen]) * 1e3:.2f} mm (MIL "
          f"{np.max(mil_error) * 1e3:.2f} mm); {len(error)} rows, {seen.sum()} with a sample")
    assert len(error) >= 0.99 * len(mil_error) and seen.sum() >= 0.9 * len(mil_error)
    assert np.max(error[seen]) <= np.max(mil_error) + 5e-3


@needs_udp
def test_a_drive_killed_at_7_s_of_10_is_a_lost_node_and_says_how_far_the_data_go(tmp_path):
    """The run must not look completed: exit 4, coverage 0.7, no "final error"; and the
    controller stops driving the dead drive within its watchdog, not seconds later."""
    run = crane_hil_run(tmp_path, "kill", "kill:process=drive,at_s=7",
                        scenario="name: e2e\nrun: {duration_s: 10.0, settle_time_s: 6.0}\n"
                        + RECOVER, mode="realtime")  # (a stall before 7 s is recovered)
    assert run.code == 4, run.stderr[-2000:]
    s = run.summary
    assert s["run"]["outcome"] == "node_lost"
    assert run.stderr.strip().splitlines()[-1].startswith("error: node_lost: ")
    (signal,) = s["faults"]["signals"]
    assert signal["process"] == "drive" and signal["signal"] == "SIGKILL"
    assert s["faults"]["injected"]["drive"] == {"kill": 1}
    # killed at 7 s of the run's time; the data go to there; the coverage (the rows both
    # sides recorded) is less by the cycles a stall of the machine cost before it (seen
    # 0.683 after a recovered stall)
    assert signal["t"] >= 7.0
    kill_t = read_node(run.out, "drive").table["t"][-1]
    assert 6.5 <= kill_t <= signal["t"] + 0.01
    assert 0.65 <= s["run"]["coverage"] <= kill_t / 10.0 + 1e-3
    table = summary_table(s)
    assert "final error" not in table
    assert f"error at t = {s['control']['last_t_s']:.3f} s" in table
    # (the summary's own coverage: a stall recovered before 7 s leaves it at 69.7 %)
    covered = f"{100 * s['run']['coverage']:.1f} %"
    assert "metrics cover" in table and covered in table.split("metrics cover")[1][:30]
    # the files: readable, each up to where its node went
    drive, ctrl = read_node(run.out, "drive"), read_node(run.out, "controller")
    assert drive.complete and ctrl.complete and ctrl.counters["final"]
    assert drive.table["t"][-1] == kill_t
    # the controller: no force from the 10th cycle without a TPDO on (its watchdog), counted
    # on its own rows: the cycles since the last TPDO came; they start right after the drive's
    # last row, or a few cycles later (a killed drive may not have recorded its last rows,
    # though it answered their SYNCs: seen 3 rows on this machine under load); the end of
    # the run within the heartbeat consumer time (300 ms)
    t, force, missing = ctrl.table["t"], ctrl.table["force_cmd"], ctrl.table["missing"]
    silent = int(np.argmax(missing[::-1] != 2))  # the last rows, both TPDOs missing
    first = len(t) - silent
    print(f"drive killed at t = {kill_t:.3f} s; the controller's first cycle without its "
          f"TPDOs at {t[first]:.3f} s, no force from {t[first + 9]:.3f} s, its last cycle at "
          f"{t[-1]:.3f} s: {s['run']['reason']}")
    assert silent >= 10 and np.all(force[first + 9:] == 0.0)
    assert kill_t < t[first] <= kill_t + 20 * T
    assert kill_t < t[-1] <= kill_t + 0.3 + 0.1


@needs_udp
def test_a_drive_paused_for_50_ms_trips_the_masters_watchdog_and_is_counted(tmp_path):
    run = crane_hil_run(tmp_path, "pause", "pause:process=drive,at_s=1.0,duration_s=0.05",
                        scenario=THREE_S + RECOVER, mode="realtime")
    assert run.code == 5, run.stderr[-2000:]  # recovered
    s = run.summary
    stop, cont = s["faults"]["signals"]
    assert (stop["signal"], cont["signal"]) == ("SIGSTOP", "SIGCONT")
    # each no earlier than asked; how much later: when the orchestrator's thread, at normal
    # priority, got the CPU (SIGCONT seen 12-17 ms late under load): judged below on the
    # times the signals were sent
    assert stop["t"] >= 1.0 and cont["t"] >= 1.05
    assert s["faults"]["injected"]["drive"] == {"pause": 1}
    paused = stop["t"], cont["t"] + 0.01
    watchdog = [e for e in run.events("controller", "master_watchdog")
                if paused[0] <= e["t"] <= paused[1]]
    ctrl = run.table("controller")
    window = (ctrl["t"] >= paused[0]) & (ctrl["t"] < paused[1])
    missing = int(np.count_nonzero(ctrl["missing"][window]))
    print(f"paused {stop['t']:.3f}..{cont['t']:.3f} s: {missing} cycles with TPDOs missing, "
          f"master watchdog at {[round(e['t'], 3) for e in watchdog]}, {s['run']['reason']}")
    assert len(watchdog) == 1 and missing >= 35
    assert s["faults"]["drive_faults"] >= 1 and s["faults"]["recoveries"] >= 1
    # both TPDOs of each cycle in the pause; the first and the last may have got one
    assert s["timing"]["missing_tpdos"] >= 2 * missing - 2
    drive = run.table("drive")
    gaps = np.diff(drive["wall"])
    assert np.max(gaps) >= 0.045  # the drive's own table shows the pause
