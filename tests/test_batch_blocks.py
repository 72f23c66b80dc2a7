"""Packed batches: targets checked all at once (the error still names the first bad index),
chunks handed back as SolutionBlocks (arrays that travel, solutions made from them equal to
the solver's), robots without meshes for the workers, and solve_ik.py's rows written from
the arrays with the same bytes as the csv module writes for the solutions."""

from __future__ import annotations

import csv
import io
import math
import pickle

import numpy as np
import pytest

from projik.cli import solve_ik as solve_cli
from projik.errors import InvalidParameter
from projik.paths.targetfiles import read_target_arrays, read_targets
from projik.solve import batch
from projik.solve.batch import (
    STATUSES,
    ChunkResult,
    SolutionBlock,
    process_robot,
    solve_chunks,
    solve_many,
)
from projik.solve.ik import IKSolution

OPTIONS = dict(position_tolerance=1e-10, orientation_tolerance=1e-10, timeout=None,
               max_iterations=300)


@pytest.fixture(scope="module", autouse=True)
def no_workers_left():
    """The forked workers kept by this file's batches are ended after it (test_cli.py
    checks that the scripts it runs in process leave no child behind)."""
    yield
    batch._close_fork_pools()


@pytest.fixture(scope="module")
def panda():
    return process_robot("panda", geometry=False)


@pytest.fixture(scope="module")
def poses(panda):
    rng = np.random.default_rng(5)
    return [panda.ee_pose(q) for q in rng.uniform(panda.lower, panda.upper, (12, 7))]


def _fields(sol: IKSolution) -> tuple:
    return (sol.q.tolist(), sol.success, sol.position_error, sol.orientation_error,
            sol.iterations, sol.restarts, sol.time_s, sol.message, sol.status, sol.distance,
            sol.pair)


def test_a_block_travels_as_arrays_and_gives_back_the_same_solutions():
    q = np.arange(6.0).reshape(2, 3)
    solutions = [IKSolution(q[0], True, 1e-12, None, 4, 0, 1e-4, "converged"),
                 IKSolution(q[1], False, 0.2, 0.3, 90, 7, 5e-3, "not solved: time",
                            "in collision", -0.01, ("link_a", "box"))]
    block = SolutionBlock.of(solutions)
    assert block.to_list() is block.to_list() and list(block) == solutions
    assert block.success.tolist() == [True, False]
    assert [STATUSES[c] for c in block.status] == ["solved", "in collision"]
    assert math.isnan(block.orientation_error[0]) and math.isnan(block.distance[0])
    back = pickle.loads(pickle.dumps(block))
    assert back._solutions is None  # made again from the arrays
    assert [_fields(s) for s in back] == [_fields(s) for s in solutions]
    assert len(back) == 2 and _fields(back[-1]) == _fields(solutions[1])


def test_matrices_and_placements_give_the_same_solutions(panda, poses):
    H = np.array([pose.homogeneous for pose in poses])
    positions = H[:, :3, 3].copy()
    by_pose = solve_many(panda, poses, **OPTIONS)
    by_matrix = solve_many(panda, H, **OPTIONS)
    assert [_fields(s)[:6] for s in by_pose] == [_fields(s)[:6] for s in by_matrix]
    by_position = solve_many(panda, positions, **OPTIONS)
    one_by_one = solve_many(panda, list(positions), **OPTIONS)
    assert all(s.orientation_error is None for s in by_position)
    assert [_fields(s)[:6] for s in by_position] == [_fields(s)[:6] for s in one_by_one]


@pytest.mark.parametrize("kind", ["matrices", "placements", "positions"])
def test_a_bad_target_among_many_is_named_by_its_index(panda, poses, kind):
    H = np.array([pose.homogeneous for pose in poses])
    if kind == "positions":
        targets = H[:, :3, 3].copy()
        targets[7, 1] = math.nan
    else:
        H[7, :3, :3] = np.diag([1.0, 1.0, -1.0])  # not a proper rotation
        targets = H if kind == "matrices" else list(H)
    with pytest.raises(InvalidParameter, match=r"^target 107: "):
        solve_many(panda, targets, first_index=100, **OPTIONS)


def test_per_target_seeds_travel_as_one_array(panda, poses):
    seeds = np.tile(panda.nominal, (len(poses), 1))
    seeds[3] += 0.1
    chunks = list(solve_chunks(panda, poses, seeds, chunk_size=5, **OPTIONS))
    assert [c.count for c in chunks] == [5, 5, 2]
    assert all(isinstance(c.solutions, SolutionBlock) for c in chunks)
    alone = solve_many(panda, [poses[3]], seeds[3], first_index=3, **OPTIONS)
    assert _fields(chunks[0].solutions[3])[:6] == _fields(alone[0])[:6]
    bad = seeds.copy()
    bad[9, 2] = math.inf
    with pytest.raises(InvalidParameter, match="seed 9"):
        solve_many(panda, poses, bad, **OPTIONS)


def test_a_robot_without_meshes_solves_as_the_whole_one(poses):
    bare = process_robot("panda", geometry=False)
    assert len(bare.collision_model.geometryObjects) == 0
    whole = process_robot("panda")
    assert len(whole.collision_model.geometryObjects) > 0
    assert process_robot("panda", geometry=False) is whole  # the loaded one serves
    a = solve_many(bare, poses, **OPTIONS)
    b = solve_many(whole, poses, **OPTIONS)
    assert [_fields(s)[:6] for s in a] == [_fields(s)[:6] for s in b]


@pytest.mark.parametrize("columns", ["x,y,z,qw,qx,qy,qz", "x,y,z"])
def test_rows_written_from_the_arrays_are_the_csv_modules(panda, poses, tmp_path, columns):
    path = tmp_path / "targets.csv"
    with path.open("w", newline="") as fh:
        writer = csv.writer(fh)
        writer.writerow(columns.split(","))
        for pose in poses:
            w, x, y, z = solve_cli._quaternion_wxyz(pose.rotation)
            writer.writerow([*pose.translation, w, x, y, z][:len(columns.split(","))])
    targets = solve_cli._BatchTargets.read(path)
    chunk = next(iter(solve_chunks(panda, targets.solved[4:], first_index=4,
                                   chunk_text=solve_cli.chunk_lines, **OPTIONS)))
    chunk = chunk._replace(solutions=pickle.loads(pickle.dumps(chunk.solutions)))
    assert isinstance(chunk, ChunkResult) and chunk.first == 4
    header = solve_cli._batch_columns(panda, targets.rotations is not None)
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=header, lineterminator="\n")
    listed, _ = read_targets(path)
    for index, sol in enumerate(chunk.solutions, start=chunk.first):
        row = solve_cli.solution_row(index, listed[index], sol)
        row.update(zip(header[-7:], sol.q.tolist(), strict=True))
        writer.writerow(row)
    assert chunk.solutions.text == buffer.getvalue()  # made where it was solved
    on_workers = list(solve_chunks("panda", targets.solved[4:], first_index=4, workers=2,
                                   chunk_size=3, chunk_text=solve_cli.chunk_lines, **OPTIONS))
    timed = header.index("time_s")  # a measurement: the rest is the same

    def untimed(text):
        return [line.split(",")[:timed] + line.split(",")[timed + 1:]
                for line in text.splitlines()]

    assert untimed("".join(c.solutions.text for c in on_workers)) == untimed(buffer.getvalue())
    arrays = read_target_arrays(path)
    assert np.array_equal(arrays.positions, np.array([t.position for t in listed]))
