"""The master's own heartbeat (``master.heartbeat_producer``) and a node that consumes it
(``heartbeat_consumer: true``, Lely's and ros2_canopen's keys): the network file's checks,
the 0x1016 entry the master writes at bring-up, the frames the controller sends, and end to
end against the simulated drive: a run completes while the heartbeat comes, and the drive
faults (EMCY 0x8130) when it stops."""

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
import yaml
from test_hil import no_leaks, udp_usable  # noqa: F401 - the leak check, as in test_hil

from fakebus import RowCollector
from hil.bus.canlog import read_log
from hil.bus.transport import resolve_bus
from hil.bus.transport import BusConfig, open_bus
from hil.canopen.network import load_network
from hil.config.scenario import load_scenario
from hil.control.node import ControllerNode
from hil.cycle import FakeClock
from hil.drive.node import DriveNode
from hil.errors import ConfigError
from hil.rundir.schema import SIGNALS
from hil.runs.assembly import node_session
from hil.runs.mil import run_mil
from hil.runs.orchestrator import run_hil
from scripted_plant import ScriptedBus, ScriptedPlant

ROOT = Path(__file__).resolve().parents[1]
CANOPEN = ROOT / "configs" / "canopen"
DATA = Path(__file__).resolve().parent / "data"
MASTER_ID = 127
HEARTBEAT_ID = 0x700 + MASTER_ID


def heartbeat_network(directory: Path, producer_ms: int = 100, consumer: bool = True,
                      **master) -> Path:
    """The default network file with the master's heartbeat and the drive consuming it."""
    net = yaml.safe_load((CANOPEN / "crane.yaml").read_text())
    net["master"].update(heartbeat_producer=producer_ms, **master)
    for node in net["nodes"].values():
        node["dcf"] = str(CANOPEN / node["dcf"])
    net["nodes"]["drive"]["heartbeat_consumer"] = consumer
    path = directory / "network.yaml"
    path.write_text(yaml.safe_dump(net))
    return path


# -- the network file ------------------------------------------------------------------------
def test_a_master_heartbeat_and_a_consuming_node_load(tmp_path):
    net = load_network(str(heartbeat_network(tmp_path)))
    assert net.master.heartbeat_producer == 100 and net.master.consumer_time_ms == 300
    assert net.nodes["drive"].heartbeat_consumer and not net.nodes["encoder"].heartbeat_consumer


def test_a_consumer_without_a_master_heartbeat_is_a_config_error(tmp_path):
    with pytest.raises(ConfigError, match=r"nodes.drive.heartbeat_consumer: true, but "
                                          r"master.heartbeat_producer is 0"):
        load_network(str(heartbeat_network(tmp_path, producer_ms=0)))


def test_a_consumer_time_beyond_16_bits_is_a_config_error(tmp_path):
    with pytest.raises(ConfigError, match=r"heartbeat_producer x heartbeat_multiplier "
                                          r"\(=90000\) must be <= 65535"):
        load_network(str(heartbeat_network(tmp_path, producer_ms=30000)))


def test_a_consumer_without_0x1016_in_its_eds_is_named_before_any_process_starts(tmp_path):
    """The foreign drive of tests/foreign_devices.py has no 0x1016."""
    text = (DATA / "ros2_bus.yml").read_text().replace(
        "  sync_period: 1000\n", "  sync_period: 1000\n  heartbeat_producer: 50\n").replace(
        '    dcf: "foreign_drive.eds"\n',
        '    dcf: "foreign_drive.eds"\n    heartbeat_consumer: true\n')
    (tmp_path / "bus.yml").write_text(text.replace('"@BUS_CONFIG_PATH@"', f'"{DATA}"'))
    with pytest.raises(ConfigError) as err:
        load_network(str(tmp_path / "bus.yml"))
    assert err.value.problems == [
        f"{DATA / 'foreign_drive.eds'}: nodes.trolley_drive: heartbeat_consumer: true, but "
        "0x1016 (consumer heartbeat time) is not in its object dictionary: give false"]


