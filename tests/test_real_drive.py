"""The simulated drive as a standard master finds it (issue 16, the drive's side): what a
CiA 402 master reads and sets (0x606C, statusword bit 12, 0x1016, the watchdog's 0x2002 and
0x2003, 0x2001), frame by frame on the fake bus; then canopen's own master with its
``SyncProducer`` (a Python thread, jitter of milliseconds) running the drive in real time
with the default watchdog."""

import json
import struct
import subprocess
import sys
import threading
import time

import can
import pytest

import canopen
from fakebus import RowCollector, drive_tpdo, frame
from hil.canopen.cia402 import ENABLE_OPERATION, SW_DRIVE_FOLLOWS, State
from hil.canopen.network import load_network
from hil.config.scenario import PlantParams, RunParams, Scenario
from hil.drive.node import DriveNode
from hil.drive.sync import SyncGate
from hil.drive.watchdog import Watchdog
from hil.rundir.files import read_node
from test_canopen import EDS, ROOT
from test_hil import no_leaks  # noqa: F401 (autouse)
from test_outcomes import SHORT, crane_hil_run, needs_udp
from test_drive import (COL, DRIVE_ID, T, configure, enable, make_drive, put,  # noqa: F401
                        rpdo, sdo_download, sdo_reply, sdo_upload, tick)

MASTER_ID = 127


def _emcy_codes(bus) -> list[int]:
    return [struct.unpack("<HB5s", f)[0] for f in bus.frames(0x080 + DRIVE_ID)]


def _sdo(node, bus, clock, index, sub, value, size):
    put(node, bus, clock, sdo_download(DRIVE_ID, index, sub, value, size))
    return sdo_reply(bus, DRIVE_ID)


def test_velocity_actual_and_bit_12_are_what_a_cia402_master_reads(make_drive):
    node, bus, clock = make_drive()
    configure(node, bus, clock)
    put(node, bus, clock, sdo_upload(DRIVE_ID, 0x6041, 0))
    assert not sdo_reply(bus, DRIVE_ID)[1] & SW_DRIVE_FOLLOWS  # not enabled: target ignored
    c = enable(node, bus, clock)
    for k in range(20):
        put(node, bus, clock, rpdo(ENABLE_OPERATION, 500))  # 50 N
        tick(node, bus, clock, c + k)
    assert drive_tpdo(bus.frames(0x181)[-1])[0] & SW_DRIVE_FOLLOWS  # follows the command
    x_dot = node.recorder.rows[-1][COL["x_dot"]]
    put(node, bus, clock, sdo_upload(DRIVE_ID, 0x606C, 0))
    # increments per second: the position's unit (1 um by default) per s
    assert x_dot > 0.01 and sdo_reply(bus, DRIVE_ID) == ("ok", round(x_dot / 1e-6))
    assert node.recorder.rows[-1][COL["statusword"]] & SW_DRIVE_FOLLOWS
    put(node, bus, clock, sdo_upload(DRIVE_ID, 0x2001, 0))
    assert sdo_reply(bus, DRIVE_ID) == ("ok", 1)  # steps the plant once per SYNC


def test_the_watchdogs_cycles_are_objects_a_master_sets_by_sdo(make_drive):
    node, bus, clock = make_drive(watchdog_cycles=5)
    for index in (0x2002, 0x2003):  # the scenario's drive.watchdog_cycles, not the EDS's 3
        put(node, bus, clock, sdo_upload(DRIVE_ID, index, 0))
        assert sdo_reply(bus, DRIVE_ID) == ("ok", 5)
    configure(node, bus, clock)
    assert _sdo(node, bus, clock, 0x2003, 0, 2, 2) == ("ok", 0)
    c = enable(node, bus, clock)
    put(node, bus, clock, rpdo(ENABLE_OPERATION, 100))
    tick(node, bus, clock, c)
    tick(node, bus, clock, c + 1)
    assert node.report.watchdog_trips == 0
    tick(node, bus, clock, c + 2)  # the second SYNC without the synchronous RPDO
    assert node.report.watchdog_trips == 1 and _emcy_codes(bus)[-1] == 0x8250


