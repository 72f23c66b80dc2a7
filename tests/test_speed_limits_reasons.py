"""The reason of a stop with the speed limits held (``limits="hard"``), confirmed
independently: arms of example-robot-data from their URDFs at mid-range (as
``scripts/arm_sweep.py --limits hard`` runs them). An ``unreachable`` stop names a point of
the path that the single-pose solver does not reach from the last recorded posture either;
a run that finishes is exact and within the speed limits in its ``trajectory.csv``."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
from sweep_runs import EXACT, REPO, arm_sweep, solve_point, sweep_run

from projik.model.limits import velocity_limits
from projik.model.loading import ARMS, example_robot_data_dir

ROUNDING = 1e-9  # relative slack on a speed limit, for the rounding of a quotient


@pytest.mark.parametrize("arm, path_name, level", [
    ("z1", "curve", "acceleration"),  # was confirmed by a projection, not by the solver
    ("so100", "curve", "velocity"),  # was `stalled` where the path leaves the workspace
])
def test_an_unreachable_stop_is_out_of_reach_for_the_single_pose_solver(arm, path_name,
                                                                         level):
    run = sweep_run(arm, path_name, level)
    robot, path, _, result = run
    h = result.history
    assert result.status == "unreachable", result.message
    assert "single-pose solver does not reach it either" in result.message
    assert np.max(h.position_error_norm) <= EXACT  # exact up to where it stopped
    tau = result.stop_path_time_s  # the point found out of reach, ahead of the last one
    assert h.path_time[-1] < tau <= path.duration
    q = h.q[-1]
    solution = solve_point(run, tau, q)  # another random state than the tracker's
    assert not solution.success
    assert solution.position_error > 1e3 * EXACT
    # the last point reached is within reach: the stop is about the path ahead
    here = solve_point(run, h.path_time[-1], q, max_iterations=100)
    assert here.success


def test_a_slowed_circle_finishes_exact_and_within_the_speed_limits(tmp_path):
    entry = ARMS["tiago"]
    out = tmp_path / "tiago"
    proc = subprocess.run(
        [sys.executable, str(REPO / "scripts" / "run_trajectory.py"), "--robot",
         str(example_robot_data_dir() / entry.urdf), "--ee", entry.tool, "--base",
         entry.base, "--relative", "--traj", "curve", "--level", "velocity", "--weight",
         "identity", "--limits", "hard", "--no-html", "--no-plots", "--out", str(out)],
        cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "ok"  # slowed or not: the saturation may keep its speed
    robot = arm_sweep.load_arm("tiago")
    assert summary["joints"] == list(robot.joint_names)
    rows = np.loadtxt(out / "trajectory.csv", delimiter=",", skiprows=1)
    n = robot.dof
    t, q, qdot, xd = rows[:, 0], rows[:, 1:1 + n], rows[:, 1 + n:1 + 2 * n], \
        rows[:, 4 + 2 * n:7 + 2 * n]
    # the tool on the path: forward kinematics of the recorded q against the desired point
    x = np.array([robot.kinematics(qk).position for qk in q])
    assert np.max(np.linalg.norm(x - xd, axis=1)) <= EXACT
    # every command and every recorded motion within the speed limits
    limit = velocity_limits(robot)
    assert np.all(np.abs(qdot) <= limit * (1 + ROUNDING))
    motion = np.abs(np.diff(q, axis=0)) / np.diff(t)[:, None]
    assert np.all(motion <= limit * (1 + ROUNDING) + 1e-12)
    assert np.max(np.abs(qdot) / limit) > 0.99  # the limits were what slowed it
