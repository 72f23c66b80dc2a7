"""Single-pose IK (projik.solve.ik) and batches (projik.solve.batch).

Every returned configuration is checked against the URDF limits and against an independent
forward kinematics: yourdfpy's, which reads the URDF itself (no Pinocchio). The solves that
assert exact counts run with an iteration budget and no timeout, so they are deterministic
on any machine.
"""

from __future__ import annotations

import math
import tempfile
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
import yourdfpy

from projik.errors import DimensionError, InvalidParameter, UnknownRobot
from projik.model.loading import load_robot
from projik.model.robot import Robot
from projik.paths.targets import Target
from projik.solve.batch import solve_many
from projik.solve.ik import IKSolver, solve_ik
from projik.solve.starts import TABLE_ROTATION_WEIGHT, pose_vector, position_vector

TOL = 1e-12
BUDGET = dict(timeout=None, max_iterations=3000)


@pytest.fixture(scope="module")
def ur5() -> Robot:
    return load_robot("ur5")


def _urdf_file(robot: Robot, folder: Path) -> Path:
    text = robot.urdf
    if text.lstrip().startswith("<"):
        path = folder / f"{robot.name}.urdf"
        path.write_text(text)
        return path
    return Path(text)


class IndependentFK:
    """yourdfpy's forward kinematics of the robot's URDF (no Pinocchio)."""

    def __init__(self, robot: Robot):
        self._tmp = tempfile.TemporaryDirectory()
        path = _urdf_file(robot, Path(self._tmp.name))
        self.urdf = yourdfpy.URDF.load(str(path), build_scene_graph=True, load_meshes=False,
                                       build_collision_scene_graph=False)
        self.names = robot.joint_names
        self.ee = robot.ee_frame
        self.base = self.urdf.base_link

    def pose(self, q) -> np.ndarray:
        cfg = dict(zip(self.names, np.asarray(q, dtype=float).tolist(), strict=True))
        self.urdf.update_cfg(cfg)
        return self.urdf.get_transform(self.ee, self.base)


def _random_poses(robot: Robot, count: int, seed: int):
    rng = np.random.default_rng(seed)
    lo, hi = robot.lower, robot.upper
    qs = lo + (hi - lo) * rng.random((count, robot.dof))
    return [robot.ee_pose(q) for q in qs]


def _residuals(T_fk: np.ndarray, target: pin.SE3) -> tuple[float, float]:
    dp = float(np.linalg.norm(target.translation - T_fk[:3, 3]))
    dr = float(np.linalg.norm(pin.log3(target.rotation @ T_fk[:3, :3].T)))
    return dp, dr


@pytest.mark.parametrize("name", ["panda", "cobot7", "ur5"])
def test_random_poses_are_solved_within_limits_and_checked_by_yourdfpy(name, request):
    robot = request.getfixturevalue(name)
    fk = IndependentFK(robot)
    poses = _random_poses(robot, 50, seed=11)
    solver = IKSolver(robot, position_tolerance=TOL, orientation_tolerance=TOL, **BUDGET)
    mid = 0.5 * (robot.lower + robot.upper)
    verified = 0
    worst = 0.0
    for i, target in enumerate(poses):
        sol = solver.solve(target, mid, random_state=i)
        assert np.all(sol.q >= robot.lower) and np.all(sol.q <= robot.upper)
        dp, dr = _residuals(fk.pose(sol.q), target)
        # the claim agrees with the independent FK to round-off
        assert abs(dp - sol.position_error) <= 1e-12 and abs(dr - sol.orientation_error) <= 1e-12
        if sol.success:
            worst = max(worst, dp, dr)
            verified += dp <= 2 * TOL and dr <= 2 * TOL
    assert verified == 50, f"{name}: {verified}/50 verified"
    assert worst <= 2e-12


def test_position_target_is_the_three_row_task(cobot7):
    fk = IndependentFK(cobot7)
    target = np.array([0.35, -0.2, 0.45])
    sol = solve_ik(cobot7, target, **BUDGET)
    assert sol.success and sol.orientation_error is None
    assert np.linalg.norm(fk.pose(sol.q)[:3, 3] - target) <= 1e-12
    # a Target without rotation is the same task
    sol2 = solve_ik(cobot7, Target(target), **BUDGET)
    assert np.array_equal(sol.q, sol2.q)


def test_target_forms_agree(panda):
    T = panda.ee_pose([0.3, -0.5, 0.2, -2.0, 0.1, 1.6, 0.7])
    a = solve_ik(panda, T, **BUDGET)
    b = solve_ik(panda, T.homogeneous, **BUDGET)
    c = solve_ik(panda, Target.from_se3(T), **BUDGET)
    assert a.success and np.array_equal(a.q, b.q) and np.array_equal(a.q, c.q)


