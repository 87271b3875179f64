"""CANopen on both sides, against clients the bench did not write: canopen's own master runs
the simulated drive, the bench's controller runs a drive built on canopen's LocalNode; the
shipped EDS load in canopen; the DBC is the network file's; heartbeat loss ends a run."""

import contextlib
import json
import os
import re
import shutil
import subprocess
import sys
import threading
import time
from dataclasses import replace
from pathlib import Path

import can
import numpy as np
import pytest

import canopen
from canopen_client import run_master
from hil.bus.canlog import FrameLogger, read_log
from hil.bus.transport import BusConfig, open_bus
from hil.canopen.dbc import dbc_text
from hil.canopen.network import load_network
from hil.canopen.od import scaling_of
from hil.config.scenario import PlantParams, RunParams, Scenario, load_scenario
from hil.drive.node import DriveNode
from hil.plant.fmu import CranePlant
from hil.runs.assembly import node_session
from hil.rundir.files import read_node
from hil.runs.mil import run_mil

ROOT = Path(__file__).resolve().parents[1]
EDS = ROOT / "configs" / "canopen"
FORCES = [300] * 150 + [-450] * 100 + [0] * 50  # per mille of 100 N: 30 N, -45 N, 0


def _socketcan() -> bool:
    return Path("/sys/class/net/vcan0").exists()


def _udp() -> bool:
    return os.geteuid() == 0 and shutil.which("ip") is not None


# --- the files ----------------------------------------------------------------------------

@pytest.mark.parametrize("name, profile, mandatory", [
    ("crane_drive.eds", 402, (0x1000, 0x1001, 0x1017, 0x1018, 0x1400, 0x1600, 0x1800, 0x1A00,
                              0x6040, 0x6041, 0x6060, 0x6061, 0x6064, 0x6071, 0x6072, 0x6076,
                              0x6077, 0x6502, 0x6007, 0x605A, 0x608F, 0x6092)),
    ("crane_encoder.eds", 406, (0x1000, 0x1001, 0x1017, 0x1018, 0x1800, 0x1A00, 0x6001,
                                0x6002, 0x6004, 0x6501))])
def test_the_eds_files_load_in_canopen(name, profile, mandatory):
    od = canopen.import_od(str(EDS / name), 1)
    assert od[0x1000].default & 0xFFFF == profile
    missing = [hex(i) for i in mandatory if i not in od]
    assert not missing
    assert [s for s in od[0x1018].subindices] == [0, 1, 2, 3, 4]
    for index in (0x1600, 0x1A00):  # mapping parameters as RECORDs with 8 entries
        if index in od:
            assert isinstance(od[index], canopen.objectdictionary.ODRecord)
            assert len(od[index].subindices) == 9


def test_encoder_default_is_22_bit_single_turn_and_units_come_from_the_od():
    s = scaling_of(load_network())
    assert s.angle_range_units == 2 ** 22
    assert s.angle_rad_per_unit == 2 * np.pi / 2 ** 22
    assert (s.position_m_per_increment, s.force_n_per_permille) == (1e-6, 0.1)
    assert s.angle_rad(2 ** 22 - 1) == -s.angle_rad_per_unit  # a negative angle wraps


def test_crane_dbc_is_generated_from_the_network_file():
    assert (ROOT / "configs" / "crane.dbc").read_text() == dbc_text(load_network())


def test_the_dbc_keeps_the_predefined_connection_set():
    import cantools

    db = cantools.database.load_file(str(ROOT / "configs" / "crane.dbc"))
    ids = {m.name: m.frame_id for m in db.messages}
    assert ids == {"NMT": 0x000, "SYNC": 0x080, "DRIVE_EMCY": 0x081, "ENCODER_EMCY": 0x082,
                   "DRIVE_TPDO1": 0x181, "ENCODER_TPDO1": 0x182, "DRIVE_RPDO1": 0x201,
                   "DRIVE_HEARTBEAT": 0x701, "ENCODER_HEARTBEAT": 0x702}
    tpdo = db.get_message_by_name("DRIVE_TPDO1")
    assert [s.name for s in tpdo.signals] == ["statusword", "position_actual_value",
                                              "torque_actual_value"]
    assert db.decode_message(0x181, bytes.fromhex("3702" "40420f00" "f401")) == {
        "statusword": 0x0237, "position_actual_value": 1.0, "torque_actual_value": 50.0}


