"""Null-space objectives (10)-(12): values against independent formulas, analytic gradients
against central finite differences of the values, at seeded configurations."""

from __future__ import annotations

import math

import coal
import numpy as np
import pinocchio as pin
import pytest

from projik.errors import InvalidParameter
from projik.model.robot import Robot
from projik.solve.laws import WeightedPseudoInverse
from projik.solve.objectives import (
    JointLimitDistance,
    Manipulability,
    ObstacleDistance,
    ObstacleScene,
    Sphere,
    make_objective,
    manipulability,
)

H = 1e-6  # central-difference step [rad]
GRAD_RTOL = 1e-6  # |grad - grad_fd| <= GRAD_RTOL * max(|grad|, 1)
N_CONFIGS = 5


def _configs(robot: Robot, seed: int, n: int = N_CONFIGS) -> np.ndarray:
    rng = np.random.default_rng(seed)
    margin = 0.1 * (robot.upper - robot.lower)
    return rng.uniform(robot.lower + margin, robot.upper - margin, size=(n, robot.dof))


def _evaluate(objective, robot: Robot, q: np.ndarray) -> tuple[float, np.ndarray]:
    state = robot.kinematics(q, hessian=objective.needs_hessian)
    return objective.evaluate(robot, state)


def _value(objective, robot: Robot, q: np.ndarray) -> float:
    return _evaluate(objective, robot, q)[0]


def _gradient_fd(objective, robot: Robot, q: np.ndarray) -> np.ndarray:
    grad = np.empty(robot.dof)
    for k in range(robot.dof):
        step = np.zeros(robot.dof)
        step[k] = H
        grad[k] = (_value(objective, robot, q + step)
                   - _value(objective, robot, q - step)) / (2 * H)
    return grad


def _assert_gradient(objective, robot: Robot, q: np.ndarray) -> np.ndarray:
    _, grad = _evaluate(objective, robot, q)
    assert grad.shape == (robot.dof,)
    fd = _gradient_fd(objective, robot, q)
    error = np.abs(grad - fd).max()
    scale = max(np.abs(grad).max(), 1.0)
    assert error <= GRAD_RTOL * scale, (
        f"{objective.name}: |grad - fd| = {error:.3e} at q = {np.round(q, 4).tolist()}")
    return grad


# --------------------------------------------------------------------- manipulability
@pytest.mark.parametrize("task", ["position", "pose"])
def test_manipulability_value_is_sqrt_det(robot, task):
    objective = Manipulability(task)
    rows = 3 if task == "position" else 6
    for q in _configs(robot, 1):
        J = robot.kinematics(q).task_jacobian(task)
        assert J.shape == (rows, robot.dof)
        # independent: the product of the singular values of J
        expected = float(np.prod(np.linalg.svd(J, compute_uv=False)))
        assert expected > 1e-4
        phi = _value(objective, robot, q)
        assert phi == pytest.approx(expected, rel=1e-10)
        assert manipulability(J) == pytest.approx(expected, rel=1e-10)


@pytest.mark.parametrize("task", ["position", "pose"])
def test_manipulability_gradient_matches_finite_differences(robot, task):
    objective = Manipulability(task)
    for q in _configs(robot, 2):
        grad = _assert_gradient(objective, robot, q)
        assert np.abs(grad).max() > 1e-3


@pytest.mark.parametrize("task", ["position", "pose"])
def test_manipulability_with_the_loops_pseudoinverse_is_the_same(robot, task):
    # the step passes its pseudo-inverse for reuse; one of other rows, or a weighted one,
    # must not be taken for the manipulability's own
    objective = Manipulability(task)
    for q in _configs(robot, 11, 3):
        state = robot.kinematics(q, hessian=True)
        phi, grad = objective.evaluate(robot, state)
        for rows in (3, 6):
            for W_inv in (None, robot.inverse_mass_matrix(robot.kinematics(q))):
                state = robot.kinematics(q, hessian=True)
                pinv = WeightedPseudoInverse(state.jacobian[:rows], W_inv)
                phi_p, grad_p = objective.evaluate(robot, state, 1.0, pinv)
                assert phi_p == pytest.approx(phi, rel=1e-12)
                np.testing.assert_allclose(grad_p, grad, rtol=1e-10, atol=1e-14)


@pytest.mark.parametrize("task", ["position", "pose"])
def test_manipulability_at_a_singularity_is_zero_and_finite(cobot7, task):
    # cobot7 at q = 0: every link on one vertical line, position Jacobian of rank 1. The
    # laws fall back to damped least squares there; the objective must not raise either.
    q = np.zeros(cobot7.dof)
    phi, grad = _evaluate(Manipulability(task), cobot7, q)
    assert 0.0 <= phi <= 1e-12
    assert grad.shape == (cobot7.dof,)
    assert np.all(np.isfinite(grad))


# ------------------------------------------------------------------ joint-limit distance
def _weights(robot: Robot, seed: int) -> np.ndarray:
    return np.random.default_rng(seed).uniform(0.2, 3.0, robot.dof)


