"""The Ray backend on a local cluster of two nodes (``ray.cluster_utils.Cluster``, one CPU
each, as two machines would be): the chunks are spread over both nodes with the results of
one process, and a node taken away in the middle of a batch costs only the chunks it was
solving, solved again on the node left, with the same results.

Skipped when Ray (the ``ray`` extra) is not installed. The node's loss is real: its raylet
and its workers are killed (``Cluster.remove_node``), as a machine of a cluster that goes
down.
"""

from __future__ import annotations

import os
import time

import batch_faults
import numpy as np
import pytest

from projik.solve.batch import solve_chunks, solve_many

ray = pytest.importorskip("ray")
cluster_utils = pytest.importorskip("ray.cluster_utils")

#: Budgets in iterations, not time: results that do not depend on the machine's load.
OPTIONS = dict(position_tolerance=1e-10, orientation_tolerance=1e-10, timeout=None,
               max_iterations=3000, warm_start=False)
COUNT, CHUNK = 40, 5
#: How long a node may take to start its first worker [s] before the test gives up.
NODE_START = 120.0


@pytest.fixture(scope="module")
def poses():
    from projik.model.loading import load_robot

    panda = load_robot("panda")
    rng = np.random.default_rng(29)
    return [panda.ee_pose(q) for q in rng.uniform(panda.lower, panda.upper, (COUNT, 7))]


@pytest.fixture(scope="module")
def cluster():
    """A head node and a second node, one CPU each, and the driver connected to them."""
    if ray.is_initialized():
        ray.shutdown()
    ray.cloudpickle.register_pickle_by_value(batch_faults)  # the workers do not see tests/
    made = cluster_utils.Cluster(initialize_head=True, head_node_args=dict(
        num_cpus=1, include_dashboard=False))
    try:
        second = made.add_node(num_cpus=1)
        ray.init(address=made.address, log_to_driver=False)
        made.wait_for_nodes()
        yield made, second
    finally:
        ray.shutdown()
        made.shutdown()
        ray.cloudpickle.unregister_pickle_by_value(batch_faults)


def _same(a, b) -> bool:
    return len(a) == len(b) and all(x.success == y.success and np.array_equal(x.q, y.q)
                                    for x, y in zip(a, b, strict=True))


def _alive_nodes() -> list[str]:
    return [n["NodeID"] for n in ray.nodes() if n["Alive"]]


def test_a_batch_is_spread_over_two_nodes_with_the_results_of_one_process(
        cluster, poses, tmp_path):
    assert len(_alive_nodes()) == 2
    objective = batch_faults.MarkNode(str(tmp_path), delay=0.005)
    chunks = list(solve_chunks("panda", poses, workers=2, backend="ray", chunk_size=CHUNK,
                               objective=objective, **OPTIONS))
    assert sorted(os.listdir(tmp_path)) == sorted(_alive_nodes())  # both nodes solved
    assert all(c.error is None and c.retried_after is None for c in chunks)
    solved = [s for c in chunks for s in c.solutions]
    assert _same(solved, solve_many("panda", poses, objective=objective, **OPTIONS))


def test_a_node_lost_mid_batch_costs_only_its_chunks(cluster, poses, tmp_path):
    made, second = cluster
    slow = second.node_id  # its chunks last seconds: one is running when it goes
    assert slow in _alive_nodes()
    objective = batch_faults.MarkNode(str(tmp_path), slow=slow, slow_delay=0.05)
    chunks, gone = [], False
    for chunk in solve_chunks("panda", poses, workers=2, backend="ray", chunk_size=CHUNK,
                              objective=objective, **OPTIONS):
        chunks.append(chunk)
        if not gone:
            deadline = time.monotonic() + NODE_START
            while not (tmp_path / slow).exists():  # the second node has a chunk
                assert time.monotonic() < deadline, "the second node took no chunk"
                time.sleep(0.01)
            made.remove_node(second)
            gone = True
    assert slow not in _alive_nodes()
    assert [(c.first, c.count) for c in chunks] == [(s, CHUNK) for s in range(0, COUNT, CHUNK)]
    assert all(c.error is None for c in chunks)
    retried = [c for c in chunks if c.retried_after is not None]
    assert retried, "no chunk was lost with the node"
    assert len(retried) <= 2  # at most the chunks that were on it (a window of two)
    solved = [s for c in chunks for s in c.solutions]
    assert _same(solved, solve_many("panda", poses, objective=objective, **OPTIONS))
