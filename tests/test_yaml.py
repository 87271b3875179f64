"""YAML as the project reads it: YAML 1.2 core numbers and booleans, shipped files unchanged,
every unreadable file one line."""

import math
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from hil.config.loader import dump_yaml, load_yaml, parse_yaml
from hil.config.scenario import Scenario, load_scenario
from hil.errors import ConfigError

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("text, value", [
    ("1e-3", 1e-3), ("1E3", 1000.0), (".5", 0.5), ("+1.0e+6", 1e6), ("-2.5E-2", -0.025),
    ("+.5", 0.5), ("1.", 1.0), ("0x1F", 31), ("0o17", 15), ("-7", -7), ("012", 12),
    ("true", True), ("False", False), ("yes", "yes"), ("no", "no"), ("on", "on"),
    ("off", "off"), ("Y", "Y"), ("1_000", "1_000"), ("0b11", "0b11"), ("~", None),
])
def test_plain_scalars_follow_the_yaml_1_2_core_schema(text, value):
    got = parse_yaml(f"key: {text}")["key"]
    assert got == value and type(got) is type(value)


def _load_text(tmp_path: Path, text: str) -> Scenario:
    path = tmp_path / "s.yaml"
    path.write_text(text)
    return load_scenario(path)


def test_infinities_and_nan_are_floats_the_loader_then_rejects(tmp_path):
    assert parse_yaml("a: -.inf")["a"] == -math.inf and math.isnan(parse_yaml("a: .nan")["a"])
    with pytest.raises(ConfigError, match=r"run.duration_s \(=inf\) must be finite"):
        _load_text(tmp_path, "run: {duration_s: .inf}")


def test_exponents_without_a_dot_are_numbers_in_a_scenario(tmp_path):
    s = _load_text(tmp_path, "run: {duration_s: 2E1, settle_time_s: 1e1}\n"
                             "controller: {period_s: 1e-3}\n")
    assert (s.run.duration_s, s.run.settle_time_s, s.controller.period_s) == (20.0, 10.0, 1e-3)


def test_an_integer_field_takes_hex_and_octal_not_an_exponent(tmp_path):
    assert _load_text(tmp_path, "drive: {watchdog_cycles: 0x10}").drive.watchdog_cycles == 16
    assert _load_text(tmp_path, "drive: {watchdog_cycles: 0o17}").drive.watchdog_cycles == 15
    with pytest.raises(ConfigError, match=r"watchdog_cycles \(=1000.0\) must be an integer"):
        _load_text(tmp_path, "drive: {watchdog_cycles: 1e3}")


def test_yes_is_not_a_boolean(tmp_path):
    from hil.bus.transport import BusConfig

    (tmp_path / "b.yaml").write_text("interface: udp_multicast\nprivate_netns: yes\n")
    with pytest.raises(ConfigError, match=r"private_netns \(='yes'\) must be true or false"):
        load_yaml(BusConfig, tmp_path / "b.yaml")


@pytest.mark.parametrize("path", sorted((ROOT / "configs").rglob("*.yaml")),
                         ids=lambda p: str(p.relative_to(ROOT / "configs")))
def test_shipped_configs_read_the_same_as_with_yaml_1_1(path):
    text = path.read_text()
    assert parse_yaml(text) == yaml.safe_load(text)


def test_strings_that_look_like_numbers_or_booleans_survive_a_dump(tmp_path):
    s = Scenario(name="1e-3", description="yes")
    dump_yaml(s, tmp_path / "s.yaml")
    assert load_scenario(tmp_path / "s.yaml") == s
    raw = yaml.safe_load((tmp_path / "s.yaml").read_text())  # a YAML 1.1 reader too
    assert (raw["name"], raw["description"]) == ("1e-3", "yes")


def _mil(config: Path, tmp_path: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "hil.cli", "mil", str(config), "--out",
                           str(tmp_path / "out")], capture_output=True, text=True, cwd=ROOT)


def test_a_binary_config_is_one_line_and_exit_2(tmp_path):
    binary = Path(sys.executable).resolve()  # an executable, as a mistyped CONFIG could be
    proc = _mil(binary, tmp_path)
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.count("\n") == 1 and proc.stderr.startswith(f"error: {binary}: ")
    assert "not a text file: byte " in proc.stderr
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("text, where", [
    ("a: [1, 2", "line 1, column 9"),
    ("run:\n  duration_s: 1\n bad: 2\n", "line 3, column 2"),
    ("a: \x00", "#x0000"),
])
def test_invalid_yaml_is_one_line_with_its_position(tmp_path, text, where):
    cfg = tmp_path / "c.yaml"
    cfg.write_text(text)
    proc = _mil(cfg, tmp_path)
    assert proc.returncode == 2
    assert proc.stderr.count("\n") == 1 and "not valid YAML: " in proc.stderr
    assert where in proc.stderr, proc.stderr
