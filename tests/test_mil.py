"""The MIL run: the paper scenarios meet the issue's targets; the bus effects are modelled."""

import gc
import json
import math
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from conftest import network_variant
from hil.plant.effects import clip, quantise
from hil.runs.mil import run_mil
from hil.rundir.schema import SIGNALS
from hil.rundir.files import read_signals, write_run
from hil.config.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[1]


def scenario(name, **run):
    s = load_scenario(ROOT / "configs" / f"{name}.yaml")
    return replace(s, run=replace(s.run, **run)) if run else s


@pytest.fixture(scope="module")
def fig_runs(crane_fmu):
    return {name: run_mil(scenario(name), crane_fmu)
            for name in ("paper_fig3", "paper_fig4", "paper_fig5")}


def test_fig3_meets_targets(fig_runs):
    c = fig_runs["paper_fig3"].summary["control"]
    assert c["final_error_m"] <= 0.005
    assert c["max_abs_sway_after_settle_rad"] <= 0.02


@pytest.mark.parametrize("name", ["paper_fig4", "paper_fig5"])
def test_disturbed_runs_stay_finite_and_track(fig_runs, name):
    r = fig_runs[name]
    assert np.all(np.isfinite(r.signals.array))
    assert r.summary["control"]["all_finite"] is True
    assert r.summary["control"]["rms_error_m"] <= 0.05


def test_fig5_sees_the_payload_schedule(fig_runs):
    sig = fig_runs["paper_fig5"].signals
    m = sig["payload_mass"]
    assert m.min() == pytest.approx(0.5) and m.max() == pytest.approx(2.0)


def test_one_row_per_cycle_on_the_grid(fig_runs):
    sig = fig_runs["paper_fig3"].signals
    assert sig.array.shape == (10000, len(SIGNALS.columns))
    assert np.array_equal(sig["t"], np.arange(10000) * 1e-3)
    assert fig_runs["paper_fig3"].summary["run"]["cycles"] == 10000
    assert fig_runs["paper_fig3"].summary["run"]["us_per_cycle"] > 0


@pytest.mark.parametrize("delay", [0, 1, 3])
def test_command_delay_quantisation_and_limit(crane_fmu, delay, tmp_path):
    # 0x6076 = 10 N rated: one per mille of the target torque is 0.01 N
    s = scenario("paper_fig3", duration_s=0.5, settle_time_s=0.1)
    s = replace(s, drive=replace(s.drive, delay_cycles=delay, force_limit_n=150.0),
                network=str(network_variant(tmp_path, drive=[(0x6076, 0, 10000)])))
    sig = run_mil(s, crane_fmu).signals
    cmd, applied = sig["force_cmd"], sig["force_applied"]
    expected = np.array([0.0] * delay + [clip(quantise(u, 0.01), 150.0) for u in cmd])
    assert np.array_equal(applied, expected[: len(applied)])
    assert np.abs(applied).max() == 150.0  # the start-up transient hits the limit


def test_controller_sees_quantised_position(crane_fmu, tmp_path):
    # with a coarse encoder (10 increments per 10 mm revolution: 1 mm) the command differs
    # from a run with the default 1 um
    s = scenario("paper_fig3", duration_s=0.3, settle_time_s=0.1)
    fine = run_mil(s, crane_fmu).signals
    net = network_variant(tmp_path, drive=[(0x608F, 1, 10)])
    coarse = run_mil(replace(s, network=str(net)), crane_fmu).signals
    assert not np.array_equal(fine["force_cmd"], coarse["force_cmd"])


def test_smc_baseline_is_one_config_field(crane_fmu):
    s = scenario("paper_fig3", duration_s=2.0, settle_time_s=1.0)
    smc = run_mil(replace(s, controller=replace(s.controller, kind="smc")), crane_fmu)
    afsmc = run_mil(s, crane_fmu)
    assert smc.summary["controller"] == "smc"
    assert not np.array_equal(smc.signals["force_cmd"], afsmc.signals["force_cmd"])
    assert np.all(np.isfinite(smc.signals.array))


