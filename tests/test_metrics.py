"""The honest metrics (hil.rundir.metrics.honest_metrics): what the overall figures hide."""

from __future__ import annotations

import math
import re
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from hil.config.scenario import MetricsParams, load_scenario
from hil.rundir.metrics import honest_metrics
from hil.rundir.schema import SIGNALS
from hil.rundir.summary import summary_table

ROOT = Path(__file__).resolve().parents[1]
PERIOD = 0.01


def signals(n=100, **columns):
    t = np.arange(n) * PERIOD
    base = {name: np.zeros(n) for name in SIGNALS.columns}
    base["t"] = t
    base.update({k: np.asarray(v, dtype=float) for k, v in columns.items()})
    return SIGNALS.from_columns(base, n)


def metrics(table, limit=200.0, **params):
    return honest_metrics(table, PERIOD, MetricsParams(**params), limit)


def test_peaks_and_chattering_after_the_start_up_leave_the_transient_out():
    cmd = np.where(np.arange(100) < 20, 2500.0, 0.0) + np.where(np.arange(100) % 2, 5.0, -5.0)
    applied = np.clip(cmd, -200, 200)
    m = metrics(signals(force_cmd=cmd, force_applied=applied), startup_s=0.5)
    assert m["peak_force_after_startup_n"] == 5.0
    assert m["peak_command_after_startup_n"] == 5.0
    # 49 steps of 10 N over 50 cycles of 10 ms
    assert m["chattering_after_startup_n_per_s"] == pytest.approx(49 * 10 / 0.5)
    assert m["command_beyond_limit_share"] == pytest.approx(0.2)
    assert m["command_beyond_limit_after_startup_share"] == 0.0


def test_settling_time_is_the_last_entry_into_the_band_for_good():
    err = np.full(100, 0.5)
    err[30:] = 0.005
    err[50] = 0.02  # one excursion: the run settles after it
    m = metrics(signals(x=err, phi=np.linspace(0.1, 0.0, 100)), position_band_m=0.01,
                sway_band_rad=0.01)
    assert m["settling_time_position_s"] == pytest.approx(0.51)
    # |phi| <= 0.01 from the first sample at or below it on
    first = np.flatnonzero(np.linspace(0.1, 0.0, 100) <= 0.01)[0]
    assert m["settling_time_sway_s"] == pytest.approx(first * PERIOD)
    err[-1] = 0.02  # outside at the end: it never settled
    assert math.isnan(metrics(signals(x=err))["settling_time_position_s"])


def test_diverged_takes_the_scenario_bounds_and_says_when():
    x = np.zeros(100)
    x[40:] = 2000.0  # 2 km away, every value finite
    m = metrics(signals(x=x))
    assert m["all_finite"] is True
    assert m["diverged"] is True and m["diverged_at_s"] == pytest.approx(0.4)
    wide = metrics(signals(x=x), diverged_error_m=5000.0)
    assert wide["diverged"] is False and math.isnan(wide["diverged_at_s"])
    phi = np.zeros(100)
    phi[70] = 0.6
    assert metrics(signals(phi=phi), diverged_sway_rad=0.5)["diverged_at_s"] == \
        pytest.approx(0.7)


def test_all_finite_covers_every_signal():
    eta = np.zeros(100)
    eta[10] = np.nan  # a column the control metrics do not look at
    m = metrics(signals(eta_x=eta))
    assert m["all_finite"] is False and m["diverged"] is True
    assert metrics(signals(), limit=200.0)["all_finite"] is True
    sigma = np.zeros(100)
    sigma[5] = np.nan  # a cycle the law was not stepped in (no sample came)
    assert metrics(signals(sigma=sigma))["all_finite"] is True
    sigma[6] = np.inf
    assert metrics(signals(sigma=sigma))["all_finite"] is False
    assert honest_metrics(signals(), PERIOD, MetricsParams(), 200.0,
                          all_finite=False)["all_finite"] is False


def test_a_mil_summary_shows_the_peak_after_the_start_up_below_the_limit(crane_fmu):
    from hil.runs.mil import run_mil

    s = load_scenario(ROOT / "configs" / "paper_fig4.yaml")
    s = replace(s, run=replace(s.run, duration_s=2.0, settle_time_s=1.0))
    summary = run_mil(s, crane_fmu).summary
    c = summary["control"]
    assert c["peak_force_n"] == pytest.approx(s.drive.force_limit_n)  # sigma(0) saturates
    assert c["peak_force_after_startup_n"] < 0.9 * s.drive.force_limit_n
    assert 0 < c["command_beyond_limit_share"] < 0.5
    assert c["chattering_after_startup_n_per_s"] != c["chattering_n_per_s"]
    assert "peak force after start-up" in summary_table(summary)


def test_the_table_of_a_summary_read_back_from_json_shows_missing_figures(crane_fmu):
    # a run stalled before its settle time has NaN metrics: null in summary.json, and the
    # table must still print (it raised TypeError on a real-time run that stopped early)
    import json

    from hil.runs.mil import run_mil

    s = load_scenario(ROOT / "configs" / "paper_fig4.yaml")
    s = replace(s, run=replace(s.run, duration_s=1.0, settle_time_s=0.5))
    summary = json.loads(json.dumps(run_mil(s, crane_fmu).summary, allow_nan=True)
                         .replace("NaN", "null"))
    summary["control"]["max_abs_error_after_settle_m"] = None
    summary["control"]["settling_time_sway_s"] = None
    table = summary_table(summary)
    assert re.search(r"max error after settle +nan mm", table), table
    assert re.search(r"settling time \(sway\) +nan s", table), table
