"""Collision-free single poses: solve_ik / IKSolver / solve_many / solve_ik.py /
reachability.py with self-collision and scene pairs. Every solution is checked against an
independent count: the robot's collision meshes, the pairs rebuilt here (adjacent links and
the SRDF's ``disable_collisions`` left out), the scene's shapes made here from the TOML
file, and coal's distances on a fresh ``pinocchio.GeometryData``."""

from __future__ import annotations

import csv
import subprocess
import sys

import coal
import numpy as np
import pinocchio as pin
import pytest
import tomllib
from dh_models import REPO

from projik.errors import InvalidParameter
from projik.model.collision import (
    CollisionSpec,
    find_srdf,
    merge_pairs,
    scene_pairs,
    self_collision_pairs,
)
from projik.model.scene import load_scene
from projik.solve.batch import solve_many
from projik.solve.ik import IKSolver, solve_ik

EXAMPLE = REPO / "examples" / "panda_table_shelf.toml"
SOLVE_IK = REPO / "scripts" / "solve_ik.py"
CLEARANCE = 0.01


# ------------------------------------------------------------------ the independent count
def _shape(obj: dict):
    if obj["shape"] == "box":
        return coal.Box(*obj["size"])
    if obj["shape"] == "sphere":
        return coal.Sphere(obj["radius"])
    if obj["shape"] == "cylinder":
        return coal.Cylinder(obj["radius"], obj["length"])
    assert obj["shape"] == "capsule"
    return coal.Capsule(obj["radius"], obj["length"])


class Independent:
    """The smallest distance [m] over the self pairs and the scene pairs, on the meshes."""

    def __init__(self, robot, scene_file=EXAMPLE, self_collision=True):
        model = robot.model
        gm = robot.collision_model.copy()
        gm.removeAllCollisionPairs()
        objects = list(gm.geometryObjects)
        if self_collision:
            for a in range(len(objects)):
                for b in range(a + 1, len(objects)):
                    ja, jb = objects[a].parentJoint, objects[b].parentJoint
                    if ja != jb and model.parents[ja] != jb and model.parents[jb] != ja:
                        gm.addCollisionPair(pin.CollisionPair(a, b))
            pin.removeCollisionPairs(model, gm, str(find_srdf(robot.urdf)))
        if scene_file is not None:
            moving = [i for i, g in enumerate(objects) if g.parentJoint != 0]
            for obj in tomllib.loads(scene_file.read_text())["objects"]:
                placement = pin.SE3(pin.rpy.rpyToMatrix(*obj.get("rpy", [0.0, 0.0, 0.0])),
                                    np.array(obj["position"], float))
                j = gm.addGeometryObject(pin.GeometryObject(obj["name"], 0, 0, placement,
                                                            _shape(obj)))
                for i in moving:
                    gm.addCollisionPair(pin.CollisionPair(i, j))
        self.model, self.gm = model, gm

    def distance(self, q) -> float:
        data, gd = self.model.createData(), pin.GeometryData(self.gm)
        pin.updateGeometryPlacements(self.model, data, self.gm, gd, np.asarray(q, float))
        pin.computeDistances(self.gm, gd)
        return min(r.min_distance for r in gd.distanceResults)


@pytest.fixture(scope="module")
def world(panda):
    return Independent(panda)


@pytest.fixture(scope="module")
def spec():
    return CollisionSpec(str(EXAMPLE))


def _free_configurations(robot, world, count, seed):
    rng = np.random.default_rng(seed)
    lo, hi = robot.model.lowerPositionLimit, robot.model.upperPositionLimit
    out = []
    while len(out) < count:
        q = lo + (hi - lo) * rng.random(robot.dof)
        if world.distance(q) >= CLEARANCE:
            out.append(q)
    return out


def _middle(robot):
    return 0.5 * (robot.model.lowerPositionLimit + robot.model.upperPositionLimit)


