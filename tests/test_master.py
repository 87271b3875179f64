"""``hil.canopen.master`` (the start-up by SDO) and ``hil.canopen.pdo`` (mappings compiled
into codecs), directly: against the scripted plant on a fake bus (``scripted_plant``), the
expected SDO sequence written out here from CiA 301 and the network file."""

from dataclasses import replace
from pathlib import Path

import pytest

from hil.canopen.master import Master
from hil.canopen.network import SdoWrite, load_network
from hil.canopen.pdo import (MappedVariable, compile_pdo, entry, mapped_variables, signal_name,
                             split_entry)
from hil.cycle import FakeClock
from hil.errors import ConfigError, FrameError, NodeError
from scripted_plant import ScriptedBus, ScriptedNode, ScriptedPlant

ROOT = Path(__file__).resolve().parents[1]
INVALID = 0x80000000


@pytest.fixture
def plant():
    clock = FakeClock()
    plant = ScriptedPlant(clock)
    bus = ScriptedBus(plant, clock)
    yield plant
    bus.shutdown()


def configure(plant, network=None, period_s=1e-3, limit_n=100.0, lockstep_=False):
    events = []
    with Master(plant.bus, network or load_network(), lambda k, t: events.append((k, t))) as m:
        return m.configure(period_s, limit_n, lockstep=lockstep_), events


def writes(plant, node_id):
    return [(i, s, v) for n, rw, i, s, v in plant.sdo_log if n == node_id and rw == "w"]


def test_the_drive_is_configured_in_the_order_cia_301_prescribes(plant):
    cfg, _ = configure(plant)
    rpdo = [(0x1400, 1, 0x201 | INVALID), (0x1400, 2, 1), (0x1600, 0, 0),
            (0x1600, 1, 0x60400010), (0x1600, 2, 0x60710010), (0x1600, 0, 2), (0x1400, 1, 0x201)]
    tpdo = [(0x1800, 1, 0x181 | INVALID), (0x1800, 2, 1), (0x1A00, 0, 0),
            (0x1A00, 1, 0x60410010), (0x1A00, 2, 0x60640020), (0x1A00, 3, 0x60770010),
            (0x1A00, 0, 3), (0x1800, 1, 0x181)]
    assert writes(plant, 1) == [
        (0x1006, 0, 0), (0x1019, 0, 240), (0x1006, 0, 1000),  # SYNC off while its counter is set
        *rpdo, *tpdo, (0x1017, 0, 100), (0x6060, 0, 10), (0x6007, 0, 1),
        (0x6072, 0, round(100.0 / cfg.scaling.force_n_per_permille))]
    assert writes(plant, 2) == [
        (0x1006, 0, 0), (0x1019, 0, 240), (0x1006, 0, 1000),
        (0x1800, 1, 0x182 | INVALID), (0x1800, 2, 1), (0x1A00, 0, 0), (0x1A00, 1, 0x60040020),
        (0x1A00, 0, 1), (0x1800, 1, 0x182), (0x1017, 0, 100)]
    # NMT: reset communication to all before any SDO, start to each node after the last
    assert plant.nmt_log == [(0x82, 0), (0x01, 1), (0x01, 2)]


def test_what_the_devices_hold_is_read_back_into_codecs(plant):
    cfg, events = configure(plant)
    (tpdo,), (rpdo,) = cfg.drive.tpdos, cfg.drive.rpdos
    assert (tpdo.cob_id, tpdo.indices, tpdo.synchronous) == (0x181, (0x6041, 0x6064, 0x6077),
                                                             True)
    assert (rpdo.cob_id, rpdo.indices) == (0x201, (0x6040, 0x6071))
    assert [p.indices for p in cfg.encoder.tpdos] == [(0x6004,)]
    assert cfg.mode_display == 10 and cfg.drive.identity["product"] == 0x402
    # the codec decodes what the device sends, by the mapping the device holds
    data = plant.drive.pdo(0x1A00, {0x6041: 0x0237, 0x6064: -123456, 0x6077: -5})
    assert tpdo.codec.decode(data) == (0x0237, -123456, -5)
    assert ("nmt", "reset communication (all nodes)") in events


