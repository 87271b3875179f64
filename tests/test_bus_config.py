"""Bus files: the UDP multicast bus needs private_netns: true, and never opens on the host's
network whatever its config says."""

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from hil.bus.netns import in_private_namespace
from hil.bus.transport import BusConfig, open_bus, resolve_bus
from hil.config.loader import load_yaml
from hil.errors import BusError, ConfigError

ROOT = Path(__file__).resolve().parents[1]
NEEDS_PRIVATE = ("private_netns (=false) must be true for interface udp_multicast: its "
                 "multicast must stay in a private network namespace, never on the host's "
                 "network")


@pytest.fixture
def host_udp_file(tmp_path) -> Path:
    path = tmp_path / "host_udp.yaml"
    path.write_text("interface: udp_multicast\nchannel: 239.74.163.2\nport: 43113\n")
    return path


def test_udp_multicast_without_private_netns_is_rejected_naming_file_and_key(host_udp_file):
    with pytest.raises(ConfigError) as info:
        load_yaml(BusConfig, host_udp_file)
    assert str(info.value) == f"{host_udp_file}: {NEEDS_PRIVATE}"
    false = host_udp_file.with_name("false.yaml")
    false.write_text(host_udp_file.read_text() + "private_netns: false\n")
    with pytest.raises(ConfigError, match="private_netns"):
        load_yaml(BusConfig, false)


def test_shipped_bus_files_load_and_the_udp_one_is_private():
    for path in sorted((ROOT / "configs" / "bus").glob("*.yaml")):
        cfg = resolve_bus(path.stem)
        assert cfg.private_netns == (cfg.interface == "udp_multicast"), path


@pytest.mark.skipif(in_private_namespace(), reason="this test runs in a private namespace")
def test_node_bus_refuses_udp_multicast_outside_a_namespace_whatever_the_config(monkeypatch):
    import can

    def must_not_open(**kwargs):
        raise AssertionError(f"the bus was opened on the host's network: {kwargs}")

    monkeypatch.setattr(can, "Bus", must_not_open)
    unchecked = BusConfig(interface="udp_multicast", channel="239.74.163.2")  # no check()
    with pytest.raises(BusError, match="outside a private network namespace"):
        open_bus(unchecked)


@pytest.mark.skipif(os.geteuid() != 0 or not shutil.which("unshare"),
                    reason="needs root and unshare: the command runs in an empty network "
                           "namespace, so that nothing could reach the host's network")
def test_cli_run_refuses_the_file_with_exit_2_before_anything_runs(host_udp_file, tmp_path):
    out = tmp_path / "out"
    proc = subprocess.run(["unshare", "--net", sys.executable, "-m", "hil.cli", "run",
                           str(ROOT / "configs" / "paper_fig3.yaml"), "--bus",
                           str(host_udp_file), "--out", str(out), "--mode", "lockstep"],
                          capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert proc.returncode == 2
    assert proc.stderr == f"error: {host_udp_file}: {NEEDS_PRIVATE}\n"
    assert not out.exists()
