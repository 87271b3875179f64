"""End to end: what a HIL run does when things go wrong. Each test runs the trigger of a bug
report through ``crane-hil run`` and asserts the fixed behaviour, in lockstep over the
private-namespace UDP bus: lockstep is deterministic, so a run with faults that must change
nothing equals the clean run of the same scenario. What is about time runs in real time:
tests/test_outcomes_realtime.py. Unit-level tests of the same rules: tests/test_drive.py,
test_sync.py, test_faults*.py, test_estimator.py.
"""

import json
import subprocess
import sys
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import pytest

from hil.bus.canlog import read_log
from hil.bus.codec import FrameCodec
from hil.rundir.files import read_node, read_signals
from test_hil import ROOT, no_leaks, udp_usable  # noqa: F401 (no_leaks: autouse)

needs_udp = pytest.mark.skipif(not udp_usable(), reason="needs root and iproute2 for the "
                               "private network namespace of the UDP bus")

CODEC = FrameCodec.from_dbc()
SHORT = "name: e2e\nrun: {duration_s: 2.0, settle_time_s: 1.0}\n"
OP_ENABLED = 0x27  # statusword & 0x6F


@dataclass
class Run:
    code: int
    summary: dict
    out: Path
    stderr: str

    def table(self, node: str):
        return read_node(self.out, node).table

    def events(self, node: str, kind: str | None = None) -> list[dict]:
        return [e for e in read_node(self.out, node).events if kind in (None, e["kind"])]

    @property
    def signals(self):
        return read_signals(self.out / "signals.csv")

    @property
    def faults(self) -> dict:
        return self.summary["faults"]

    def frames(self, can_id: int, extended=False, remote=False, dlc=None, data=None,
               heard=False) -> int:
        """Frames of that kind in the run's CAN log; ``heard``: only those before the
        master's last RPDO (both nodes still listened: a window may outlast a fast run)."""
        log = list(read_log(self.out / "frames.blf"))
        end = max(f.timestamp for f in log if f.arbitration_id == 0x201 and f.dlc == 4
                  and not f.is_extended_id) if heard else 1e300
        return sum(1 for f in log if f.arbitration_id == can_id and f.timestamp < end
                   and f.is_extended_id == extended and f.is_remote_frame == remote
                   and (dlc is None or f.dlc == dlc) and (data is None or f.data == data))

    def rejected(self, node: str, kind: str) -> int:
        return self.faults["rejected_frames"][node].get(kind, 0)


def crane_hil_run(directory: Path, name: str, *faults: str, scenario: str = SHORT,
                  mode: str = "lockstep") -> Run:
    """``crane-hil run`` of ``scenario`` with one ``--fault`` per fault, no recording."""
    cfg = directory / f"{name}.yaml"
    cfg.write_text(scenario)
    out = directory / name
    args = [a for f in faults for a in ("--fault", f)]
    proc = subprocess.run([sys.executable, "-m", "hil.cli", "run", str(cfg), "--out", str(out),
                           "--bus", "udp_multicast", "--mode", mode, "--no-recording", *args],
                          cwd=ROOT, capture_output=True, text=True, timeout=900)
    assert (out / "summary.json").exists(), proc.stderr[-3000:]
    return Run(proc.returncode, json.loads((out / "summary.json").read_text()), out,
               proc.stderr)


@pytest.fixture(scope="module")
def clean(tmp_path_factory) -> Run:
    """The clean lockstep run of SHORT, which the runs with faults are compared with."""
    run = crane_hil_run(tmp_path_factory.mktemp("clean"), "clean")
    assert run.code == 0 and run.summary["run"]["outcome"] == "completed", run.stderr[-2000:]
    return run


def data(message: str, **values) -> str:
    """A frame's payload as a --fault value (bytes joined by +)."""
    return "+".join(hex(b) for b in CODEC.message(message).encode_values(values))


def assert_same_signals(run: Run, clean: Run) -> None:
    a, b = run.signals, clean.signals
    assert a.array.shape == b.array.shape
    for column in a.columns:
        assert np.array_equal(a[column], b[column], equal_nan=True), column
    assert run.summary["control"] == clean.summary["control"]