def test_deterministic_for_a_random_state(panda):
    poses = _random_poses(panda, 40, seed=5)
    solver = IKSolver(panda, position_tolerance=1e-10, orientation_tolerance=1e-10, **BUDGET)
    mid = 0.5 * (panda.lower + panda.upper)
    first = [solver.solve(T, mid, random_state=7) for T in poses]
    again = [solver.solve(T, mid, random_state=7) for T in poses]
    assert all(np.array_equal(x.q, y.q) and x.iterations == y.iterations
               for x, y in zip(first, again, strict=True))
    assert sum(s.restarts for s in first) > 0  # the restarts were exercised


def test_unreachable_target_reports_the_best_residual(cobot7):
    far = np.array([3.0, 0.0, 0.3])
    sol = solve_ik(cobot7, far, timeout=None, max_iterations=400)
    assert not sol.success
    reach = max(np.linalg.norm(cobot7.ee_pose(q).translation)
                for q in np.random.default_rng(0).uniform(cobot7.lower, cobot7.upper, (500, 7)))
    # the best residual is about the distance beyond the reach (the base is at the origin)
    assert np.linalg.norm(far) - reach - 0.05 <= sol.position_error <= np.linalg.norm(far)
    assert abs(sol.position_error - np.linalg.norm(cobot7.ee_pose(sol.q).translation - far)) < 1e-12
    assert np.all(sol.q >= cobot7.lower) and np.all(sol.q <= cobot7.upper)
    assert "best residual" in sol.message and sol.restarts > 0


def test_timeout_bounds_the_solve(cobot7):
    sol = solve_ik(cobot7, np.array([3.0, 0.0, 0.3]), timeout=0.01)
    # it stops one iteration past the budget (the bound leaves room for a loaded machine)
    assert not sol.success and 0.01 <= sol.time_s < 0.5


def test_limits_hold_for_targets_at_the_limits(panda):
    fk = IndependentFK(panda)
    lo, hi = panda.lower, panda.upper
    q = np.where(np.arange(7) % 2 == 0, lo, hi)  # every joint on a limit
    q[0] = 0.3
    target = panda.ee_pose(q)
    sol = solve_ik(panda, target, **BUDGET)
    assert sol.success
    assert np.all(sol.q >= lo) and np.all(sol.q <= hi)
    dp, dr = _residuals(fk.pose(sol.q), target)
    assert dp <= 2 * TOL and dr <= 2 * TOL


def test_singular_target_is_reached(cobot7):
    """The stretched arm (q = 0) is singular; the damping carries the iteration there."""
    target = cobot7.ee_pose(np.zeros(7))
    sol = solve_ik(cobot7, target, position_tolerance=1e-10, orientation_tolerance=1e-10,
                   **BUDGET)
    assert sol.success and sol.position_error <= 1e-10


def test_unbounded_joints(cobot7):
    model = cobot7.model.copy()
    model.lowerPositionLimit[:] = -np.inf
    model.upperPositionLimit[:] = np.inf
    robot = Robot(model, cobot7.collision_model, cobot7.visual_model, cobot7.ee_frame,
                  cobot7.nominal, "cobot7-unbounded")
    poses = _random_poses(cobot7, 10, seed=3)
    for T in poses:
        sol = solve_ik(robot, T, **BUDGET)
        assert sol.success and np.all(np.isfinite(sol.q))
        assert np.abs(cobot7.ee_pose(sol.q).translation - T.translation).max() < 1e-11


def test_some_joints_unbounded(cobot7):
    """Bounded and unbounded joints together: the bounded ones stay within their limits."""
    model = cobot7.model.copy()
    free = [0, 2, 4]
    for i in free:
        model.lowerPositionLimit[i] = -np.inf
        model.upperPositionLimit[i] = np.inf
    robot = Robot(model, cobot7.collision_model, cobot7.visual_model, cobot7.ee_frame,
                  cobot7.nominal, "cobot7-mixed")
    bounded = [i for i in range(7) if i not in free]
    for T in _random_poses(cobot7, 15, seed=8):
        sol = solve_ik(robot, T, **BUDGET)
        assert sol.success
        assert np.all(sol.q[bounded] >= cobot7.lower[bounded])
        assert np.all(sol.q[bounded] <= cobot7.upper[bounded])
        assert np.linalg.norm(cobot7.ee_pose(sol.q).translation - T.translation) < 1e-11