# --- canopen's master runs the simulated drive --------------------------------------------

def _open_loop_positions(crane_fmu, forces_n):
    """x after each step from rest, the forces held one period each: what the drive reports
    at the SYNC of step j is the position after forces 0..j-1."""
    plant_params = PlantParams(phi0_rad=0.0)
    xs = []
    with CranePlant(crane_fmu, plant_params.fmu_start_values(), 2.24) as plant:
        for f in forces_n:
            xs.append(round(plant.outputs()[0] / 1e-6))
            plant.step(1e-3, f, 0.0, 0.0, 2.24)
    return xs


def _at_rest_scenario() -> Scenario:
    # the default watchdog (drive.watchdog_cycles: 3): canopen's master sends no RPDO at the
    # SYNCs its producer sends while it enables the drive, and needs none, since its RPDO1 is
    # event-driven (the EDS's 255): the drive's RPDO timeout (0x2003) watches a synchronous
    # RPDO only, as a real drive's deadline monitoring
    return Scenario(run=RunParams(duration_s=10.0, settle_time_s=1.0),
                    plant=PlantParams(phi0_rad=0.0))


@contextlib.contextmanager
def _drive_running(crane_fmu, cfg: BusConfig, finish_s: float = 0.0):
    """The simulated drive at rest, in lockstep, in a thread on ``cfg``'s bus, for the body
    of the ``with``; then ``finish_s`` for it to end its run by itself before it is stopped."""
    with open_bus(cfg) as drive_bus:
        node = DriveNode(_at_rest_scenario(), crane_fmu, load_network(), drive_bus, "lockstep")
        thread = threading.Thread(target=node.run, daemon=True)
        thread.start()
        try:
            yield node
        finally:
            thread.join(finish_s)
            node.stop_event.set()
            thread.join(5)


def _check_master_result(out, crane_fmu):
    assert out["device_type"] == 0x00020192 and out["identity"][1] == 0x402
    assert out["nmt_after_boot"] == "PRE-OPERATIONAL"
    assert out["tpdo1"] == ["Statusword", "Position actual value", "Torque actual value"]
    assert out["rpdo1"] == ["Controlword", "Target torque"]
    assert out["mode_display"] == 10 and out["state"] == "OPERATION ENABLED"
    expected = _open_loop_positions(crane_fmu, [f * 0.1 for f in FORCES])
    assert out["positions"] == expected
    assert max(expected) > 30_000  # the crane moved: more than 30 mm


def test_canopens_master_runs_the_simulated_drive_on_the_virtual_bus(crane_fmu):
    channel = f"canopen-master-{os.getpid()}"
    with _drive_running(crane_fmu, BusConfig(interface="virtual", channel=channel),
                        finish_s=5) as node:
        out = run_master(can.Bus(interface="virtual", channel=channel), FORCES)
    assert node.ended  # Disable voltage after the run
    assert node.report.watchdog_trips == 0 and node.report.rejected_syncs == 0
    _check_master_result(out, crane_fmu)
    assert node.report.rejected_frames.get("malformed", 0) == 0


