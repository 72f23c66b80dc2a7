"""Coordinate projection (14) and velocity projection (15-16).

The coordinate projection must land on the manifold f(q) = x to the tolerance, at the point
nearest to q* in the metric P (checked by the optimality condition P (q - q*) = J(q)^T lambda),
and report honestly when it cannot. The velocity projection must be exact, the nearest
solution in the metric Q, and leave an already feasible velocity alone."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from projik._fast import error_floats
from projik.model.robot import Robot
from projik.paths.targets import Target
from projik.solve.correctors import (
    DAMPED_ITERATIONS,
    MAX_ITERATIONS,
    TOLERANCE,
    CoordinateProjection,
    VelocityProjection,
    error_norm,
    project_coordinates,
    project_velocity,
    task_error,
)
from projik.solve.laws import WeightedPseudoInverse

SCALES = (1e-3, 1e-2, 1e-1)  # norm of the perturbation of q* off the manifold [rad]
N_CONFIGS = 4


def _configs(robot: Robot, seed: int, n: int = N_CONFIGS) -> np.ndarray:
    """Seeded configurations around the nominal posture, inside the limits."""
    rng = np.random.default_rng(seed)
    q = robot.nominal + rng.uniform(-0.4, 0.4, size=(n, robot.dof))
    return np.clip(q, robot.lower + 0.1, robot.upper - 0.1)


def _target(robot: Robot, q: np.ndarray, task: str) -> Target:
    state = robot.kinematics(q)
    return Target(state.position.copy(), state.rotation.copy() if task == "pose" else None)


def _metric(robot: Robot, q: np.ndarray, metric: str):
    """(P, P_inv): identity, or the mass matrix at q (P_inv from Pinocchio's Minverse)."""
    if metric == "identity":
        return np.eye(robot.dof), None
    return robot.mass_matrix(robot.kinematics(q)), robot.inverse_mass_matrix(robot.kinematics(q))


def _projection_cases(robot: Robot, seed: int):
    rng = np.random.default_rng(seed)
    for q_on in _configs(robot, seed):
        for task in ("position", "pose"):
            target = _target(robot, q_on, task)
            for metric in ("identity", "mass"):
                for scale in SCALES:
                    direction = rng.standard_normal(robot.dof)
                    q_star = q_on + scale * direction / np.linalg.norm(direction)
                    P, P_inv = _metric(robot, q_star, metric)
                    yield task, target, q_star, P, P_inv


# ----------------------------------------------------------------- coordinate projection
def test_coordinate_projection_lands_on_the_manifold(robot):
    worst = 0
    for _, target, q_star, _, P_inv in _projection_cases(robot, 1):
        result = project_coordinates(robot, q_star, target, P_inv)
        assert isinstance(result, CoordinateProjection)
        assert result.converged is True
        assert result.residual <= TOLERANCE
        assert 1 <= result.iterations <= MAX_ITERATIONS
        worst = max(worst, result.iterations)
        # independently of the reported residual: recompute f(q)
        pose = robot.ee_pose(result.q)
        assert np.abs(pose.translation - target.position).max() <= 1e-13
        if target.rotation is not None:
            np.testing.assert_allclose(pose.rotation, target.rotation, rtol=0, atol=1e-13)
        # the returned state is the kinematics at the returned q
        np.testing.assert_array_equal(result.state.q, result.q)
        np.testing.assert_allclose(result.state.position, pose.translation, atol=1e-15)
    assert worst <= 10  # a handful even 0.1 rad off (measured: 6 cobot7, 8 Panda)


def test_coordinate_projection_is_the_nearest_point_in_the_metric(robot):
    for task, target, q_star, P, P_inv in _projection_cases(robot, 2):
        result = project_coordinates(robot, q_star, target, P_inv)
        J = robot.kinematics(result.q).task_jacobian(task)
        v = P @ (result.q - q_star)
        # optimality of (14): P (q - q*) is in range(J(q)^T)
        lam = np.linalg.lstsq(J.T, v, rcond=None)[0]
        relative = np.linalg.norm(J.T @ lam - v) / np.linalg.norm(v)
        # The iteration stops on the task error, so the last J is that of the previous
        # iterate: the condition holds to the size of the last step (measured <= 3e-7).
        assert relative <= 1e-5, f"{task}: optimality residual {relative:.2e}"


def test_coordinate_projection_metric_matters(cobot7):
    # The optimality check above can fail: projecting in the wrong metric breaks it.
    q_on = _configs(cobot7, 3, 1)[0]
    target = _target(cobot7, q_on, "position")
    q_star = q_on + 0.05 * np.random.default_rng(3).standard_normal(cobot7.dof)
    M = cobot7.mass_matrix(cobot7.kinematics(q_star))
    wrong = project_coordinates(cobot7, q_star, target, None)  # P = I, judged with P = M
    J = cobot7.kinematics(wrong.q).task_jacobian("position")
    v = M @ (wrong.q - q_star)
    lam = np.linalg.lstsq(J.T, v, rcond=None)[0]
    assert np.linalg.norm(J.T @ lam - v) / np.linalg.norm(v) > 1e-2


def test_coordinate_projection_on_the_manifold_takes_no_iteration(robot):
    for q in _configs(robot, 4):
        for task in ("position", "pose"):
            target = _target(robot, q, task)
            result = project_coordinates(robot, q, target)
            assert result.iterations == 0
            assert result.converged is True
            assert result.residual <= 1e-15
            np.testing.assert_array_equal(result.q, q)


def test_coordinate_projection_of_an_unreachable_target(cobot7):
    target = Target(np.array([3.0, 0.0, 0.0]))  # 3 m away: the arm reaches about 1.1 m
    result = project_coordinates(cobot7, cobot7.nominal, target)
    assert result.converged is False
    assert np.isfinite(result.residual)
    assert result.residual > 1.5
    assert MAX_ITERATIONS < result.iterations <= MAX_ITERATIONS + DAMPED_ITERATIONS
    assert np.all(np.isfinite(result.q))
    few = project_coordinates(cobot7, cobot7.nominal, target, max_iterations=3,
                              damped_iterations=0)
    assert few.iterations == 3 and few.converged is False


def test_task_error_shapes_and_values(cobot7):
    q = _configs(cobot7, 5, 1)[0]
    state = cobot7.kinematics(q)
    offset = np.array([0.01, -0.02, 0.03])
    e = task_error(state, Target(state.position + offset))
    assert e.shape == (3,)
    np.testing.assert_allclose(e, offset, atol=1e-15)
    e = task_error(state, Target(state.position.copy(), state.rotation.copy()))
    assert e.shape == (6,)
    np.testing.assert_allclose(e, np.zeros(6), atol=1e-15)


# ------------------------------------------------------------------- velocity projection
def _velocity_cases(robot: Robot, seed: int):
    rng = np.random.default_rng(seed)
    for q in _configs(robot, seed):
        for task in ("position", "pose"):
            J = robot.kinematics(q).task_jacobian(task)
            for metric in ("identity", "mass"):
                Q, Q_inv = _metric(robot, q, metric)
                xdot = rng.uniform(-0.3, 0.3, J.shape[0])
                qdot_star = rng.uniform(-1.0, 1.0, robot.dof)
                yield J, Q, WeightedPseudoInverse(J, Q_inv), xdot, qdot_star


def test_velocity_projection_is_exact(robot):
    for J, _, pinv, xdot, qdot_star in _velocity_cases(robot, 6):
        result = project_velocity(pinv, qdot_star, xdot)
        assert isinstance(result, VelocityProjection)
        assert result.qdot.shape == (robot.dof,)
        assert np.abs(J @ result.qdot - xdot).max() <= 1e-12
        assert result.residual <= 1e-12
        assert result.converged is True
        assert result.iterations == 1
        assert np.abs(J @ qdot_star - xdot).max() > 1e-3  # it had something to correct


def test_velocity_projection_is_the_nearest_solution_in_the_metric(robot):
    rng = np.random.default_rng(7)
    for J, Q, pinv, xdot, qdot_star in _velocity_cases(robot, 7):
        qdot = project_velocity(pinv, qdot_star, xdot).qdot
        d = qdot - qdot_star
        best = d @ Q @ d
        N = pinv.nullspace_projector()
        for _ in range(20):
            other = qdot + N @ rng.standard_normal(robot.dof)
            assert np.abs(J @ other - xdot).max() <= 1e-12  # feasible too
            e = other - qdot_star
            assert e @ Q @ e >= best * (1 - 1e-12)
        # and the correction is Q-orthogonal to the self-motions
        assert np.abs((N @ rng.standard_normal(robot.dof)) @ Q @ d) <= 1e-10


def test_velocity_projection_leaves_a_feasible_velocity_unchanged(robot):
    rng = np.random.default_rng(8)
    for _, _, pinv, xdot, _ in _velocity_cases(robot, 8):
        feasible = pinv.solve(xdot, rng.standard_normal(robot.dof))
        result = project_velocity(pinv, feasible, xdot)
        np.testing.assert_allclose(result.qdot, feasible, rtol=0, atol=1e-12)
        assert result.residual <= 1e-12


@pytest.mark.parametrize("angle", [0.0, 1e-12, 1e-7, 1e-6, 2e-6, 0.3, 1.5, 2.9, 3.05, np.pi - 1e-9])
def test_error_floats_match_task_error(cobot7, angle):
    """The Python-float error of the projection equals task_error (pin.log3) and its norm,
    from zero rotation up to pi, where the two formulas for log3 hand over."""
    rng = np.random.default_rng(7)
    state = cobot7.kinematics(cobot7.nominal + rng.uniform(-0.5, 0.5, cobot7.dof))
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    rotation = pin.exp3(angle * axis) @ state.rotation
    target = Target(state.position + rng.normal(scale=1e-3, size=3), rotation)
    floats, residual = error_floats(state.position, state.rotation.T.ravel(), target.floats)
    exact = task_error(state, target)
    assert np.allclose(floats, exact, rtol=1e-12, atol=1e-15)
    assert residual == pytest.approx(error_norm(exact), rel=1e-12, abs=1e-15)
    position_only = Target(target.position)
    floats, residual = error_floats(state.position, state.rotation.T.ravel(), position_only.floats)
    assert np.allclose(floats, task_error(state, position_only), rtol=0, atol=1e-16)