def test_seed_outside_the_limits_is_clipped(cobot7):
    seed = cobot7.upper + 1.0
    sol = solve_ik(cobot7, np.array([0.3, 0.2, 0.5]), seed, **BUDGET)
    assert sol.success and np.all(sol.q <= cobot7.upper)


@pytest.mark.parametrize("name", ["panda", "cobot7", "ur5"])
def test_a_seed_near_the_solution_is_tried_first(name, request):
    """With the table of stored starts on, a seed at the target's solution (or a hair
    from it) starts the first attempt, however manipulable the stored poses are: an exact
    seed takes no iteration and comes back unchanged, a near one a few Newton steps."""
    robot = request.getfixturevalue(name)
    rng = np.random.default_rng(11)
    solver = IKSolver(robot, position_tolerance=1e-10, orientation_tolerance=1e-10,
                      timeout=None, max_iterations=200)
    for _ in range(10):
        q = robot.lower + (robot.upper - robot.lower) * rng.uniform(0.1, 0.9, robot.dof)
        goal = robot.ee_pose(q)
        exact = solver.solve(goal, q)
        assert exact.success and exact.iterations == 0 and exact.restarts == 0
        np.testing.assert_array_equal(exact.q, q)
        near = solver.solve(goal, q + 1e-3)
        assert near.success and near.restarts == 0 and near.iterations <= 4
        assert np.linalg.norm(near.q - q) < 1e-2  # the seed's solution, not another one


def test_objective_seed_gives_the_solution_nearest_the_seed(cobot7):
    """Nearest: the displacement from the seed has no component left in the null space
    (first-order optimality of min |q - seed| on f(q) = x), and it is no longer."""
    seed = cobot7.nominal + 0.3
    target = cobot7.ee_pose(
        cobot7.nominal + np.array([0.5, -0.4, 0.6, 0.2, -0.5, 0.3, 0.1])).translation
    plain = solve_ik(cobot7, target, seed, warm_start=False, **BUDGET)
    near = solve_ik(cobot7, target, seed, objective="seed", **BUDGET)
    assert plain.success and near.success and near.position_error <= TOL

    def null_part(q):
        J = cobot7.kinematics(q).task_jacobian("position")
        return np.linalg.norm((np.eye(7) - np.linalg.pinv(J) @ J) @ (q - seed))

    assert null_part(plain.q) > 1e-2
    assert null_part(near.q) < 1e-8
    assert np.linalg.norm(near.q - seed) < np.linalg.norm(plain.q - seed)


def test_projik_objective_is_increased(cobot7):
    from projik.solve.objectives import JointLimitDistance

    objective = JointLimitDistance(cobot7.lower, cobot7.upper)
    target = cobot7.ee_pose(cobot7.nominal + 0.4).translation
    plain = solve_ik(cobot7, target, cobot7.nominal, **BUDGET)
    better = solve_ik(cobot7, target, cobot7.nominal, objective=objective, **BUDGET)
    phi = [objective.value(cobot7, cobot7.kinematics(s.q)) for s in (plain, better)]
    assert better.success and better.position_error <= TOL
    assert phi[1] > phi[0]


@pytest.mark.parametrize("kwargs, error", [
    (dict(position_tolerance=0.0), InvalidParameter),
    (dict(orientation_tolerance=float("nan")), InvalidParameter),
    (dict(timeout=None), InvalidParameter),
    (dict(objective="far"), InvalidParameter),
    (dict(max_iterations=-1), InvalidParameter),
])
def test_bad_options(cobot7, kwargs, error):
    with pytest.raises(error):
        IKSolver(cobot7, **kwargs)


def test_bad_target_and_seed(cobot7):
    with pytest.raises(InvalidParameter):
        solve_ik(cobot7, np.zeros(5))
    with pytest.raises(DimensionError):
        solve_ik(cobot7, np.zeros(3), np.zeros(6))
    with pytest.raises(InvalidParameter):
        solve_ik(cobot7, np.zeros(3), np.full(7, np.nan))


# --------------------------------------------------------------------------- batches
def test_batch_in_order_and_equal_on_one_and_two_workers(panda):
    poses = _random_poses(panda, 24, seed=21)
    opts = dict(position_tolerance=1e-10, orientation_tolerance=1e-10, **BUDGET)
    mid = 0.5 * (panda.lower + panda.upper)
    one = solve_many("panda", poses, mid, workers=1, **opts)
    two = solve_many("panda", poses, mid, workers=2, chunk_size=5, **opts)
    assert len(one) == len(two) == 24
    for T, a, b in zip(poses, one, two, strict=True):
        assert a.success and np.array_equal(a.q, b.q)
        assert np.linalg.norm(panda.ee_pose(a.q).translation - T.translation) <= 1e-10


