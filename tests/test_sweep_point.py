"""One point of a sweep run as its worker runs it: a lockstep point on the virtual bus gives
bitwise the metrics of the same point in MIL (as tests/test_hil.py holds for the runs)."""

from __future__ import annotations

import math
from dataclasses import asdict
from pathlib import Path

import pytest

from hil.rundir.schema import METRIC_PREFIX, RESULT_METRICS
from hil.sweep.point import run_point
from hil.sweep.spec import load_sweep

BASE = Path(__file__).resolve().parents[1] / "configs" / "paper_fig4.yaml"


def test_a_lockstep_point_equals_its_mil_point(tmp_path, crane_fmu):
    rows = {}
    for mode in ("mil", "lockstep"):
        f = tmp_path / f"{mode}.yaml"
        f.write_text(f"base: {BASE}\nmode: {mode}\nvariants: [afsmc]\n"
                     "set: {run.duration_s: 0.4, run.settle_time_s: 0.2}\n")
        (point,) = load_sweep(f).points
        rows[mode] = run_point(asdict(point), crane_fmu.read_bytes())
    mil, lockstep = rows["mil"], rows["lockstep"]
    assert (mil["outcome"], lockstep["outcome"]) == ("completed", "completed")
    assert mil["key"] != lockstep["key"]  # the mode is part of a point's key
    for m in RESULT_METRICS:
        a, b = mil[METRIC_PREFIX + m], lockstep[METRIC_PREFIX + m]
        assert a == b or (math.isnan(a) and math.isnan(b)), m
    assert math.isnan(lockstep["diag.w_rms_n"]) and mil["diag.w_rms_n"] > 0


def test_a_sweep_file_is_read_as_a_config_is(tmp_path):
    # bounded, a regular file, every key once (a device was read until memory ran out)
    from hil.errors import ConfigError
    from hil.sweep.spec import load_sweep

    with pytest.raises(ConfigError, match="not a regular file"):
        load_sweep("/dev/zero")
    twice = tmp_path / "twice.yaml"
    twice.write_text("base: paper_fig3\nbase: paper_fig4\n")
    with pytest.raises(ConfigError, match="duplicate key 'base'"):
        load_sweep(twice)
