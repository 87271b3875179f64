"""The network file in the dialect of ros2_canopen and Lely (``hil.canopen.network``)."""

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from hil.canopen.network import load_network
from hil.errors import ConfigError

DATA = Path(__file__).resolve().parent / "data"
DCFGEN = Path(sys.executable).parent / "dcfgen"  # dcf-tools in the venv, maybe not on PATH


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


# -- crane-hil network export: the flat form of Lely's dcfgen ----------------------------------
def _export(tmp_path, source) -> dict:
    from hil.cli import main
    from hil.config.loader import parse_yaml

    out = tmp_path / "flat.yml"
    assert main(["network", "export", str(source), "--out", str(out)]) == 0
    return parse_yaml(out.read_text())


def _dcfgen_slaves(flat: dict) -> dict:
    """What dcfgen reads as slaves: every top-level key but master, options and dotted ones."""
    return {k: v for k, v in flat.items() if k not in ("master", "options")
            and not k.startswith(".")}


def test_export_flattens_a_ros2_canopen_bus_file_into_dcfgens_form(tmp_path):
    flat = _export(tmp_path, DATA / "ros2_bus.yml")
    assert "nodes" not in flat and "defaults" not in flat
    slaves = _dcfgen_slaves(flat)
    assert set(slaves) == {"trolley_drive", "rope_encoder"}
    for name, node in slaves.items():
        assert Path(node["dcf"]).is_absolute() and Path(node["dcf"]).is_file(), name
        assert node["heartbeat_producer"] == 100 and node["heartbeat_multiplier"] == 3.0
    assert slaves["trolley_drive"]["node_id"] == 3 and slaves["rope_encoder"]["node_id"] == 4
    assert slaves["trolley_drive"]["sdo"] == [{"index": 0x6060, "sub_index": 0, "value": 10}]
    assert flat["master"]["sync_period"] == 1000
    assert flat["options"] == {"heartbeat_multiplier": 3.0}


def test_export_of_a_scenario_takes_its_sync_period(tmp_path):
    flat = _export(tmp_path, Path(__file__).resolve().parents[1] / "configs" / "paper_fig3.yaml")
    assert flat["master"]["sync_period"] == 1000  # controller.period_s 0.001
    assert set(_dcfgen_slaves(flat)) == {"drive", "encoder"}


@pytest.mark.skipif(shutil.which("dcfgen") is None and not DCFGEN.exists(),
                    reason="needs Lely's dcfgen (pip install dcf-tools)")
@pytest.mark.parametrize("source", ["tests/data/ros2_bus.yml", "configs/paper_fig3.yaml"])
def test_lelys_dcfgen_accepts_the_export(tmp_path, source):
    root = Path(__file__).resolve().parents[1]
    flat = tmp_path / "flat.yml"
    from hil.cli import main
    assert main(["network", "export", str(root / source), "--out", str(flat)]) == 0
    dcfgen = shutil.which("dcfgen") or str(DCFGEN)
    run = subprocess.run([dcfgen, "-d", str(tmp_path), str(flat)], capture_output=True,
                         text=True, cwd=tmp_path)
    assert run.returncode == 0, run.stderr[-1500:]
    assert (tmp_path / "master.dcf").is_file()
    # and the file as ros2_canopen writes it is what dcfgen refuses (the nesting)
    if source.endswith("ros2_bus.yml"):
        raw = subprocess.run([dcfgen, "-d", str(tmp_path), str(root / source)],
                             capture_output=True, text=True, cwd=tmp_path)
        assert raw.returncode != 0 and "KeyError: 'dcf'" in raw.stderr