def test_batch_progress_and_per_target_seeds(cobot7):
    targets = [np.array([0.3, 0.1 * i, 0.4]) for i in range(5)]
    seeds = np.tile(cobot7.nominal, (5, 1))
    calls = []
    sols = solve_many("cobot7", targets, seeds, chunk_size=2,
                      progress=lambda done, total: calls.append((done, total)), **BUDGET)
    assert [s.success for s in sols] == [True] * 5
    assert calls == [(2, 5), (4, 5), (5, 5)]


def test_batch_refuses_a_robot_object_on_workers(cobot7):
    with pytest.raises(InvalidParameter, match="spec"):
        solve_many(cobot7, [np.zeros(3)], workers=2)
    with pytest.raises(InvalidParameter):
        solve_many("cobot7", [np.zeros(3)], workers=0)
    with pytest.raises(InvalidParameter, match="loky"):
        solve_many("cobot7", [np.zeros(3)], backend="dask")
    with pytest.raises(UnknownRobot, match="ur5"):
        load_robot("nope")


def test_ray_backend_when_installed(panda):
    ray = pytest.importorskip("ray")
    ray.init(num_cpus=2, include_dashboard=False, ignore_reinit_error=True,
             log_to_driver=False)
    try:
        poses = _random_poses(panda, 6, seed=2)
        opts = dict(position_tolerance=1e-10, orientation_tolerance=1e-10, **BUDGET)
        local = solve_many("panda", poses, workers=1, **opts)
        remote = solve_many("panda", poses, workers=2, backend="ray", **opts)
        assert all(np.array_equal(a.q, b.q) for a, b in zip(local, remote, strict=True))
    finally:
        ray.shutdown()


def test_ur5_loader_has_six_joints(ur5):
    assert ur5.dof == 6 and ur5.ee_frame == "tool0"
    assert math.isclose(float(ur5.upper[0]), 2 * math.pi, rel_tol=1e-6)


def test_damped_solve_kernel_against_numpy():
    """The damped normal-equation solve of an iteration: (J J^T + lambda W^-1) y = e, as
    numpy solves it, on the arrays the solver gives it; None when not positive definite."""
    from projik import _fast
    from projik.solve.starts import Chain

    rng = np.random.default_rng(3)
    chain = Chain(load_robot("panda", geometry=False))
    for pose, w2 in ((True, 0.09), (False, 1.0)):
        work = chain.work(pose, w2)
        m = work.size
        J = rng.normal(size=(m, 7))
        e = rng.normal(size=m).tolist()
        y = _fast.damped_solve(work, J.T, e, 1e-3, 1)
        expected = np.linalg.solve(J @ J.T + 1e-3 * np.diag(work.diagonal), e)
        assert np.allclose(y, expected, rtol=1e-12, atol=1e-12)
    singular = np.zeros((3, 7))
    assert _fast.damped_solve(chain.work(False, 1.0), singular.T, [1.0, 0.0, 0.0], 0.0, 1) is None


def test_float_rotation_log_matches_pinocchio():
    """The per-iteration rotation vector on floats against pinocchio.log3, from tiny angles
    to the pinocchio.log3 fallback near pi."""
    from projik._fast import rotation_log_floats

    rng = np.random.default_rng(5)
    worst = 0.0
    for angle in (0.0, 1e-9, 1e-7, 1e-3, 0.5, 2.0, 2.99, 3.01, 3.1, math.pi - 1e-6):
        for _ in range(20):
            axis = rng.normal(size=3)
            R_d = pin.exp3(rng.normal(size=3))
            R = pin.exp3(-angle * axis / np.linalg.norm(axis)).dot(R_d)  # R_d R^T = exp(angle u)
            # R column by column, the order the solver reads it from Pinocchio
            wx, wy, wz, found = rotation_log_floats(R_d.ravel().tolist(), R.T.ravel().tolist())
            got = np.array((wx, wy, wz))
            assert abs(found - angle) < 1e-9
            worst = max(worst, float(np.abs(got - pin.log3(R_d.dot(R.T))).max()))
            assert abs(np.linalg.norm(got) - angle) < 1e-9
    assert worst < 1e-9