@needs_udp
def test_malformed_remote_and_extended_frames_are_rejected_never_used(tmp_path, clean):
    """A 2-byte frame on 0x181 used to kill the controller; remote and extended-ID frames must
    not pass for a TPDO (an extended 0x181 says x = 5 m) or an RPDO (an extended 0x201 says
    Disable voltage)."""
    forged_x = data("DRIVE_TPDO1", statusword=0x0237, position_actual_value=5.0,
                    torque_actual_value=0.0)
    disable = data("DRIVE_RPDO1", controlword=0x0000, target_torque=0.0)
    window = "rate_hz=100,end_s=1.0"
    run = crane_hil_run(tmp_path, "bad", f"babble:id=0x181,dlc=2,data=0x37+0x02,{window}",
                        f"babble:id=0x181,remote=true,dlc=8,{window}",
                        f"babble:id=0x181,extended=true,dlc=8,data={forged_x},{window}",
                        f"babble:id=0x201,extended=true,dlc=4,data={disable},{window}")
    assert CODEC.message("DRIVE_RPDO1").dlc == 4
    assert run.code == 0 and run.summary["run"]["outcome"] == "completed", run.stderr[-2000:]
    frames = {"short": dict(can_id=0x181, dlc=2), "remote": dict(can_id=0x181, remote=True),
              "x": dict(can_id=0x181, extended=True), "off": dict(can_id=0x201, extended=True)}
    sent = {k: run.frames(**f) for k, f in frames.items()}
    heard = {k: run.frames(**f, heard=True) for k, f in frames.items()}
    # every kind reached the nodes while they listened (how many: the babble's wall time
    # against the run's, which a loaded machine stretches: judged below against the counts)
    assert all(n > 0 for n in heard.values()), heard
    assert run.faults["injected"]["babbler"] == {"babble": sum(sent.values())}
    # counted by kind at the node they were sent to (each node's bus drops its own IDs)
    assert set(run.faults["rejected_frames"]["controller"]) == {"malformed", "remote",
                                                                 "extended"}
    assert set(run.faults["rejected_frames"]["drive"]) == {"extended"}
    for frame, node, kind in (("short", "controller", "malformed"),
                              ("remote", "controller", "remote"),
                              ("x", "controller", "extended"), ("off", "drive", "extended")):
        assert heard[frame] <= run.rejected(node, kind) <= sent[frame], frame
    texts = [e["text"] for e in run.events("controller", "frame_rejected")]
    assert "malformed: DRIVE_TPDO1: data is 2 bytes, expected 8" in texts
    assert {"remote: 0x181", "extended: 0x181"} <= set(texts)
    # the first ten of each kind are events
    assert len(texts) == sum(min(10, n) for n in run.faults["rejected_frames"]["controller"]
                             .values())
    assert [e["text"] for e in run.events("drive", "frame_rejected")][0] == "extended: 0x201"
    # never used: the law never saw x = 5 m, the drive was never disabled, nothing changed
    assert np.max(run.table("controller")["x_meas"]) < 1.0
    drive = run.table("drive")
    assert len(drive) == 2000 and np.all((drive["statusword"].astype(int) & 0x6F) == OP_ENABLED)
    assert_same_signals(run, clean)


@needs_udp
def test_a_flood_of_unknown_and_malformed_frames_changes_nothing(tmp_path, clean):
    """5 kHz of frames for 1.5 s: random bytes at an unknown ID, and frames of the wrong
    length at the encoder's TPDO and the drive's RPDO. The babble runs on wall time: how many
    frames fall in the run depends on how fast the machine runs it, so the counts are judged
    against the frames the CAN log shows; the babbler's rate is a benchmark row (crane-hil
    bench faults: babbler)."""
    run = crane_hil_run(tmp_path, "flood", "babble:id=0x123,rate_hz=2500,end_s=1.5",
                        "babble:id=0x182,rate_hz=1250,dlc=8,seed=1,end_s=1.5",
                        "babble:id=0x201,rate_hz=1250,dlc=3,seed=2,end_s=1.5")
    assert run.code == 0 and run.summary["run"]["outcome"] == "completed", run.stderr[-2000:]
    c, f = run.summary["control"], clean.summary["control"]
    print(f"rms error clean {f['rms_error_m'] * 1e3:.4f} mm, flood {c['rms_error_m'] * 1e3:.4f}"
          f" mm; {run.faults['injected']['babbler']['babble']} frames babbled")
    for key in ("rms_error_m", "max_abs_error_after_settle_m", "peak_command_n", "energy_j"):
        assert c[key] == pytest.approx(f[key], rel=0.05), key
    assert_same_signals(run, clean)  # lockstep: not only within 5 %, equal
    frames = {"unknown": dict(can_id=0x123), "enc": dict(can_id=0x182, dlc=8),
              "rpdo": dict(can_id=0x201, dlc=3)}
    sent = {k: run.frames(**f) for k, f in frames.items()}
    heard = {k: run.frames(**f, heard=True) for k, f in frames.items()}
    assert sum(sent.values()) == run.faults["injected"]["babbler"]["babble"]
    assert all(n > 0 for n in heard.values()), heard  # every kind reached the nodes
    assert set(run.faults["rejected_frames"]["controller"]) == {"unknown_id", "malformed"}
    assert set(run.faults["rejected_frames"]["drive"]) == {"unknown_id", "malformed"}
    for frame, node, kind in (("unknown", "controller", "unknown_id"),
                              ("unknown", "drive", "unknown_id"),
                              ("enc", "controller", "malformed"),
                              ("rpdo", "drive", "malformed")):
        assert heard[frame] <= run.rejected(node, kind) <= sent[frame], (frame, node)