def test_joint_limit_distance_value_is_equation_11(robot):
    weights = _weights(robot, 3)
    objective = JointLimitDistance(robot.lower, robot.upper, weights)
    mid = 0.5 * (robot.lower + robot.upper)
    span = robot.upper - robot.lower
    assert _value(objective, robot, mid) == 0.0
    np.testing.assert_array_equal(_evaluate(objective, robot, mid)[1], np.zeros(robot.dof))
    for q in _configs(robot, 4):
        expected = -0.5 * np.sum(weights * ((q - mid) / span) ** 2)
        phi = _value(objective, robot, q)
        assert phi == pytest.approx(expected, rel=1e-12)
        assert phi < 0.0
    # one joint off the middle is enough to make it negative
    q = mid.copy()
    q[2] += 0.01
    assert _value(objective, robot, q) == pytest.approx(
        -0.5 * weights[2] * (0.01 / span[2]) ** 2, rel=1e-9)


def test_joint_limit_distance_gradient_matches_finite_differences(robot):
    objective = JointLimitDistance(robot.lower, robot.upper, _weights(robot, 5))
    for q in _configs(robot, 6):
        grad = _assert_gradient(objective, robot, q)
        # it points back towards the middle of each range
        mid = 0.5 * (robot.lower + robot.upper)
        assert np.all(grad * (q - mid) <= 0.0)


def test_joint_limit_distance_default_weights_are_ones(cobot7):
    q = _configs(cobot7, 7, 1)[0]
    ones = JointLimitDistance(cobot7.lower, cobot7.upper, np.ones(cobot7.dof))
    default = make_objective("joint-limits", cobot7)
    assert _value(default, cobot7, q) == _value(ones, cobot7, q)


@pytest.mark.parametrize("weights", [[1.0] * 6, [-1.0] + [1.0] * 6, [math.nan] + [1.0] * 6])
def test_joint_limit_distance_rejects_bad_weights(cobot7, weights):
    with pytest.raises(InvalidParameter, match="7 non-negative numbers"):
        JointLimitDistance(cobot7.lower, cobot7.upper, weights)


# ------------------------------------------------------------------- obstacle distance
def _shape_distance(geometry, placement: pin.SE3, point: np.ndarray) -> float:
    """Signed distance from a world point to a sphere or a finite cylinder (analytic)."""
    local = placement.actInv(point)
    if isinstance(geometry, coal.Sphere):
        return float(np.linalg.norm(local) - geometry.radius)
    if isinstance(geometry, coal.Cylinder):
        radial = math.hypot(local[0], local[1]) - geometry.radius
        axial = abs(local[2]) - geometry.halfLength
        outside = math.hypot(max(radial, 0.0), max(axial, 0.0))
        return outside + min(max(radial, axial), 0.0)
    raise TypeError(f"no analytic distance for {type(geometry).__name__}")


def _independent_clearance(robot: Robot, q: np.ndarray, spheres: list[Sphere]) -> float:
    """Smallest distance between the moving collision shapes and the spheres, without coal's
    distance queries: forward kinematics on a fresh data, closed-form shape distances."""
    data = robot.model.createData()
    pin.forwardKinematics(robot.model, data, q)
    best = math.inf
    for g in robot.collision_model.geometryObjects:
        if g.parentJoint == 0:  # the fixed base cannot move away: not part of the scene
            continue
        placement = data.oMi[g.parentJoint] * g.placement
        for s in spheres:
            d = _shape_distance(g.geometry, placement, np.asarray(s.centre)) - s.radius
            best = min(best, d)
    return best


def _q_ref(cobot7: Robot) -> np.ndarray:
    return cobot7.nominal + np.array([0.3, -0.2, 0.4, 0.1, -0.3, 0.2, 0.1])


def _spheres_near_the_arm(cobot7: Robot) -> list[Sphere]:
    """One sphere beside the wrist, one beside the elbow, at the reference posture."""
    q = _q_ref(cobot7)
    pin.forwardKinematics(cobot7.model, cobot7.data, q)
    ee = cobot7.ee_pose(q).translation
    elbow = cobot7.data.oMi[4].translation.copy()
    return [Sphere(tuple(ee + [0.0, 0.18, 0.10]), 0.04),
            Sphere(tuple(elbow + [0.17, -0.08, 0.08]), 0.03)]


def _obstacle_configs(cobot7: Robot, seed: int, n: int = N_CONFIGS) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return _q_ref(cobot7) + 0.1 * rng.standard_normal((n, cobot7.dof))


def test_obstacle_distance_value_matches_analytic_distances(cobot7):
    spheres = _spheres_near_the_arm(cobot7)
    objective = ObstacleDistance(cobot7, spheres)
    closest_obstacles = set()
    for q in _obstacle_configs(cobot7, 8, 10):
        phi = _value(objective, cobot7, q)
        expected = _independent_clearance(cobot7, q, spheres)
        # near the arm, not touching it (coal 3.0.3's depth for a sphere deep inside a
        # cylinder is not exact, so penetration is left out)
        assert 0.0 < expected < 0.2
        assert phi == pytest.approx(expected, abs=1e-9)
        closest_obstacles.add(objective.scene.closest(cobot7, cobot7.current).obstacle)
    assert closest_obstacles == {0, 1}  # both spheres are the closest somewhere