def test_sync_loss_is_emcy_0x8700_after_the_periods_of_0x2002(make_drive):
    node, bus, clock = make_drive(mode="realtime")
    configure(node, bus, clock)  # 0x1006 = 1000 us
    assert _sdo(node, bus, clock, 0x2002, 0, 10, 2) == ("ok", 0)
    assert node.watchdog.sync_timeout_s == pytest.approx(10.5 * T)
    assert _sdo(node, bus, clock, 0x2002, 0, 0, 2) == ("ok", 0)  # 0: not watched
    assert node.watchdog.sync_timeout_s == float("inf")
    assert _sdo(node, bus, clock, 0x2002, 0, 3, 2) == ("ok", 0)
    c = enable(node, bus, clock)
    put(node, bus, clock, rpdo(ENABLE_OPERATION, 0))
    tick(node, bus, clock, c)
    clock.advance(3.6 * T)
    node.on_idle(clock.now())
    assert node.report.watchdog_trips == 1 and _emcy_codes(bus)[-1] == 0x8700


def _heartbeat(node, bus, clock):
    put(node, bus, clock, frame(0x700 + MASTER_ID, b"\x05"))


def test_without_0x1016_no_master_heartbeat_is_expected(make_drive):
    node, bus, clock = make_drive()
    configure(node, bus, clock)
    c = enable(node, bus, clock)
    for k in range(5):  # no heartbeat of anyone, and 1 s passes
        put(node, bus, clock, rpdo(ENABLE_OPERATION, 0))
        tick(node, bus, clock, c + k, dt=0.2)
        node.devices.poll(clock.now())
    assert node.servo.sm.state is State.OPERATION_ENABLED


def test_the_masters_heartbeat_lost_faults_the_drive_with_emcy_0x8130(make_drive):
    node, bus, clock = make_drive(lockstep_sync_timeout_s=60.0)
    entry = MASTER_ID << 16 | 300  # node 127, 300 ms
    assert _sdo(node, bus, clock, 0x1016, 1, entry, 4) == ("ok", 0)
    put(node, bus, clock, sdo_upload(DRIVE_ID, 0x1016, 1))
    assert sdo_reply(bus, DRIVE_ID) == ("ok", entry)
    configure(node, bus, clock)
    c = enable(node, bus, clock)
    clock.advance(1.0)
    node.devices.poll(clock.now())  # not armed before the first heartbeat
    assert node.servo.sm.state is State.OPERATION_ENABLED
    for k in range(4):  # heartbeats every 200 ms: nothing
        _heartbeat(node, bus, clock)
        clock.advance(0.2)
        node.devices.poll(clock.now())
        put(node, bus, clock, rpdo(ENABLE_OPERATION, 0))
        tick(node, bus, clock, c + k)
    assert node.servo.sm.state is State.OPERATION_ENABLED
    clock.advance(0.11)  # 310 ms since the last: lost
    node.devices.poll(clock.now())
    assert node.servo.sm.state is State.FAULT and _emcy_codes(bus)[-1] == 0x8130
    assert [e for e in node.report.events if e[2] == "heartbeat_lost"]


# --- canopen's master with its SyncProducer, in real time ---------------------------------

SYNC_PERIOD_S = 0.005  # canopen's SyncProducer: a thread; Python wakes it 0..ms late
SYNC_LOSS_S = 3.5 * SYNC_PERIOD_S  # 0x2002 = 3 (default) periods + 1/2


def _listen(channel: str, stop: threading.Event, arrivals: list) -> None:
    """Every SYNC on the bus, when it was sent (the virtual bus stamps a frame with
    ``time.time()`` as it is sent: a listener's own stall adds no gap), on the monotonic clock
    of the drive's events."""
    offset = time.time() - time.monotonic()
    with can.Bus(interface="virtual", channel=channel) as bus:
        while not stop.is_set():
            msg = bus.recv(0.05)
            if msg is not None and msg.arbitration_id == 0x080:
                arrivals.append(msg.timestamp - offset)


