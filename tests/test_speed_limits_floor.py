"""A projection that stops at the rounding floor near a singularity is not called out of
reach: the Z1 of example-robot-data from its URDF at mid-range, on the relative line and
circle at the velocity level with the speed limits held (``scripts/arm_sweep.py --limits
hard``), stops ``singular`` where the single-pose solver reaches the point."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

from projik import Manipulability, Target, TrackingConfig, solve_ik, track
from projik.paths.trajectories import relative_trajectory

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "scripts"))
import arm_sweep  # noqa: E402

EXACT = 1e-12  # [m]


@pytest.mark.parametrize("path_name", ["linear", "curve"])
def test_a_stop_near_a_singularity_of_the_z1_is_singular_and_within_reach(path_name):
    robot = arm_sweep.load_arm("z1")
    config = TrackingConfig(level="velocity", weight="identity", limits="hard")
    path = relative_trajectory(path_name, robot.ee_pose(robot.nominal).translation)
    with np.errstate(all="ignore"):
        result = track(robot, path, config, Manipulability())
    h = result.history
    assert result.status == "singular", result.message
    assert "is within reach" in result.message
    assert "smallest singular value of J" in result.message
    assert np.max(h.position_error_norm) <= EXACT  # exact up to where it stopped
    tau = result.stop_path_time_s
    assert h.path_time[-1] < tau <= path.duration
    # confirmed independently: the point is reached from the last posture, inside the
    # ranges, by the solver with another random state than the tracker's
    q = h.q[-1]
    solution = solve_ik(robot, Target(path.sample(tau)[0]), q, position_tolerance=EXACT,
                        timeout=None, max_iterations=arm_sweep.SOLVER_ITERATIONS,
                        objective="seed", random_state=1)
    assert solution.success
    assert np.all(solution.q >= robot.lower) and np.all(solution.q <= robot.upper)
    # and the Jacobian there is near-singular: its smallest singular value is small
    sigma = np.linalg.svd(robot.kinematics(q).jacobian[:3], compute_uv=False)[-1]
    assert sigma < 10 * config.singular_threshold