def test_obstacle_distance_to_the_end_effector_sphere(cobot7):
    q = _q_ref(cobot7)
    state = cobot7.kinematics(q)
    ee_sphere = next(g for g in cobot7.collision_model.geometryObjects if g.name == "ee_0")
    ee_centre = (cobot7.data.oMi[ee_sphere.parentJoint] * ee_sphere.placement).translation
    # straight out along the tool axis, so the ee sphere is the closest robot shape
    centre = ee_centre + 0.08 * state.rotation[:, 2]
    sphere = Sphere(tuple(centre), 0.02)
    objective = ObstacleDistance(cobot7, [sphere])
    phi, grad = objective.evaluate(cobot7, state)
    expected = 0.08 - ee_sphere.geometry.radius - 0.02
    assert phi == pytest.approx(expected, abs=1e-12)
    c = objective.scene.closest(cobot7, state)
    assert c.joint_id == 7
    np.testing.assert_allclose(c.normal, -state.rotation[:, 2], atol=1e-12)
    np.testing.assert_allclose(c.point_obstacle, centre - 0.02 * state.rotation[:, 2],
                               atol=1e-12)
    assert np.linalg.norm(c.point_robot - c.point_obstacle) == pytest.approx(expected,
                                                                            abs=1e-12)


def test_obstacle_distance_gradient_matches_finite_differences(cobot7):
    objective = ObstacleDistance(cobot7, _spheres_near_the_arm(cobot7))
    for q in _obstacle_configs(cobot7, 9):
        _assert_gradient(objective, cobot7, q)


def test_obstacle_gradient_moves_the_closest_body_only(cobot7):
    objective = ObstacleDistance(cobot7, _spheres_near_the_arm(cobot7))
    for q in _obstacle_configs(cobot7, 10):
        phi, grad = _evaluate(objective, cobot7, q)
        c = objective.scene.closest(cobot7, cobot7.current)
        # joints beyond the closest body's joint do not move it: zero gradient there
        np.testing.assert_array_equal(grad[c.joint_id:], np.zeros(cobot7.dof - c.joint_id))
        # the joints carrying it do
        assert np.linalg.norm(grad[:c.joint_id]) > 0.01
        # and a small step along the gradient increases the clearance
        step = 1e-4 * grad / np.linalg.norm(grad)
        assert _value(objective, cobot7, q + step) > phi + 0.5e-4 * np.linalg.norm(grad)


def test_obstacle_scene_rejects_bad_input(cobot7):
    with pytest.raises(InvalidParameter, match="at least one obstacle"):
        ObstacleDistance(cobot7, [])
    with pytest.raises(InvalidParameter, match="at least one obstacle"):
        make_objective("obstacle", cobot7)
    with pytest.raises(InvalidParameter, match="radius must be positive"):
        Sphere((0.4, 0.0, 0.5), -0.1)
    with pytest.raises(InvalidParameter, match="centre must be 3 finite numbers"):
        Sphere((0.4, math.nan, 0.5), 0.1)
    assert ObstacleScene(cobot7, []).closest(cobot7, cobot7.kinematics(cobot7.nominal)) is None


def test_make_objective_names(cobot7):
    assert isinstance(make_objective("manipulability", cobot7), Manipulability)
    assert make_objective("manipulability", cobot7, task="pose").rows == 6
    assert isinstance(make_objective("joint-limits", cobot7), JointLimitDistance)
    spheres = [Sphere((0.4, 0.0, 0.5), 0.05)]
    assert isinstance(make_objective("obstacle", cobot7, obstacles=spheres), ObstacleDistance)
    none = make_objective("none", cobot7)
    phi, grad = _evaluate(none, cobot7, cobot7.nominal)
    assert phi == 0.0
    np.testing.assert_array_equal(grad, np.zeros(cobot7.dof))
    with pytest.raises(InvalidParameter,
                       match="unknown objective 'comfort'.*manipulability, joint-limits"):
        make_objective("comfort", cobot7)


@pytest.mark.parametrize("name", ["manipulability", "joint-limits", "obstacle", "none"])
@pytest.mark.parametrize("scale", [2.5, -0.3])
def test_scale_multiplies_the_gradient_only(cobot7, name, scale):
    """evaluate(..., gain) returns the same phi and gain times the same gradient, as a
    fresh array, with and without the step's pseudo-inverse."""
    obstacles = [Sphere((0.3, 0.2, 0.3), 0.05)]
    objective = make_objective(name, cobot7, "position", obstacles)
    for q in _configs(cobot7, seed=5, n=3):
        state = cobot7.kinematics(q, hessian=objective.needs_hessian)
        phi, grad = objective.evaluate(cobot7, state)
        pinv = WeightedPseudoInverse(state.jacobian[:3])
        phi_s, grad_s = objective.evaluate(cobot7, state, scale, pinv)
        assert phi_s == pytest.approx(phi, rel=1e-12, abs=1e-15)
        np.testing.assert_allclose(grad_s, scale * grad, rtol=1e-12, atol=1e-15)
        assert grad_s is not grad and not np.shares_memory(grad_s, grad)