def _bring_up(net, node_id=DRIVE_ID):
    """canopen 2.4 as a user brings up a CiA 402 drive: 0x1006 and 0x1016 by SDO, a master
    heartbeat of 100 ms, TPDO1 and a TPDO2 with statusword and 0x606C on every SYNC, CST,
    OPERATIONAL; returns the node and the heartbeat's task."""
    node = canopen.BaseNode402(node_id, str(EDS / "crane_drive.eds"))
    net.add_node(node)
    booted = threading.Event()
    node.nmt.add_heartbeat_callback(lambda state: booted.set() if state == 0 else None)
    node.nmt.state = "RESET COMMUNICATION"
    assert booted.wait(5), "no boot-up after NMT reset communication"
    node.sdo[0x1006].raw = round(SYNC_PERIOD_S * 1e6)
    node.sdo[0x1016][1].raw = MASTER_ID << 16 | 300
    heartbeat = net.send_periodic(0x700 + MASTER_ID, b"\x05", 0.1)
    node.tpdo.read()
    node.rpdo.read()
    node.tpdo[1].trans_type = 1
    node.tpdo[2].clear()
    node.tpdo[2].add_variable(0x6041)
    node.tpdo[2].add_variable(0x606C)
    node.tpdo[2].trans_type = 1
    node.tpdo[2].enabled = True
    node.tpdo.save()
    node.setup_402_state_machine()
    node.op_mode = "CYCLIC SYNCHRONOUS TORQUE"
    node.nmt.state = "OPERATIONAL"
    return node, heartbeat


def _canopen_master_with_sync_producer(bus) -> dict:
    """The SyncProducer running from the enable on, torque by the event-driven RPDO1 (the
    EDS's 255) for 2 s; at the end the heartbeat stops."""
    net = canopen.Network(bus)
    net.connect()
    try:
        node, heartbeat = _bring_up(net)
        out = {"consumer_heartbeat": node.sdo[0x1016][1].raw}
        net.sync.start(SYNC_PERIOD_S)
        try:
            node.state = "OPERATION ENABLED"
            for f in [400] * 20 + [-400] * 20:  # 40 N, then -40 N: 2 s
                node.rpdo[1]["Target torque"].raw = f
                node.rpdo[1].transmit()
                time.sleep(0.05)
            tpdo2 = node.tpdo[2]
            out["statusword"] = tpdo2["Statusword"].raw
            out["velocity"] = tpdo2["Velocity actual value"].raw
            out["state"] = node.state
            heartbeat.stop()
            out["emcy"] = node.emcy.wait(0x8130, 2.0)
        finally:
            net.sync.stop()
        return out
    finally:
        net.disconnect()


def _canopen_master_stepping(bus, steps: int) -> dict:
    """Enabled with the SyncProducer running (as tests/canopen_client.py), then one SYNC
    per step with 40 N by RPDO before it, TPDO2 read after each; then the heartbeat stops."""
    net = canopen.Network(bus)
    net.connect()
    try:
        node, heartbeat = _bring_up(net)
        net.sync.start(SYNC_PERIOD_S)
        try:
            node.state = "OPERATION ENABLED"
        finally:
            net.sync.stop()
        time.sleep(0.2)
        tpdo2, read = node.tpdo[2], []
        for _ in range(steps):
            node.rpdo[1]["Target torque"].raw = 400
            node.rpdo[1].transmit()
            with tpdo2.receive_condition:
                before = tpdo2.timestamp
                net.sync.transmit()
                assert tpdo2.receive_condition.wait_for(
                    lambda: tpdo2.timestamp != before, 2.0), "no TPDO2 after SYNC"
            read.append((tpdo2["Statusword"].raw, tpdo2["Velocity actual value"].raw))
        heartbeat.stop()
        emcy = node.emcy.wait(0x8130, 2.0)
        return {"read": read, "emcy": emcy, "statusword_after": node.sdo[0x6041].raw,
                "error_code": node.sdo[0x603F].raw}
    finally:
        net.disconnect()