def test_an_aborted_sdo_names_the_node_the_object_and_the_abort_code(plant):
    plant.aborts[(2, 0x1019, 0)] = 0x06090011  # sub-index does not exist
    with pytest.raises(NodeError) as err:
        configure(plant)
    assert str(err.value) == ("encoder (node 2) 0x1019:0: SDO write aborted: Code 0x06090011, "
                              "Subindex does not exist")
    assert (0x01, 1) not in plant.nmt_log  # nothing is started


def test_a_node_without_boot_up_is_named(plant):
    net = load_network()
    net = replace(net, master=replace(net.master, boot_time=50))
    object.__setattr__(net, "source", load_network().source)
    plant.nodes.pop(2)  # the encoder is not on the bus
    with pytest.raises(NodeError, match=r"encoder \(node 2\) sent no boot-up within 50 ms"):
        configure(plant, net)


def test_a_node_of_the_wrong_profile_is_refused(plant):
    plant.drive.values[(0x1000, 0)] = 0x00020191  # CiA 401
    with pytest.raises(NodeError, match="profile 401, not CiA 402 as its role drive needs"):
        configure(plant)


def test_a_sync_period_that_differs_from_the_scenario_is_refused(plant):
    net = load_network()
    net = replace(net, master=replace(net.master, sync_period=500))
    object.__setattr__(net, "source", load_network().source)
    with pytest.raises(NodeError, match="sync_period 500 us differs"):
        configure(plant, net)
    assert plant.nmt_log == []  # refused before anything was sent


def _network_with(**node_changes):
    net = load_network()
    name, drive = net.node("drive")
    net = replace(net, nodes={**net.nodes, name: replace(drive, **node_changes)})
    object.__setattr__(net, "source", load_network().source)
    return net


def test_an_identity_other_than_the_network_files_is_refused_before_any_write(plant):
    with pytest.raises(NodeError, match=r"drive \(node 1\) 0x1018:2 product is 0x00000402, "
                                        r"the network file's product_code 0x00000403"):
        configure(plant, _network_with(product_code=0x403))
    assert writes(plant, 1) == [] and (0x01, 1) not in plant.nmt_log


def test_a_device_type_other_than_its_eds_says_is_refused(plant):
    plant.encoder.values[(0x1000, 0)] = 0x00020196  # CiA 406, multi-turn: not this EDS's
    with pytest.raises(NodeError, match=r"encoder \(node 2\) has device type 0x00020196, its "
                                        r"EDS 0x00010196"):
        configure(plant)


def test_a_write_the_network_file_asks_for_of_an_object_the_eds_lacks_is_sent(plant):
    """Sent anyway (the user asked): the device's abort is the one line that says why."""
    net = _network_with(sdo=(SdoWrite(0x5FFF, 0, 7),))
    with pytest.raises(NodeError) as err:
        configure(plant, net)
    assert str(err.value).startswith("drive (node 1) 0x5FFF:0: SDO write aborted: "
                                     "Code 0x06020000")


def test_lockstep_needs_a_drive_that_says_it_steps_per_sync(plant):
    cfg, _ = configure(plant, lockstep_=True)
    assert cfg.mode_display == 10  # 0x2001 = 1: configured
    plant.drive.values[(0x2001, 0)] = 0
    with pytest.raises(NodeError, match=r"lockstep refused: drive \(node 1\) has 0x2001 = 0"):
        configure(plant, lockstep_=True)


# -- hil.canopen.pdo ------------------------------------------------------------------------
def test_mapping_entries_pack_index_sub_and_bits():
    assert entry(0x6064, 0, 32) == 0x60640020
    assert split_entry(0x60640020) == (0x6064, 0, 32)
    assert signal_name("Position actual value") == "position_actual_value"