# ------------------------------------------------------------------ the pairs
def test_clear_gives_the_meshes_closest_distance_and_the_merge_keeps_every_pair(panda):
    own = self_collision_pairs(panda)
    world = scene_pairs(panda, load_scene(EXAMPLE))
    both = merge_pairs(panda, own, world)
    assert len(both) == len(own) + len(world)
    assert both.labels == own.labels + world.labels
    assert merge_pairs(panda, own, None) is own and merge_pairs(panda) is None
    rng = np.random.default_rng(5)
    lo, hi = panda.model.lowerPositionLimit, panda.model.upperPositionLimit
    for q in lo + (hi - lo) * rng.random((40, panda.dof)):
        exact = min(own.closest(panda, q).distance, world.closest(panda, q).distance)
        found = both.clear(panda, q, CLEARANCE)
        if exact > 0.0:  # the meshes' distance is 0 in a penetration, the hulls' negative
            assert found.distance == pytest.approx(exact, abs=1e-5)
        assert (found.distance >= CLEARANCE) == (exact >= CLEARANCE)


def test_clear_computes_a_non_convex_mesh_on_the_mesh():
    from projik.model.loading import load_robot

    ur5 = load_robot("ur5")  # its collision meshes are not convex
    own = self_collision_pairs(ur5)
    rng = np.random.default_rng(2)
    lo, hi = ur5.model.lowerPositionLimit, ur5.model.upperPositionLimit
    for q in lo + (hi - lo) * rng.random((20, ur5.dof)):
        exact = own.closest(ur5, q)
        found = own.clear(ur5, q, -1.0)
        if exact.distance > 0.0:
            assert found.distance == pytest.approx(exact.distance, abs=1e-5)
            assert found[1:3] == exact[1:3]


def test_without_pairs_nothing_changes(panda):
    goal = panda.ee_pose([0.3, -0.5, 0.2, -2.0, 0.1, 1.6, 0.7])
    plain = solve_ik(panda, goal)
    assert plain.success and plain.status == "solved"
    assert plain.distance is None and plain.pair is None
    assert IKSolver(panda, collisions=None).collisions is None


@pytest.mark.parametrize("bad", [-0.01, float("nan"), float("inf"), True, "x"])
def test_a_bad_clearance_is_refused(panda, bad):
    with pytest.raises(InvalidParameter, match="clearance"):
        IKSolver(panda, clearance=bad)


def test_collisions_of_another_type_are_refused(panda):
    with pytest.raises(InvalidParameter, match="collisions must be"):
        IKSolver(panda, collisions=str(EXAMPLE))


# ------------------------------------------------------------------ single poses
def test_every_solution_keeps_the_clearance(panda, world, spec):
    solver = IKSolver(panda, timeout=None, max_restarts=300, collisions=spec)
    mid = _middle(panda)
    for q in _free_configurations(panda, world, 25, 11):
        sol = solver.solve(panda.ee_pose(q), mid)
        assert sol.success and sol.status == "solved", sol.message
        assert sol.position_error <= 1e-12 and sol.orientation_error <= 1e-12
        d = world.distance(sol.q)
        assert d >= CLEARANCE
        assert sol.distance == pytest.approx(d, abs=1e-5)
        assert sol.pair is not None


def test_the_easiest_solution_through_the_table_gives_way_to_a_free_one(panda, world, spec):
    """A target whose collision-unaware solution puts an arm link into the table (found
    among collision-free configurations' poses) gets a collision-free solution."""
    unaware = IKSolver(panda, timeout=None, max_restarts=300)
    aware = IKSolver(panda, timeout=None, max_restarts=300, collisions=spec)
    own = self_collision_pairs(panda)
    table = scene_pairs(panda, load_scene(EXAMPLE))
    mid = _middle(panda)
    for q in _free_configurations(panda, world, 400, 0):
        goal = panda.ee_pose(q)
        first = unaware.solve(goal, mid)
        hit = table.closest(panda, first.q)
        if first.success and hit.second == "table" and hit.distance < CLEARANCE:
            break
    else:
        pytest.fail("no target whose unaware solution touches the table")
    assert own.closest(panda, first.q).distance > 0.0  # the table, not the arm itself
    sol = aware.solve(goal, mid)
    assert sol.success and sol.status == "solved", sol.message
    assert sol.position_error <= 1e-12 and sol.orientation_error <= 1e-12
    assert world.distance(sol.q) >= CLEARANCE
    assert sol.restarts > 0 or sol.iterations > first.iterations


