"""Batches on worker processes: a lost worker costs only its chunk (solved again, the same
results as an undisturbed run), a chunk lost twice is named by a BatchError that keeps the
other results, and solve_ik.py gives the same rows on one and two workers.

A worker is lost by SIGKILL from inside its own solve (tests/batch_faults.py), on loky's
pool and, when Ray is installed, on Ray tasks. loky's pool and its resource trackers stay
up after these tests (the pool is kept between batches), so this file runs after
test_cli.py, which checks that the scripts it runs in process leave no child behind.
"""

from __future__ import annotations

import csv
import subprocess
import sys
import threading

import batch_faults
import numpy as np
import pytest
from script_helpers import RUN_TRAJECTORY

from projik.errors import BatchError, InvalidParameter
from projik.solve.batch import solve_chunks, solve_many

SOLVE_IK = RUN_TRAJECTORY.with_name("solve_ik.py")
#: Budgets in iterations, not time: results that do not depend on the machine's load.
OPTIONS = dict(position_tolerance=1e-10, orientation_tolerance=1e-10, timeout=None,
               max_iterations=3000)
#: The same without the table of stored starts: a lost worker's successor starts sooner.
COLD = dict(OPTIONS, warm_start=False)
COUNT, CHUNK = 40, 5


@pytest.fixture(scope="module")
def poses(panda):
    rng = np.random.default_rng(11)
    return [panda.ee_pose(q) for q in rng.uniform(panda.lower, panda.upper, (COUNT, 7))]


@pytest.fixture(scope="module")
def panda(request):
    from projik.model.loading import load_robot

    return load_robot("panda")


@pytest.fixture(scope="module", autouse=True)
def faults_by_value():
    """The fault objective travels by value (Ray's workers do not see tests/)."""
    import cloudpickle  # what loky pickles with

    cloudpickle.register_pickle_by_value(batch_faults)
    try:
        import ray.cloudpickle
    except ImportError:
        ray = None
    else:
        ray.cloudpickle.register_pickle_by_value(batch_faults)
    yield
    cloudpickle.unregister_pickle_by_value(batch_faults)
    if ray is not None:
        ray.cloudpickle.unregister_pickle_by_value(batch_faults)


@pytest.fixture(params=["loky", "ray"])
def backend(request):
    if request.param == "ray":
        ray = pytest.importorskip("ray")
        ray.init(num_cpus=2, include_dashboard=False, ignore_reinit_error=True,
                 log_to_driver=False)
        yield "ray"
        ray.shutdown()
    else:
        yield "loky"


def _same(a, b) -> bool:
    return all(x.success == y.success and np.array_equal(x.q, y.q)
               for x, y in zip(a, b, strict=True)) and len(a) == len(b)


def test_a_lost_worker_costs_only_its_chunk(poses, backend, tmp_path):
    objective = batch_faults.LoseWorker(marker=str(tmp_path / "lost"))
    done = []
    disturbed = solve_many("panda", poses, workers=2, backend=backend, chunk_size=CHUNK,
                           objective=objective, progress=lambda *a: done.append(a),
                           **COLD)
    assert (tmp_path / "lost").is_file()  # a worker was lost
    reference = solve_many("panda", poses, objective=objective, **COLD)  # in this process
    assert _same(disturbed, reference)
    assert [d for d, _ in done] == list(range(CHUNK, COUNT + 1, CHUNK))


def test_a_chunk_lost_twice_is_named_and_the_others_are_kept(poses, backend):
    bad = 17  # in the chunk of targets 15-19
    objective = batch_faults.LoseWorker(position=poses[bad].translation)
    with pytest.raises(BatchError) as caught:
        solve_many("panda", poses, workers=2, backend=backend, chunk_size=CHUNK,
                   objective=objective, first_index=100, **COLD)
    error = caught.value
    assert error.failed == list(range(115, 120))
    assert "targets 115-119" in str(error) and len(error.causes) == 1
    reference = solve_many("panda", poses, objective=objective, first_index=100, **COLD)
    kept = error.results
    assert len(kept) == COUNT and all(kept[i] is None for i in range(15, 20))
    others = [i for i in range(COUNT) if not 15 <= i < 20]
    assert _same([kept[i] for i in others], [reference[i] for i in others])


