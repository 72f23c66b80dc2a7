"""The loop of Fig. 2 end to end: with both projections the task error stays at machine
precision for every law and weight; without them it drifts; the obstacle objective keeps
the arm clear of the CLI's default sphere; an unreachable path stops with its history."""

from __future__ import annotations

import math

import numpy as np
import pytest

from projik.cli.run_trajectory import DEFAULT_OBSTACLES
from projik.errors import InvalidParameter
from projik.paths.trajectories import LinearTrajectory, make_trajectory
from projik.solve.objectives import make_objective
from projik.solve.tracking import (
    Tracker,
    TrackingConfig,
    TrackingHistory,
    TrackingResult,
    track,
)

DT = 0.01
EXACT = 1e-12  # [m], [m/s], [rad]: what the projections must hold


def _run(robot, traj="linear", duration=1.0, objective="manipulability", obstacles=None,
         task="position", **config):
    trajectory = make_trajectory(traj, duration=duration)
    config.setdefault("limits", "ranges")  # the timing kept (the speed limits held in the
    # law, which slow the path, are tests/test_speed_limits.py's)
    cfg = TrackingConfig(task=task, dt=DT, **config)
    return track(robot, trajectory, cfg, make_objective(objective, robot, task, obstacles),
                 obstacles)


COMBINATIONS = [(traj, level, weight) for traj in ("linear", "curve")
                for level in ("velocity", "acceleration") for weight in ("identity", "mass")]


# ---------------------------------------------------------------- exact with projection
@pytest.mark.parametrize(("traj", "level", "weight"), COMBINATIONS)
def test_projected_tracking_is_exact(cobot7, traj, level, weight):
    result = _run(cobot7, traj, level=level, weight=weight, projection="both")
    s = result.summary()
    assert s["status"] == "ok", s["message"]
    assert s["message"] == ""
    assert (s["level"], s["weight"], s["projection"]) == (level, weight, "both")
    assert s["steps"] == 100 and len(result.history) == 101
    assert s["final_time_s"] == pytest.approx(1.0, abs=1e-12)
    assert s["max_position_error_m"] <= EXACT
    assert s["rms_position_error_m"] <= s["max_position_error_m"]
    assert s["max_velocity_residual"] <= EXACT
    assert s["min_joint_limit_margin_rad"] > 0.0
    assert s["min_manipulability"] > 0.01
    assert s["singular_steps"] == 0
    assert s["max_orientation_error_rad"] is None
    assert s["min_obstacle_clearance_m"] is None
    assert 1 <= s["max_projection_iterations"] <= 20
    h = result.history
    # the recorded error is desired minus actual, and the path is the requested one
    np.testing.assert_allclose(h.error, h.x_desired - h.x, atol=1e-15)
    trajectory = make_trajectory(traj, duration=1.0)
    for k in (0, 37, 100):
        np.testing.assert_allclose(h.x_desired[k], trajectory.sample(h.t[k])[0], atol=1e-15)
    # the run ends where the path ends, the task at rest (the joints may still self-move)
    np.testing.assert_allclose(h.x[-1], trajectory.sample(1.0)[0], atol=EXACT)
    J_end = cobot7.kinematics(h.q[-1]).task_jacobian("position")
    assert np.abs(J_end @ h.qdot[-1]).max() <= EXACT


@pytest.mark.parametrize(("traj", "level", "weight"), COMBINATIONS)
def test_without_projection_the_error_drifts(cobot7, traj, level, weight):
    result = _run(cobot7, traj, level=level, weight=weight, projection="none")
    s = result.summary()
    assert s["status"] == "ok"
    # measured at dt = 0.01 over 1 s: 6e-3 to 1.8e-2 m, the Euler drift
    assert s["max_position_error_m"] > 1e-9
    assert s["max_position_error_m"] > 1e6 * _run(cobot7, traj, level=level, weight=weight)\
        .summary()["max_position_error_m"]


def test_coordinate_projection_alone_holds_the_position(cobot7):
    s = _run(cobot7, "curve", level="velocity", projection="coordinate").summary()
    assert s["status"] == "ok"
    assert s["max_position_error_m"] <= EXACT


