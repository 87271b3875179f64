"""``crane-hil bench sweep``'s arithmetic and its account of the machine: the verdicts are on
the median of the interleaved rounds, a round's ratio is of its own two sweeps, the overhead
is the timed part per point less the worker's cost, and a sweep while other processes took
CPUs is flagged; the CPU accounting counts this process's children as the bench's own. (The
bench's figures themselves are timings: measured by ``crane-hil bench sweep``, never asserted.)"""

from __future__ import annotations

import subprocess
import sys
import time

import pytest

from hil.bench import cpu_share
from hil.bench.sweep import QUIET_OTHERS_CPUS, print_sweep, sweep_rows


def _sweep(workers: int, wall_s: float, mil_s: float, others: float = 0.0) -> dict:
    return {"workers": workers, "wall_s": wall_s, "points_per_s": 8 / wall_s,
            "mil_s_per_point": mil_s, "loop_s_per_point": mil_s / 2, "cpu_s_per_point": mil_s,
            "worker_pids": [1], "cpus": {"busy_cpus": 1.0 + others, "ours_cpus": 1.0,
                                         "workers_cpus": 0.9, "others_cpus": others,
                                         "steal_cpus": 0.0, "load_1min": 1.0}, "rows": []}


def test_the_verdicts_are_on_the_median_round_and_each_round_keeps_its_own_ratio():
    rounds = [{1: _sweep(1, 8.4, 1.0), 2: _sweep(2, 4.4, 1.0)},     # 1.909 x, 5 %
              {2: _sweep(2, 8.0, 1.2), 1: _sweep(1, 10.0, 1.2)},    # 1.25 x (a load came)
              {1: _sweep(1, 8.16, 1.0), 2: _sweep(2, 4.4, 1.0)}]    # 1.855 x, 2 %
    r = sweep_rows(rounds, 8)
    assert [round(x["speedup_2_over_1"], 3) for x in r["rounds"]] == [1.909, 1.25, 1.855]
    assert r["speedup_2_over_1"] == pytest.approx(8.16 / 4.4)
    assert r["speedup_met"] and r["quiet"]
    # the overhead per point: 8.4 / 8 - 1.0, 10 / 8 - 1.2, 8.16 / 8 - 1.0
    assert r["overhead_s_per_point"] == pytest.approx(0.05)
    assert r["overhead_share"] == pytest.approx(0.05 / 1.2)
    assert r["overhead_met"]
    assert "rows" not in r["rounds"][0]["workers_1"]
    assert r["cpu_s_per_point_2_over_1"] == pytest.approx(1.0)


def test_a_sweep_while_others_took_cpus_is_no_verdict_and_a_slow_median_fails():
    busy = QUIET_OTHERS_CPUS + 0.5
    rounds = [{1: _sweep(1, 9.6, 1.0), 2: _sweep(2, 6.4, 1.0, others=busy)}] * 3
    r = sweep_rows(rounds, 8)
    assert r["speedup_2_over_1"] == pytest.approx(1.5)
    assert not r["speedup_met"] and not r["overhead_met"]  # 0.2 s of 1.0 s per point
    assert not r["quiet"] and r["others_cpus_max"] == pytest.approx(busy)


def test_the_table_prints_each_round_and_says_a_busy_machine_gives_no_verdict(capsys):
    rounds = [{1: _sweep(1, 9.6, 1.0), 2: _sweep(2, 6.4, 1.0, others=1.0)}]
    r = {**sweep_rows(rounds, 8), "costs": {"ray_round_trip_s": 0.003, "table_write_s": 0.02,
                                            "network_s": 0.1, "grid_s": 0.1,
                                            "fmu_open_s": 0.05}}
    print_sweep(r)
    out = capsys.readouterr().out
    assert "median of 1 rounds: 1.50 x (target >= 1.8 x: NOT met)" in out
    assert "other processes took up to 1.00 CPUs" in out and "no verdict" in out


def test_the_cpus_of_this_process_and_its_children_are_the_benchs_own():
    before = cpu_share.sample()
    child = subprocess.Popen([sys.executable, "-c",
                              "import time\nt = time.process_time()\n"
                              "while time.process_time() - t < 0.5: pass\n"
                              "time.sleep(30)"])
    try:
        after = cpu_share.sample()
        while after.ours.get(child.pid, 0.0) < 0.4 and child.poll() is None \
                and after.t_s - before.t_s < 20:  # the child's busy half second, counted
            time.sleep(0.05)
            after = cpu_share.sample()
    finally:
        child.kill()
        child.wait()
    d, wall_s = cpu_share.between(before, after, frozenset({child.pid})), after.t_s - before.t_s
    assert d["workers_cpus"] * wall_s >= 0.4  # the child, as a worker of a sweep
    assert d["ours_cpus"] >= d["workers_cpus"]
    assert d["busy_cpus"] * wall_s >= d["ours_cpus"] * wall_s - 0.05  # ours is in the busy
    assert d["others_cpus"] >= 0.0 and d["steal_cpus"] >= 0.0