# -- the bring-up and the frames -------------------------------------------------------------
def _controller(tmp_path, mode: str, duration_s: float, **network):
    sc = load_scenario(ROOT / "configs" / "paper_fig3.yaml")
    sc = replace(sc, run=replace(sc.run, duration_s=duration_s))
    clock = FakeClock(100.0)
    plant = ScriptedPlant(clock)
    bus = ScriptedBus(plant, clock)
    node = ControllerNode(sc, load_network(str(heartbeat_network(tmp_path, **network))), bus,
                          mode, clock=clock, recorder=RowCollector())
    return node, plant, bus


def test_the_master_writes_the_consumers_0x1016_after_its_0x1017(tmp_path):
    node, plant, bus = _controller(tmp_path, "lockstep", 0.01, heartbeat_multiplier=2.5)
    try:
        assert node.run().outcome == "completed"
    finally:
        bus.shutdown()
    drive = [(i, s, v) for n, rw, i, s, v in plant.sdo_log if n == 1 and rw == "w"]
    at = drive.index((0x1017, 0, 100))
    # Lely: node id of the master << 16 | its producer time x its heartbeat_multiplier
    assert drive[at + 1] == (0x1016, 1, MASTER_ID << 16 | 250)
    assert not [i for n, rw, i, s, v in plant.sdo_log if n == 2 and i == 0x1016]


def test_the_controller_sends_its_heartbeat_every_producer_time_after_the_rpdo(tmp_path):
    node, plant, bus = _controller(tmp_path, "realtime", 0.5)
    try:
        rep = node.run()
    finally:
        bus.shutdown()
    assert rep.outcome == "completed"
    beats = [(i, m) for i, m in enumerate(bus.sent) if m.arbitration_id == HEARTBEAT_ID]
    assert all(bytes(m.data) == b"\x05" for _, m in beats)  # OPERATIONAL
    # 0.5 s of cycles plus the enable and stop SYNCs: one every 100 ms of the node's clock,
    # 100 SYNCs of 1 ms apart
    syncs = [sum(m.arbitration_id == 0x080 for m in bus.sent[a:b])
             for (a, _), (b, _) in zip(beats, beats[1:])]
    assert len(beats) in (5, 6) and syncs == [100] * (len(beats) - 1), syncs
    # in the cycles, in the slack after the RPDO: never between a SYNC and its TPDOs
    assert all(bus.sent[i - 1].arbitration_id == 0x201 for i, _ in beats[1:])


def test_no_heartbeat_is_sent_when_the_network_file_asks_for_none(tmp_path):
    node, plant, bus = _controller(tmp_path, "realtime", 0.3, producer_ms=0, consumer=False)
    try:
        assert node.run().outcome == "completed"
    finally:
        bus.shutdown()
    assert bus.frames(HEARTBEAT_ID) == []


# -- end to end: the simulated drive consumes it ---------------------------------------------
def _lockstep_with_drive(crane_fmu, tmp_path, kill_after_s: float | None, **master):
    """A lockstep run of the controller and the simulated drive (threads, virtual bus), the
    master's heartbeat stopped ``kill_after_s`` of wall time after time zero if given."""
    sc = load_scenario(ROOT / "configs" / "paper_fig3.yaml")
    sc = replace(sc, run=replace(sc.run, duration_s=10.0 if kill_after_s else 1.0,
                                 settle_time_s=0.5),
                 network=str(heartbeat_network(tmp_path, **master)))
    cfg = BusConfig(interface="virtual", channel=f"master-heartbeat-{time.monotonic_ns()}")
    with open_bus(cfg) as drive_bus, open_bus(cfg) as ctrl_bus, \
            can.Bus(interface="virtual", channel=cfg.channel) as listener:
        drive = DriveNode(sc, crane_fmu, load_network(sc.network), drive_bus, "lockstep")
        thread = threading.Thread(target=drive.run, daemon=True)
        thread.start()
        try:
            with node_session("controller", sc, ctrl_bus, "lockstep", tmp_path) as ctrl:
                if kill_after_s is not None:
                    def kill():
                        while not ctrl.phases.started:
                            time.sleep(0.001)
                        time.sleep(kill_after_s)
                        ctrl.beat.due = float("inf")  # never due again
                    threading.Thread(target=kill, daemon=True).start()
                report = ctrl.run()
        finally:
            drive.stop_event.set()
            thread.join(5)
        heard = []
        while (msg := listener.recv(0.0)) is not None:
            if msg.arbitration_id == HEARTBEAT_ID:
                heard.append(msg.timestamp)
    return report, drive, ctrl, heard


