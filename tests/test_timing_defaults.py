"""The master's deadlines where the scenario leaves them unset (``hil.control.timing``): from
the drive's own watchdog (0x2002, 0x2003, read by SDO at bring-up) and the heartbeat times of
the network file; and the error that ends a run on one says what was measured and where the
limit came from."""

from dataclasses import replace
from pathlib import Path

import canopen
import pytest
import yaml

from fakebus import RowCollector
from hil.canopen.network import load_network
from hil.config.scenario import load_scenario
from hil.control.node import ControllerNode
from hil.control.timing import (FALLBACK_WATCHDOG_CYCLES, LOCKSTEP_LOST_S, lockstep_lost,
                                master_watchdog_cycles, verdict_cycles)
from hil.cycle import FakeClock
from scripted_plant import ScriptedBus, ScriptedPlant
from test_master_heartbeat import heartbeat_network

ROOT = Path(__file__).resolve().parents[1]
ENABLE_SYNCS = 4  # the scripted drive: time zero is the 4th SYNC


# -- the rules ------------------------------------------------------------------------------
def test_the_scenarios_watchdog_wins_else_the_drives_times_the_multiplier_plus_one():
    assert master_watchdog_cycles(7, 3, 3.0)[0] == 7
    cycles, why = master_watchdog_cycles(None, 3, 3.0)
    assert cycles == 10 and why.startswith("3 x the drive's watchdog of 3 SYNCs")
    assert master_watchdog_cycles(None, 5, 2.5)[0] == 14  # ceil(12.5) + 1
    assert master_watchdog_cycles(None, 0, 3.0)[0] == FALLBACK_WATCHDOG_CYCLES


def test_a_silent_drive_may_answer_for_its_heartbeat_consumer_time():
    assert verdict_cycles(0.3, 1e-3) == 300 and verdict_cycles(None, 1e-3) == 0


def test_lockstep_waits_for_the_longer_of_one_second_and_the_consumer_time():
    assert lockstep_lost(0.3) == (LOCKSTEP_LOST_S, "the limit 1.0 s")
    assert lockstep_lost(None)[0] == LOCKSTEP_LOST_S
    assert lockstep_lost(3.0) == (3.0, "the limit 3.0 s: the drive's heartbeat consumer time")


# -- against the scripted plant -------------------------------------------------------------
def _run(tmp_path, mode="realtime", script=lambda plant: None, watchdog_cycles=None,
         duration_s=0.05, network=None):
    sc = load_scenario(ROOT / "configs" / "paper_fig3.yaml")
    sc = replace(sc, run=replace(sc.run, duration_s=duration_s),
                 master=replace(sc.master, watchdog_cycles=watchdog_cycles))
    clock = FakeClock(100.0)
    plant = ScriptedPlant(clock)
    bus = ScriptedBus(plant, clock)
    script(plant)
    try:
        node = ControllerNode(sc, network or load_network(sc.network), bus, mode, clock=clock,
                              recorder=RowCollector())
        return node, node.run()
    finally:
        bus.shutdown()


def _silent_drive_from(k: int):
    return lambda plant: plant.dropped.update((n, "drive") for n in range(ENABLE_SYNCS + k,
                                                                          100_000))


def test_the_master_watchdog_follows_the_drives_0x2002_read_at_bring_up(tmp_path):
    node, rep = _run(tmp_path)
    assert node.supervisor.watchdog_cycles == 10  # the bench's drive: 3 x 3 + 1
    assert any(e[2] == "timing" and e[3].startswith("master watchdog 10 cycles (3 x the "
                                                    "drive's watchdog of 3 SYNCs")
               for e in rep.events)

    def slow_drive(plant):
        plant.drive.values[(0x2002, 0)] = 5  # the drive trips after 5 SYNC periods
        _silent_drive_from(5)(plant)
    node, rep = _run(tmp_path, script=slow_drive, duration_s=1.0)
    assert node.supervisor.watchdog_cycles == 16
    assert rep.outcome == "node_lost"
    # the reason: the measured silence, where the limit came from, the master's own lateness
    assert ("the drive sent no valid TPDO for 16 cycles from t = 0.005 s (3 x the drive's "
            "watchdog of 5 SYNCs (0x2002, 0x2003) + 1, master.watchdog_cycles unset; the "
            "master's SYNCs meanwhile up to") in rep.reason, rep.reason


def test_the_scenarios_watchdog_is_taken_as_given(tmp_path):
    node, rep = _run(tmp_path, watchdog_cycles=4, script=_silent_drive_from(5), duration_s=1.0)
    assert node.supervisor.watchdog_cycles == 4
    assert "no valid TPDO for 4 cycles from t = 0.005 s (master.watchdog_cycles;" in rep.reason


def _without_watchdog_objects(directory: Path) -> Path:
    """The default network file, its drive's EDS without 0x2002 and 0x2003."""
    text = (ROOT / "configs" / "canopen" / "crane_drive.eds").read_text()
    sections = text.split("\n[")  # each section from its name on
    eds = "\n[".join(x for x in sections if not x.startswith(("2002]", "2003]")))
    eds = eds.replace("SupportedObjects=4\n1=0x2000\n2=0x2001\n3=0x2002\n4=0x2003\n",
                      "SupportedObjects=2\n1=0x2000\n2=0x2001\n")
    (directory / "drive.eds").write_text(eds)
    net = yaml.safe_load(heartbeat_network(directory, producer_ms=0, consumer=False).read_text())
    net["nodes"]["drive"]["dcf"] = str(directory / "drive.eds")
    path = directory / "network.yaml"
    path.write_text(yaml.safe_dump(net))
    return path


def test_a_drive_that_declares_no_watchdog_gets_the_fallback(tmp_path):
    net = load_network(str(_without_watchdog_objects(tmp_path)))
    od = canopen.import_od(str(net.eds_path(net.node("drive")[1])), 1)
    assert 0x2001 in od and 0x2002 not in od and 0x2003 not in od
    node, rep = _run(tmp_path, network=net)
    assert rep.outcome == "completed"
    assert node.supervisor.watchdog_cycles == FALLBACK_WATCHDOG_CYCLES
    assert "the drive declares no watchdog" in node.supervisor.watchdog_why


@pytest.mark.parametrize("producer_ms, limit", [(100, "the limit 1.0 s"),
                                                (1000, "the limit 3.0 s: the drive's "
                                                       "heartbeat consumer time")])
def test_lockstep_ends_node_lost_after_the_limit_the_network_file_gives(tmp_path, producer_ms,
                                                                        limit):
    net = load_network(str(heartbeat_network(tmp_path, producer_ms=0, consumer=False)))
    name, drive = net.node("drive")
    net = replace(net, nodes={**net.nodes, name: replace(drive, heartbeat_producer=producer_ms)})
    object.__setattr__(net, "source", str(tmp_path / "network.yaml"))

    def silent(plant):
        plant.dropped.update((n, w) for n in range(ENABLE_SYNCS + 5, 100_000)
                             for w in ("drive", "encoder"))
        plant._heartbeat_s = producer_ms / 1000
    node, rep = _run(tmp_path, mode="lockstep", script=silent, duration_s=1.0, network=net)
    assert rep.outcome == "node_lost"
    seconds = 1.0 if producer_ms == 100 else 3.0
    assert f"no TPDO from the plant for {seconds:.1f} s (SYNC tick" in rep.reason, rep.reason
    assert rep.reason.endswith(f"lockstep; {limit})"), rep.reason
