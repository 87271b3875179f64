"""Interrupted runs keep everything: Ctrl-C and SIGTERM of ``crane-hil run`` stop both nodes
in order (the drive ends in Quick stop), every file is flushed and readable and the summary
says ``interrupted``; nothing is left running, no network namespace is left. After a SIGKILL
of the orchestrator its children die with it, and the next run deletes the namespace it
left. A clean real-time run ends without a watchdog trip."""

import itertools
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from hil.bus import netns
from hil.bus.canlog import read_log
from hil.bus.codec import FrameCodec
from hil.bus.netns import PrivateNetns, delete_stale, list_namespaces, stale_namespaces
from hil.bus.transport import resolve_bus
from hil.config.scenario import load_scenario
from hil.canopen.cia402 import DISABLE_VOLTAGE, ENABLE_OPERATION, QUICK_STOP, State, \
    state_from_statusword
from hil.recording.rrd import read_recording, rerun_cli, rerun_env
from hil.rundir.files import read_node, read_signals, read_summary
from hil.rundir.schema import RunDir
from hil.runs.orchestrator import run_hil
from conftest import network_variant

ROOT = Path(__file__).resolve().parents[1]
UDP = pytest.mark.skipif(os.geteuid() != 0 or not shutil.which("ip"),
                         reason="needs root and iproute2 for the private network namespace")
# not about watchdogs: a stall of this loaded machine must not end the run before the signal
SCENARIO = ("name: interrupt\nrun: {{duration_s: {duration_s}, settle_time_s: 1.0}}\n"
            "drive: {{watchdog_cycles: 1000}}\nmaster: {{watchdog_cycles: 1000}}\nnetwork: ")
# how long a run lasts: 8 s in real time; lockstep (3,000-5,000 cycles/s) is given 40 s of
# scenario, 8-13 s of wall time, so that the signal that follows its first 1000 rows always
# comes mid-run
DURATION_S = {"realtime": 8.0, "lockstep": 40.0}

_RUNS: list[subprocess.Popen] = []


@pytest.fixture(autouse=True)
def no_run_left():
    """A test that fails mid-run does not leave its run going (its children die with it)."""
    yield
    while _RUNS:
        proc = _RUNS.pop()
        if proc.poll() is None:
            proc.kill()
            proc.communicate()


