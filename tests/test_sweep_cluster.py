"""The CI sweep on a two-node Ray cluster started by the test (``ray.cluster_utils.Cluster``,
two raylets of one CPU each on this machine), reached by its address as ``--address`` does:
the rows show both nodes, and they are the rows of a run on one worker."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from hil.rundir.schema import METRIC_PREFIX, RESULT_METRICS, SWEEP_RESULTS
from hil.sweep.results import read_results
from hil.sweep.runner import run_sweep
from hil.sweep.spec import load_sweep

SMOKE = Path(__file__).resolve().parents[1] / "configs" / "sweeps" / "smoke.yaml"


@pytest.fixture(scope="module")
def two_nodes():
    from ray.cluster_utils import Cluster

    cluster = Cluster(initialize_head=True, head_node_args={"num_cpus": 1})
    try:
        cluster.add_node(num_cpus=1)
        cluster.wait_for_nodes()
        yield cluster
    finally:
        cluster.shutdown()


def test_the_sweep_runs_on_both_nodes_of_a_cluster(two_nodes, tmp_path, crane_fmu):
    import ray

    assert not ray.is_initialized()
    sweep = load_sweep(SMOKE)
    result = run_sweep(sweep, tmp_path / "cluster", address=two_nodes.address, progress=False)
    assert not ray.is_initialized()  # the sweep connected, and let go
    assert (result.nodes, result.ran, result.errors) == (2, 8, 0)
    rows = read_results(tmp_path / "cluster" / SWEEP_RESULTS)
    nodes = {n.node_id for n in two_nodes.list_all_nodes()}
    assert {r["worker_node"] for r in rows} == nodes
    # the same rows, point by point, as the points run in this process (one worker)
    from hil.sweep.point import run_point
    from dataclasses import asdict

    fmu_bytes = crane_fmu.read_bytes()
    for p, row in zip(sweep.points, rows):
        alone = run_point(asdict(p), fmu_bytes)
        for m in RESULT_METRICS:
            a, b = row[METRIC_PREFIX + m], alone[METRIC_PREFIX + m]
            assert a == b or (math.isnan(a) and math.isnan(b)), (p.key, m)