def test_summary_and_signals_written(tmp_path, fig_runs):
    r = fig_runs["paper_fig4"]
    write_run(tmp_path, r.signals, r.summary)
    summary = json.loads((tmp_path / "summary.json").read_text())
    for key in ("rms_error_m", "final_error_m", "max_abs_error_after_settle_m",
                "max_abs_sway_after_settle_rad", "peak_force_n", "chattering_n_per_s",
                "energy_j"):
        assert math.isfinite(summary["control"][key])
    for key in ("cycles", "wall_s", "us_per_cycle"):
        assert summary["run"][key] > 0
    back = read_signals(tmp_path / "signals.csv")
    assert back.columns[:9] == ("t", "x", "phi", "x_dot", "phi_dot", "x_ref", "force_cmd",
                                "force_applied", "sigma")
    assert np.array_equal(back["x"], r.signals["x"])  # written at full precision


def test_metrics_recomputed_from_signals(fig_runs):
    r = fig_runs["paper_fig3"]
    sig = r.signals
    settled = sig["t"] >= 6.0
    c = r.summary["control"]
    assert c["max_abs_sway_after_settle_rad"] == np.abs(sig["phi"][settled]).max()
    assert c["final_error_m"] == abs(sig["x"][-1] - sig["x_ref"][-1])
    tv = np.abs(np.diff(sig["force_cmd"])).sum() / 10.0
    assert c["chattering_n_per_s"] == pytest.approx(tv)


def test_cli_mil_end_to_end(tmp_path, crane_fmu):
    import yaml

    cfg = yaml.safe_load((ROOT / "configs" / "paper_fig3.yaml").read_text())
    cfg["run"] = {"duration_s": 1.0, "settle_time_s": 0.5}
    path = tmp_path / "short.yaml"
    path.write_text(yaml.safe_dump(cfg))
    proc = subprocess.run([sys.executable, "-m", "hil.cli", "mil", str(path), "--out",
                           str(tmp_path / "run")], capture_output=True, text=True, cwd=ROOT)
    assert proc.returncode == 0, proc.stderr
    assert "tracking RMS error" in proc.stdout and "cost per cycle" in proc.stdout
    assert (tmp_path / "run" / "summary.json").exists()
    assert len(read_signals(tmp_path / "run" / "signals.csv")["t"]) == 1000


def test_boundary_layer_cuts_chattering(crane_fmu):
    from controller.params import SwitchingParams

    s = scenario("paper_fig3", duration_s=3.0, settle_time_s=2.0)
    sign = run_mil(s, crane_fmu).summary["control"]
    sat = run_mil(replace(s, controller=replace(
        s.controller, switching=SwitchingParams(kind="sat", boundary_layer=0.05))),
        crane_fmu).summary["control"]
    assert sat["chattering_n_per_s"] < sign["chattering_n_per_s"] / 5


def test_controller_table_holds_every_cycles_internals(fig_runs):
    # the law overwrites one Sample every step: the run copies each cycle's, and its theta
    from controller import make_law

    c = fig_runs["paper_fig4"].controller
    law = make_law(scenario("paper_fig4").controller)
    for k in range(400):
        u = law.step(*(float(c[name][k]) for name in ("x_meas", "phi_meas", "x_ref",
                                                        "x_ref_dot", "x_ref_ddot")))
        s = law.last
        assert (c["force_cmd"][k], c["sigma"][k], c["sigma_dot"][k], c["x_dot_est"][k],
                c["phi_dot_est"][k], c["w"][k], c["switching"][k]) == (
            u, s.sigma, s.sigma_dot, s.x_dot, s.phi_dot, s.w_n, s.switching_n)
        assert tuple(c[name][k] for name in law.adaptive_names) == law.adaptive_values()
    assert len(set(c["sigma"][:400])) > 300


def test_loop_runs_with_the_gc_paused_and_restores_it(crane_fmu):
    s = scenario("paper_fig3", duration_s=2.5, settle_time_s=0.1)
    seen = []
    run_mil(s, crane_fmu, progress=lambda k, n: seen.append((k, gc.isenabled())))
    assert seen == [(0, False), (1000, False), (2000, False), (2500, True)]
    gc.disable()
    try:
        run_mil(s, crane_fmu)
        assert not gc.isenabled()  # left as it was
    finally:
        gc.enable()
