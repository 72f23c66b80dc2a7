"""The Robot layer: world-aligned Jacobian, Jdot qdot, Jdot and the kinematic Hessian against
finite differences of the forward kinematics; the mass matrix; limits, shapes and loaders."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from dh_models import COBOT7_TOML, COBOT7_URDF

from projik.errors import DimensionError, ProjikError
from projik.model.loading import load_robot
from projik.model.robot import KinematicState, Robot

H = 1e-6  # central-difference step [rad]
FD_TOL = 1e-6
N_CONFIGS = 10


def _configs(robot: Robot, seed: int, n: int = N_CONFIGS) -> np.ndarray:
    rng = np.random.default_rng(seed)
    # Inside the limits, away from them so q +- h stays inside too.
    margin = 0.05 * (robot.upper - robot.lower)
    return rng.uniform(robot.lower + margin, robot.upper - margin, size=(n, robot.dof))


def _qdot(robot: Robot, seed: int) -> np.ndarray:
    return np.random.default_rng(seed).uniform(-1.0, 1.0, robot.dof) * robot.velocity_limit


def _jacobian_fd(robot: Robot, q: np.ndarray) -> np.ndarray:
    """World-aligned pose Jacobian by central differences of the end-effector placement."""
    J = np.empty((6, robot.dof))
    for k in range(robot.dof):
        step = np.zeros(robot.dof)
        step[k] = H
        plus, minus = robot.ee_pose(q + step), robot.ee_pose(q - step)
        J[:3, k] = (plus.translation - minus.translation) / (2 * H)
        J[3:, k] = pin.log3(plus.rotation @ minus.rotation.T) / (2 * H)
    return J


# ------------------------------------------------------------------------- Jacobians
def test_jacobian_matches_finite_differences(robot):
    for q in _configs(robot, 1):
        J = robot.kinematics(q).task_jacobian("pose")
        assert J.shape == (6, robot.dof)
        error = np.abs(J - _jacobian_fd(robot, q)).max()
        assert error <= FD_TOL, f"{robot.name}: |J - J_fd| = {error:.3e}"
        np.testing.assert_array_equal(robot.kinematics(q).task_jacobian("position"), J[:3])
        assert robot.kinematics(q).task_jacobian("position").shape == (3, robot.dof)


def test_jacobian_derivative_matches_finite_differences(robot):
    for q in _configs(robot, 2, 3):
        Hq = robot.kinematics(q, hessian=True).hessian
        assert Hq.shape == (6, robot.dof, robot.dof)
        for k in range(robot.dof):
            step = np.zeros(robot.dof)
            step[k] = H
            dJ = (robot.kinematics(q + step).jacobian
                  - robot.kinematics(q - step).jacobian) / (2 * H)
            error = np.abs(Hq[:, :, k] - dJ).max()
            assert error <= FD_TOL, f"{robot.name}: dJ/dq_{k} off by {error:.3e}"


def test_jdot_qdot_and_jdot_match_finite_differences(robot):
    for i, q in enumerate(_configs(robot, 3)):
        qdot = _qdot(robot, 100 + i)
        Jdot_fd = (robot.kinematics(q + H * qdot).jacobian
                   - robot.kinematics(q - H * qdot).jacobian) / (2 * H)
        state = robot.kinematics(q)
        Jdot = robot.jacobian_time_variation(state, qdot)
        assert Jdot.shape == (6, robot.dof)
        assert np.abs(Jdot - Jdot_fd).max() <= FD_TOL
        np.testing.assert_allclose(robot.jacobian_time_variation(state, qdot, "position"),
                                   Jdot[:3], atol=1e-15)
        jdqd = robot.jdot_qdot(state, qdot)
        assert jdqd.shape == (6,)
        assert np.abs(jdqd - Jdot_fd @ qdot).max() <= FD_TOL
        np.testing.assert_allclose(robot.jdot_qdot(state, qdot, 3), jdqd[:3], atol=1e-15)
        # The three derivatives agree with each other to round-off.
        np.testing.assert_allclose(Jdot @ qdot, jdqd, atol=1e-10)
        np.testing.assert_allclose(robot.kinematics(q, hessian=True).hessian @ qdot, Jdot,
                                   atol=1e-10)


def test_kinematics_state_is_consistent(robot):
    q = _configs(robot, 4, 1)[0]
    state = robot.kinematics(q, hessian=True)
    assert isinstance(state, KinematicState)
    pose = robot.ee_pose(q)
    np.testing.assert_allclose(state.position, pose.translation, atol=1e-15)
    np.testing.assert_allclose(state.rotation, pose.rotation, atol=1e-15)
    np.testing.assert_allclose(state.jacobian, robot.kinematics(q).jacobian, atol=1e-15)
    np.testing.assert_allclose(state.hessian, robot.kinematics(q, hessian=True).hessian, atol=1e-15)
    assert state.task_jacobian("position").shape == (3, robot.dof)
    assert state.task_jacobian("pose").shape == (6, robot.dof)
    np.testing.assert_allclose(robot.ee_pose(q).translation, pose.translation, atol=0)
    assert robot.kinematics(q).hessian is None


def test_point_jacobian_of_the_ee_origin_is_the_linear_jacobian(robot):
    q = _configs(robot, 5, 1)[0]
    state = robot.kinematics(q)
    J_point = robot.point_jacobian(state, robot.ee_joint_id, state.position)
    np.testing.assert_allclose(J_point, state.jacobian[:3], atol=1e-12)


# ------------------------------------------------------------------------ mass matrix
def test_mass_matrix_is_spd_and_gives_the_kinetic_energy(robot):
    data = robot.model.createData()
    for i, q in enumerate(_configs(robot, 6)):
        M = robot.mass_matrix(robot.kinematics(q))
        assert M.shape == (robot.dof, robot.dof)
        np.testing.assert_array_equal(M, M.T)
        assert np.linalg.eigvalsh(M).min() > 0.0
        qdot = _qdot(robot, 200 + i)
        energy = pin.computeKineticEnergy(robot.model, data, q, qdot)
        assert energy > 0.0
        assert 0.5 * qdot @ M @ qdot == pytest.approx(energy, rel=1e-12)
        Minv = robot.inverse_mass_matrix(robot.kinematics(q))
        np.testing.assert_array_equal(Minv, Minv.T)
        np.testing.assert_allclose(Minv @ M, np.eye(robot.dof), atol=1e-9)


# ------------------------------------------------------------------ limits and shapes
def test_limits_have_the_right_shape(robot):
    for limits in (robot.lower, robot.upper, robot.velocity_limit, robot.nominal):
        assert limits.shape == (robot.dof,)
        assert np.all(np.isfinite(limits))
    assert np.all(robot.lower < robot.upper)
    assert np.all(robot.velocity_limit > 0.0)
    assert np.all((robot.lower <= robot.nominal) & (robot.nominal <= robot.upper))
    assert len(robot.joint_names) == robot.dof


def test_cobot7_limits_are_the_robot_file_values(cobot7):
    rows = cobot7.description.joints
    np.testing.assert_array_equal(cobot7.lower, [j.lower for j in rows])
    np.testing.assert_array_equal(cobot7.upper, [j.upper for j in rows])
    np.testing.assert_array_equal(cobot7.velocity_limit, [j.velocity for j in rows])
    np.testing.assert_array_equal(cobot7.nominal, cobot7.description.nominal)
    assert cobot7.joint_names == [f"joint{i}" for i in range(1, 8)]
    assert (cobot7.dof, cobot7.ee_frame, cobot7.name) == (7, "ee", "cobot7")


def test_limit_arrays_are_copies(cobot7):
    cobot7.lower[0] = 123.0
    assert cobot7.lower[0] != 123.0


def test_panda(panda):
    assert panda.dof == 7
    assert panda.model.nq == 7
    assert panda.ee_frame == "panda_hand_tcp"
    assert panda.joint_names == [f"panda_joint{i}" for i in range(1, 8)]
    assert panda.name == "panda"
    # The TCP is 0.1034 m past the flange along the hand's z axis, 0.107 m past joint 7.
    T = panda.ee_pose(np.zeros(7))
    flange = panda.data.oMi[7].act(np.array([0.0, 0.0, 0.107]))
    assert np.linalg.norm(T.translation - flange) == pytest.approx(0.1034, abs=1e-9)


@pytest.mark.parametrize("bad", [np.zeros(6), np.zeros(8), np.zeros((7, 1)), np.zeros((1, 7)),
                                 0.0])
def test_wrong_configuration_shape_raises_dimension_error(cobot7, bad):
    good = np.zeros(7)
    state = cobot7.kinematics(good)
    calls = [lambda: cobot7.ee_pose(bad), lambda: cobot7.kinematics(bad),
             lambda: cobot7.kinematics(bad, hessian=True),
             lambda: cobot7.kinematics(bad, chain=True),
             lambda: cobot7.jdot_qdot(state, bad),
             lambda: cobot7.jacobian_time_variation(state, bad)]
    for call in calls:
        with pytest.raises(DimensionError, match=r"expects \(7,\)"):
            call()


def test_unknown_task_is_refused(cobot7):
    with pytest.raises(ProjikError, match="position, pose"):
        cobot7.kinematics(np.zeros(7)).task_jacobian("orientation")
    with pytest.raises(ProjikError, match="position, pose"):
        cobot7.jacobian_time_variation(cobot7.kinematics(np.zeros(7)), np.zeros(7), "twist")


def test_wrong_nominal_length_raises_dimension_error(cobot7):
    with pytest.raises(DimensionError, match="nominal"):
        Robot(cobot7.model, cobot7.collision_model, cobot7.visual_model, "ee",
              nominal=np.zeros(6))


# -------------------------------------------------------------------------- loaders
def test_toml_and_urdf_loaders_give_the_same_fk(cobot7):
    from_toml = load_robot(str(COBOT7_TOML))
    from_urdf = load_robot(str(COBOT7_URDF), "ee")
    assert from_toml.dof == from_urdf.dof == 7
    np.testing.assert_array_equal(from_urdf.lower, cobot7.lower)
    np.testing.assert_array_equal(from_urdf.upper, cobot7.upper)
    assert [i.mass for i in from_urdf.model.inertias] == [i.mass for i in cobot7.model.inertias]
    assert len(from_urdf.collision_model.geometryObjects) == len(
        cobot7.collision_model.geometryObjects)
    for q in _configs(cobot7, 7, 20):
        T = cobot7.ee_pose(q).homogeneous
        np.testing.assert_allclose(from_toml.ee_pose(q).homogeneous, T, rtol=0, atol=1e-12)
        np.testing.assert_allclose(from_urdf.ee_pose(q).homogeneous, T, rtol=0, atol=1e-12)
        np.testing.assert_allclose(from_urdf.kinematics(q).jacobian,
                                   cobot7.kinematics(q).jacobian, atol=1e-12)
