"""``crane-hil report`` on a sweep: the maps, distributions, pass/fail and worst points of a
results table written as a sweep writes it (no Ray needed)."""

from __future__ import annotations

import json
import math

from hil.report.sweep import is_sweep, passes, sweep_report
from hil.rundir.schema import DIAG_PREFIX, METRIC_PREFIX, RESULT_DIAGNOSTICS, RESULT_METRICS, \
    SWEEP_MANIFEST, SWEEP_RESULTS
from hil.sweep.results import write_results

AXES = ["plant.l_m", "payload.mass_kg", "seed_draw"]


def _row(i, variant, l, m, draw, rms, outcome="completed", error=""):
    row = {"point": i, "key": f"k{i:03d}", "variant": variant, "controller": variant,
           "mode": "mil", "outcome": outcome, "error": error, "wall_s": 0.2, "run_wall_s": 0.1,
           "worker_node": "n", "worker_host": "h", "worker_pid": 1, "warnings": "",
           "param.plant.l_m": l, "param.payload.mass_kg": m, "param.seed_draw": draw,
           **{METRIC_PREFIX + k: 0.0 for k in RESULT_METRICS},
           **{DIAG_PREFIX + k: 0.0 for k in RESULT_DIAGNOSTICS}}
    row[METRIC_PREFIX + "rms_error_m"] = rms
    return row


def _sweep_dir(tmp_path):
    rows, i = [], 0
    for variant in ("afsmc", "smc"):
        for l in (0.5, 0.8):
            for m in (1.0, 2.0):
                for draw in (0.1, 0.2):
                    bad = variant == "afsmc" and l == 0.5
                    rows.append(_row(i, variant, l, m, draw, 0.12 if bad else 0.01 * m + draw / 100))
                    i += 1
    rows[-1] = _row(i - 1, "smc", 0.8, 2.0, 0.2, math.nan, "error", "ConfigError: bad")
    write_results(tmp_path / SWEEP_RESULTS, rows, AXES)
    (tmp_path / SWEEP_MANIFEST).write_text(json.dumps({
        "name": "t", "axes": AXES, "grid_axes": AXES[:2], "random_axes": AXES[2:],
        "variants": ["afsmc", "smc"], "thresholds": {"rms_error_m": {"max": 0.05}},
        "report_metrics": ["rms_error_m"]}))
    return rows


def test_passes_judges_each_threshold_and_nan_fails():
    row = _row(0, "afsmc", 1, 1, 0, 0.1)
    assert passes(row, {"rms_error_m": {"max": 0.2}}) == (True, [])
    ok, missed = passes(row, {"rms_error_m": {"max": 0.05, "min": 0.2}})
    assert not ok and len(missed) == 2
    row[METRIC_PREFIX + "rms_error_m"] = math.nan
    assert not passes(row, {"rms_error_m": {"max": 1.0}})[0]
    assert passes({**row, "outcome": "error"}, {}) == (False, ["error"])


def test_the_report_of_a_sweep_maps_judges_and_names_the_worst(tmp_path):
    _sweep_dir(tmp_path)
    assert is_sweep(tmp_path) and not is_sweep(tmp_path / "report")
    written = sweep_report(tmp_path)
    names = {p.name for p in written}
    assert {"map_rms_error_m.png", "distribution_rms_error_m.png", "sweep.md"} <= names
    assert all(p.stat().st_size > 1000 for p in written if p.suffix == ".png")
    text = (tmp_path / "report" / "sweep.md").read_text()
    # afsmc: the 4 points at l = 0.5 fail; smc: the error row fails
    assert "| afsmc | 8 | 4 | 4 | 0 | 0 | 0 |" in text
    assert "| smc | 8 | 7 | 1 | 0 | 1 | 0 |" in text
    # the map: worst over the draws and the variants side by side, l down, m across
    assert "| 0.5 | afsmc | 0.12 | 0.12 |" in text
    assert "| 0.8 | smc | 0.012 | inf |" in text  # the error is the worst there is
    worst = text.split("Worst")[1].splitlines()
    assert "error: ConfigError: bad" in worst[4]  # the error row first, then the 0.12s
    assert "crane-hil mil" in worst[4] and "points/k015.yaml" in worst[4]
    assert "| afsmc | 0.5 |" in worst[5]


def test_crane_hil_report_on_a_sweep_directory(tmp_path, capsys):
    from hil.cli import main

    _sweep_dir(tmp_path)
    assert main(["report", str(tmp_path), "--out", str(tmp_path / "r")]) == 0
    assert (tmp_path / "r" / "sweep.md").exists() and (tmp_path / "r" / "map_rms_error_m.png").exists()
    assert "Worst" in capsys.readouterr().out
