"""The HIL bench over CAN: the same integration tests on every transport available here.

virtual (threads, one process) and the private-namespace UDP multicast bus run on this
machine; socketcan runs where vcan0 exists (the ``socketcan`` tier, natively or in the QEMU
guest). The lockstep run must reproduce the MIL run of the same scenario bit for bit.
"""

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

from leaks import children

from hil.plant.effects import quantise
from hil.bus.canlog import read_log
from hil.bus.codec import FrameCodec
from hil.runs.mil import run_mil
from hil.rundir.files import read_node
from hil.rundir.schema import NODES, SIGNALS, RunDir
from hil.rundir.summary import summary_table
from hil.bus.netns import creator_pid, list_namespaces
from hil.runs.orchestrator import run_hil
from hil.config.scenario import load_scenario
from hil.bus.transport import BusConfig, resolve_bus
from conftest import network_variant
from vm import in_guest

ROOT = Path(__file__).resolve().parents[1]
CODEC = FrameCodec.from_dbc()
CYCLE_IDS = [CODEC.message(n).frame_id
             for n in ("SYNC", "DRIVE_TPDO1", "ENCODER_TPDO1", "DRIVE_RPDO1")]


def udp_usable() -> bool:
    return os.geteuid() == 0 and shutil.which("ip") is not None


def vcan0_usable() -> bool:
    import socket

    try:
        socket.socket(socket.AF_CAN, socket.SOCK_RAW, socket.CAN_RAW).close()
    except (AttributeError, OSError):
        return False
    return Path("/sys/class/net/vcan0").exists()


TRANSPORTS = [
    pytest.param("virtual", id="virtual"),
    pytest.param("udp_multicast", id="udp_multicast",
                 marks=pytest.mark.skipif(not udp_usable(), reason="needs root and iproute2 "
                                          "for the private network namespace")),
    pytest.param("socketcan", id="socketcan", marks=[
        pytest.mark.socketcan,
        pytest.mark.skipif(not vcan0_usable(), reason="no SocketCAN vcan0 on this kernel: "
                           "the socketcan tier runs these in a QEMU guest")]),
]




def _spawned(monkeypatch) -> set[int]:
    """This process and every process the test starts from now on (``subprocess.Popen``):
    the processes whose bench namespaces (``crane-hil-PID-N``) are the test's. A namespace
    whose creator is gone is not enough: another session's killed run leaves its namespace
    to the next run to delete (tests/test_interrupts.py does so on purpose), and a session
    in parallel took that for a leak of its own."""
    pids = {os.getpid()}
    init = subprocess.Popen.__init__

    def tracked(self, *args, **kwargs):
        init(self, *args, **kwargs)
        pids.add(self.pid)

    monkeypatch.setattr(subprocess.Popen, "__init__", tracked)
    return pids


@pytest.fixture(autouse=True)
def no_leaks(monkeypatch):
    """Fails a test that leaves a network namespace or a child process behind."""
    ns_before, kids_before = set(list_namespaces()), children()
    ours = _spawned(monkeypatch)
    yield
    leaked = {n for n in set(list_namespaces()) - ns_before if creator_pid(n) in ours}
    assert not leaked, f"a network namespace was leaked: {leaked}"
    deadline = time.monotonic() + 5
    while (children() - kids_before) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not (children() - kids_before), "a child process was leaked"


def scenario(name="paper_fig4", duration_s=2.0):
    s = load_scenario(ROOT / "configs" / f"{name}.yaml")
    return replace(s, run=replace(s.run, duration_s=duration_s,
                                  settle_time_s=min(s.run.settle_time_s, duration_s / 2)))


REFERENCE_LOG_ENV = "CRANE_HIL_REFERENCE_LOG"  # a UDP lockstep log made outside the guest
_LOCKSTEP: dict[str, tuple] = {}


# the paper scenarios, cut short (fig5 past its first payload change at 2 s), shorter in
# the emulated guest; paper_fig4 stays 2 s: its vcan0 log is compared with the host's
PAPER = ({"paper_fig3": 0.5, "paper_fig4": 2.0, "paper_fig5": 2.2} if in_guest() else
         {"paper_fig3": 1.0, "paper_fig4": 2.0, "paper_fig5": 2.6})