def test_a_mapping_compiles_into_a_codec_that_round_trips_at_its_size():
    od = ScriptedNode(1, "crane_drive.eds").od
    variables = mapped_variables(od, [entry(0x6041, 0, 16), entry(0x6064, 0, 32),
                                      entry(0x6077, 0, 16)], "drive tpdo 1")
    assert [(v.name, v.bits, v.signed) for v in variables] == [
        ("statusword", 16, False), ("position_actual_value", 32, True),
        ("torque_actual_value", 16, True)]
    pdo = compile_pdo("T", 1, 0x181, 1, variables)
    data = pdo.codec.encode(0xFFFF, -(1 << 31), 32767)
    assert len(data) == 8 and pdo.codec.decode(data) == (0xFFFF, -(1 << 31), 32767)
    assert data == bytes.fromhex("ffff00000080ff7f")  # little-endian from bit 0, in order
    with pytest.raises(FrameError):
        pdo.codec.encode(0, 1 << 31, 0)  # out of range: a status is never clamped


def test_a_command_is_saturated_and_an_odd_size_is_rounded_up_to_bytes():
    v = (MappedVariable(0x6040, 0, "controlword", 16, False),
         MappedVariable(0x6071, 0, "target_torque", 16, True),
         MappedVariable(0x2001, 0, "flag", 8, False))
    pdo = compile_pdo("R", 1, 0x201, 1, v, saturate=frozenset({"target_torque"}))
    assert pdo.codec.decode(pdo.codec.encode(0x0F, 1e9, 1)) == (0x0F, 32767, 1)
    assert len(pdo.codec.encode(0, 0, 0)) == 5


def test_a_mapping_the_object_dictionary_does_not_fit_is_a_config_error():
    od = ScriptedNode(1, "crane_drive.eds").od
    with pytest.raises(ConfigError, match="maps 0x6064:0 with 16 bits; its data type has 32"):
        mapped_variables(od, [entry(0x6064, 0, 16)], "drive tpdo 1")
    with pytest.raises(ConfigError, match="maps 0x5FFF:0, which the object dictionary"):
        mapped_variables(od, [entry(0x5FFF, 0, 8)], "drive tpdo 1")
    too_long = tuple(MappedVariable(0x6064, 0, f"p{i}", 32, True) for i in range(3))
    with pytest.raises(ConfigError, match="maps 96 bits; a CAN frame holds 64"):
        compile_pdo("T", 1, 0x181, 1, too_long)


def _with_sdo_timeouts(master_ms=None, encoder_ms=None):
    net = load_network()
    name, enc = net.node("encoder")
    net = replace(net, nodes={**net.nodes, name: replace(enc, sdo_timeout_ms=encoder_ms)})
    if master_ms is not None:
        net = replace(net, master=replace(net.master, sdo_timeout_ms=master_ms))
    object.__setattr__(net, "source", load_network().source)
    return net


def test_each_node_waits_its_own_sdo_timeout_else_the_masters(plant):
    """ros2_canopen's per-node ``sdo_timeout_ms``; unset, the master's (1000 ms)."""
    m = Master(plant.bus, _with_sdo_timeouts(encoder_ms=250), lambda k, t: None)
    assert m.links["encoder"].remote.sdo.RESPONSE_TIMEOUT == 0.25
    assert m.links["drive"].remote.sdo.RESPONSE_TIMEOUT == 1.0
    m = Master(plant.bus, _with_sdo_timeouts(master_ms=400), lambda k, t: None)
    assert {r: link.remote.sdo.RESPONSE_TIMEOUT for r, link in m.links.items()} == \
        {"drive": 0.4, "encoder": 0.4}


def test_an_sdo_server_that_never_answers_is_named_with_the_timeout_waited(plant):
    answer = plant._sdo
    plant._sdo = lambda node, data: [] if node.node_id == 2 else answer(node, data)
    with pytest.raises(NodeError, match=r"^encoder \(node 2\) 0x[0-9A-F]{4}:\d+: SDO (read|write) "
                                        r"failed: .*\(sdo_timeout_ms 50 of the network file\)$"):
        configure(plant, _with_sdo_timeouts(encoder_ms=50))


def test_sdo_and_enable_times_are_bounded():
    net = load_network()
    assert replace(net.master, sdo_timeout_ms=10**7).check()
    assert replace(net.master, enable_time=10**7).check()
    assert replace(net.node("drive")[1], sdo_timeout_ms=10**7).check()
    assert not replace(net.master, sdo_timeout_ms=300, enable_time=2000).check()
