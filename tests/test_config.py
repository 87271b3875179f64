"""Scenario configs: the shipped ones load; a bad one gives one error listing every problem."""

import subprocess
import sys
from pathlib import Path

import pytest

from hil.config.loader import load_dataclass
from hil.errors import ConfigError
from hil.config.scenario import Scenario, load_scenario

ROOT = Path(__file__).resolve().parents[1]
PAPER = ["paper_fig3", "paper_fig4", "paper_fig5"]


@pytest.mark.parametrize("name", PAPER)
def test_paper_configs_load(name):
    s = load_scenario(ROOT / "configs" / f"{name}.yaml")
    assert s.name == name
    assert (s.plant.x0_m, s.plant.phi0_rad) == (0.0, 0.2)
    assert s.run.duration_s == 10.0
    assert s.reference(0.0)[0] == 0.0 and s.reference(10.0)[0] == 1.0
    assert s.controller.period_s == 1e-3


def test_fig4_and_fig5_disturbances_within_paper_bounds():
    for name in ("paper_fig4", "paper_fig5"):
        s = load_scenario(ROOT / "configs" / f"{name}.yaml")
        assert s.disturbance.eta_x.bound <= 10.0 and s.disturbance.eta_phi.bound <= 20.0
        assert s.disturbance.eta_x.components and s.disturbance.eta_phi.components


def test_fig5_payload_changes_each_way_within_range():
    s = load_scenario(ROOT / "configs" / "paper_fig5.yaml")
    masses = [s.payload(t / 100) for t in range(1001)]
    assert min(masses) == pytest.approx(0.5) and max(masses) == pytest.approx(2.0)
    steps = [b - a for a, b in zip(masses, masses[1:])]
    assert any(d > 0 for d in steps) and any(d < 0 for d in steps)


BAD = {
    "run": {"duration_s": -1, "speed": 3},
    "controller": {"mu_per_s": -3, "switching": {"kind": "tanh"},
                   "adaptation": {"theta_g_min": 200}},
    "reference": {"kind": "spline"},
    "drive": {"delay_cycles": 1.5, "force_limit_n": "big"},
}


def test_every_problem_reported_with_its_path():
    with pytest.raises(ConfigError) as info:
        load_dataclass(Scenario, BAD, "bad.yaml")
    problems = info.value.problems
    expected = [
        "run.speed: unknown key",
        "run.duration_s (=-1.0) must be > 0",
        "controller.mu_per_s (=-3.0) must be > 0",
        "controller.switching.kind (='tanh') must be one of sign, sat",
        "controller.adaptation.theta_g_max (=150.0) must be > theta_g_min (=200.0)",
        "reference.kind (='spline') must be one of quintic, trapezoid, sine, waypoints",
        "drive.delay_cycles (=1.5) must be an integer",
        "drive.force_limit_n (='big') must be a number",
    ]
    for e in expected:
        assert any(p.startswith(e) for p in problems), (e, problems)
    assert len(problems) == len(expected)


def test_cross_field_rule_on_settle_time():
    with pytest.raises(ConfigError, match=r"settle_time_s \(=12.0\) must be < run.duration_s"):
        load_dataclass(Scenario, {"run": {"settle_time_s": 12.0}})


def test_cli_rejects_bad_config_with_exit_2_and_runs_nothing(tmp_path):
    import yaml

    cfg = tmp_path / "bad.yaml"
    cfg.write_text(yaml.safe_dump(BAD))
    out = tmp_path / "out"
    proc = subprocess.run([sys.executable, "-m", "hil.cli", "mil", str(cfg), "--out", str(out)],
                          capture_output=True, text=True, cwd=ROOT)
    assert proc.returncode == 2
    assert proc.stderr.startswith("error: ")
    assert "8 problem(s)" in proc.stderr and "controller.mu_per_s" in proc.stderr
    assert "Traceback" not in proc.stderr
    assert not out.exists()


def test_cli_reports_unreadable_and_invalid_yaml(tmp_path):
    for text, msg in ((None, "cannot read file"), ("a: [1, 2", "not valid YAML")):
        cfg = tmp_path / "c.yaml"
        if text is not None:
            cfg.write_text(text)
        proc = subprocess.run([sys.executable, "-m", "hil.cli", "mil", str(cfg), "--out",
                               str(tmp_path / "o")], capture_output=True, text=True, cwd=ROOT)
        assert proc.returncode == 2 and msg in proc.stderr
