"""What a run may hold: a hard limit on run.duration_s, and the memory of the disturbance grid
and of a MIL run checked when the scenario is loaded, with the measured figures kept honest."""

import dataclasses
import subprocess
import sys
import tracemalloc
from dataclasses import replace
from pathlib import Path

import pytest
import yaml

from hil.config.loader import load_dataclass
from hil.config.scenario import (DISTURBANCE_CHANNELS, GRID_BYTES_PER_POINT, MAX_DURATION_S,
                                 MEMORY_LIMIT_BYTES, MIL_BYTES_PER_CYCLE, DisturbanceParams,
                                 Scenario, load_scenario, memory_problems)
from hil.errors import ConfigError

ROOT = Path(__file__).resolve().parents[1]


def _problems(data: dict) -> list[str]:
    with pytest.raises(ConfigError) as info:
        load_dataclass(Scenario, data, "s.yaml")
    return info.value.problems


def test_the_limits_are_the_documented_ones():
    assert MAX_DURATION_S == 86400.0 and MEMORY_LIMIT_BYTES == 2 * 1024 ** 3


def test_duration_has_a_hard_upper_bound():
    assert _problems({"run": {"duration_s": 1.0e6}}) == [
        "run.duration_s (=1e+06) must be <= 86400 (24 h)"]
    load_dataclass(Scenario, {"run": {"duration_s": 600.0}})  # 10 min: fine


def test_a_disturbance_grid_over_the_limit_is_rejected_at_load():
    day = _problems({"run": {"duration_s": 86400.0}})  # 24 h at 1 kHz: 7.7 GiB of grid
    assert len(day) == 1 and day[0].startswith("run.duration_s (=86400) at controller.period_s "
                                               "(=0.001): the disturbance grid")
    assert "7.72 GiB, more than the limit of 2 GiB" in day[0]
    fine = _problems({"run": {"duration_s": 10.0}, "controller": {"period_s": 1e-8}})
    assert "controller.period_s (=1e-08)" in fine[0] and "89.4 GiB" in fine[0]


def test_the_mil_limit_applies_to_a_mil_run_only():
    hour = load_dataclass(Scenario, {"run": {"duration_s": 3600.0}})  # grid 0.54 GiB: loads
    assert memory_problems(hour) == []
    (problem,) = memory_problems(hour, mil=True)
    assert problem == ("run.duration_s (=3600) at controller.period_s (=0.001): a MIL run of "
                       "3600000 cycles (3072 B each) would take 10.3 GiB, more than the limit "
                       "of 2 GiB")
    ten_min = load_dataclass(Scenario, {"run": {"duration_s": 600.0}})
    assert memory_problems(ten_min, mil=True) == []


def test_cli_mil_rejects_a_run_over_the_memory_limit_before_anything_runs(tmp_path):
    cfg = tmp_path / "long.yaml"
    cfg.write_text(yaml.safe_dump({"name": "long", "run": {"duration_s": 3600.0}}))
    out = tmp_path / "out"
    proc = subprocess.run([sys.executable, "-m", "hil.cli", "mil", str(cfg), "--out", str(out)],
                          capture_output=True, text=True, cwd=ROOT, timeout=60)
    assert proc.returncode == 2
    assert proc.stderr == f"error: {cfg}: {memory_problems(load_scenario(cfg), mil=True)[0]}\n"
    assert not out.exists()


def test_cli_rejects_a_huge_duration_at_once(tmp_path):
    cfg = tmp_path / "huge.yaml"
    cfg.write_text("run:\n  duration_s: 1.0e+6\n")
    proc = subprocess.run([sys.executable, "-m", "hil.cli", "run", str(cfg), "--out",
                           str(tmp_path / "out"), "--bus", "virtual"],
                          capture_output=True, text=True, cwd=ROOT, timeout=60)
    assert proc.returncode == 2
    assert proc.stderr == f"error: {cfg}: run.duration_s (=1e+06) must be <= 86400 (24 h)\n"


def test_the_grid_figure_holds_for_a_noisy_channel():
    import scipy.signal  # noqa: F401 - imported before tracing: its import allocates too

    from hil.plant.disturbance import DisturbanceChannel, DisturbanceSignal, NoiseComponent

    assert DISTURBANCE_CHANNELS == len(dataclasses.fields(DisturbanceParams))
    channel = DisturbanceChannel(bound=10.0, components=(NoiseComponent(), NoiseComponent(seed=1)))
    n = 200_000
    tracemalloc.start()
    try:
        signal = DisturbanceSignal(channel, 1e-3, n + 2)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert len(signal.noise) == n + 2
    assert peak / n <= GRID_BYTES_PER_POINT


def test_the_mil_figure_holds_for_the_afsmc(crane_fmu):
    """The memory a MIL cycle adds (the peak of a 3 s run minus a 1 s run's, per cycle)."""
    from hil.runs.mil import run_mil

    base = load_scenario(ROOT / "configs" / "paper_fig4.yaml")

    def peak(duration_s: float) -> int:
        s = replace(base, run=replace(base.run, duration_s=duration_s, settle_time_s=0.2))
        tracemalloc.start()
        try:
            run_mil(s, crane_fmu)
            return tracemalloc.get_traced_memory()[1]
        finally:
            tracemalloc.stop()

    peak(0.5)  # first-use allocations (imports, caches) out of the way
    per_cycle = (peak(3.0) - peak(1.0)) / 2000
    assert base.controller.kind == "afsmc"
    assert 1000 < per_cycle <= MIL_BYTES_PER_CYCLE
