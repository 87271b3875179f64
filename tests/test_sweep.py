"""Sweeps on a local Ray: the CI sweep (8 points of 2 s) gives bitwise the results of each
point run alone with ``crane-hil mil``, with 1 worker as with 2; a rerun skips the points done;
a failed point is a row; the code reaches the workers through Ray, not the checkout; Ctrl-C,
a stop noted by a handler and SIGTERM keep the rows finished and end the command with 130."""

from __future__ import annotations

import json
import math
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from hil.cli import main
from hil.rundir.schema import METRIC_PREFIX, RESULT_METRICS, SWEEP_POINTS, SWEEP_RESULTS
from hil.sweep.results import arrow_schema, read_results
from hil.sweep.runner import run_sweep
from hil.sweep.spec import load_sweep

ROOT = Path(__file__).resolve().parents[1]
SMOKE = ROOT / "configs" / "sweeps" / "smoke.yaml"


@pytest.fixture(scope="module")
def ray_local():
    """One local Ray of 2 CPUs for the module (ray.init takes about 5 s here)."""
    import ray

    from hil.sweep.cluster import ray_session

    with ray_session(workers=2) as session:
        yield ray, session


@pytest.fixture(scope="module")
def smoke_runs(ray_local, tmp_path_factory):
    sweep = load_sweep(SMOKE)
    out = {}
    for workers in (2, 1):  # two first: both workers started, the run on one is quick
        d = tmp_path_factory.mktemp(f"smoke{workers}")
        out[workers] = (d, run_sweep(sweep, d, workers=workers, progress=False))
    return sweep, out


def _same(a, b) -> bool:
    """Bitwise equal, NaN equal to NaN (a metric not measured)."""
    return (isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b)) \
        or a == b


def test_the_sweep_expands_the_grid_and_the_variants():
    sweep = load_sweep(SMOKE)
    assert len(sweep.points) == 8
    assert len({p.key for p in sweep.points}) == 8
    assert {(p.variant, p.params["payload.mass_kg"], p.params["plant.l_m"])
            for p in sweep.points} == {(v, m, l) for v in ("afsmc", "smc")
                                       for m in (1.0, 2.24) for l in (0.6, 0.795)}
    for p in sweep.points:
        assert p.scenario["run"]["duration_s"] == 2.0
        assert p.scenario["plant"]["l_m"] == p.params["plant.l_m"]
        assert p.scenario["controller"]["kind"] == p.variant


def test_rows_are_the_same_with_one_worker_or_two_and_as_crane_hil_mil_alone(smoke_runs,
                                                                            tmp_path):
    _, runs = smoke_runs
    (d1, r1), (d2, r2) = runs[1], runs[2]
    assert (r1.ran, r1.errors, r2.ran, r2.errors) == (8, 0, 8, 0)
    rows1, rows2 = read_results(d1 / SWEEP_RESULTS), read_results(d2 / SWEEP_RESULTS)
    assert [r["outcome"] for r in rows1] == ["completed"] * 8
    metrics = [METRIC_PREFIX + m for m in RESULT_METRICS]
    for a, b in zip(rows1, rows2):
        assert a["key"] == b["key"]
        assert all(_same(a[m], b[m]) for m in metrics), a["key"]
    assert len({r["worker_pid"] for r in rows2}) == 2  # two workers did share the points
    for row in rows1:
        run = tmp_path / row["key"]
        assert main(["mil", str(d1 / SWEEP_POINTS / f"{row['key']}.yaml"),
                     "--out", str(run)]) == 0
        control = json.loads((run / "summary.json").read_text())["control"]
        for m in RESULT_METRICS:
            alone = math.nan if control[m] is None else float(control[m])
            assert _same(row[METRIC_PREFIX + m], alone), (row["key"], m)


def test_rows_hold_the_law_diagnostics_and_the_assumptions_violated(smoke_runs):
    _, runs = smoke_runs
    for row in read_results(runs[2][0] / SWEEP_RESULTS):
        afsmc = row["variant"] == "afsmc"
        # the paper's g_ = 0.202 is above g at every rope length of the smoke sweep
        assert ("not a lower bound" in row["warnings"]) is afsmc
        share = row["diag.theta_g_at_bound_share"]
        assert 0.0 <= share <= 1.0 if afsmc else math.isnan(share)
        # the adaptive term is small next to the one on sigma (the inert adaptation)
        if afsmc:
            assert row["diag.w_rms_n"] < 0.1 * row["diag.sigma_term_rms_n"]


def test_results_hold_the_declared_columns(smoke_runs):
    _, runs = smoke_runs
    import pyarrow.parquet as pq

    sweep = load_sweep(SMOKE)
    table = pq.read_table(runs[2][0] / SWEEP_RESULTS)
    assert table.schema.equals(arrow_schema(sweep.axes))
    row = table.to_pylist()[0]
    assert row["worker_node"] and row["worker_host"] and row["wall_s"] > row["run_wall_s"] > 0


def test_every_summary_metric_is_a_declared_column(crane_fmu):
    from dataclasses import replace

    from hil.config.scenario import load_scenario
    from hil.runs.mil import run_mil

    s = load_scenario(ROOT / "configs" / "paper_fig3.yaml")
    s = replace(s, run=replace(s.run, duration_s=0.3, settle_time_s=0.1))
    assert set(run_mil(s, crane_fmu).summary["control"]) == set(RESULT_METRICS)


def test_a_rerun_skips_the_points_done(ray_local, smoke_runs):
    sweep, runs = smoke_runs
    d, _ = runs[1]
    before = read_results(d / SWEEP_RESULTS)
    again = run_sweep(sweep, d, progress=False)
    assert (again.ran, again.kept) == (0, 8)
    after = read_results(d / SWEEP_RESULTS)
    assert [r.keys() for r in after] == [r.keys() for r in before]
    assert all(_same(a[k], b[k]) for a, b in zip(after, before) for k in a)