def test_restarts_take_each_stored_start_once_nearest_first():
    """The first attempt's stored start is the nearest of the nearest cluster of stored
    poses, the first restart does not repeat it, and the restarts come in order of
    nearness (the table's own score) until the cluster is used up, then from the next
    nearest cluster."""
    robot = load_robot("panda")
    solver = IKSolver(robot, position_tolerance=1e-5, orientation_tolerance=1e-5,
                      timeout=None, max_restarts=3)
    starts = solver.chain.starts()
    index = starts.pose_index
    goal = robot.ee_pose([0.3, -0.5, 0.2, -2.0, 0.1, 1.6, 0.7])
    p, R = goal.translation.copy(), goal.rotation.copy()
    far_seed = solver.chain.lower + 1e-3  # a seed far from the goal: the table wins
    first = starts.first(far_seed, p, R)
    assert not np.array_equal(first, far_seed)
    w = TABLE_ROTATION_WEIGHT
    features = np.concatenate((p, w * R.ravel(), (1.0,))).astype(np.float32)
    # the centres' layout: their products with the target's homogeneous matrix
    cluster = int(index.centres.dot(goal.homogeneous.ravel().astype(np.float32)).argmax())
    a, b = index.offsets[cluster], index.offsets[cluster + 1]
    size = b - a
    restarts = [starts.next(p, R) for _ in range(size + 2)]  # past the end of the cluster
    picked = [first] + restarts
    rows = [int(np.flatnonzero((index.q == q).all(1))[0]) for q in picked]
    assert len(set(rows)) == len(rows)
    scores = index.features.dot(features)
    assert rows[0] == a + int(scores[a:b].argmax())
    inside = rows[:size]
    assert all(a <= r < b for r in inside)
    assert all(scores[r] >= scores[s] for r, s in zip(inside, inside[1:], strict=False))
    assert not any(a <= r < b for r in rows[size:])  # then the next cluster


def test_table_lookup_is_near_the_exact_best(panda):
    """The clustered lookup against a pass over the whole table: over random targets, most
    first starts have the best score of the table (nearness plus the bonus for
    manipulability and distance to the limits), and the others nearly as good: twice the
    score gap at most 0.15 m^2, and a squared feature distance at most 0.3 m^2 above the
    smallest one (the bonus trades up to 0.14 m^2 of it), where a random stored pose is
    about 1 m^2 off."""
    solver = IKSolver(panda, position_tolerance=1e-5, orientation_tolerance=1e-5)
    starts = solver.chain.starts()
    table = starts.pose_index.features.astype(float)
    far_seed = solver.chain.lower + 1e-3
    best, worst_gap, worst_excess = 0, 0.0, 0.0
    for target in _random_poses(panda, 60, seed=4):
        p, R = target.translation.copy(), target.rotation.copy()
        got = starts.first(far_seed, p, R)
        row = int(np.flatnonzero((starts.q == got).all(1))[0])
        f = np.concatenate((p, TABLE_ROTATION_WEIGHT * R.ravel()))
        scores = table @ np.append(f, 1.0)  # (|f|^2 - |f - f_i|^2) / 2 + bonus_i
        best += row == int(scores.argmax())
        worst_gap = max(worst_gap, 2 * (scores.max() - scores[row]))
        d2 = ((table[:, :12] - f) ** 2).sum(1)
        worst_excess = max(worst_excess, d2[row] - d2.min())
    assert best >= 30 and worst_gap <= 0.15 and worst_excess <= 0.3


def test_table_scores_in_the_target_layout_equal_the_feature_scores(panda):
    """The stored rows are rearranged so that a score is a product with the target's
    homogeneous matrix as it comes: the same scores as g_i . (p, w R, 1) on the features,
    and the same vector from a placement's matrix as from its position and rotation."""
    starts = IKSolver(panda).chain.starts()
    w = TABLE_ROTATION_WEIGHT
    for target in _random_poses(panda, 5, seed=8):
        p, R = target.translation.copy(), target.rotation.copy()
        v = pose_vector(p, R)
        assert np.array_equal(v, target.homogeneous.ravel().astype(np.float32))
        f = np.concatenate((p, w * R.ravel(), (1.0,)))
        for index, vector, plain in ((starts.pose_index, v, f),
                                     (starts.position_index, position_vector(p),
                                      np.append(p, 1.0))):
            table = index.features.astype(float)
            for j in (0, len(index.blocks) - 1):
                a, block = index.block(j)
                expected = table[a:a + len(block)] @ plain
                got = block.astype(float) @ vector.astype(float)
                assert np.abs(got - expected).max() < 1e-5
        # an SE3 target and the same Target solve to the same bits
        solver = IKSolver(panda, position_tolerance=1e-5, orientation_tolerance=1e-5,
                          timeout=None, max_iterations=200)
        a = solver.solve(target, random_state=3)
        b = solver.solve(Target(p, R), random_state=3)
        assert a.success and np.array_equal(a.q, b.q) and a.iterations == b.iterations