def test_velocity_projection_alone_holds_the_velocity(cobot7):
    # at the acceleration level the integrated velocity drifts without it
    both = _run(cobot7, "curve", level="acceleration", projection="velocity").summary()
    coordinate = _run(cobot7, "curve", level="acceleration", projection="coordinate").summary()
    assert both["max_velocity_residual"] <= EXACT
    assert coordinate["max_velocity_residual"] > 1e-6


# ------------------------------------------------------------------------ pose task
@pytest.mark.parametrize("level", ["velocity", "acceleration"])
@pytest.mark.parametrize("weight", ["identity", "mass"])
def test_cobot7_pose_task_holds_the_orientation(cobot7, level, weight):
    result = _run(cobot7, "linear", task="pose", level=level, weight=weight)
    s = result.summary()
    assert s["status"] == "ok", s["message"]
    assert s["task"] == "pose"
    assert s["max_position_error_m"] <= EXACT
    assert s["max_orientation_error_rad"] <= EXACT  # measured 3e-14
    assert s["max_velocity_residual"] <= EXACT
    assert s["min_manipulability"] > 0.01  # of the 6 x 7 Jacobian; measured 0.05
    # the orientation held is the start one, every step
    first = result.history.q[0]
    R0 = cobot7.ee_pose(first).rotation
    for q in result.history.q[::20]:
        np.testing.assert_allclose(cobot7.ee_pose(q).rotation, R0, atol=EXACT)


@pytest.mark.parametrize("level", ["velocity", "acceleration"])
def test_panda_pose_task_on_a_short_line(panda, level):
    x0 = panda.ee_pose(panda.nominal).translation
    line = LinearTrajectory(x0, x0 + np.array([0.0, 0.1, 0.1]), 1.0)
    cfg = TrackingConfig(task="pose", level=level, dt=DT, limits="ranges")
    result = track(panda, line, cfg, make_objective("manipulability", panda, "pose"))
    s = result.summary()
    assert s["status"] == "ok", s["message"]
    assert s["max_position_error_m"] <= EXACT  # measured 8e-14
    assert s["max_orientation_error_rad"] <= EXACT  # measured 9e-14
    assert s["max_velocity_residual"] <= EXACT
    assert s["min_joint_limit_margin_rad"] > 0.0
    np.testing.assert_allclose(result.history.x[-1], x0 + [0.0, 0.1, 0.1], atol=EXACT)


# ----------------------------------------------------------------------- obstacle
def test_obstacle_objective_keeps_the_arm_clear(cobot7):
    spheres = list(DEFAULT_OBSTACLES["linear"])
    # the CLI's run: 5 s, alpha = 1, here at dt = 0.01 (about 0.1 s each)
    manip = _run(cobot7, "linear", duration=5.0, objective="manipulability",
                 obstacles=spheres).summary()
    avoid = _run(cobot7, "linear", duration=5.0, objective="obstacle",
                 obstacles=spheres).summary()
    for s in (manip, avoid):
        assert s["status"] == "ok", s["message"]
        assert s["max_position_error_m"] <= EXACT
        assert s["max_velocity_residual"] <= EXACT
    assert avoid["objective"] == "obstacle"
    # measured with the sphere (0.25, 0.25, 0.20), r = 0.05: 0.0005 m vs 0.0763 m
    assert avoid["min_obstacle_clearance_m"] > manip["min_obstacle_clearance_m"] + 0.01
    assert avoid["min_obstacle_clearance_m"] > 0.0


def test_clearance_is_recorded_whatever_the_objective(cobot7):
    spheres = list(DEFAULT_OBSTACLES["linear"])
    result = _run(cobot7, "linear", objective="joint-limits", obstacles=spheres)
    assert np.all(np.isfinite(result.history.clearance))
    assert result.summary()["min_obstacle_clearance_m"] == pytest.approx(
        float(result.history.clearance.min()))


