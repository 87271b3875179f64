"""One point of a sweep run as its worker runs it: a lockstep point on the virtual bus gives
bitwise the metrics of the same point in MIL (as tests/test_hil.py holds for the runs); a sweep
file is read as a config is; a Ray that does not start is tried again, then one line."""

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


def test_a_local_ray_that_does_not_start_is_tried_again_then_one_line(monkeypatch):
    import ray

    from hil.errors import CraneHilError
    from hil.sweep import cluster

    calls = []

    def timed_out(**kwargs):
        calls.append(kwargs)
        raise Exception("The current node timed out during startup. This could happen "
                        "because some of the raylet failed to startup")

    monkeypatch.setattr(ray, "is_initialized", lambda: False)
    monkeypatch.setattr(ray, "init", timed_out)
    monkeypatch.setattr(ray, "shutdown", lambda: calls.append("shutdown"))
    with pytest.raises(CraneHilError, match=r"^cannot start or reach Ray \(3 attempts\): "
                                            r"The current node timed out during startup"):
        with cluster.ray_session(workers=2):
            pass
    assert len(calls) == 2 * cluster.START_ATTEMPTS  # each failed start shut down
    assert calls[0]["num_cpus"] == 2 and calls[1] == "shutdown"
    calls.clear()
    with pytest.raises(CraneHilError, match=r"^cannot start or reach Ray at ray://x:1: "):
        with cluster.ray_session(address="ray://x:1"):
            pass
    assert len(calls) == 2  # a cluster's address: one attempt