@needs_udp
def test_duplicated_and_second_source_syncs_never_step_the_plant(tmp_path, clean):
    """Every SYNC twice, and a second source's SYNCs without a counter and with one out of
    1..240: the drive counts them and steps each slot once; the signals are not shifted."""
    run = crane_hil_run(tmp_path, "syncs", "duplicate:ids=0x80",
                        "babble:id=0x080,dlc=0,rate_hz=200,end_s=1.0",
                        "babble:id=0x080,dlc=1,data=0xf5,rate_hz=200,end_s=1.0")
    assert run.code == 0 and run.summary["run"]["outcome"] == "completed", run.stderr[-2000:]
    assert_same_signals(run, clean)
    faults = run.faults
    duplicates = faults["injected"]["drive"]["duplicate"]
    plain, wrong = run.frames(0x080, dlc=0), run.frames(0x080, data=b"\xf5")
    heard = run.frames(0x080, dlc=0, heard=True), run.frames(0x080, data=b"\xf5", heard=True)
    # every master SYNC of the 2000 cycles (and the enable's) twice, and babble of both
    # kinds reached the drive while it listened (how much: the babble's wall time)
    assert duplicates > 2000 and min(heard) > 0
    assert faults["injected"]["babbler"]["babble"] == plain + wrong
    kinds = [e["kind"] for e in run.events("drive") if e["kind"].startswith("sync_")]
    # the babbled SYNCs are duplicated too: every copy is refused
    assert 2 * heard[0] <= kinds.count("sync_other_source") <= 2 * plain
    assert 2 * heard[1] <= kinds.count("sync_invalid") <= 2 * wrong
    masters = duplicates - (kinds.count("sync_other_source") + kinds.count("sync_invalid")) // 2
    # (the last duplicate of the master's SYNCs may come after the drive has stopped)
    assert masters - 1 <= kinds.count("sync_repeated") <= masters
    assert faults["rejected_syncs"] == len(kinds) and faults["lost_syncs"] == 0
    assert np.array_equal(run.table("drive")["seq"], np.arange(2000))


