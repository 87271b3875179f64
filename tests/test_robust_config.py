"""No traceback from any config (issue 17, item 6): a device, a pipe or a huge file is refused
before it is read whole, duplicate keys are errors, an empty file warns, every problem of a
run's files comes in one round (exit 2), and every count a user sets has an upper bound."""

from __future__ import annotations

import os
import warnings
from pathlib import Path

import pytest

from hil.cli import main
from hil.config.scenario import MAX_DELAY_CYCLES, Scenario, load_scenario
from hil.config.loader import load_yaml
from hil.errors import ConfigError, ConfigWarning
from hil.config.yaml12 import MAX_CONFIG_BYTES

ROOT = Path(__file__).resolve().parents[1]


def _cli(capsys, *argv: str) -> tuple[int, str]:
    code = main(list(argv))
    return code, capsys.readouterr().err


def test_a_device_is_refused_without_reading_it():
    # before: /dev/zero was read whole (MemoryError after filling the memory)
    with pytest.raises(ConfigError, match="not a regular file"):
        load_scenario("/dev/zero")


def test_a_pipe_is_refused_without_waiting_for_a_writer(tmp_path):
    fifo = tmp_path / "s.yaml"
    os.mkfifo(fifo)
    with pytest.raises(ConfigError, match="not a regular file"):
        load_scenario(fifo)


def test_a_file_over_the_bound_is_refused(tmp_path):
    big = tmp_path / "big.yaml"
    big.write_text("# " + "x" * MAX_CONFIG_BYTES + "\n")
    with pytest.raises(ConfigError, match="larger than 1 MiB"):
        load_scenario(big)


def test_a_key_given_twice_is_an_error_naming_both_lines(tmp_path):
    # before: PyYAML kept the second run: silently
    f = tmp_path / "s.yaml"
    f.write_text("run: {duration_s: 3.0, settle_time_s: 1.0}\ndrive: {delay_cycles: 2}\n"
                 "run: {duration_s: 2.0}\n")
    with pytest.raises(ConfigError) as exc:
        load_scenario(f)
    assert exc.value.problems[0] == "duplicate key 'run' at line 3, column 1 (first at line 1)"


def test_a_nested_duplicate_key_is_found_too(tmp_path):
    f = tmp_path / "s.yaml"
    f.write_text("drive:\n  delay_cycles: 1\n  delay_cycles: 2\n")
    with pytest.raises(ConfigError, match=r"duplicate key 'delay_cycles' at line 3"):
        load_scenario(f)


def test_an_empty_config_warns_in_one_line(tmp_path, capsys):
    # before: an empty file ran the defaults silently
    f = tmp_path / "empty.yaml"
    f.write_text("# nothing\n")
    with pytest.warns(ConfigWarning, match="is empty: every key takes its default"):
        assert load_scenario(f) == Scenario()
    code, err = _cli(capsys, "mil", str(f), "--out", str(tmp_path / "out"))
    assert code == 0
    assert err.splitlines()[0] == f"warning: {f} is empty: every key takes its default"


def test_a_full_config_does_not_warn(tmp_path):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        load_scenario(ROOT / "configs" / "paper_fig3.yaml")


BAD = """\
run: {duration_s: 1.0, settle_time_s: 5.0}
controller: {mu_per_s: -3}
drive: {delay_cycles: 0, force_limit_n: -1}
master: {rx_deadline_fraction: 2.0}
network: missing_network.yaml
"""


def test_every_problem_of_a_run_in_one_round(tmp_path, capsys):
    # before: 4 problems, then (fixed) 1 (settle time), then the network, then delay_cycles
    f = tmp_path / "bad.yaml"
    f.write_text(BAD)
    code, err = _cli(capsys, "run", str(f), "--out", str(tmp_path / "out"),
                     "--fault", "drop:probability=3")
    assert code == 2
    lines = err.splitlines()
    assert lines[0] == f"error: {f}: 7 problem(s):"
    assert lines[1:6] == ["  - controller.mu_per_s (=-3.0) must be > 0",
                          "  - drive.force_limit_n (=-1.0) must be > 0",
                          "  - master.rx_deadline_fraction (=2.0) must be < 1",
                          "  - run.settle_time_s (=5.0) must be < run.duration_s (=1.0)",
                          "  - --fault 'drop:probability=3': probability (=3.0) must be <= 1"]
    assert "missing_network.yaml: cannot read file" in lines[6]
    assert lines[7].startswith("  - drive.delay_cycles (=0) must be >= 1 in a HIL run")
    assert not (tmp_path / "out").exists()


def test_a_cross_field_rule_is_not_judged_on_a_default_that_stood_in(tmp_path):
    # duration_s is wrong: its default (10 s) must not make settle_time_s look wrong
    f = tmp_path / "s.yaml"
    f.write_text("run: {duration_s: -1.0, settle_time_s: 12.0}\n")
    with pytest.raises(ConfigError) as exc:
        load_scenario(f)
    assert exc.value.problems == ["run.duration_s (=-1.0) must be > 0"]


@pytest.mark.parametrize("yaml_text, problem", [
    # before: 10^7 was accepted and stalled the end of the run
    ("drive: {delay_cycles: 10000000}", f"drive.delay_cycles (=10000000) must be <= "
                                        f"{MAX_DELAY_CYCLES}"),
    ("drive: {watchdog_cycles: 100000000}", "drive.watchdog_cycles (=100000000) must be <= "
                                            "10000"),
    ("master: {watchdog_cycles: 100000000}", "master.watchdog_cycles (=100000000) must be <= "
                                             "10000"),
    ("faults: [{kind: drop, burst: 100000000}]", "faults[0].burst (=100000000) must be <= "
                                                 "65535; a longer loss is a silence"),
    # before: a negative noise seed was a ValueError traceback from numpy during the run
    ("disturbance: {eta_x: {bound: 1, components: [{kind: noise, seed: -1}]}}",
     "disturbance.eta_x.components[0].seed (=-1) must be 0 .. 4294967295"),
])
def test_every_count_has_an_upper_bound(tmp_path, yaml_text, problem):
    f = tmp_path / "s.yaml"
    f.write_text(yaml_text + "\n")
    with pytest.raises(ConfigError) as exc:
        load_scenario(f)
    assert exc.value.problems == [problem]


def test_the_bounds_themselves_are_accepted(tmp_path):
    f = tmp_path / "s.yaml"
    f.write_text(f"drive: {{delay_cycles: {MAX_DELAY_CYCLES}, watchdog_cycles: 10000}}\n"
                 "faults: [{kind: drop, burst: 65535}]\n")
    s = load_scenario(f)
    assert (s.drive.delay_cycles, s.faults[0].burst) == (MAX_DELAY_CYCLES, 65535)


def test_a_bus_file_is_read_with_the_same_bounds(tmp_path):
    from hil.bus.transport import BusConfig

    with pytest.raises(ConfigError, match="not a regular file"):
        load_yaml(BusConfig, "/dev/zero")