def test_chunks_come_in_order_and_match_one_process(poses):
    chunks = list(solve_chunks("panda", poses, workers=2, chunk_size=7, **OPTIONS))
    assert [(c.first, c.count) for c in chunks] == [(s, min(7, COUNT - s))
                                                    for s in range(0, COUNT, 7)]
    assert all(c.error is None for c in chunks)
    assert _same([s for c in chunks for s in c.solutions],
                 solve_many("panda", poses, **OPTIONS))


def test_ray_is_refused_from_another_thread_until_started(poses):
    ray = pytest.importorskip("ray")
    if ray.is_initialized():
        ray.shutdown()
    caught = []

    def batch():
        try:
            solve_many("panda", poses[:4], workers=2, backend="ray", **OPTIONS)
        except InvalidParameter as exc:
            caught.append(exc)

    thread = threading.Thread(target=batch)
    thread.start()
    thread.join(300)
    assert len(caught) == 1 and "ray.init()" in str(caught[0])
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:  # started in the main thread: two batches from another thread, the same results
        results = []
        thread = threading.Thread(target=lambda: results.extend(
            solve_many("panda", poses[:6], workers=2, backend="ray", **OPTIONS)
            for _ in range(2)))
        thread.start()
        thread.join(300)
        assert not thread.is_alive() and len(results) == 2
        reference = solve_many("panda", poses[:6], **OPTIONS)
        assert _same(results[0], reference) and _same(results[1], reference)
    finally:
        ray.shutdown()


def _rows(path) -> list[dict]:
    rows = list(csv.DictReader(path.open(newline="")))
    for row in rows:
        del row["time_s"]  # a measurement
    return rows


def test_solve_ik_gives_the_same_rows_on_one_and_two_workers(panda, poses, tmp_path):
    targets = tmp_path / "targets.csv"
    with targets.open("w", newline="") as fh:
        writer = csv.writer(fh)
        writer.writerow(["x", "y", "z"])
        for pose in poses * 5:  # 200 position targets
            writer.writerow(pose.translation)
    outputs = []
    for workers in (1, 2):
        out = tmp_path / f"solved_{workers}.csv"
        r = subprocess.run([sys.executable, str(SOLVE_IK), "--robot", "panda", "--targets",
                            str(targets), "--out", str(out), "--workers", str(workers),
                            "--timeout", "1", "--no-progress"], capture_output=True,
                           text=True, timeout=300)
        assert r.returncode == 0, r.stderr
        outputs.append(_rows(out))
    assert len(outputs[0]) == 200
    assert [row["index"] for row in outputs[1]] == [str(i) for i in range(200)]
    assert outputs[0] == outputs[1]


def test_the_table_of_stored_starts_is_saved_and_read_back(tmp_path, monkeypatch, poses):
    from projik.model.loading import load_robot
    from projik.solve.starts import chain_of

    monkeypatch.setenv("PROJIK_CACHE", str(tmp_path / "cache"))
    built_robot, read_robot = load_robot("panda"), load_robot("panda")
    built = solve_many(built_robot, poses, **OPTIONS)
    saved = list((tmp_path / "cache").iterdir())
    assert len(saved) == 1 and saved[0].name.startswith("starts-")
    stamp = saved[0].stat().st_mtime_ns
    read = solve_many(read_robot, poses, **OPTIONS)  # another robot: the file read back
    assert saved[0].stat().st_mtime_ns == stamp  # not built and saved again
    assert chain_of(read_robot).starts() is not chain_of(built_robot).starts()
    assert np.array_equal(chain_of(read_robot).starts().q, chain_of(built_robot).starts().q)
    assert _same(built, read)
    monkeypatch.setenv("PROJIK_CACHE", "off")
    solve_many(load_robot("panda"), poses[:2], **OPTIONS)
    assert list((tmp_path / "cache").iterdir()) == saved