@needs_udp
def test_a_second_masters_syncs_with_a_counter_of_their_own_never_step_the_plant(tmp_path,
                                                                                 clean):
    """A second master's SYNCs carry a counter that is now behind the master's (an old SYNC:
    counter - 1, - 2, ...), now ahead: behind ones are refused, and one ahead used to be
    taken for lost slots (the plant jumped) and then to lock the master's SYNCs out. One with
    the master's next counter before its RPDO takes the slot: the master's SYNC after its
    RPDO tells it (sync_slot_taken), and the run is failed, no longer completed."""
    run = crane_hil_run(tmp_path, "second", "babble:id=0x080,dlc=1,data=0x05,rate_hz=200,"
                                            "end_s=1.0")
    faults = run.faults
    slots_taken = faults["sync_slots_taken"]
    assert (run.code, run.summary["run"]["outcome"]) == (
        (1, "failed") if slots_taken else (0, "completed")), run.stderr[-2000:]
    sent, heard = (run.frames(0x080, data=b"\x05", heard=h) for h in (False, True))
    assert faults["injected"]["babbler"]["babble"] >= sent - 2 * 9  # (the master's 5s: 8-9)
    assert faults["lost_syncs"] == 0
    assert np.array_equal(run.table("drive")["seq"], np.arange(2000))  # no slot stepped twice
    texts = [e["text"] for e in run.events("drive") if e["kind"].startswith("sync_")]
    # behind the master's (5 after 6 .. 124 of 240: an old SYNC) refused: which ones come
    # depends on where the babble falls in the cycles
    behind = [t for t in texts if t.startswith("SYNC counter 5 after ")
              and 5 < int(t.split()[4].rstrip(":")) < 5 + 240 // 2]
    assert behind and all("ignored" in t for t in behind)
    # a jump ahead (5 after 2..4) is never taken: no lost slots above. Whether one comes
    # depends on where the 200 Hz babble falls in the cycles (tests/test_sync.py has each)
    jumps = sum("before the RPDO of its slot" in t for t in texts)
    # the slots a second master's SYNC took (the master's own 5 after it is a repeat)
    taken = sum(t.startswith("SYNC counter 5 after 5:") for t in texts)
    # each of the second master's SYNCs is refused, or (when it comes with the master's next
    # counter) the master's own SYNC after it is: one refusal each
    babbled = faults["injected"]["babbler"]["babble"]
    assert babbled - (sent - heard) <= faults["rejected_syncs"] <= babbled
    c, f = run.summary["control"], clean.summary["control"]
    misses = run.summary["timing"]["deadline_misses"]
    print(f"rms error clean {f['rms_error_m'] * 1e3:.6f} mm, second master "
          f"{c['rms_error_m'] * 1e3:.6f} mm; deadline misses {misses}, slots taken by the "
          f"second master {len(slots_taken)} (of {taken} repeats of 5), jumps refused {jumps}; "
          f"{run.summary['run']['outcome']}: {run.summary['run']['reason']}")
    # each slot taken is a deadline miss of the drive, and each miss a slot taken
    assert len(slots_taken) == misses
    # a SYNC of the second master that comes with the master's next counter before the RPDO
    # of the slot takes the slot (as on a real bus): that slot keeps the force before (a
    # deadline miss); nothing else changes: up to the first miss the plant is the clean
    # run's bit for bit, and each missed slot holds the force of the slot before
    assert misses <= taken
    drive, drive_clean = run.table("drive"), clean.table("drive")
    missed = np.flatnonzero(~drive["rpdo_on_time"].astype(bool))
    assert len(missed) == misses
    first = missed[0] if misses else len(drive["seq"])
    for col in ("x", "phi", "force_applied"):
        assert np.array_equal(drive[col][:first], drive_clean[col][:first]), col
    assert all(drive["force_applied"][k] == drive["force_applied"][k - 1] for k in missed)
    # a force held for a slot where the sliding-mode law switches moves the RMS error by up
    # to ~1e-3 (seen: 8e-4 for one miss)
    assert c["rms_error_m"] == pytest.approx(f["rms_error_m"], rel=1e-4 if not misses else 1e-2)


LOSSY = SHORT + "master: {lockstep_rx_timeout_s: 0.05}\n"  # a lost TPDO costs 50 ms of wall


def drops(run: Run, node: str) -> dict[int, int]:
    """Frames the node's bus dropped, by CAN ID (one event each)."""
    out: dict[int, int] = {}
    for e in run.events(node, "fault_drop"):
        can_id = int(e["text"].split()[0], 16)
        out[can_id] = out.get(can_id, 0) + 1
    return out


# the frames of the cycle: only they draw from the drops' random streams, so the same frames
# are lost in every run (heartbeats, on the wall clock, would shift the streams by run speed)
CYCLIC = "ids=0x080+0x181+0x182+0x201"


@needs_udp
def test_one_percent_loss_completes_and_both_sides_count_it(tmp_path, clean):
    run = crane_hil_run(tmp_path, "loss", f"drop:{CYCLIC},probability=0.01,end_s=1.5",
                        scenario=LOSSY)
    assert run.code == 0 and run.summary["run"]["outcome"] == "completed", run.stderr[-2000:]
    faults, timing = run.faults, run.summary["timing"]
    at_ctrl, at_drive = drops(run, "controller"), drops(run, "drive")
    assert faults["injected"]["controller"] == {"drop": sum(at_ctrl.values())}
    assert faults["injected"]["drive"] == {"drop": sum(at_drive.values())}
    tpdos = at_ctrl.get(0x181, 0) + at_ctrl.get(0x182, 0)
    syncs, rpdos = at_drive.get(0x080, 0), at_drive.get(0x201, 0)
    held = len(run.events("drive", "sync_held"))
    print(f"dropped: {tpdos} TPDOs at the controller, {syncs} SYNCs and {rpdos} RPDOs at the "
          f"drive; missing TPDOs {timing['missing_tpdos']}, lost SYNC slots "
          f"{faults['lost_syncs']} ({held} SYNCs held for the next), deadline misses "
          f"{timing['deadline_misses']}, stale TPDOs {timing['stale_frames']}")
    assert tpdos >= 10 and syncs >= 5 and rpdos >= 5
    # the drive: a lost SYNC is a lost slot, a lost RPDO a deadline miss (unless the next
    # SYNC was lost too); the controller: a lost TPDO is missing, and so are both TPDOs of a
    # SYNC lost or held (a SYNC after a lost one waits for the next); a machine stall of
    # more than lockstep_rx_timeout_s makes a TPDO missing that comes later, stale (or
    # never, after the last cycle)
    assert syncs <= faults["lost_syncs"] <= syncs + faults["rejected_syncs"]
    assert rpdos - syncs <= timing["deadline_misses"] <= rpdos
    expected = tpdos + 2 * (syncs + held)
    assert expected <= timing["missing_tpdos"] <= expected + timing["stale_frames"] + 2
    c, f = run.summary["control"], clean.summary["control"]
    print(f"rms error clean {f['rms_error_m'] * 1e3:.4f} mm, 1 % loss "
          f"{c['rms_error_m'] * 1e3:.4f} mm; max error after settle "
          f"{f['max_abs_error_after_settle_m'] * 1e3:.3f} / "
          f"{c['max_abs_error_after_settle_m'] * 1e3:.3f} mm")
    assert c["all_finite"] and not c["diverged"]
    assert c["rms_error_m"] <= 1.2 * f["rms_error_m"]
    assert c["max_abs_error_after_settle_m"] <= 2 * f["max_abs_error_after_settle_m"] + 1e-3


def peak_after_start(run: Run, column: str, t_s: float = 0.1) -> float:
    """max |column| of the controller's rows from t_s on (the start-up transient left out:
    sigma(0) = -2 asks for 2.6 kN)."""
    table = run.table("controller")
    return float(np.nanmax(np.abs(table[column][table["t"] >= t_s])))


@needs_udp
def test_missing_tpdos_do_not_make_the_law_differentiate_a_jump(tmp_path, clean):
    """Bursts of lost drive TPDOs: the law used to take the held position as a new sample
    (a velocity of 0, then of several samples in one period) and spike."""
    run = crane_hil_run(tmp_path, "holes", "drop:ids=0x181,probability=0.01,burst=4,end_s=1.5",
                        scenario=LOSSY)
    assert run.code == 0 and run.summary["run"]["outcome"] == "completed", run.stderr[-2000:]
    lost = drops(run, "controller").get(0x181, 0)
    missing = run.summary["timing"]["missing_tpdos"]
    # (more missing than lost: a machine stall beyond lockstep_rx_timeout_s, its TPDO stale)
    assert lost >= 20 and lost <= missing <= lost + run.summary["timing"]["stale_frames"] + 2
    c, f = run.summary["control"], clean.summary["control"]
    peaks = {name: (peak_after_start(clean, column), peak_after_start(run, column))
             for name, column in (("command [N]", "force_cmd"), ("sigma_dot [1/s]", "sigma_dot"),
                                  ("x_dot estimate [m/s]", "x_dot_est"))}
    print(f"{lost} drive TPDOs lost, {missing} missing; peak command {f['peak_command_n']:.0f} N clean, "
          f"{c['peak_command_n']:.0f} N with them; after 0.1 s (clean, lost): "
          + ", ".join(f"{k} {a:.4g} / {b:.4g}" for k, (a, b) in peaks.items()))
    # the estimates see no jump (before the fix: 605 1/s and 3.5 m/s, a peak of 4.3 kN); the
    # command corrects what the trolley did in the gap, it does not spike
    assert c["peak_command_n"] <= 1.05 * f["peak_command_n"]
    assert peaks["sigma_dot [1/s]"][1] <= 1.5 * peaks["sigma_dot [1/s]"][0]
    assert peaks["x_dot estimate [m/s]"][1] <= 1.5 * peaks["x_dot estimate [m/s]"][0]
    assert peaks["command [N]"][1] <= 3 * peaks["command [N]"][0]
    assert c["rms_error_m"] == pytest.approx(f["rms_error_m"], rel=0.02)


# -- the summary of a run that went wrong: hand-made run directories ------------------------

def summarise(directory: Path, **columns: np.ndarray) -> dict:
    """hil_summary of a 1 s run of 1000 cycles at rest, on its reference, every other value 0,
    but the ``columns`` given (drive: x, ...; controller: force_cmd, ...)."""
    from hil.config.scenario import RunParams, Scenario
    from hil.rundir.files import write_node
    from hil.rundir.schema import CONTROLLER, DRIVE, Table
    from hil.rundir.summary import hil_summary

    n = 1000
    for node, schema in (("drive", DRIVE), ("controller", CONTROLLER)):
        table = Table(schema, np.zeros((n, len(schema.columns))))
        table["seq"][:] = np.arange(n)
        table["t"][:] = table["wall"][:] = np.arange(n) * 1e-3
        for name, values in columns.items():
            if name in schema.columns and (node == "drive") == (name in ("x", "phi")):
                table[name][:] = values
        counters = {"outcome": "completed", "final": True} if node == "controller" else {}
        write_node(directory, node, table, [], counters)
    return hil_summary(directory, Scenario(run=RunParams(duration_s=1.0, settle_time_s=0.5)),
                       mode="lockstep", bus="test", wall_s=1.0, failures=[])[1]


def test_a_value_that_is_nan_or_a_loop_that_diverged_fails_the_run(tmp_path):
    # (data that end before run.settle_time_s: tests/test_stream.py)
    ok = summarise(tmp_path / "ok")
    assert ok["run"]["outcome"] == "completed" and ok["control"]["all_finite"]
    x = np.zeros(1000)
    x[500] = np.nan  # one row of the drive's table
    s = summarise(tmp_path / "nan", x=x)
    assert s["control"]["all_finite"] is False
    assert (s["run"]["outcome"], s["run"]["reason"]) == ("failed",
                                                         "a value became NaN or infinite")
    command = np.zeros(1000)
    command[-1] = np.inf
    assert summarise(tmp_path / "inf", force_cmd=command)["control"]["all_finite"] is False
    x = np.linspace(0.0, 12.0, 1000)  # 12 m away from the reference
    s = summarise(tmp_path / "away", x=x)
    assert s["control"]["diverged"] is True and s["control"]["all_finite"] is True
    assert s["run"]["outcome"] == "failed" and "diverged" in s["run"]["reason"]
    phi = np.full(1000, 1.7)  # the rope past horizontal
    assert summarise(tmp_path / "over", phi=phi)["control"]["diverged"] is True


# -- drive.delay_cycles in a HIL run -------------------------------------------------------

def test_lockstep_hil_with_a_delay_of_two_cycles_equals_mil_with_it(tmp_path, crane_fmu):
    from hil.bus.transport import resolve_bus
    from hil.config.scenario import RunParams, Scenario
    from hil.errors import ConfigError
    from hil.runs.mil import run_mil
    from hil.runs.orchestrator import run_hil

    sc = Scenario(name="delay", run=RunParams(duration_s=1.0, settle_time_s=0.5))

    def delayed(cycles):
        return replace(sc, drive=replace(sc.drive, delay_cycles=cycles))

    hil = run_hil(delayed(2), resolve_bus("virtual"), "lockstep", tmp_path / "two",
                  record=False)
    assert hil.outcome == "completed"
    two, one, none = (run_mil(delayed(d), crane_fmu).signals for d in (2, 1, 0))
    for column in hil.signals.columns:
        assert np.array_equal(hil.signals[column], two[column]), column
    assert not np.array_equal(two["x"], one["x"]) and not np.array_equal(two["x"], none["x"])
    with pytest.raises(ConfigError, match=r"drive.delay_cycles \(=0\) must be >= 1 in a HIL"):
        run_hil(delayed(0), resolve_bus("virtual"), "lockstep", tmp_path / "none")
