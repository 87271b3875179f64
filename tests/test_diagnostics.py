"""The law's diagnostics of one run (issue 19, item 4): the warning at the start of
``crane-hil mil`` and ``crane-hil run`` when the scenario's plant violates the AFSMC's
assumptions, the summary's ``law`` section, and the report's diagnostics figure drawn from
the controller's table."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from hil.cli import main
from hil.report.diagnostics import at_bound_share, command_terms, moving_rms
from hil.report.run import load_run
from hil.report.write import write_report
from hil.rundir.schema import Schema, Table

ROOT = Path(__file__).resolve().parents[1]


def _config(tmp_path: Path, *, duration_s: float = 0.3, kind: str = "afsmc",
            **plant) -> Path:
    data = yaml.safe_load((ROOT / "configs" / "paper_fig4.yaml").read_text())
    data.setdefault("run", {}).update(duration_s=duration_s, settle_time_s=duration_s / 2)
    data.setdefault("controller", {})["kind"] = kind
    data.setdefault("plant", {}).update(plant)
    f = tmp_path / f"{kind}_{duration_s}_{'_'.join(map(str, plant.values()))}.yaml"
    f.write_text(yaml.safe_dump(data))
    return f


def _warnings(text: str) -> list[str]:
    return [line for line in text.splitlines() if line.startswith("WARNING")]


def test_mil_warns_once_per_violated_assumption_on_stderr(tmp_path, capsys, crane_fmu):
    assert main(["mil", str(_config(tmp_path)), "--out", str(tmp_path / "paper")]) == 0
    out, err = capsys.readouterr()
    (line,) = _warnings(err)  # the paper's g_ = 1/(M+m) is not a lower bound of g
    assert "g_ = 0.202 1/kg is not a lower bound of g" in line and not _warnings(out)
    short = _config(tmp_path, l_m=0.55)  # near alpha_u / alpha_a = 0.5 m
    assert main(["mil", str(short), "--out", str(tmp_path / "short")]) == 0
    lines = _warnings(capsys.readouterr().err)
    assert len(lines) == 2 and "rope length 0.55 m is near alpha_u / alpha_a" in lines[1]
    smc = _config(tmp_path, kind="smc")  # assumptions of the AFSMC's proof only
    assert main(["mil", str(smc), "--out", str(tmp_path / "smc")]) == 0
    assert not _warnings(capsys.readouterr().err)


def test_run_warns_at_start_too(tmp_path, capsys, crane_fmu):
    import signal

    before = signal.getsignal(signal.SIGINT)
    code = main(["run", str(_config(tmp_path, duration_s=0.1)), "--out", str(tmp_path / "r"),
                 "--bus", "virtual", "--mode", "lockstep", "--no-recording"])
    assert code == 0
    # the run gives its caller's handlers back: a SIGINT left ignored is inherited by every
    # process started afterwards (a web viewer then ignored Ctrl-C, tests/test_recording.py)
    assert signal.getsignal(signal.SIGINT) is before
    err = capsys.readouterr().err
    (line,) = _warnings(err)
    assert "not a lower bound of g" in line
    assert err.index("WARNING") < err.index("bus: ")  # before the run starts


def test_the_summary_holds_what_the_diagnostics_need(tmp_path, crane_fmu):
    assert main(["mil", str(_config(tmp_path)), "--out", str(tmp_path / "a")]) == 0
    law = json.loads((tmp_path / "a" / "summary.json").read_text())["law"]
    assert law["theta_f_bounds"] == [-200.0, 200.0] and law["theta_g_bounds"] == [50.0, 150.0]
    assert law["sigma_gain_n"] == pytest.approx(250.0 / (1 / 4.94), rel=1e-3)
    assert main(["mil", str(_config(tmp_path, kind="smc")), "--out", str(tmp_path / "s")]) == 0
    assert "law" not in json.loads((tmp_path / "s" / "summary.json").read_text())


def test_report_of_a_mil_run_draws_the_diagnostics_from_the_controller_table(tmp_path,
                                                                              crane_fmu):
    run_dir = tmp_path / "run"
    assert main(["mil", str(_config(tmp_path)), "--out", str(run_dir)]) == 0
    written = write_report([run_dir], tmp_path / "report")
    names = sorted(p.name for p in written)
    assert names == ["run_diagnostics.png", "run_paper.png"]  # no bus timing in MIL
    run = load_run(run_dir)
    terms = command_terms(run.controller)
    sigma_term = -run.summary["law"]["sigma_gain_n"] * run.controller["sigma"]
    assert np.allclose(terms["-(mu/g_) sigma"], sigma_term, rtol=1e-9, atol=1e-9)
    total = terms["w"] + terms["-(mu/g_) sigma"] + terms["-switching"]
    assert np.allclose(total, run.controller["force_cmd"], rtol=1e-12, atol=1e-9)
    assert terms["w"].any() and terms["-switching"].any()


def test_the_smc_gets_the_figure_without_the_bounds_panel(tmp_path, crane_fmu):
    run_dir = tmp_path / "smc"
    assert main(["mil", str(_config(tmp_path, kind="smc")), "--out", str(run_dir)]) == 0
    assert (tmp_path / "r" / "smc_diagnostics.png") in write_report([run_dir], tmp_path / "r")


def test_at_bound_share_counts_the_rules_at_either_bound():
    schema = Schema("controller", ("t", "theta_g_0", "theta_g_1", "theta_g_2", "theta_g_3"))
    rows = np.array([[0.0, 50.0, 100.0, 150.0, 120.0],
                     [1.0, 49.0, 151.0, 150.0, 50.0],
                     [2.0, 51.0, 149.0, 100.0, 60.0]])
    share = at_bound_share(Table(schema, rows), "theta_g", (50.0, 150.0))
    assert share.tolist() == [0.5, 1.0, 0.0]
    assert at_bound_share(Table(schema, rows), "theta_f", (-1.0, 1.0)) is None


def test_moving_rms_is_the_rms_of_the_last_samples():
    v = np.array([3.0, -4.0, 0.0, math.nan, 1.0])
    assert moving_rms(v, 2) == pytest.approx([3.0, math.sqrt(12.5), math.sqrt(8.0), 0.0,
                                              math.sqrt(0.5)])