def test_canopens_master_reads_0x606c_and_bit_12_and_its_heartbeat_is_supervised(crane_fmu):
    """Lockstep (nothing here depends on the machine's load): TPDO2 carries bit 12 set in
    OPERATION ENABLED and 0x606C equal to the drive's x_dot in increments/s at each SYNC;
    the master's heartbeat stopped, the drive faults with EMCY 0x8130 within 0x1016's 300 ms
    (the no-SYNC watchdog of lockstep waits 2 s: the heartbeat is what trips)."""
    channel = f"real-drive-ls-{time.monotonic_ns()}"
    sc = Scenario(run=RunParams(duration_s=60.0, settle_time_s=1.0),
                  plant=PlantParams(phi0_rad=0.0))
    with can.Bus(interface="virtual", channel=channel) as drive_bus:
        node = DriveNode(sc, crane_fmu, load_network(), drive_bus, "lockstep",
                         recorder=RowCollector())
        thread = threading.Thread(target=node.run, daemon=True)
        thread.start()
        try:
            out = _canopen_master_stepping(can.Bus(interface="virtual", channel=channel), 100)
        finally:
            node.stop_event.set()
            thread.join(5)
    rep, per_increment = node.report, node.devices.scaling.position_m_per_increment
    assert rep.watchdog_trips == 0 and rep.rejected_syncs == 0
    assert all(sw & SW_DRIVE_FOLLOWS and sw & 0x6F == 0x27 for sw, _ in out["read"])
    x_dots = [round(r[COL["x_dot"]] / per_increment) for r in node.recorder.rows]
    read = [v for _, v in out["read"]]
    # the rows at rest before the first step (the producer's SYNCs from time zero on), then
    # one per step (then the own timer's, after the fault)
    start = x_dots.index(read[1]) - 1
    assert read[0] == 0 and x_dots[start:start + len(read)] == read
    assert out["read"][-1][1] > 0.01 / per_increment  # 40 N for 0.1 s: above 1 cm/s
    assert out["emcy"] is not None and out["emcy"].code == 0x8130
    assert out["error_code"] == 0x8130
    after = out["statusword_after"]
    assert after & 0x4F == 0x08 and not after & SW_DRIVE_FOLLOWS  # FAULT: target ignored


def test_canopens_sync_producer_runs_the_drive_with_the_default_watchdog(crane_fmu):
    """Every SYNC the producer sent steps the drive and none is rejected, whatever the
    machine's load; the drive trips (SYNC loss, 17.5 ms) only if the producer's thread left a
    gap that long: judged on the arrival times recorded beside the drive, with 5 ms of margin
    for the drive's own wake-up (its frames queue while it waits, so a late drive does not
    see a gap the bus did not have). A CiA 402 master reads bit 12 and 0x606C by TPDO; when
    its heartbeat stops, the drive faults with EMCY 0x8130."""
    channel = f"real-drive-{id(crane_fmu)}-{time.monotonic_ns()}"
    sc = Scenario(run=RunParams(duration_s=60.0, settle_time_s=1.0),
                  plant=PlantParams(phi0_rad=0.0))  # drive.watchdog_cycles: 3, the default
    stop, arrivals = threading.Event(), []
    listener = threading.Thread(target=_listen, args=(channel, stop, arrivals), daemon=True)
    listener.start()
    with can.Bus(interface="virtual", channel=channel) as drive_bus:
        node = DriveNode(sc, crane_fmu, load_network(), drive_bus, "realtime",
                         recorder=RowCollector())
        thread = threading.Thread(target=node.run, daemon=True)
        thread.start()
        try:
            out = _canopen_master_with_sync_producer(can.Bus(interface="virtual",
                                                             channel=channel))
        finally:
            time.sleep(0.1)
            node.stop_event.set()
            thread.join(5)
            stop.set()
            listener.join(5)
    rep = node.report
    walls = {e[2]: e[0] for e in reversed(rep.events)}  # the first of each kind
    gaps = [b - a for a, b in zip(arrivals, arrivals[1:])]
    # armed from time zero (enabled) until the heartbeat's loss faulted the drive
    armed = [t for t in arrivals if walls["start"] <= t <= walls.get("heartbeat_lost", 1e300)]
    armed_gap = max(b - a for a, b in zip(armed, armed[1:]))
    print(f"{len(arrivals)} SYNCs, gaps {min(gaps) * 1e3:.2f}..{max(gaps) * 1e3:.2f} ms "
          f"({armed_gap * 1e3:.2f} ms at most while enabled); drive: {rep.syncs} taken, "
          f"{rep.rejected_syncs} rejected, {rep.lost_syncs} slots lost, jitter max "
          f"{rep.sync_jitter_max_us:.0f} us rms {rep.sync_jitter_rms_us:.0f} us, watchdog "
          f"trips {rep.watchdog_trips}")
    assert len(armed) >= 300 and rep.rejected_syncs == 0
    assert rep.syncs == len(arrivals)  # each stepped the drive
    assert rep.sync_jitter_max_us > 0
    # the gate alone, on the recorded arrivals: each taken, the reference moving with each
    gate = SyncGate(SYNC_PERIOD_S, False, lambda: 0)
    assert all(gate.judge(None, t, True, False).slots >= 1 for t in arrivals)
    trips = [e for e in rep.events if e[2] == "watchdog"]
    if armed_gap < SYNC_LOSS_S - 0.005:
        assert not trips, trips
    else:  # a stall of the producer's thread: a SYNC loss at most, never an RPDO timeout
        assert all("no SYNC for" in e[3] for e in trips)
    if not trips:  # what the master read (a trip would have faulted the drive first)
        assert out["state"] == "OPERATION ENABLED"
        assert out["statusword"] & SW_DRIVE_FOLLOWS
        rows = {round(r[COL["x_dot"]] / 1e-6) for r in node.recorder.rows}
        assert out["velocity"] in rows and out["velocity"] != 0
        assert out["emcy"] is not None and out["emcy"].code == 0x8130
    assert out["consumer_heartbeat"] == MASTER_ID << 16 | 300