def test_a_target_reached_only_in_collision_is_reported_so(panda, spec):
    goal = pin.SE3(pin.rpy.rpyToMatrix(np.pi, 0.0, 0.0), np.array([0.5, 0.0, -0.1]))
    mid = _middle(panda)
    assert solve_ik(panda, goal, mid, timeout=0.05).success  # without the scene
    sol = solve_ik(panda, goal, mid, timeout=0.05, collisions=spec)
    assert not sol.success and sol.status == "in collision"
    assert sol.position_error <= 1e-12  # it did reach the pose
    assert sol.distance < CLEARANCE and "table" in sol.pair
    assert "closer than the clearance" in sol.message and "table" in sol.message
    unreachable = solve_ik(panda, [3.0, 0.0, 0.5], mid, timeout=0.01, collisions=spec)
    assert unreachable.status == "not solved" and unreachable.distance is None


def test_a_larger_clearance_is_kept(panda, world, spec):
    solver = IKSolver(panda, timeout=None, max_restarts=300, collisions=spec,
                      clearance=0.05)
    for q in _free_configurations(panda, world, 12, 3):
        if world.distance(q) < 0.05:
            continue
        sol = solver.solve(panda.ee_pose(q), _middle(panda))
        assert sol.success and world.distance(sol.q) >= 0.05


def test_scene_only_pairs_leave_the_arm_free_to_touch_itself(panda):
    spec = CollisionSpec(load_scene(EXAMPLE), self_collision=False)
    solver = IKSolver(panda, collisions=spec)
    assert {pair[1] for pair in solver.collisions.labels} <= {
        o.name for o in load_scene(EXAMPLE).objects}
    scene_only = Independent(panda, self_collision=False)
    for q in _free_configurations(panda, scene_only, 5, 8):
        sol = solver.solve(panda.ee_pose(q), _middle(panda))
        assert sol.success and scene_only.distance(sol.q) >= CLEARANCE


# ------------------------------------------------------------------ batches
def test_a_batch_on_two_workers_gives_the_serial_results(panda, world, spec):
    qs = _free_configurations(panda, world, 12, 21)
    targets = [panda.ee_pose(q) for q in qs]
    options = dict(timeout=None, max_restarts=300, collisions=spec)
    serial = solve_many("panda", targets, _middle(panda), **options)
    parallel = solve_many("panda", targets, _middle(panda), workers=2, chunk_size=3,
                          **options)
    for a, b in zip(serial, parallel, strict=True):
        assert a.success and b.success
        np.testing.assert_array_equal(a.q, b.q)
        assert (a.pair, a.status) == (b.pair, b.status)
        assert a.distance == pytest.approx(b.distance, abs=1e-6)  # GJK warm-started
        assert world.distance(a.q) >= CLEARANCE


def test_collision_pairs_cannot_travel_to_workers(panda):
    pairs = self_collision_pairs(panda)
    with pytest.raises(InvalidParameter, match="CollisionSpec"):
        solve_many("panda", [[0.4, 0.0, 0.4]], workers=2, collisions=pairs)


# ------------------------------------------------------------------ the scripts
def _run(*args, cwd):
    return subprocess.run([sys.executable, str(SOLVE_IK), *map(str, args)], cwd=cwd,
                          capture_output=True, text=True, timeout=300)