def guest_margins(sc, directory: Path):
    """The scenario with the margins a lockstep run needs in the emulated guest, else as it
    is. Lockstep judges no timing, but three limits guard it against a lost node in wall
    time: the master's heartbeat consumer (300 ms: 3 x the nodes' 100 ms), the master's limit
    without any TPDO (1 s, or that consumer time if longer: ``hil.control.timing``) and the
    drive's no-SYNC watchdog (2 s, ``drive.lockstep_sync_timeout_s``). The guest runs 15 to
    50 times slower than the host (a lockstep cycle about 50 ms, gaps up to 500 ms) and
    stalls as a whole when the host is busy: vcan0 lockstep runs of fig. 4 ended node_lost,
    "no TPDO from the plant for 1.2 s" (1 of 4 tier runs in CI) and "heartbeat of encoder
    (node 2) lost: none for 304 ms", their rows up to then equal to MIL's. A stall of 10 s is
    a hang: the consumer time becomes 10 s (multiplier 100), which the no-TPDO limit
    follows, and the no-SYNC watchdog 30 s. None of these changes a frame on the bus (the
    consumer's side only), so the vcan0 log still equals the host's."""
    if not in_guest():
        return sc
    return replace(sc, network=str(network_variant(directory, multiplier=100)),
                   drive=replace(sc.drive, lockstep_sync_timeout_s=30.0))


def lockstep_run(transport: str, tmp_path_factory, name: str = "paper_fig4"):
    """The lockstep run of a paper scenario on a transport, made once per session (the guest
    is slow: the MIL check and the log comparison share the vcan0 run)."""
    if (transport, name) not in _LOCKSTEP:
        out = tmp_path_factory.mktemp(f"lockstep-{transport}-{name}")
        sc = guest_margins(scenario(name, PAPER[name]),
                           tmp_path_factory.mktemp(f"network-{transport}-{name}"))
        run = run_hil(sc, resolve_bus(transport), "lockstep", out)
        _LOCKSTEP[transport, name] = (run, out)
    return _LOCKSTEP[transport, name]