def test_the_gate_takes_each_sync_of_a_recorded_jittery_producer():
    """A SyncProducer's arrivals with jitter of milliseconds and a late one (a 12 ms gap):
    the watchdog (17.5 ms) sees no SYNC loss, and no SYNC is dropped."""
    gaps_ms = [5.0, 4.1, 6.2, 3.3, 7.9, 2.0, 5.0, 12.0, 0.4, 5.1, 4.9] * 20
    t, times = 0.0, []
    for g in gaps_ms:
        t += g * 1e-3
        times.append(t)
    gate, dog = SyncGate(SYNC_PERIOD_S, False, lambda: 0), Watchdog(3, SYNC_LOSS_S)
    for now in times:
        assert not dog.on_idle(now - 1e-6, gate.last_wall)  # the wake-up just before
        v = gate.judge(None, now, True, False)
        assert v.slots >= 1 and not v.rejected
    # the largest: 0.4 ms after the late one, one slot, 4.6 ms off (12 ms: two slots, 2 off)
    assert gate.jitter_max_s == pytest.approx(4.6e-3)


def test_the_dbc_decodes_a_negative_rope_angle_as_negative():
    """CiA 406's position value is unsigned modulo 0x6002 = 2^22: the DBC declares its low
    22 bits signed, so cantools reads -0.1 rad as -0.1 rad (it read about 6.18 rad)."""
    import math

    import cantools

    from hil.paths import DBC

    db = cantools.database.load_file(str(DBC))
    units = 1 << 22
    raw = round(-0.1 / (2 * math.pi / units)) % units  # what the encoder sends
    frame = db.get_message_by_name("ENCODER_TPDO1")
    assert frame.decode(struct.pack("<I", raw))["position_value"] == pytest.approx(-0.1, abs=2e-6)
    assert frame.decode(struct.pack("<I", 1000))["position_value"] > 0


# --- the project's master after a stall, in real time --------------------------------------