def test_solve_ik_with_a_scene_end_to_end(panda, world, tmp_path):
    qs = _free_configurations(panda, world, 6, 4)
    targets = tmp_path / "targets.csv"
    with targets.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["x", "y", "z", "qw", "qx", "qy", "qz"])
        for q in qs:
            M = panda.ee_pose(q)
            x, y, z, qw = pin.Quaternion(M.rotation).coeffs().tolist()
            w.writerow([*M.translation.tolist(), qw, x, y, z])
    below = _run("--robot", "panda", "--position", "0.5,0,-0.1", "--rpy", "3.14159,0,0",
                 "--scene", EXAMPLE, "--timeout", "0.05", cwd=tmp_path)
    assert below.returncode == 1 and "closer than the clearance" in below.stderr
    assert "closest pair" in below.stdout and "table" in below.stdout
    out = tmp_path / "solved.csv"
    done = _run("--robot", "panda", "--targets", targets, "--out", out, "--scene", EXAMPLE,
                "--timeout", "0.5", "--no-progress", cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    rows = list(csv.DictReader(out.open()))
    assert len(rows) == len(qs)
    for row in rows:
        q = [float(row[f"q_{n}"]) for n in panda.joint_names]
        assert row["status"] == "solved" and row["success"] == "1"
        assert float(row["distance_m"]) == pytest.approx(world.distance(q), abs=1e-5)
        assert world.distance(q) >= CLEARANCE and "|" in row["closest_pair"]
    # --resume checks the header: the same batch without the scene is another batch
    again = _run("--robot", "panda", "--targets", targets, "--out", out, "--resume",
                 "--no-progress", cwd=tmp_path)
    assert again.returncode == 2 and "columns are not this batch's" in again.stderr


@pytest.mark.parametrize("text, field", [
    ('[[objects]]\nname = "t"\nshape = "box"\nsize = [1, 1]\n', "size"),
    ('[[objects]]\nname = "t"\nshape = "cone"\n', "shape"),
    ("objects = [", "objects")])
def test_a_bad_scene_file_is_one_error_line(tmp_path, text, field):
    bad = tmp_path / "bad.toml"
    bad.write_text(text)
    done = _run("--robot", "panda", "--position", "0.4,0,0.4", "--scene", bad, cwd=tmp_path)
    lines = done.stderr.strip().splitlines()
    assert done.returncode == 2 and len(lines) == 1, done.stderr
    assert lines[0].startswith("error: ") and "bad.toml" in lines[0]


def test_srdf_and_no_self_collision_together_are_refused(panda, tmp_path):
    done = _run("--robot", "panda", "--position", "0.4,0,0.4", "--srdf",
                find_srdf(panda.urdf), "--no-self-collision", cwd=tmp_path)
    assert done.returncode == 2 and done.stderr.count("\n") == 1
    assert "--no-self-collision" in done.stderr


def test_reachability_counts_only_collision_free_points(panda, world, tmp_path, capsys):
    from projik.cli.reachability import main as reach_main

    out = tmp_path / "map.png"
    assert reach_main(["--robot", "panda", "--resolution", "9", "--scene", str(EXAMPLE),
                       "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    rows = list(csv.DictReader(out.with_suffix(".csv").open()))
    reached = [r for r in rows if r["success"] == "1"]
    assert reached and "reached collision-free" in printed
    for row in reached:
        q = [float(row[f"q_{n}"]) for n in panda.joint_names]
        assert world.distance(q) >= CLEARANCE
    collided = sum(float(r["in_collision"]) == 1 for r in rows)
    assert collided > 0  # under the table, only through it
    assert f"{collided} more reached only in collision" in printed


def test_the_collision_benchmark_checks_every_solution(tmp_path):
    import json

    done = subprocess.run([sys.executable, str(REPO / "scripts" / "benchmark_ik.py"),
                           "--scene", str(EXAMPLE), "--quick", "--timeout", "0.02",
                           "--out", str(tmp_path)], capture_output=True, text=True,
                          timeout=600)
    assert done.returncode == 0, done.stderr
    data = json.loads((tmp_path / "bench_ik_collision.json").read_text())
    rows = {row["solver"]: row for row in data["rows"]}
    assert data["protocol"]["poses"] == 100
    assert data["protocol"]["configurations_drawn"] >= 100
    aware, unaware = rows["aware"], rows["unaware"]
    assert aware["collision_free"] == aware["solved"] >= 95  # every solution verified
    assert unaware["collision_free"] <= unaware["solved"]
    assert data["mean_ratio_aware_to_unaware"] == pytest.approx(
        aware["mean_ms"] / unaware["mean_ms"])
    assert "aware / unaware" in done.stdout
