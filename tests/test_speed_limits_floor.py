"""A projection that stops at the rounding floor near a singularity is not called out of
reach: arms of example-robot-data from their URDFs at mid-range at the velocity level with
the speed limits held (``scripts/arm_sweep.py --limits hard``): the Z1 on the relative line
and circle, the TALOS left arm and Baxter's left arm on the line. Each stops ``singular``
where the single-pose solver reaches the point, J's smallest singular value small there."""

from __future__ import annotations

import numpy as np
import pytest
from sweep_runs import EXACT, solve_point, sweep_run


@pytest.mark.parametrize("arm, path_name", [
    ("z1", "linear"), ("z1", "curve"),
    ("talos_left", "linear"),  # the solver's point 0.36 rad away
    ("baxter_left", "linear"),  # 1.43 rad away: another branch of the arm
])
def test_a_stop_near_a_singularity_is_singular_and_within_reach(arm, path_name):
    run = sweep_run(arm, path_name, "velocity")
    robot, path, config, result = run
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
    solution = solve_point(run, tau, q)
    assert solution.success
    assert np.all(solution.q >= robot.lower) and np.all(solution.q <= robot.upper)
    # and the Jacobian there is near-singular: its smallest singular value is small
    sigma = np.linalg.svd(robot.kinematics(q).jacobian[:3], compute_uv=False)[-1]
    assert sigma < 10 * config.singular_threshold