@needs_udp
@pytest.mark.parametrize("stall_ms", [2, 5, 20])
def test_a_stalled_master_is_followed_after_its_stall_never_locked_out(tmp_path, stall_ms):
    """The controller (the SYNC producer) stopped for 2, 5 and 20 ms: its SYNCs come late,
    then with the slots it skipped. The drive takes each (it used to reject every later one
    as too soon for its lost slots, and trip). A stall longer than the SYNC loss time (3.5
    ms) trips the drive, and under ``on_fault: recover`` the run goes on: either way the run
    reaches the end of the scenario, with no SYNC rejected. (SIGSTOP and SIGCONT take their
    own time: a 2 ms pause may leave more than 3.5 ms without SYNC, seen once.)"""
    run = crane_hil_run(tmp_path, f"stall{stall_ms}",
                        f"pause:process=controller,at_s=1.0,duration_s={stall_ms / 1000}",
                        scenario=SHORT + "master: {on_fault: recover}\n", mode="realtime")
    s = run.summary
    outcome, faults = s["run"], s["faults"]
    jitter = s["timing"]["sync_jitter_at_drive_us"]
    print(f"stall {stall_ms} ms: {outcome['outcome']} ({outcome['reason']}); lost slots "
          f"{faults['lost_syncs']}, rejected {faults['rejected_syncs']}, trips "
          f"{faults['watchdog_trips']}, recoveries {faults['recoveries']}, jitter max "
          f"{jitter['max']:.0f} us rms {jitter['rms']:.0f} us")
    # completed (exit 0), or recovered (exit 5: every trip recovered, the scenario covered)
    assert (run.code, outcome["outcome"]) in ((0, "completed"), (5, "recovered")), \
        run.stderr[-2000:]
    assert faults["rejected_syncs"] == 0
    assert s["run"]["cycles"] + s["timing"]["skipped_ticks"] == 2000
    assert faults["watchdog_trips"] <= faults["recoveries"] + (outcome["outcome"] == "completed")
    assert not [e for e in run.events("drive") if "too soon" in e["text"]]
    assert jitter["max"] >= jitter["rms"] > 0  # measured at the drive, in the summary


@needs_udp
def test_a_second_master_without_counter_steps_the_drive_and_its_rate_is_reported(tmp_path):
    """A master whose SYNCs carry no counter (``sync_overflow: 0``) and a second source's
    counterless SYNCs at 200 Hz: nothing tells them apart, so each steps the drive, as on a
    real drive. What the run reports: a ``sync_rate`` event for each 200-period window (about
    1.2 SYNCs a period against 0x1006), a deadline miss at each SYNC that came without its
    RPDO, no SYNC rejected."""
    network = tmp_path / "network.yaml"
    text = (ROOT / "configs" / "canopen" / "crane.yaml").read_text()
    network.write_text(text.replace("sync_overflow: 240", "sync_overflow: 0"))
    for eds in ("crane_drive.eds", "crane_encoder.eds"):
        (tmp_path / eds).write_text((EDS / eds).read_text())
    cfg = tmp_path / "scenario.yaml"
    cfg.write_text(SHORT + "master: {on_fault: recover}\n")
    out = tmp_path / "run"
    proc = subprocess.run([sys.executable, "-m", "hil.cli", "run", str(cfg), "--network",
                           str(network), "--out", str(out), "--bus", "udp_multicast", "--mode",
                           "realtime", "--no-recording", "--fault",
                           "babble:id=0x080,dlc=0,rate_hz=200,end_s=1.5"],
                          cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert (out / "summary.json").exists(), proc.stderr[-3000:]
    summary = json.loads((out / "summary.json").read_text())
    events = read_node(out, "drive").events
    rates = [e for e in events if e["kind"] == "sync_rate"]
    print(f"{summary['run']['outcome']}: {len(rates)} sync_rate events, e.g. "
          f"{rates[0]['text'] if rates else '-'}; deadline misses "
          f"{summary['timing']['deadline_misses']}, babbled "
          f"{summary['faults']['injected']['babbler']['babble']}")
    assert summary["faults"]["rejected_syncs"] == 0
    # 1.5 s of babble: 7 windows of 200 ms (one may fall in a stall of the machine)
    assert len(rates) >= 5 and all("where 0x1006 expects 1000 us" in e["text"] for e in rates)
    assert summary["timing"]["deadline_misses"] >= 0.5 * summary["faults"]["injected"][
        "babbler"]["babble"]
