"""Singular postures: the coordinate projection's damped fallback, the honest reason of a
step that fails (``singular`` against ``unreachable``), a singular start posture, and a
sample of the arm sweep (``scripts/arm_sweep.py``)."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

import projik
from projik import Manipulability, ProjectedIK, Target, TrackingConfig, solve_ik
from projik.errors import ProjectionError, SingularityError
from projik.report.limits import stop_report
from projik.solve.correctors import TOLERANCE, project_coordinates
from projik.solve.pinv import SINGULAR_THRESHOLD

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "scripts"))
import arm_sweep  # noqa: E402

#: A cobot7 posture with the last four joints straight: its position Jacobian has rank 2.
COBOT7_SINGULAR = np.array([0.383612, 0.538893, 0.0, 0.0, 0.0, 0.0, -0.099169])


def _sigma_min(robot, q) -> float:
    return float(np.linalg.svd(robot.kinematics(q).jacobian[:3], compute_uv=False)[-1])


def _solver_reaches(robot, target, seed) -> bool:
    return solve_ik(robot, Target(target.position), seed, position_tolerance=1e-13,
                    timeout=None, max_iterations=5000, objective="seed",
                    random_state=0).success


def test_the_damped_fallback_converges_where_newton_stalls(cobot7):
    q = COBOT7_SINGULAR + np.array([0.0, 0.0, 0.0, 0.01, 0.0, 0.0, 0.0])
    state = cobot7.kinematics(q)
    U = np.linalg.svd(state.jacobian[:3])[0]
    assert _sigma_min(cobot7, q) < 10 * SINGULAR_THRESHOLD  # near the singularity
    target = Target(state.position - 1e-3 * (U[:, 2] + 0.1 * U[:, 1]))
    newton = project_coordinates(cobot7, q, target, damped_iterations=0)
    assert not newton.converged  # the undamped Newton iteration alone stalls
    result = project_coordinates(cobot7, q, target)
    assert result.converged and result.residual <= TOLERANCE
    assert result.iterations > newton.iterations  # the fallback's iterations counted
    np.testing.assert_allclose(cobot7.kinematics(result.q).position, target.position,
                               atol=TOLERANCE)
    assert np.all(result.q >= cobot7.lower) and np.all(result.q <= cobot7.upper)
    # the returned state is the kinematics at the returned posture
    np.testing.assert_allclose(result.state.position, target.position, atol=TOLERANCE)
    pose = Target(target.position, state.rotation)  # the pose task through it too
    assert project_coordinates(cobot7, q, pose, rows=3).converged


def test_a_stall_at_a_singularity_is_singular_not_unreachable(cobot7):
    state = cobot7.kinematics(COBOT7_SINGULAR)
    U, S, _ = np.linalg.svd(state.jacobian[:3])
    target = Target(state.position + 1e-3 * U[:, 2])  # along the direction J cannot move
    assert _solver_reaches(cobot7, target, COBOT7_SINGULAR)
    ik = ProjectedIK(cobot7, TrackingConfig(), Manipulability())
    start = ik.reset(COBOT7_SINGULAR)
    with pytest.raises(SingularityError, match="smallest singular value of J") as info:
        ik.step(target, 1e-3)
    error = info.value
    assert error.status == "singular" and isinstance(error, ProjectionError)
    assert error.sigma_min == pytest.approx(S[-1], abs=1e-12)
    assert f"{error.sigma_min:.2e}" in str(error) and "manipulability" in str(error)
    assert "out of reach" not in str(error)
    assert ik.last is start  # the tracker stays where it was


def test_an_out_of_reach_target_is_still_unreachable(cobot7):
    ik = ProjectedIK(cobot7, TrackingConfig(), Manipulability())
    path = projik.LinearTrajectory(duration=1.0)
    start = ik.reset(cobot7.nominal, path.target(0.0))
    target = Target([3.0, 0.0, 0.0])
    with pytest.raises(ProjectionError, match="out of reach") as info:
        ik.step(target, 1e-3)
    assert type(info.value) is ProjectionError and info.value.status == "unreachable"
    assert "single-pose solver does not reach it" in str(info.value)
    assert not _solver_reaches(cobot7, target, start.q)  # the solver confirms it


def test_a_singular_start_is_moved_off_in_the_null_space(cobot7):
    x0 = cobot7.kinematics(COBOT7_SINGULAR).position.copy()
    assert _sigma_min(cobot7, COBOT7_SINGULAR) < 1e-9
    ik = ProjectedIK(cobot7, TrackingConfig(), Manipulability())
    start = ik.reset(COBOT7_SINGULAR, Target(x0))
    assert _sigma_min(cobot7, start.q) >= SINGULAR_THRESHOLD
    assert start.position_error <= 1e-12  # the tool did not move
    assert not np.array_equal(start.q, COBOT7_SINGULAR)
    assert np.all(start.q >= cobot7.lower) and np.all(start.q <= cobot7.upper)
    again = ProjectedIK(cobot7, TrackingConfig(), Manipulability()).reset(
        COBOT7_SINGULAR, Target(x0))
    np.testing.assert_array_equal(again.q, start.q)  # deterministic
    path = projik.relative_trajectory("linear", x0, 1.0)
    for k in range(1, 21):  # the path starts from there
        assert ik.step(path.target(k * 1e-3), 1e-3).position_error <= 1e-12


def test_a_start_that_cannot_leave_the_singularity_says_why():
    kinova = arm_sweep.load_arm("kinova")  # mid-range: the arm stretched straight
    q0 = kinova.nominal
    assert _sigma_min(kinova, q0) < 1e-9
    ik = ProjectedIK(kinova, TrackingConfig(), Manipulability())
    with pytest.raises(SingularityError, match="edge of the workspace") as info:
        ik.reset(q0, Target(kinova.kinematics(q0).position.copy()))
    assert info.value.status == "singular" and info.value.sigma_min < 1e-9
    assert "start from another posture" in str(info.value)
    path = projik.relative_trajectory("linear", kinova.kinematics(q0).position, 1.0)
    result = projik.track(kinova, path, TrackingConfig(), Manipulability())
    assert result.status == "singular" and len(result.history) == 0
    for duration in (None, 1.0):  # a start refused is a run stopped, not a finished one
        stop = stop_report(result, duration)
        assert stop.reason == "singular" and "singular" in stop.message


@pytest.mark.parametrize("arm, path, level", [
    ("panda", "curve", "velocity"),
    ("kinova", "linear", "acceleration"),
    ("ur10", "linear", "acceleration"),
])
def test_a_sample_of_the_arm_sweep_ends_ok_or_with_a_confirmed_reason(arm, path, level):
    robot = arm_sweep.load_arm(arm)
    row = arm_sweep.run_one(robot, arm, path, level)
    assert row.status in ("ok", "unreachable", "singular", "joint_limit")
    if row.status == "ok":
        assert np.isnan(row.stop_time) and row.max_error <= 1e-12
        return
    if row.stop_time > 0.0:  # exact up to where it stopped (0: a start refused)
        assert row.max_error <= 1e-12
    if row.status == "unreachable":
        assert row.solver == "no" and "single-pose solver does not reach" in row.reason
    elif row.status == "singular":
        assert "smallest singular value" in row.reason
