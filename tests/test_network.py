"""The network file in the dialect of ros2_canopen and Lely (``hil.canopen.network``)."""

from pathlib import Path

import pytest

from hil.canopen.network import load_network
from hil.errors import ConfigError

DATA = Path(__file__).resolve().parent / "data"


def test_a_ros2_canopen_bus_file_loads_unmodified_with_roles_from_device_types():
    net = load_network(str(DATA / "ros2_bus.yml"))
    assert {n: (p.node_id, p.role) for n, p in net.nodes.items()} == {
        "trolley_drive": (3, "drive"), "rope_encoder": (4, "encoder")}
    drive = net.nodes["trolley_drive"]
    # defaults merged, the node's own keys win; ros2_canopen's driver keys kept aside
    assert (drive.heartbeat_producer, drive.revision_number, drive.driver) == (
        100, 1, "ros2_canopen::Cia402Driver")
    assert net.nodes["rope_encoder"].driver == "ros2_canopen::ProxyDriver"
    assert net.driver_params["trolley_drive"] == {"period": 10, "position_mode": 10}
    assert (net.master.node_id, net.master.sync_period, net.master.package) == (
        1, 1000, "canopen_master_driver")
    assert net.eds_path(drive) == DATA / "foreign_drive.eds"  # @BUS_CONFIG_PATH@: here


def test_the_former_key_names_are_read_as_aliases(tmp_path):
    text = (DATA / "ros2_bus.yml").read_text().replace(
        "  sync_period: 1000\n", "  sync_period: 1000\n  boot_timeout_ms: 700\n").replace(
        "        transmission: 0x01\n", "        transmission: 0x01\n        event_timer_ms: 5\n")
    (tmp_path / "bus.yml").write_text(text.replace('"@BUS_CONFIG_PATH@"', f'"{DATA}"'))
    net = load_network(str(tmp_path / "bus.yml"))
    assert net.master.boot_time == 700
    assert net.nodes["trolley_drive"].rpdo[1].event_timer == 5


def test_a_node_whose_profile_gives_no_role_is_named(tmp_path):
    text = (DATA / "ros2_bus.yml").read_text().replace('"foreign_encoder.eds"',
                                                       '"foreign_drive.eds"')
    (tmp_path / "bus.yml").write_text(text.replace('"@BUS_CONFIG_PATH@"', f'"{DATA}"'))
    with pytest.raises(ConfigError, match="exactly one node with role encoder, found 0"):
        load_network(str(tmp_path / "bus.yml"))