def test_a_lockstep_run_with_the_drive_consuming_the_masters_heartbeat_completes(
        crane_fmu, tmp_path):
    # consumer time 1 s (multiplier 10): no pause of this loaded machine trips it
    report, drive, ctrl, heard = _lockstep_with_drive(crane_fmu, tmp_path, None,
                                                      heartbeat_multiplier=10)
    assert (report.outcome, report.cycles) == ("completed", 1000)
    assert drive.servo.consumed_heartbeats() == {MASTER_ID: 1000}
    # every one the controller sent is on the bus (its cadence: the fake-clock test above)
    assert len(heard) == ctrl.beat.sent >= 1 and drive.report.rejected_frames == {}
    assert not [e for e in drive.report.events if e[2] == "heartbeat_lost"]


def test_the_masters_heartbeat_stopped_faults_the_drive_with_emcy_0x8130(crane_fmu, tmp_path):
    report, drive, ctrl, heard = _lockstep_with_drive(crane_fmu, tmp_path, 0.2)
    print(report.reason)
    assert report.outcome == "drive_fault", report.reason
    assert "EMCY 0x8130" in report.reason, report.reason
    assert 0x8130 in [code for node_id, code, _ in ctrl.watch.emcy if node_id == 1]
    assert report.cycles < 10000


# -- lockstep with the master's heartbeat stays MIL, bit for bit -----------------------------
@pytest.mark.parametrize("transport", [
    "virtual", pytest.param("udp_multicast_1mbit", marks=pytest.mark.skipif(
        not udp_usable(), reason="needs root and iproute2 for the private network namespace"))])
def test_lockstep_with_the_masters_heartbeat_equals_mil(transport, crane_fmu, tmp_path):
    """Its frames share the bus (on the wire-timed UDP bus, the arbitration) with the cycle's;
    no device steps on them: the loop is MIL's."""
    sc = load_scenario(ROOT / "configs" / "paper_fig4.yaml")
    sc = replace(sc, run=replace(sc.run, duration_s=1.0, settle_time_s=0.5),
                 network=str(heartbeat_network(tmp_path, heartbeat_multiplier=10)))
    hil = run_hil(sc, resolve_bus(transport), "lockstep", tmp_path / "run", record=False)
    mil = run_mil(sc, crane_fmu)
    assert hil.summary["run"]["outcome"] == "completed", hil.summary["run"]["reason"]
    for name in SIGNALS.columns:
        assert np.array_equal(hil.signals[name], mil.signals[name]), name
    beats = [f for f in read_log(tmp_path / "run" / "frames.blf")
             if f.arbitration_id == HEARTBEAT_ID]
    assert beats and all(bytes(f.data) == b"\x05" for f in beats)


# -- the same 0x1016 entry as Lely's dcfgen makes of the exported file -----------------------
DCFGEN = shutil.which("dcfgen") or str(Path(sys.executable).parent / "dcfgen")


@pytest.mark.skipif(not Path(DCFGEN).exists(), reason="needs Lely's dcfgen (pip install "
                                                       "dcf-tools)")
def test_lelys_dcfgen_writes_the_drive_the_0x1016_entry_the_master_writes(tmp_path):
    from hil.cli import main

    flat = tmp_path / "flat.yml"
    assert main(["network", "export", str(heartbeat_network(tmp_path)), "--out",
                 str(flat)]) == 0
    run = subprocess.run([DCFGEN, "-v", "-d", str(tmp_path), str(flat)], capture_output=True,
                         text=True, cwd=tmp_path)
    assert run.returncode == 0, run.stderr[-1500:]
    entry = (MASTER_ID << 16 | 300).to_bytes(4, "little")  # what the master writes (above)
    assert (f"drive: writing 4 bytes to 0x1016/1: {entry.hex(' ').upper()}"
            in run.stdout), run.stdout
    assert "encoder: writing 4 bytes to 0x1016" not in run.stdout