@pytest.mark.skipif(not _udp(), reason="needs root and iproute2 for a private namespace")
def test_canopens_master_runs_the_simulated_drive_over_udp(crane_fmu, tmp_path):
    from hil.bus.netns import PrivateNetns
    from hil.config.loader import dump_yaml

    bus = BusConfig(interface="udp_multicast", channel="239.74.163.9", port=43119,
                    private_netns=True)
    dump_yaml(bus, tmp_path / "bus.yaml")
    dump_yaml(_at_rest_scenario(), tmp_path / "scenario.yaml")
    with PrivateNetns() as ns:
        drive = subprocess.Popen(ns.prefix + [sys.executable, "-m", "hil.cli", "drive",
                                              str(tmp_path / "scenario.yaml"), "--bus",
                                              str(tmp_path / "bus.yaml"), "--mode", "lockstep",
                                              "--out", str(tmp_path), "--no-recording"],
                                 cwd=ROOT, stdout=subprocess.PIPE, text=True)
        try:
            assert "ready" in drive.stdout.readline()
            result = tmp_path / "master.json"
            subprocess.run(ns.prefix + [sys.executable, str(ROOT / "tests" / "canopen_client.py"),
                                        "udp_multicast", bus.channel, str(bus.port),
                                        json.dumps(FORCES), str(result)],
                           cwd=ROOT, check=True, timeout=120,
                           env={**os.environ, "PYTHONPATH": str(ROOT)})
            assert drive.wait(30) == 0
        finally:
            if drive.poll() is None:
                drive.kill()
                drive.wait()
    _check_master_result(json.loads(result.read_text()), crane_fmu)


@pytest.mark.socketcan
def test_canopens_master_runs_the_simulated_drive_on_vcan0(crane_fmu):
    with _drive_running(crane_fmu, BusConfig(interface="socketcan", channel="vcan0"),
                        finish_s=10):
        # the emulated guest runs the drive 20 to 50 times slower than the host: a SYNC every
        # 5 ms while enabling queued SYNCs faster than it answered them (their TPDOs then
        # came after the steps' SYNCs, and canopen's 0.8 s to OPERATION ENABLED ran out)
        out = run_master(can.Bus(interface="socketcan", channel="vcan0"), FORCES,
                         sync_period_s=0.05)
    _check_master_result(out, crane_fmu)


# --- the bench's controller runs a LocalNode drive ----------------------------------------

def test_the_controller_runs_a_drive_built_on_canopens_localnode(crane_fmu, tmp_path):
    from localnode_drive import LocalNodePlant

    sc = load_scenario(ROOT / "configs" / "paper_fig3.yaml")
    sc = replace(sc, run=replace(sc.run, duration_s=2.0, settle_time_s=1.0))
    channel = f"localnode-{os.getpid()}"
    cfg = BusConfig(interface="virtual", channel=channel)
    plant = LocalNodePlant(can.Bus(interface="virtual", channel=channel), crane_fmu, sc)
    with open_bus(cfg) as log_bus, open_bus(cfg) as ctrl_bus:
        logger = FrameLogger(log_bus, tmp_path / "frames.blf")
        log_thread = threading.Thread(target=logger.run, daemon=True)
        log_thread.start()
        plant.start()
        try:
            with node_session("controller", sc, ctrl_bus, "lockstep", tmp_path) as ctrl:
                report = ctrl.run()
        finally:
            plant.stop()
            logger.stop.set()
            log_thread.join(5)
    mil = run_mil(sc, crane_fmu)
    assert report.cycles == 2000 and report.missing_tpdos == 0
    x_meas = read_node(tmp_path, "controller").table["x_meas"]
    x_mil = np.round(mil.signals["x"] / 1e-6) * 1e-6
    assert np.array_equal(x_meas, x_mil)  # the same cycle semantics as the simulated drive
    # the SDO configuration, in the CAN log: mode of operation, remap of RPDO1 in CiA 301
    # order, heartbeat, max torque, then NMT start
    sdo = [f.data for f in read_log(tmp_path / "frames.blf") if f.arbitration_id == 0x601]
    writes = [(int.from_bytes(d[1:3], "little"), d[3], int.from_bytes(d[4:8], "little"))
              for d in sdo if d[0] & 0xE0 == 0x20]
    assert (0x6060, 0, 10) in writes and (0x6072, 0, 2000) in writes
    rpdo = [w for w in writes if w[0] in (0x1400, 0x1600)]
    assert rpdo[:2] == [(0x1400, 1, 0x80000201), (0x1400, 2, 1)]
    assert rpdo[2:] == [(0x1600, 0, 0), (0x1600, 1, 0x60400010), (0x1600, 2, 0x60710010),
                        (0x1600, 0, 2), (0x1400, 1, 0x201)]
    assert plant.sdo_requests >= len(writes)


# --- heartbeat consumer -------------------------------------------------------------------

