"""The three runs of ``scripts/arm_sweep.py --limits hard`` whose path used to stall (the
path time advancing by less than 1 % of its speed over 500 steps), each from its URDF at
mid-range: they now finish, or stop further on with a reason confirmed independently.

- SO-100, line, velocity level: the line passes within 1 mm of the pan axis (the smallest
  singular value of J below the threshold, the damped pseudo-inverse) with its velocity
  in J's range; it goes through and stops later where the line leaves the workspace.
- TIAGo, line, acceleration level: the joints' motion points off the path faster than
  one step's change of speed can turn it, 0.08 s of path time before the line leaves the
  workspace (where the velocity level stops): the stop is ``unreachable``, at that point.
- PR2 (left arm), circle, velocity level: the torso (0.013 m/s) held outside the box of
  one step's change of speed, with no scale found; it finishes.
"""

from __future__ import annotations

import numpy as np
import pytest
from sweep_runs import EXACT, solve_point, sweep_run

from projik.model.limits import velocity_limits
from projik.solve.pinv import SINGULAR_THRESHOLD

ROUNDING = 1e-9  # relative slack on a limit, for the rounding of a quotient
#: The path time [s] at which each run used to stall.
STALLED_AT = {"so100": 2.4336, "tiago": 2.7653, "pr2_left": 4.4977}


def _run(arm: str, path_name: str, level: str):
    run = sweep_run(arm, path_name, level)
    return run.robot, run.path, run


def _within_the_limits(robot, h) -> None:
    """Every recorded step on the path, every command and every recorded motion within
    the speed limits."""
    assert np.max(h.position_error_norm) <= EXACT
    limit = velocity_limits(robot)
    assert np.all(np.abs(h.qdot) <= limit * (1 + ROUNDING))
    motion = np.diff(h.q, axis=0) / np.diff(h.t)[:, None]
    assert np.all(np.abs(motion) <= limit * (1 + ROUNDING) + 1e-12)


def _out_of_reach(run) -> None:
    """The stop's point is beyond the single-pose solver too (another random state than
    the tracker's), the last point reached is not, and the stop is past the old stall."""
    h = run.result.history
    tau = run.result.stop_path_time_s
    assert h.path_time[-1] < tau <= run.path.duration
    q = h.q[-1]
    far = solve_point(run, tau, q)
    assert not far.success and far.position_error > 1e3 * EXACT
    assert solve_point(run, h.path_time[-1], q, max_iterations=100).success


def test_so100_line_goes_through_the_pan_axis_and_stops_where_it_leaves_the_workspace():
    robot, path, run = _run("so100", "linear", "velocity")
    result = run.result
    h = result.history
    assert result.status == "unreachable", result.message
    assert h.path_time[-1] > STALLED_AT["so100"] + 0.1
    # it went through the singular zone: damped steps, J's smallest singular value there
    # below the threshold (J from the recorded posture, not the step's record)
    damped = np.flatnonzero(h.singular)
    assert len(damped)
    sigma = [np.linalg.svd(robot.kinematics(h.q[k]).jacobian[:3], compute_uv=False)[-1]
             for k in damped[:: max(1, len(damped) // 20)]]
    assert min(sigma) < SINGULAR_THRESHOLD
    _within_the_limits(robot, h)
    _out_of_reach(run)


def test_tiago_line_at_the_acceleration_level_stops_where_it_leaves_the_workspace():
    robot, path, run = _run("tiago", "linear", "acceleration")
    result = run.result
    assert result.status == "unreachable", result.message
    assert "before it leaves the workspace" in result.message
    assert result.stop_path_time_s > STALLED_AT["tiago"]
    _within_the_limits(robot, result.history)
    _out_of_reach(run)


@pytest.mark.parametrize("arm, path_name, level", [("pr2_left", "curve", "velocity")])
def test_pr2_circle_finishes_exact_and_within_the_limits(arm, path_name, level):
    robot, path, run = _run(arm, path_name, level)
    result = run.result
    h = result.history
    assert result.status in ("ok", "singular"), result.message
    assert h.path_time[-1] == pytest.approx(path.duration, abs=1e-9)
    assert np.any(h.scale != 1.0)  # the limits changed its timing
    _within_the_limits(robot, h)