# --------------------------------------------------------------------- unreachable
def test_unreachable_path_stops_with_its_history(cobot7):
    trajectory = make_trajectory("linear", end=(3.0, 0.0, 0.0), duration=1.0)
    result = track(cobot7, trajectory, TrackingConfig(dt=DT, limits="ranges"),
                   make_objective("manipulability", cobot7))
    assert isinstance(result, TrackingResult)
    assert result.status == "unreachable"
    assert "did not converge" in result.message and "out of reach" in result.message
    h = result.history
    assert isinstance(h, TrackingHistory)
    # measured: stops at t = 0.24 s, 24 rows recorded
    assert 1 < len(h) < 101
    # the failed step may or may not be counted as done (its projection did not converge)
    assert len(h) - 1 <= result.steps <= len(h)
    for name, values in h.__dict__.items():
        assert len(values) == len(h), name
    assert np.all(np.isfinite(h.q)) and np.all(np.isfinite(h.t))
    assert h.t[-1] < 1.0
    assert np.max(h.position_error_norm) <= EXACT  # exact up to where it stopped
    s = result.summary()
    assert s["status"] == "unreachable"
    assert s["message"] == result.message
    assert s["final_time_s"] == pytest.approx(h.t[-1])


def test_unreachable_start_gives_an_empty_history(cobot7):
    trajectory = make_trajectory("linear", start=(3.0, 0.0, 0.0), duration=1.0)
    result = track(cobot7, trajectory, TrackingConfig(dt=DT, limits="ranges"))
    assert result.status == "unreachable"
    assert "start point" in result.message
    assert len(result.history) == 0
    assert result.summary()["max_position_error_m"] is None


# ---------------------------------------------------------------------- config
@pytest.mark.parametrize(("kwargs", "message"), [
    ({"dt": -0.01}, "dt must be positive"),
    ({"dt": 0.0}, "dt must be positive"),
    ({"dt": math.nan}, "dt must be a finite number"),
    ({"alpha": math.nan}, "alpha must be a finite number"),
    ({"alpha": math.inf}, "alpha must be a finite number"),
    ({"kd": -1.0}, "kd must be non-negative"),
    ({"tol": 0.0}, "tol must be positive"),
    ({"max_iterations": -1}, "max_iterations must be a non-negative integer"),
    ({"max_iterations": 2.5}, "max_iterations must be a non-negative integer"),
    ({"level": "jerk"}, "unknown level 'jerk'; choose one of velocity, acceleration"),
    ({"weight": "inertia"}, "unknown weight 'inertia'; choose one of identity, mass"),
    ({"task": "orientation"}, "unknown task 'orientation'; choose one of position, pose"),
    ({"projection": "all"}, "unknown projection 'all'; choose one of both, coordinate"),
])
def test_tracking_config_rejects_bad_values(kwargs, message):
    with pytest.raises(InvalidParameter, match=message):
        TrackingConfig(**kwargs)


@pytest.mark.parametrize("dt", [0.03, 0.4])
def test_a_step_that_does_not_divide_the_duration_still_covers_the_path(cobot7, dt):
    # 1 s / 0.03 s = 33.3 steps. Either the time step is refused, or the run ends at t_f on
    # the path's end point (a shorter last step); never stopping short with status "ok".
    trajectory = make_trajectory("linear", duration=1.0)
    try:
        config = TrackingConfig(dt=dt)
        result = track(cobot7, trajectory, config)
    except InvalidParameter:
        return
    h = result.history
    assert h.t[-1] == pytest.approx(1.0, abs=1e-12), f"the run ended at t = {h.t[-1]} s"
    np.testing.assert_allclose(h.x_desired[-1], trajectory.end, atol=1e-12)
    np.testing.assert_allclose(h.x[-1], trajectory.end, atol=1e-12)


def test_tracker_records_one_row_per_step(cobot7):
    trajectory = make_trajectory("curve", duration=0.5)
    result = Tracker(cobot7, trajectory, TrackingConfig(dt=0.05, limits="ranges")).run()
    h = result.history
    assert len(h) == 11
    np.testing.assert_allclose(h.t, np.linspace(0.0, 0.5, 11), atol=1e-12)
    assert h.q.shape == h.qdot.shape == h.qddot.shape == (11, 7)
    assert h.x.shape == h.x_desired.shape == h.error.shape == (11, 3)
    assert result.objective == "none"
    assert np.isnan(h.clearance).all()