def test_a_lost_heartbeat_ends_the_run_within_the_consumer_time(crane_fmu, tmp_path):
    sc = load_scenario(ROOT / "configs" / "paper_fig3.yaml")
    sc = replace(sc, run=replace(sc.run, duration_s=10.0, settle_time_s=1.0))
    channel = f"heartbeat-{os.getpid()}"
    cfg = BusConfig(interface="virtual", channel=channel)
    with open_bus(cfg) as drive_bus, open_bus(cfg) as ctrl_bus:
        drive = DriveNode(sc, crane_fmu, load_network(), drive_bus, "lockstep")
        thread = threading.Thread(target=drive.run, daemon=True)
        thread.start()
        silenced = []

        def silence_heartbeats():  # 0.5 s into the run the encoder's heartbeat stops
            time.sleep(0.5)
            drive.encoder.poll = lambda now: float("inf")
            silenced.append(time.monotonic())

        try:
            # lockstep: the heartbeats run on the wall clock whatever the mode, and no
            # stall of this machine trips the drive's watchdog first
            with node_session("controller", sc, ctrl_bus, "lockstep", tmp_path) as ctrl:
                threading.Thread(target=silence_heartbeats, daemon=True).start()
                report = ctrl.run()
                lost_at = time.monotonic()
        finally:
            drive.stop_event.set()
            thread.join(5)
    assert report.outcome == "node_lost"
    none_for = re.fullmatch(r"heartbeat of encoder \(node 2\) lost: none for (\d+) ms "
                            r"\(consumer time 300 ms\)", report.reason)
    assert none_for and int(none_for[1]) >= 300  # never before the consumer time
    # the last heartbeat came at most 100 ms before the silence: detected 300 ms after it,
    # the stop sequence a few cycles later; 2 s of margin for a loaded machine (the lockstep
    # run alone would go on for seconds: 10 s of simulated time)
    print(f"lost {lost_at - silenced[0]:.3f} s after the silence: {report.reason}")
    assert lost_at - silenced[0] <= 0.3 + 0.1 + 2.0


# --- probe ----------------------------------------------------------------------------------

def test_probe_reads_identity_modes_and_pdo_mapping_of_each_node(crane_fmu):
    from hil.canopen.probe import probe, table

    channel = f"probe-{os.getpid()}"
    with _drive_running(crane_fmu, BusConfig(interface="virtual", channel=channel)):
        infos = probe(can.Bus(interface="virtual", channel=channel), listen_s=0.5)
    assert [i.node_id for i in infos] == [1, 2]
    drive, enc = infos
    assert drive.values["device type"] == "0x00020192 (CiA 402 drive)"
    assert enc.values["device type"] == "0x00010196 (CiA 406 encoder)"
    assert drive.values["supported modes"] == "cst"
    assert drive.values["name"] == "crane-hil trolley drive"
    assert "product 0x00000402" in drive.values["identity"]
    tpdo1 = next(p for p in drive.pdos if (p.kind, p.number) == ("TPDO", 1))
    assert (tpdo1.cob_id, tpdo1.valid) == (0x181, True)
    assert tpdo1.entries == [(0x6041, 0, 16), (0x6064, 0, 32), (0x6077, 0, 16)]
    text = table(infos, "virtual")
    assert "TPDO1 0x181 event-driven: 0x6041:0 statusword (16 bit)" in text
    assert "RPDO1 0x201" in text and "node 2" in text


def test_probe_of_an_empty_bus_says_so_and_exits_1():
    proc = subprocess.run([sys.executable, "-m", "hil.cli", "probe", "--bus", "virtual",
                           "--listen", "0.2"], cwd=ROOT, capture_output=True, text=True,
                          timeout=60)
    assert proc.returncode == 1
    assert proc.stdout.strip() == "no CANopen node answered on virtual:crane-hil"


def test_dbc_command_writes_the_committed_dbc(tmp_path):
    out = tmp_path / "crane.dbc"
    subprocess.run([sys.executable, "-m", "hil.cli", "dbc", "--out", str(out)], cwd=ROOT,
                   check=True, capture_output=True)
    assert out.read_text() == (ROOT / "configs" / "crane.dbc").read_text()