@pytest.mark.parametrize("name", PAPER)
@pytest.mark.parametrize("transport", TRANSPORTS)
def test_lockstep_reproduces_mil_and_logs_every_frame(transport, name, crane_fmu,
                                                      tmp_path_factory):
    bus = resolve_bus(transport)
    sc = scenario(name, PAPER[name])
    mil = run_mil(sc, crane_fmu)
    hil, tmp_path = lockstep_run(transport, tmp_path_factory, name)
    assert hil.signals.array.shape == mil.signals.array.shape
    assert hil.signals.columns == mil.signals.columns == SIGNALS.columns
    s = hil.summary
    for name in SIGNALS.columns:  # a difference names its first row and the run's faults
        bad = np.flatnonzero(hil.signals[name] != mil.signals[name])
        if len(bad):  # in full (pytest cuts an assertion's message): captured, shown on failure
            print(json.dumps({k: s[k] for k in ("run", "timing", "faults")}, indent=1,
                             default=str))
        assert not len(bad), (name, "first differing row", int(bad[0]), "of", len(bad),
                              s["run"], s["timing"], s["faults"])
    assert s["run"]["mode"] == "lockstep" and s["run"]["bus"] == bus.name
    assert s["timing"]["deadline_misses"] == 0 and s["timing"]["stale_frames"] == 0
    assert s["faults"]["watchdog_trips"] == 0
    assert s["control"] == mil.summary["control"]

    # the cycles in the CAN log: SYNC, drive TPDO, encoder TPDO, RPDO, from time zero on
    cyclic = _cyclic_frames(tmp_path / "frames.blf")
    n = len(mil.signals)
    assert [fid for fid, _ in cyclic[:4 * n]] == CYCLE_IDS * n
    sync, tpdo, enc, rpdo = (CODEC.message(m) for m in ("SYNC", "DRIVE_TPDO1",
                                                         "ENCODER_TPDO1", "DRIVE_RPDO1"))
    x, phi, cmd = (mil.signals[c] for c in ("x", "phi", "force_cmd"))
    unit = 2 * np.pi / 2 ** 22
    counters = [sync.decode(d)[0] for fid, d in cyclic[:4 * n:4]]
    assert all(b == a % 240 + 1 for a, b in zip(counters, counters[1:]))  # 1..240
    for k in (0, 1, n // 2, n - 1):
        _, (_, t_f), (_, e_f), (_, r_f) = cyclic[4 * k: 4 * k + 4]
        assert tpdo.decode_values(t_f)["position_actual_value"] == quantise(x[k], 1e-6)
        # the DBC reads the CiA 406 value (unsigned modulo 2^22) as the signed angle
        assert enc.decode_values(e_f)["position_value"] == round(phi[k] / unit) * unit
        assert rpdo.decode_values(r_f)["target_torque"] == quantise(cmd[k], 0.1)
        assert rpdo.decode_values(r_f)["controlword"] == 0x0F


@pytest.mark.skipif(not udp_usable(), reason="needs root and iproute2")
def test_realtime_run_over_udp_measures_its_timing(tmp_path):
    # ``on_fault: recover``: a stall of a loaded host that trips the drive's watchdog (a CI
    # run's ended drive_fault at 3.585 s) is recovered and the run goes on to its end, so
    # what is judged is the timing the run measured, not whether the host stalled meanwhile
    # (the drive or the controller stopped for 20-50 ms at 2 s: recovered, and all of it
    # holds)
    sc = scenario("paper_fig3", duration_s=5.0)
    sc = replace(sc, master=replace(sc.master, on_fault="recover"))
    r = run_hil(sc, resolve_bus("udp_multicast"), "realtime", tmp_path)
    s, t = r.summary, r.summary["timing"]
    cycles = s["run"]["cycles"]
    assert s["run"]["outcome"] in ("completed", "recovered"), s["run"]["reason"]
    assert cycles + t["skipped_ticks"] == 5000
    for key in ("sync_lateness_us", "rtt_us", "compute_us", "slack_us"):
        p = t[key]
        assert p["n"] > 0 and 0.0 <= p["p50"] <= p["p99"] <= p["max"], key
    assert t["compute_us"]["p50"] > 0.5  # the law was really timed
    # an RTT for every complete cycle
    missing = read_node(tmp_path, "controller").table["missing"]
    assert t["rtt_us"]["n"] == cycles - int(np.count_nonzero(missing))
    # the drive saw the SYNCs at the period the master's clock kept
    assert t["sync_period_at_drive_us"]["p50"] == pytest.approx(1000.0, rel=0.1)
    assert 0 <= t["deadline_misses"] <= cycles
    assert "SCHED_" in s["run"]["realtime"]["controller"]
    # one time zero: the drive's first SYNC enabled is the master's cycle 0
    zero = s["faults"]["zero_sync_counters"]
    assert zero["drive"] == zero["controller"] >= 1, zero
    sig = r.signals
    dt = np.diff(sig["t"])
    assert np.all(dt > 0)
    assert all(np.all(np.isfinite(sig[c])) for c in ("x", "phi", "x_dot", "phi_dot"))
    summary = json.loads((tmp_path / "summary.json").read_text())  # valid JSON, NaN-free
    assert summary["run"]["mode"] == "realtime"
    # what the machine did meanwhile: sampled over the whole run, the nodes' longest gaps
    m = summary["machine"]
    # (at the start, at the end, and by the sampler's thread between: how often it got the
    # CPU beside two SCHED_FIFO loops depends on the machine's load)
    assert m["cpus"] == os.cpu_count() and m["wall_s"] >= 5.0 and m["samples"] > 2
    assert 0.0 <= m["steal_pct"] <= 100.0
    assert set(m["gaps"]) == {"drive", "controller"}
    assert m["gaps"]["controller"][0]["length_ms"] >= 1.0  # a cycle at least
    assert m["schedulers"] == s["run"]["realtime"]
    table = summary_table(summary)
    assert "machine stole" in table and "controller's longest gap" in table


@pytest.mark.skipif(not udp_usable(), reason="needs root and iproute2")
def test_killed_controller_trips_the_watchdog_and_the_crane_keeps_being_recorded(tmp_path):
    """SIGKILL the controller mid-run: the drive's watchdog trips, the drive runs the crane
    on its own timer to the end, the run exits non-zero and still writes its results.
    (``on_fault: recover``: a stall of the machine before the kill that trips the watchdog
    too is recovered, and the run goes on to the kill.)"""
    cfg = tmp_path / "sc.yaml"
    cfg.write_text("name: kill\nrun: {duration_s: 6.0, settle_time_s: 1.0}\n"
                   "master: {on_fault: recover}\n")
    out = tmp_path / "run"
    proc = subprocess.Popen([sys.executable, "-m", "hil.cli", "run", str(cfg), "--out",
                             str(out), "--bus", "udp_multicast", "--mode", "realtime"],
                            cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    victim = None
    deadline = time.monotonic() + 60
    while victim is None and time.monotonic() < deadline:
        for cmdline in Path("/proc").glob("[0-9]*/cmdline"):
            try:
                args = cmdline.read_bytes().split(b"\0")
            except OSError:
                continue
            if b"hil.cli" in args and b"controller" in args and str(out).encode() in args:
                victim = int(cmdline.parent.name)
        time.sleep(0.05)
    assert victim is not None, "the controller process never started"
    deadline = time.monotonic() + 60  # into the run: its table streams the first rows
    while time.monotonic() < deadline:
        table = read_node(out, "controller").table if (out / "controller.arrow").exists() else None
        if table is not None and len(table) >= 200:
            break
        if proc.poll() is not None:
            pytest.fail(f"the run ended before the kill (exit {proc.returncode}):\n"
                        f"{proc.stdout.read()}\n{proc.stderr.read()}")
        time.sleep(0.05)
    os.kill(victim, signal.SIGKILL)
    stdout, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 4  # node_lost
    assert stderr.strip().splitlines()[-1].startswith(
        "error: node_lost: controller was killed by SIGKILL")
    s = json.loads((out / "summary.json").read_text())
    trips = [e for e in s["faults"]["drive_events"] if e["text"].startswith("watchdog tripped")]
    assert s["faults"]["watchdog_trips"] == len(trips) >= 1  # (the kill's is the last)
    assert "no SYNC" in trips[-1]["text"]
    drive = read_node(out, "drive").table
    own = drive["own_timer"]
    assert own.any() and own[-1] == 1
    t = drive["t"]
    assert t[-1] == pytest.approx(5.999, abs=2e-3)  # recorded to the scenario's end
    # the recording: the controller's part up to the kill, the drive's to the end
    from hil.recording.rrd import read_recording

    rec = read_recording(RunDir(out).recordings())
    n_ctrl = len(rec["/controller/force_cmd"]["cycle"])
    assert 200 <= n_ctrl < 6000
    assert rec["/plant/x"]["sim_time"][-1] == pytest.approx(5.999, abs=2e-3)
    assert any("watchdog" in text for text in rec["/events/drive"]["text"])
    # the killed controller's own files: its writer noticed, wrote the ring and closed
    # controller.arrow: every row up to the kill, as many as its recorder got
    ctrl = read_node(out, "controller")
    # tripped by the kill (the trip has about the time of the drive's last slot before it)
    assert ctrl.complete and trips[-1]["t"] >= ctrl.table["t"][-1] - 2e-3
    assert np.array_equal(ctrl.table["seq"], rec["/controller/force_cmd"]["cycle"])
    assert len(ctrl.table) == n_ctrl and np.all(np.diff(ctrl.table["seq"]) > 0)  # (skips)
    assert any(e["kind"] == "state" for e in ctrl.events)  # written as they happened
    assert ctrl.counters["final"] is False and "SCHED_" in ctrl.counters["realtime"]
    assert "stale_frames" in ctrl.counters
    assert read_node(out, "drive").complete and read_node(out, "drive").counters["final"]


def test_a_failing_bus_gives_one_error_line_and_a_nonzero_exit(tmp_path):
    bad = tmp_path / "bus.yaml"
    bad.write_text("interface: socketcan\nchannel: nosuchcan0\n")
    cfg = tmp_path / "sc.yaml"
    cfg.write_text("run: {duration_s: 0.5, settle_time_s: 0.1}\n")
    proc = subprocess.run([sys.executable, "-m", "hil.cli", "run", str(cfg), "--out",
                           str(tmp_path / "o"), "--bus", str(bad), "--mode", "lockstep"],
                          cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 1
    last = proc.stderr.strip().splitlines()[-1]
    assert last.startswith("error: ") and ("AF_CAN" in last or "nosuchcan0" in last)


def test_default_bus_is_vcan0_if_present_else_private_udp():
    bus = resolve_bus(None)
    if Path("/sys/class/net/vcan0").exists():
        assert (bus.interface, bus.channel) == ("socketcan", "vcan0")
    else:
        assert bus.interface == "udp_multicast" and bus.private_netns


def test_udp_bus_refuses_to_run_outside_a_private_namespace():
    from hil.bus.transport import BusError, open_bus

    with pytest.raises(BusError, match="outside a private network namespace"):
        open_bus(BusConfig(interface="udp_multicast", channel="239.74.163.2",
                          private_netns=True))


def _cyclic_frames(path: Path) -> list[tuple[int, bytes]]:
    """(id, payload) of the SYNC, PDO frames from the SYNC of time zero on: the first SYNC
    whose drive TPDO reports OPERATION ENABLED (heartbeats, which follow the wall clock, and
    the start-up before, whose retries depend on how fast each process came up, are left
    out)."""
    frames = [(f.arbitration_id, bytes(f.data)) for f in read_log(path)
              if f.arbitration_id in CYCLE_IDS]
    tpdo = CODEC.message("DRIVE_TPDO1")
    for i, (fid, data) in enumerate(frames):
        if fid == CYCLE_IDS[1] and tpdo.decode_values(data)["statusword"] & 0x6F == 0x27:
            return frames[i - 1:]
    raise AssertionError("the drive never reported OPERATION ENABLED")


def _log_of(transport: str, tmp_path_factory) -> Path:
    reference = os.environ.get(REFERENCE_LOG_ENV)
    if transport == "udp_multicast" and reference and Path(reference).exists():
        return Path(reference)
    return lockstep_run(transport, tmp_path_factory)[1] / "frames.blf"


def _same_log_on_two_buses(bus_a: str, bus_b: str, tmp_path_factory) -> None:
    a = _cyclic_frames(_log_of(bus_a, tmp_path_factory))
    b = _cyclic_frames(_log_of(bus_b, tmp_path_factory))
    assert len(a) >= 4 * 2000
    assert a == b  # the same frames, in the same order, with the same payloads


def make_reference_log(out: Path) -> Path:
    """The UDP lockstep log the guest compares its vcan0 log with (tests/test_socketcan_tier.py
    makes it on the host, where it is fast, and passes it in $CRANE_HIL_REFERENCE_LOG)."""
    run_hil(scenario(), resolve_bus("udp_multicast"), "lockstep", out)
    return out / "frames.blf"


@pytest.mark.skipif(not udp_usable(), reason="needs root and iproute2")
def test_the_udp_log_equals_the_virtual_bus_log(tmp_path_factory):
    _same_log_on_two_buses("virtual", "udp_multicast", tmp_path_factory)


@pytest.mark.socketcan
@pytest.mark.skipif(not udp_usable(), reason="needs root and iproute2")
def test_the_vcan0_log_equals_the_udp_log(tmp_path_factory):
    _same_log_on_two_buses("socketcan", "udp_multicast", tmp_path_factory)


@pytest.mark.socketcan
def test_a_short_realtime_run_completes_on_vcan0(tmp_path):
    """The guest is emulated and slow: no timing thresholds, only that it completes and
    measures. Its round trip (about 1.3 ms) is longer than the receive deadline of a 1 kHz
    cycle (0.6 ms), so every TPDO would be late: the run is at 100 Hz. (At 200 Hz, beside a
    CPU hog on the host, the two SCHED_FIFO nodes left the guest's writer, recorder and
    logger too little CPU: they were killed at closing and the logger lost frames.)"""
    # the emulated guest stalls for longer than the default 300 ms heartbeat consumer time,
    # and for longer than the watchdogs' 3 and 10 cycles
    sc = scenario("paper_fig3", duration_s=1.0)
    sc = replace(sc, controller=replace(sc.controller, period_s=0.01),
                 drive=replace(sc.drive, watchdog_cycles=1000),
                 master=replace(sc.master, watchdog_cycles=1000),
                 network=str(network_variant(tmp_path, heartbeat_ms=2000)))
    r = run_hil(sc, resolve_bus("socketcan"), "realtime", tmp_path / "run")
    s = r.summary
    assert s["run"]["bus"] == "socketcan:vcan0" and s["run"]["mode"] == "realtime"
    events = {n: [(round(e["t"], 4), e["kind"], e["text"]) for e in read_node(r.out, n).events
                  if e["kind"] not in ("sdo", "state", "nmt", "identity")][:20] for n in NODES}
    # (a string, the reason first: pytest cuts the repr of anything else at 240 characters)
    assert s["run"]["cycles"] + s["timing"]["skipped_ticks"] == 100, \
        f"{s['run']['reason']}\n{s['run']}\n{events}"
    assert s["timing"]["sync_lateness_us"]["n"] == s["run"]["cycles"]
    assert [p.name for p in RunDir(tmp_path / "run").recordings()] == ["drive.rrd",
                                                                       "controller.rrd"]
    assert (tmp_path / "run" / "frames.blf").exists()