def test_a_failed_point_is_a_row_and_the_others_run(ray_local, tmp_path):
    # 800 s at 1 kHz: more MIL rows than a process may hold, refused by the point's worker
    sweep_file = tmp_path / "failing.yaml"
    sweep_file.write_text(f"base: {ROOT / 'configs' / 'paper_fig3.yaml'}\n"
                          "set: {run.settle_time_s: 0.1}\n"
                          "axes: [{key: run.duration_s, values: [0.3, 800.0]}]\n")
    result = run_sweep(load_sweep(sweep_file), tmp_path / "out", progress=False)
    ok, failed = read_results(tmp_path / "out" / SWEEP_RESULTS)
    assert (result.ran, result.errors) == (2, 1)
    assert ok["outcome"] == "completed" and not ok["error"]
    assert failed["outcome"] == "error" and "ConfigError" in failed["error"]
    assert "\n" not in failed["error"] and math.isnan(failed[METRIC_PREFIX + "rms_error_m"])
    # the failed point runs again on a rerun, the completed one is kept
    again = run_sweep(load_sweep(sweep_file), tmp_path / "out", progress=False)
    assert (again.ran, again.kept, again.errors) == (1, 1, 1)


def test_the_code_reaches_the_workers_through_ray(ray_local):
    ray, _ = ray_local

    @ray.remote
    def where() -> str:
        import hil

        return hil.__file__

    path = Path(ray.get(where.remote())).resolve()
    assert ROOT not in path.parents  # the staged copy Ray unpacked, not this checkout
    assert path.name == "__init__.py" and path.parent.name == "hil"


def test_ctrl_c_keeps_every_finished_row_and_a_rerun_finishes(ray_local, tmp_path,
                                                              monkeypatch):
    import hil.sweep.runner as runner

    class InterruptAfterTwo(runner.Progress):
        def __call__(self, done: int, errors: int) -> None:
            if done == 2:
                raise KeyboardInterrupt  # as Ctrl-C arrives in the driver's loop

    monkeypatch.setattr(runner, "Progress", InterruptAfterTwo)
    sweep = load_sweep(SMOKE)
    stopped = run_sweep(sweep, tmp_path, workers=1, progress=False)
    assert stopped.interrupted and stopped.ran == 2
    rows = read_results(tmp_path / SWEEP_RESULTS)
    assert len(rows) == 2 and all(r["outcome"] == "completed" for r in rows)
    monkeypatch.undo()
    rest = run_sweep(sweep, tmp_path, workers=2, progress=False)
    assert (rest.ran, rest.kept, rest.interrupted) == (6, 2, False)
    assert len(read_results(tmp_path / SWEEP_RESULTS)) == 8


def test_a_stop_noted_by_a_handler_ends_the_sweep_as_ctrl_c_does(ray_local, tmp_path,
                                                                  monkeypatch):
    import hil.sweep.runner as runner

    stop = threading.Event()

    class StopAfterTwo(runner.Progress):
        def __call__(self, done: int, errors: int) -> None:
            if done == 2:
                stop.set()  # as the handler of ``crane-hil sweep`` notes a SIGTERM

    monkeypatch.setattr(runner, "Progress", StopAfterTwo)
    stopped = run_sweep(load_sweep(SMOKE), tmp_path, workers=1, progress=False, stop=stop)
    assert stopped.interrupted and stopped.ran == 2
    rows = read_results(tmp_path / SWEEP_RESULTS)
    assert len(rows) == 2 and all(r["outcome"] == "completed" for r in rows)


def test_sigterm_ends_a_sweep_as_ctrl_c_does(tmp_path):
    """Not Ray's own handler (exit 15, a stack printed by its core worker): the summary, the
    rows finished kept, exit 130."""
    sweep_file = tmp_path / "long.yaml"
    sweep_file.write_text(
        f"name: long\nbase: {ROOT / 'configs' / 'paper_fig4.yaml'}\n"
        "set: {run.duration_s: 2.0, run.settle_time_s: 1.0}\n"
        "random: {samples: 2000, seed: 3, axes: [{key: payload.mass_kg, uniform: [1.0, 2.0]}]}\n")
    out = tmp_path / "out"
    proc = subprocess.Popen([sys.executable, "-m", "hil.cli", "sweep", str(sweep_file), "--out",
                             str(out), "--workers", "1"], cwd=ROOT, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 180
        while not (out / SWEEP_RESULTS).is_file():  # Ray is up and a row is written
            assert proc.poll() is None, proc.communicate()
            assert time.monotonic() < deadline, "no row within 180 s"
            time.sleep(0.2)
        before = len(read_results(out / SWEEP_RESULTS))  # (written whole, then renamed)
        proc.send_signal(signal.SIGTERM)
        stdout, stderr = proc.communicate(timeout=120)
    finally:
        proc.kill()
    assert proc.returncode == 130, (stdout, stderr[-2000:])
    assert "interrupted: the rows finished are kept" in stdout
    assert "SIGTERM received" not in stderr
    ran = int(stdout.split(" points, ")[1].split(" run now")[0])
    rows = read_results(out / SWEEP_RESULTS)
    assert ran == len(rows), (ran, len(rows))  # every row counted is in the table
    # every row on disk when the signal came is kept, and the sweep stopped short of its end
    assert before <= ran < 2000, (before, ran)
    # one worker, one point at a time: the rows are the sweep's first points, none skipped
    assert sorted(r["point"] for r in rows) == list(range(ran)), [r["point"] for r in rows]
    assert [r["outcome"] for r in rows] == ["completed"] * ran
