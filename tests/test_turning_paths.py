"""Pose paths that turn the tool, tracked by the step API: the line turning 1 rad about z
and the circle turning 0.5 rad about x, at both levels, W = I and W = M(q), on cobot7 and
the Panda. Position and orientation errors and J qdot - [v; w] stay at rounding level at
every step, against the turning target."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

import projik
from projik.paths.trajectories import make_trajectory

EXACT = 1e-12
PATHS = {"linear": (0.0, 0.0, 1.0), "curve": (0.5, 0.0, 0.0)}


@pytest.mark.parametrize("weight", ["identity", "mass"])
@pytest.mark.parametrize("level", ["velocity", "acceleration"])
@pytest.mark.parametrize("traj", sorted(PATHS))
@pytest.mark.parametrize("name", ["cobot7", "panda"])
def test_turning_pose_path_is_tracked_exactly(request, name, traj, level, weight):
    robot = request.getfixturevalue(name)
    path = make_trajectory(traj, duration=5.0, rotate=PATHS[traj])  # the paper's paths
    config = projik.TrackingConfig(task="pose", level=level, weight=weight, dt=0.05)
    result = projik.track(robot, path, config, projik.Manipulability())
    assert result.status == "ok", result.message
    h = result.history
    assert len(h) == 101
    assert h.position_error_norm.max() <= EXACT
    assert h.orientation_error.max() <= EXACT
    assert h.velocity_residual.max() <= EXACT
    # the target really turns: the reached orientation ends rotated by the path's vector
    start, end = robot.ee_pose(h.q[0]).rotation, robot.ee_pose(h.q[-1]).rotation
    turned = pin.log3(end @ start.T)
    np.testing.assert_allclose(turned, PATHS[traj], atol=1e-9)
