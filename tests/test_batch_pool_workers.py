"""Batches on workers forked from the calling process (the ``"processes"`` backend on
Linux): a lost worker costs only its chunk, a chunk lost twice is named and the others
kept, the chunks come in order with the results of one process, the workers start with
the robot's solver already built, and an interrupt stops them.

A worker is lost by SIGKILL from inside its own solve (tests/batch_faults.py).
"""

from __future__ import annotations

import os

import batch_faults
import numpy as np
import pytest

from projik.errors import BatchError
from projik.solve import batch
from projik.solve.batch import forks, solve_chunks, solve_many, start_workers
from projik.solve.objectives import Objective

pytestmark = pytest.mark.skipif(not forks(), reason="the workers are forked on Linux only")

#: Budgets in iterations, not time: results that do not depend on the machine's load.
OPTIONS = dict(position_tolerance=1e-10, orientation_tolerance=1e-10, timeout=None,
               max_iterations=3000)
COLD = dict(OPTIONS, warm_start=False)
COUNT, CHUNK = 40, 5


@pytest.fixture(scope="module", autouse=True)
def no_workers_left():
    """The forked workers this file's batches keep are ended after it (test_cli.py checks
    that the scripts it runs in process leave no child behind)."""
    yield
    batch._close_fork_pools()


@pytest.fixture(scope="module")
def poses(panda):
    rng = np.random.default_rng(11)
    return [panda.ee_pose(q) for q in rng.uniform(panda.lower, panda.upper, (COUNT, 7))]


def _same(a, b) -> bool:
    return len(a) == len(b) and all(x.success == y.success and np.array_equal(x.q, y.q)
                                    for x, y in zip(a, b, strict=True))


def _workers() -> list[int]:
    """The pids of the kept pool's live workers."""
    pools = batch._FORK_POOLS
    return [w.process.pid for p in pools for w in (*p.idle, *p.busy) if w.process.is_alive()]


def test_a_lost_worker_costs_only_its_chunk(poses, tmp_path):
    objective = batch_faults.LoseWorker(marker=str(tmp_path / "lost"))
    done = []
    chunks = list(solve_chunks("panda", poses, workers=2, chunk_size=CHUNK,
                               objective=objective, **COLD))
    assert (tmp_path / "lost").is_file()  # a worker was lost
    retried = [c for c in chunks if c.retried_after is not None]
    assert len(retried) == 1 and "WorkerLost" in retried[0].retried_after
    assert "signal 9" in retried[0].retried_after
    reference = solve_many("panda", poses, objective=objective, **COLD)  # in this process
    assert _same([s for c in chunks for s in c.solutions], reference)
    (tmp_path / "lost").unlink()
    disturbed = solve_many("panda", poses, workers=2, chunk_size=CHUNK, objective=objective,
                           progress=lambda *a: done.append(a), **COLD)
    assert (tmp_path / "lost").is_file() and _same(disturbed, reference)
    assert [d for d, _ in done] == list(range(CHUNK, COUNT + 1, CHUNK))


def test_a_chunk_lost_twice_is_named_and_the_others_are_kept(poses):
    bad = 17  # in the chunk of targets 15-19
    objective = batch_faults.LoseWorker(position=poses[bad].translation)
    with pytest.raises(BatchError) as caught:
        solve_many("panda", poses, workers=2, chunk_size=CHUNK, objective=objective,
                   first_index=100, **COLD)
    error = caught.value
    assert error.failed == list(range(115, 120))
    assert "targets 115-119" in str(error) and len(error.causes) == 1
    assert "WorkerLost" in error.causes[0]
    reference = solve_many("panda", poses, objective=objective, first_index=100, **COLD)
    others = [i for i in range(COUNT) if not 15 <= i < 20]
    assert all(error.results[i] is None for i in range(15, 20))
    assert _same([error.results[i] for i in others], [reference[i] for i in others])


def test_chunks_come_in_order_and_match_one_process(poses):
    chunks = list(solve_chunks("panda", poses, workers=2, chunk_size=7, **OPTIONS))
    assert [(c.first, c.count) for c in chunks] == [(s, min(7, COUNT - s))
                                                    for s in range(0, COUNT, 7)]
    assert all(c.error is None and c.retried_after is None for c in chunks)
    assert _same([s for c in chunks for s in c.solutions],
                 solve_many("panda", poses, **OPTIONS))


class RaiseInWorker(Objective):
    """phi = 0 in the process that made it; anywhere else a ValueError."""

    name = "raise-in-worker"

    def __init__(self):
        self.owner = os.getpid()

    def evaluate(self, robot, state, gain=1.0, pinv=None):
        if os.getpid() != self.owner:
            raise ValueError("not in this process")
        return 0.0, np.zeros(robot.dof)


def test_a_chunk_that_raises_is_solved_again_then_named(poses):
    with pytest.raises(BatchError) as caught:
        solve_many("panda", poses[:10], workers=2, chunk_size=CHUNK,
                   objective=RaiseInWorker(), **COLD)
    error = caught.value
    assert error.failed == list(range(10)) and error.results == [None] * 10
    assert error.causes == ["ValueError: not in this process"] * 2
    assert len(_workers()) == 2  # a chunk that raises loses no worker


def test_the_workers_start_with_the_solver_built(poses):
    batch._close_fork_pools()
    batch._PROCESS_SOLVERS.clear()
    start_workers("panda", 2, **OPTIONS)
    assert len(_workers()) == 2 and len(batch._PROCESS_SOLVERS) == 1  # built here, inherited
    first = _workers()
    results = solve_many("panda", poses, workers=2, **OPTIONS)
    assert sorted(_workers()) == sorted(first)  # the same two workers solved the batch
    assert _same(results, solve_many("panda", poses, **OPTIONS))
    start_workers("panda", 3, **OPTIONS)  # another count: a pool of three
    assert len(_workers()) == 3 and not set(first) & set(_workers())
    start_workers("panda", 1, **OPTIONS)  # one worker: this process, nothing started
    assert len(_workers()) == 3


def test_an_interrupt_stops_the_workers(poses):
    start_workers("panda", 2, **OPTIONS)
    pids = _workers()
    chunks = solve_chunks("panda", poses * 20, workers=2, chunk_size=CHUNK, **OPTIONS)
    next(chunks)
    with pytest.raises(KeyboardInterrupt):  # a Ctrl-C while the batch waits for its chunks
        chunks.throw(KeyboardInterrupt())
    assert _workers() == [] and all(not _alive(pid) for pid in pids)
    assert _same(solve_many("panda", poses, workers=2, **OPTIONS),  # new workers
                 solve_many("panda", poses, **OPTIONS))


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    return True


def test_without_fork_the_workers_are_lokys(poses, monkeypatch):
    from concurrent.futures import ThreadPoolExecutor

    from joblib.externals import loky

    batch._close_fork_pools()
    monkeypatch.setattr(batch, "forks", lambda: False)  # macOS, Windows, or Ray running
    started = []

    def executor(max_workers):  # loky's pool, as one thread (the solvers of this process
        started.append(max_workers)  # are not shared): no child left for test_cli.py
        return ThreadPoolExecutor(1)

    monkeypatch.setattr(loky, "get_reusable_executor", executor)
    start_workers("panda", 2, **OPTIONS)  # nothing to start ahead
    results = solve_many("panda", poses[:10], workers=2, **OPTIONS)
    assert started == [2] and batch._FORK_POOLS == []
    assert _same(results, solve_many("panda", poses[:10], **OPTIONS))
