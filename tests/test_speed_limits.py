"""The joint speed and acceleration limits held inside the law (``limits="hard"``): the
saturation in the null space against a linear program, the braking before a range end, the
paper's line in 0.4 s slowed within the limits and exact, a target that jumps, two
waypoints closer in time than a step, and the speed report of the recorded motion."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
from scipy.optimize import linprog

from projik.model.limits import velocity_limits
from projik.paths.retiming import retime
from projik.paths.targets import Target
from projik.paths.trajectories import LinearTrajectory
from projik.paths.waypoints import WaypointPath
from projik.report.limits import limit_summary, limit_warnings, velocity_report
from projik.solve.saturation import MotionLimits, saturate
from projik.solve.step import ProjectedIK, TrackingConfig
from projik.solve.tracking import track

EXACT = 1e-12  # [m]
ROUNDING = 1e-9  # relative slack on a bound, for the rounding of a product


def _largest_scale(J, y, lo, hi) -> float:
    """The largest s in [0, 1] with J u = s y and lo <= u <= hi: a linear program."""
    n = J.shape[1]
    res = linprog(np.r_[np.zeros(n), -1.0], A_eq=np.c_[J, -y], b_eq=np.zeros(len(y)),
                  bounds=[*zip(lo, hi, strict=True), (0.0, 1.0)], method="highs")
    assert res.status == 0
    return float(res.x[-1])


def test_saturation_keeps_the_box_and_the_task_direction_against_a_linear_program():
    rng = np.random.default_rng(7)
    shares = []
    for _ in range(200):
        J = rng.normal(size=(3, 7))
        y = 3.0 * rng.normal(size=3)
        lo, hi = -rng.uniform(0.2, 2.0, 7), rng.uniform(0.2, 2.0, 7)
        sat = saturate(J, None, y, None, lo, hi)
        assert np.all(sat.u >= lo) and np.all(sat.u <= hi)  # exactly, not within rounding
        np.testing.assert_allclose(J @ sat.u, sat.scale * y, rtol=0, atol=1e-9 * np.abs(y).max())
        best = _largest_scale(J, y, lo, hi)
        assert sat.scale <= best + 1e-7  # never more than is possible
        shares.append(sat.scale / best)
    # the greedy saturation finds the largest scale in most cases, and most of it in all
    assert np.mean(np.array(shares) >= 0.999) >= 0.9
    assert min(shares) >= 0.8


def test_a_joint_braking_from_its_stopping_speed_stops_inside_its_range():
    """At its speed limit towards the end of its range, a joint that never moves faster than
    its stopping speed stops inside the range, at its end, braking at its acceleration
    limit and no harder."""
    limits = MotionLimits([2.0], [10.0], [-1.0], [1.0])
    for h in (1e-3, 1e-2):
        q, v = np.array([0.0]), 2.0
        for _ in range(5000):
            lo, hi = limits.velocity_box(q, np.array([v]), h, h)
            v_next = float(hi[0])
            assert v - v_next <= 10.0 * h * (1 + ROUNDING)  # braking within the limit
            v = v_next
            q = q + h * v
            assert q[0] <= 1.0
        assert q[0] == pytest.approx(1.0, abs=1e-12) and v == 0.0


@pytest.fixture(scope="module")
def fast_line(cobot7):
    """The paper's line in 0.4 s with the default flags, and toppra's time-optimal timing
    of the same path within the same limits."""
    path = LinearTrajectory(duration=0.4)
    result = track(cobot7, path, TrackingConfig(limits="hard"))
    free = track(cobot7, path, TrackingConfig(limits="ranges"))  # the path's own timing
    acceleration = MotionLimits.from_robot(cobot7).acceleration
    optimal = retime(cobot7, path, free.history.t, free.history.q, margin=1.0,
                     acceleration_limit=acceleration)
    return result, optimal.duration, acceleration


def test_the_fast_line_is_slowed_within_the_limits_and_stays_exact(cobot7, fast_line):
    result, optimal, acceleration = fast_line
    s, h = result.summary(), result.history
    assert s["status"] == "ok", s["message"]
    v = velocity_limits(cobot7)
    assert np.all(np.abs(h.qdot) <= v * (1 + ROUNDING))  # every command within its limit
    moved = np.abs(np.diff(h.q, axis=0)) / np.diff(h.t)[:, None]
    assert np.all(moved <= v * (1 + ROUNDING))  # and the motion between two steps too
    assert np.all(np.abs(h.qddot) <= acceleration * (1 + ROUNDING))
    assert s["max_position_error_m"] <= EXACT  # on the path, at its own (slower) time
    assert h.path_time[-1] == 0.4 and h.t[-1] > 0.4
    assert s["slowed"] and s["nominal_duration_s"] == 0.4
    assert s["duration_s"] == h.t[-1] and s["min_scale"] < 1.0
    # within a quarter of the time-optimal timing, without knowing the path ahead
    assert h.t[-1] <= 1.25 * optimal


@pytest.mark.parametrize("level, weight", [("velocity", "identity"),
                                           ("acceleration", "mass")])
def test_an_acceleration_limit_of_the_user_is_held(cobot7, level, weight):
    config = TrackingConfig(level=level, weight=weight, limits="hard",
                            acceleration_limit=10.0)
    result = track(cobot7, LinearTrajectory(duration=0.4), config)
    h = result.history
    assert result.status == "ok", result.message
    assert np.all(np.abs(h.qddot) <= 10.0 * (1 + ROUNDING))
    assert np.all(np.abs(h.qdot) <= velocity_limits(cobot7) * (1 + ROUNDING))
    assert result.summary()["max_position_error_m"] <= EXACT


def test_a_target_that_jumps_is_approached_at_the_limits(cobot7):
    ik = ProjectedIK(cobot7, TrackingConfig(limits="hard"))
    x0 = cobot7.kinematics(cobot7.nominal).placement[:3, 3].copy()
    previous = ik.reset(cobot7.nominal, Target(x0))
    goal = Target(x0 + [0.05, 0.0, 0.0])  # 5 cm in one cycle, then still
    v = velocity_limits(cobot7)
    a = MotionLimits.from_robot(cobot7).acceleration
    scales, reached = [], None
    for k in range(1000):
        result = ik.step(goal, 1e-3)
        assert np.all(np.abs(result.qdot) <= v * (1 + ROUNDING))
        assert np.all(np.abs(result.q - previous.q) / 1e-3 <= v * (1 + ROUNDING))
        assert np.all(np.abs(result.qddot) <= a * (1 + ROUNDING))
        scales.append(result.scale)
        if reached is None and result.position_error <= EXACT:
            reached = k
        previous = result
    assert min(scales) < 1.0  # it said it was not doing all of it
    assert reached is not None and reached < 500
    assert result.position_error <= EXACT and np.abs(result.qdot).max() <= 1e-9  # at rest


def test_a_joint_running_at_its_limit_brakes_before_the_end_of_its_range():
    import projik

    robot = projik.load_robot("cobot7")  # its own copy: the range is changed below
    robot.model.lowerPositionLimit[2] = -0.05
    config = TrackingConfig(limits="hard", acceleration_limit=10.0)
    result = track(robot, LinearTrajectory(duration=0.8), config)
    h = result.history
    assert result.status == "ok", result.message
    assert h.q[:, 2].min() >= -0.05  # never beyond, not even by rounding
    assert np.all(np.abs(h.qddot) <= 10.0 * (1 + ROUNDING))
    assert h.q[:, 2].min() <= -0.05 + 1e-6  # it did go to its limit
    assert result.summary()["max_position_error_m"] <= EXACT


def _close_waypoints(robot):
    """Four waypoints, the middle two 0.5 ms apart (closer in time than one step)."""
    x0 = robot.kinematics(robot.nominal).placement[:3, 3].copy()
    points = [x0, x0 + [0.05, 0.0, 0.0], x0 + [0.05, 0.02, 0.0], x0 + [0.05, 0.02, 0.05]]
    return WaypointPath(points, times=[0.0, 0.3, 0.3005, 0.6])


def _recorded_ratio(history, limit) -> float:
    """The largest recorded joint speed over its limit: the commands and the motion
    between two recorded steps."""
    moved = np.abs(np.diff(history.q, axis=0)) / np.diff(history.t)[:, None]
    return float(max((np.abs(history.qdot) / limit).max(), (moved / limit).max()))


def test_the_speed_report_reads_the_recorded_motion_as_well_as_the_command(cobot7):
    robot = SimpleNamespace(velocity_limit=np.array([1.0, 2.0]), joint_names=["a", "b"])
    t = np.array([0.0, 0.1, 0.2])
    q = np.array([[0.0, 0.0], [0.05, 0.0], [0.35, 0.0]])  # joint a moves 3 rad/s at 0.2 s
    qdot = np.array([[0.5, 0.0], [0.5, 1.0], [0.0, 1.0]])  # while its command is 0
    assert velocity_report(t, qdot, robot).max_joint_velocity_ratio == 0.5
    r = velocity_report(t, qdot, robot, q)
    assert r.max_joint_velocity_ratio == pytest.approx(3.0)
    assert (r.joint, r.time_s, r.velocity) == ("a", 0.2, pytest.approx(3.0))
    # a path with two waypoints closer in time than a step, the speeds only reported: the
    # summary and the warning say what trajectory.csv shows
    result = track(cobot7, _close_waypoints(cobot7), TrackingConfig(limits="ranges"))
    summary = limit_summary(result, cobot7)
    recorded = _recorded_ratio(result.history, velocity_limits(cobot7))
    assert recorded > 2.0
    assert summary["max_joint_velocity_ratio"] == pytest.approx(recorded, rel=1e-12)
    assert any("x its velocity limit" in line for line in limit_warnings(summary))


@pytest.mark.parametrize("level, weight", [("velocity", "identity"),
                                           ("acceleration", "mass")])
def test_two_waypoints_closer_than_a_step_are_followed_within_the_limits(cobot7, level,
                                                                         weight):
    """The path's own time does not skip the short segment: it is followed slowly, and
    no recorded motion exceeds a limit."""
    config = TrackingConfig(level=level, weight=weight, limits="hard")
    result = track(cobot7, _close_waypoints(cobot7), config)
    h = result.history
    assert result.status == "ok", result.message
    assert _recorded_ratio(h, velocity_limits(cobot7)) <= 1.0 + ROUNDING
    assert np.all(np.abs(h.qddot) <= MotionLimits.from_robot(cobot7).acceleration
                  * (1 + ROUNDING))
    assert result.summary()["max_position_error_m"] <= EXACT
    assert h.path_time[-1] == 0.6 and h.t[-1] > 0.6  # slowed, to the end of the path
    summary = limit_summary(result, cobot7)
    assert summary["max_joint_velocity_ratio"] <= 1.0 + ROUNDING
    assert limit_warnings(summary) == []