def _start(tmp_path: Path, mode: str = "realtime", *extra: str) -> tuple[subprocess.Popen, Path]:
    cfg, out = tmp_path / "sc.yaml", tmp_path / "run"
    cfg.write_text(SCENARIO.format(duration_s=DURATION_S[mode])
                   + str(network_variant(tmp_path, heartbeat_ms=1000)) + "\n")
    proc = subprocess.Popen([sys.executable, "-m", "hil.cli", "run", str(cfg), "--out",
                             str(out), "--bus", "udp_multicast", "--mode", mode, *extra],
                            cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    _RUNS.append(proc)
    return proc, out


def _wait_for_rows(proc: subprocess.Popen, out: Path, rows: int) -> None:
    """Until the controller's table (streamed in blocks of 1000 rows or 0.5 s) has ``rows``."""
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        if (out / "controller.arrow").exists():
            table = read_node(out, "controller").table
            if table is not None and len(table) >= rows:
                return
        if proc.poll() is not None:
            pytest.fail(f"the run ended first (exit {proc.returncode}): {proc.stderr.read()}")
        time.sleep(0.05)
    pytest.fail("the run never got that far")


def _processes_of(out: Path) -> list[str]:
    """The command lines of the processes that name ``out`` (nodes, writers, recorders)."""
    found = []
    for path in Path("/proc").glob("[0-9]*/cmdline"):
        try:
            args = path.read_bytes().split(b"\0")
        except OSError:
            continue
        if int(path.parent.name) != os.getpid() and any(str(out).encode() in a for a in args):
            found.append(b" ".join(args).decode(errors="replace"))
    return found


def _nothing_left(proc: subprocess.Popen, out: Path, within_s: float = 5.0) -> None:
    """No process of the run after ``within_s``, no namespace of its pid."""
    t0 = time.monotonic()
    while _processes_of(out) and time.monotonic() - t0 < within_s:
        time.sleep(0.05)
    assert not _processes_of(out), f"left running: {_processes_of(out)}"
    assert not [n for n in list_namespaces() if netns.creator_pid(n) == proc.pid]


def _readable(out: Path) -> dict:
    """Every file the run wrote, read back with the readers the project uses; the summary."""
    summary = read_summary(out / "summary.json")
    signals = read_signals(out / "signals.csv")
    t = signals["t"]
    assert signals.columns[0] == "t" and np.all(np.diff(t[np.isfinite(t)]) > 0)
    for node in ("drive", "controller"):
        if (out / f"{node}.arrow").exists():
            output = read_node(out, node)
            assert output.complete and output.counters["final"], node
    if (out / "frames.blf").exists():
        read_log(out / "frames.blf")  # python-can's BLFReader, to the end of the file
    assert not (out / "recording.rrd").exists()  # the nodes' files are not merged
    if files := RunDir(out).recordings():
        read_recording(files)  # rerun.chunk's reader
        for path in files:
            verify = subprocess.run([rerun_cli(), "rrd", "verify", str(path)],
                                    capture_output=True, text=True, env=rerun_env(), timeout=60)
            assert verify.returncode == 0, verify.stderr
    return summary


@UDP
@pytest.mark.parametrize("signame, mode", [("SIGINT", "realtime"), ("SIGTERM", "realtime"),
                                           ("SIGTERM", "lockstep")])
def test_a_signal_mid_run_stops_both_nodes_in_order_and_keeps_every_file(tmp_path, signame,
                                                                        mode):
    rows = 3000 if mode == "realtime" else 1000  # about 3 s into a real-time run
    proc, out = _start(tmp_path, mode)
    _wait_for_rows(proc, out, rows)
    sent = time.monotonic()
    proc.send_signal(getattr(signal, signame))
    stdout, stderr = proc.communicate(timeout=60)
    print(f"{signame}: the orchestrator ended {time.monotonic() - sent:.2f} s after it")
    assert proc.returncode == 130, stderr
    assert stderr.strip().splitlines()[-1].startswith(
        f"error: interrupted: stopped by {signame} after ")
    assert "wrote " in stdout and "drive.rrd, controller.rrd" in stdout
    _nothing_left(proc, out)
    s = _readable(out)
    run = s["run"]
    assert run["outcome"] == "interrupted" and signame in run["reason"]
    assert rows <= run["cycles"] < run["expected_cycles"] == round(DURATION_S[mode] * 1000)
    assert s["faults"]["watchdog_trips"] == 0 and s["faults"]["emcy"] == []
    ctrl, drive = read_node(out, "controller"), read_node(out, "drive")
    assert ctrl.counters["outcome"] == "interrupted" and len(ctrl.table) == run["cycles"]
    texts = [e["text"] for e in ctrl.events]
    assert any(t.startswith("stop requested at t = ") for t in texts)
    assert texts[-2:] == ["stop: drive reports QUICK_STOP_ACTIVE",
                          "stop: drive reports SWITCH_ON_DISABLED"]
    # the drive's rows: enabled up to the signal, then Quick stop with no force, then disabled
    states = [state_from_statusword(int(sw)) for sw in drive.table["statusword"]]
    enabled = states.index(State.QUICK_STOP_ACTIVE)
    assert set(states[:enabled]) == {State.OPERATION_ENABLED}
    stop = states[enabled:]
    quick = stop.count(State.QUICK_STOP_ACTIVE)
    assert stop == [State.QUICK_STOP_ACTIVE] * quick + [State.SWITCH_ON_DISABLED] * (
        len(stop) - quick) and quick < len(stop) <= 10, stop
    assert np.all(drive.table["force_applied"][enabled:] == 0.0)
    # on the bus: the last Enable operation, Quick stop, Disable voltage, NMT pre-operational
    codec = FrameCodec.from_dbc()
    rpdo = codec.message("DRIVE_RPDO1")
    frames = read_log(out / "frames.blf")
    words = [rpdo.decode_values(bytes(f.data))["controlword"] for f in frames
             if f.arbitration_id == rpdo.frame_id]
    ends = [w for i, w in enumerate(words) if i == 0 or w != words[i - 1]]
    assert ends[-3:] == [ENABLE_OPERATION, QUICK_STOP, DISABLE_VOLTAGE]
    assert (frames[-1].arbitration_id, bytes(frames[-1].data)) == (0x000, bytes((0x80, 0)))
    rec = read_recording(RunDir(out).recordings())
    assert len(rec["/plant/x"]["cycle"]) == len(drive.table)
    assert len(rec["/controller/force_cmd"]["cycle"]) == len(ctrl.table)


@UDP
def _catches_sigterm(pid: int) -> bool:
    """Whether the process has a handler for SIGTERM (SigCgt of /proc/PID/status)."""
    status = Path(f"/proc/{pid}/status").read_text()
    caught = int(next(ln.split()[1] for ln in status.splitlines() if ln.startswith("SigCgt")), 16)
    return bool(caught >> (signal.SIGTERM - 1) & 1)


@pytest.mark.parametrize("when", ["as soon as it handles signals", "while the drive starts"])
def test_a_signal_during_the_start_up_ends_truthfully(tmp_path, when):
    """Nothing more is started, the drive is never enabled; the files there are readable.
    (Early: once crane-hil handles SIGTERM, not a fixed 0.3 s after the start: on a loaded
    machine its imports took longer, and SIGTERM killed it before it could handle it.)"""
    proc, out = _start(tmp_path)
    deadline = time.monotonic() + 60
    if when == "while the drive starts":  # the logger is up: the drive was just started
        while not (out / "drive.stderr").exists() and time.monotonic() < deadline:
            time.sleep(0.01)
    else:
        while not _catches_sigterm(proc.pid) and time.monotonic() < deadline:
            time.sleep(0.01)
    proc.send_signal(signal.SIGTERM)
    stdout, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 130, stderr
    assert stderr.strip().splitlines()[-1].startswith("error: interrupted")
    _nothing_left(proc, out)
    if when == "as soon as it handles signals" and not (out / "summary.json").exists():
        assert not (out / "signals.csv").exists()  # stopped before the run: nothing written
        return
    s = _readable(out)
    assert (s["run"]["outcome"], s["run"]["reason"]) == (
        "interrupted", "stopped by SIGTERM during the start-up, before time zero")
    assert s["run"]["cycles"] == 0 and s["run"]["failures"] == []
    assert not read_node(out, "controller").table  # no cycle ran
    if when == "while the drive starts":
        assert not (out / "controller.stderr").exists()  # not started after the signal
    assert not any(e["kind"] == "start" for e in read_node(out, "drive").events)
    for name in ("summary.json", "signals.csv", "frames.blf"):
        assert (name in stdout) == (out / name).exists(), name  # "wrote" says what is there
    for path in (out / "drive.rrd", out / "controller.rrd"):  # those that hold a recording
        assert (path.name in stdout) == (path in RunDir(out).recordings()), path.name


def test_a_signal_that_lands_inside_generated_code_still_ends_the_run_with_130(tmp_path):
    """As SIGTERM did 1 fresh-clone run in 3, when it came while a dataclass was being made
    (its methods are generated source run by exec()): had the signal raised there, Python
    run as ``python -m`` (as the tests and the orchestrator start it) would end by SIGINT
    (exit -2) although the command returned 130. Here the signal comes inside an exec()
    while the config is read, every time."""
    cfg, out = tmp_path / "sc.yaml", tmp_path / "run"
    cfg.write_text("name: interrupt\nrun: {duration_s: 2.0, settle_time_s: 1.0}\n")
    (tmp_path / "signal_in_exec.py").write_text(
        "import sys\nimport hil.cli.run as run\nread = run.load_scenario\n\n\n"
        "def load_scenario(args):\n"
        "    exec('import os, signal\\nos.kill(os.getpid(), signal.SIGTERM)\\n'\n"
        "         'for _ in range(100000): pass\\n')\n"
        "    return read(args)\n\n\n"
        "run.load_scenario = load_scenario\n"
        "from hil.cli import main\n"
        f"sys.exit(main(['run', {str(cfg)!r}, '--out', {str(out)!r}, '--bus', 'virtual']))\n")
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(tmp_path), str(ROOT)]))
    proc = subprocess.run([sys.executable, "-m", "signal_in_exec"], cwd=ROOT, env=env,
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 130, proc.stderr
    assert proc.stderr.strip().splitlines()[-1] == "error: interrupted"
    assert not out.exists()  # stopped before the run directory was touched


def test_a_signal_that_comes_while_the_stop_events_lock_is_held_still_stops_the_node():
    """As when a burst of SIGTERMs comes (a logger orphaned by a SIGKILL of its run got four,
    nested): the handler runs inside the code it interrupted, here one that holds the stop
    event's lock (``stop.wait()``, or the handler of the signal before in ``stop.set()``)."""
    child = ("import signal, threading\nfrom hil.runs.processes import stop_on_signals\n"
             "stop = threading.Event()\nstop_on_signals(stop)\nwith stop._cond:\n"
             "    signal.getsignal(signal.SIGTERM)(signal.SIGTERM, None)\n"
             "print(stop.wait(10))\n")
    proc = subprocess.Popen([sys.executable, "-c", child], cwd=ROOT, stdout=subprocess.PIPE,
                            text=True)
    _RUNS.append(proc)
    try:
        out, _ = proc.communicate(timeout=15)
    except subprocess.TimeoutExpired:
        pytest.fail("the signal handler waited for the lock its own thread holds")
    assert (proc.returncode, out) == (0, "True\n")


def test_the_outcome_is_interrupted_only_if_the_signal_cut_the_run_short():
    from hil.rundir.outcome import run_outcome

    faults = {"watchdog_trips": 0, "drive_events": []}

    def outcome(ctrl, cycles):
        return run_outcome(ctrl, faults, [], "SIGINT", cycles, 2000, {}, 1e-3)

    assert outcome({"outcome": "interrupted", "final": True}, 1234) == (
        "interrupted", "stopped by SIGINT after 1.234 s")
    assert outcome({"outcome": "failed", "final": False}, 1234)[0] == "interrupted"  # killed
    assert outcome({}, 0) == ("interrupted",
                              "stopped by SIGINT during the start-up, before time zero")
    # the signal came after the controller had ended the run: it changed nothing of it
    assert outcome({"outcome": "completed", "final": True}, 2000) == ("completed", "")
    assert outcome({"outcome": "drive_fault", "reason": "EMCY", "final": True}, 900) == (
        "drive_fault", "EMCY")
    # without a signal: a tick skipped (the controller late) is no cycle missing
    done = {"outcome": "completed", "final": True, "skipped_ticks": 3}
    assert run_outcome(done, faults, [], "", 1997, 2000, {}, 1e-3) == ("completed", "")
    assert run_outcome(done, faults, [], "", 1996, 2000, {}, 1e-3)[0] == "failed"


@pytest.mark.parametrize("when", ["before the start-up", "before time zero"])
def test_a_stop_requested_before_time_zero_never_enables_the_drive(tmp_path, when):
    """The controller alone, on the virtual bus: stopped before it sends anything, or after
    it configured the drive, it ends interrupted and the drive never reaches time zero."""
    import threading
    from hil.bus.transport import BusConfig, open_bus
    from hil.runs.assembly import node_session
    sc = load_scenario(ROOT / "configs" / "paper_fig3.yaml")
    cfg = BusConfig(channel=f"stop-{os.getpid()}-{when}")
    with open_bus(cfg) as b_drive, open_bus(cfg) as b_ctrl, \
            node_session("drive", sc, b_drive, "lockstep", tmp_path) as drive, \
            node_session("controller", sc, b_ctrl, "lockstep", tmp_path) as ctrl:
        (thread := threading.Thread(target=drive.run, daemon=True)).start()
        if when == "before the start-up":
            ctrl.stop_requested.set()
        else:
            configure = ctrl.configure
            ctrl.configure = lambda: (configure(), ctrl.stop_requested.set())[0]
        rep = ctrl.run()
        drive.stop_event.set()
        thread.join(10)
    assert (rep.outcome, rep.reason) == ("interrupted", f"stopped by a signal {when}")
    assert not drive.started  # never enabled: no time zero
    assert (drive.report.sdo_requests > 0) == (when == "before time zero")  # configured


# -- a killed orchestrator: its namespace, deleted by the next run ---------------------------
def test_stale_namespaces_are_those_of_dead_runs_only():
    me = os.getpid()
    made = f"crane-hil-{me}-{10 ** 6}"
    netns._made.add(made)
    try:
        names = ["crane-hil-100-0", "crane-hil-200-3", made, f"crane-hil-{me}-7",
                 "crane-hil-x-1", "crane-hil-300", "other-300-0"]
        assert stale_namespaces(names, alive=lambda pid: pid == 200) == [
            "crane-hil-100-0", f"crane-hil-{me}-7"]  # our pid, but not ours: a dead run's
    finally:
        netns._made.discard(made)


def test_a_zombie_is_not_alive():
    child = subprocess.Popen(["sleep", "30"])
    assert netns.process_alive(child.pid)
    child.kill()
    deadline = time.monotonic() + 5
    while netns.process_alive(child.pid) and time.monotonic() < deadline:
        time.sleep(0.01)
    assert not netns.process_alive(child.pid) and Path(f"/proc/{child.pid}").exists()
    child.wait()
    assert not netns.process_alive(child.pid) and not netns.process_alive(-1)


@UDP
def test_a_live_runs_namespace_is_kept_a_dead_ones_deleted_our_pids_reused(monkeypatch):
    """A process that lives keeps its namespace; once it is gone, the next PrivateNetns
    deletes it. A namespace with this process's pid that it did not make (a dead run's: the
    pid was reused) is deleted too, so its name cannot collide ("File exists")."""
    owner = subprocess.Popen(["sleep", "60"])
    live = f"crane-hil-{owner.pid}-0"
    reused = f"crane-hil-{os.getpid()}-{10 ** 6}"
    try:
        for name in (live, reused):
            subprocess.run(["ip", "netns", "add", name], check=True)
        monkeypatch.setattr(netns, "_counter", itertools.count(10 ** 6))
        with PrivateNetns() as ns:  # the name the dead run left
            assert ns.name == reused and reused in ns.deleted and live not in ns.deleted
            assert live in list_namespaces()
            assert reused not in delete_stale()  # now this process's own
        assert reused not in list_namespaces()
        owner.kill()
        owner.wait()
        assert live in delete_stale() and live not in list_namespaces()
    finally:
        owner.kill()
        owner.wait()
        for name in (live, reused):
            subprocess.run(["ip", "netns", "delete", name], capture_output=True)


@UDP
def test_after_a_sigkill_of_the_orchestrator_nothing_is_left_once_the_next_run_ran(tmp_path):
    proc, out = _start(tmp_path, "realtime", "--no-recording")
    _wait_for_rows(proc, out, 500)
    stale = [n for n in list_namespaces() if netns.creator_pid(n) == proc.pid]
    assert len(stale) == 1
    proc.kill()
    proc.communicate(timeout=10)
    t0 = time.monotonic()
    while _processes_of(out) and time.monotonic() - t0 < 5:  # the children die with it
        time.sleep(0.05)
    assert not _processes_of(out), _processes_of(out)
    print(f"the children were gone {time.monotonic() - t0:.2f} s after the SIGKILL")
    assert stale[0] in list_namespaces()  # what the killed run could not delete
    cfg = tmp_path / "next.yaml"
    cfg.write_text("name: next\nrun: {duration_s: 0.3, settle_time_s: 0.1}\n")
    nxt = subprocess.run([sys.executable, "-m", "hil.cli", "run", str(cfg), "--out",
                          str(tmp_path / "next"), "--bus", "udp_multicast", "--mode", "lockstep",
                          "--no-recording"], cwd=ROOT, capture_output=True, text=True,
                         timeout=120)
    assert nxt.returncode == 0, nxt.stderr
    assert stale[0] not in list_namespaces()
    assert read_summary(tmp_path / "next" / "summary.json")["run"]["outcome"] == "completed"


# -- the end of a clean real-time run -------------------------------------------------------
def _stall_covers(machine: dict, t_s: float, watchdog_s: float) -> bool:
    """A gap of either node's loop of at least the watchdog time that ends at ``t_s`` or
    less than 50 ms before it: the machine stalled the loop there."""
    return any(g["length_ms"] / 1e3 >= watchdog_s and
               g["t_s"] <= t_s <= g["t_s"] + g["length_ms"] / 1e3 + 0.05
               for gaps in machine["gaps"].values() for g in gaps)


@UDP
def test_three_clean_realtime_runs_in_a_row_end_without_a_watchdog_trip(tmp_path):
    """The old bug: after the last SYNC more than 3 ms passed before the Quick stop, so every
    clean run ended with a watchdog trip and an EMCY in its last cycle. So in no run may the
    drive's watchdog trip or an EMCY come in the last 10 cycles, whatever the machine did.

    This machine is shared and loaded: a process can stall for longer than the watchdog time
    (3 ms) mid-run, and the drive then trips as it should. Such a trip counts only if the
    summary's machine section shows a gap of the loop of at least the watchdog time where it
    happened; any other trip fails the test. A run stopped so never reaches its end, so one
    more run is made for three that end cleanly (completed, no trip, no EMCY); a
    machine that stalls even those skips the test, saying so."""
    base = load_scenario(ROOT / "configs" / "paper_fig3.yaml")
    sc = replace(base, run=replace(base.run, duration_s=2.0, settle_time_s=1.0))
    period = sc.controller.period_s
    watchdog_s = sc.drive.watchdog_cycles * period
    end = sc.run.duration_s - 10 * period
    clean, stalled = 0, []
    for i in range(4):
        s = run_hil(sc, resolve_bus("udp_multicast"), "realtime", tmp_path / f"run{i}").summary
        ctrl = read_node(tmp_path / f"run{i}", "controller")
        late = ([e for e in s["faults"]["drive_events"] if e["t"] >= end]
                + [e for e in ctrl.events if e["kind"] == "emcy" and e["t"] >= end])
        assert not late, f"run {i}: the end of the loop tripped the watchdog: {late}"
        # the watchdogs: the drive's (no SYNC), the controller's (no TPDO from the drive)
        trips = ([e["t_s"] for e in s["machine"]["events"]
                  if e["text"].startswith("watchdog tripped")]
                 + [e["t"] for e in ctrl.events if e["kind"] == "master_watchdog"])
        if s["run"]["outcome"] == "completed":
            assert not trips and s["faults"]["watchdog_trips"] == 0
            assert s["faults"]["emcy"] == []
            assert s["run"]["cycles"] + s["timing"]["skipped_ticks"] == 2000
            clean += 1
        else:
            assert trips and all(_stall_covers(s["machine"], t, watchdog_s) for t in trips), \
                f"run {i}: {s['run']['reason']}, and no stall of the machine explains it: " + \
                json.dumps({"trips": trips, "gaps": s["machine"]["gaps"]})
            stalled.append(f"{s['run']['outcome']} at t = {min(trips):.3f} s")
        if clean == 3:
            break
    if clean < 3:
        pytest.skip(f"the machine stalled the loop mid-run in {len(stalled)} of {i + 1} runs "
                    f"({', '.join(stalled)}): {clean} clean ends")
