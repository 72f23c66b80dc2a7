"""Every bundled arm of example-robot-data runs the paper's line and circle where its tool is
(``--relative``), with both projections, at the velocity and the acceleration level.

The runs are short (1 s at dt = 0.01 s) and go through the Python API, with the joint ranges
held and the speeds only reported (``limits="ranges"``: the paths keep their timing; the
speed limits held inside the law are ``tests/test_speed_limits.py``'s); two runs go through
``scripts/run_trajectory.py`` as a user runs it (an arm out of a humanoid, a URDF whose meshes
are missing).
"""

from __future__ import annotations

import base64
import functools
import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
import umsgpack

from projik.errors import ProjikError
from projik.model.loading import ARMS, example_robot_data_dir, load_robot
from projik.paths.trajectories import POINT_A, POINT_B, relative_trajectory
from projik.solve.objectives import make_objective
from projik.solve.tracking import TrackingConfig, track

REPO = Path(__file__).resolve().parents[1]
RUN = REPO / "scripts" / "run_trajectory.py"
EXACT = 1e-12  # [m], [m/s]
DURATION, DT = 1.0, 0.01
#: (arm, path) pairs whose path leaves the arm's workspace: the line A->B is 0.556 m long,
#: longer than these small arms can reach across (README, "Robots"). The run stops where it
#: leaves: ``unreachable``, or ``joint_limit`` when the tracker holds the joint ranges and a
#: joint meets its limit first.
OUT_OF_REACH = {("so100", "linear"), ("finger_edu", "linear")}
#: (arm, path) pairs on which a joint has to go beyond its range: the manipulability
#: objective takes it there (a tracker that holds the ranges stops with ``joint_limit``).
LEAVES_RANGE = {("finger_edu", "curve"), ("talos_arm", "curve")}
#: Arms with fewer joints than the position task's 3 rows (the CLI refuses them).
TOO_FEW_JOINTS = {"twodof"}
ARM_NAMES = [name for name in ARMS if name not in TOO_FEW_JOINTS]


@functools.cache
def _robot(name: str):
    return load_robot(name, geometry=False)


def _path(robot, path: str):
    return relative_trajectory(path, robot.ee_pose(robot.nominal).translation, DURATION)


def _run(robot, path: str, level: str, task: str = "position", objective="manipulability"):
    config = TrackingConfig(task=task, level=level, dt=DT, limits="ranges")
    return track(robot, _path(robot, path), config, make_objective(objective, robot, task))


@pytest.mark.parametrize("level", ["velocity", "acceleration"])
@pytest.mark.parametrize("path", ["linear", "curve"])
@pytest.mark.parametrize("name", ARM_NAMES)
def test_every_arm_tracks_the_paths_where_its_tool_is(name, path, level):
    robot = _robot(name)
    result = _run(robot, path, level)
    s = result.summary()
    # the path starts where the tool is (so the start needs no projection) and keeps A->B's
    # displacement, or the circle's radius
    trajectory = _path(robot, path)
    start = trajectory.sample(0.0)[0]
    np.testing.assert_allclose(start, robot.ee_pose(robot.nominal).translation, atol=1e-15)
    if path == "linear":
        np.testing.assert_allclose(trajectory.sample(DURATION)[0] - start,
                                   np.subtract(POINT_B, POINT_A), atol=1e-12)
    else:  # at t_f / 2 the motion law (17) is half-way round: opposite the start
        assert np.linalg.norm(trajectory.sample(DURATION / 2)[0] - start) == \
            pytest.approx(0.30, abs=1e-12)
    if (name, path) in OUT_OF_REACH:
        assert s["status"] in ("unreachable", "joint_limit")
        assert ("out of reach" if s["status"] == "unreachable" else "limit") in s["message"]
        assert 0 < s["steps"] < round(DURATION / DT)
        assert s["max_position_error_m"] <= EXACT  # exact as long as it ran
        return
    if (name, path) in LEAVES_RANGE:
        if s["status"] == "joint_limit":
            assert "limit" in s["message"] and s["steps"] < round(DURATION / DT)
        else:  # the joint passes its limit
            assert s["status"] == "ok", s["message"]
            assert s["min_joint_limit_margin_rad"] < 0.0
        assert s["max_position_error_m"] <= EXACT
        return
    assert s["status"] == "ok", s["message"]
    assert s["steps"] == round(DURATION / DT)
    assert s["final_time_s"] == pytest.approx(DURATION)
    assert s["max_position_error_m"] <= EXACT
    assert s["max_velocity_residual"] <= EXACT


def test_the_catalogue_is_every_serial_arm_with_a_tool_frame():
    # each entry's URDF exists and its tool frame is in it; the parametrized list above is
    # the catalogue minus the arms with too few joints
    for entry in ARMS.values():
        assert (example_robot_data_dir() / entry.urdf).is_file()
    assert set(ARM_NAMES) | TOO_FEW_JOINTS == set(ARMS)
    assert {"panda", "ur3", "ur5", "ur10"} <= set(ARM_NAMES)


def test_ur5_pose_task_has_no_null_space():
    """6 joints, 6 rows: N = I - J^+ J = 0, so the manipulability term changes nothing."""
    robot = _robot("ur5")
    with_objective = _run(robot, "linear", "velocity", task="pose")
    without = _run(robot, "linear", "velocity", task="pose", objective="none")
    for result in (with_objective, without):
        s = result.summary()
        assert s["status"] == "ok", s["message"]
        assert s["max_position_error_m"] <= EXACT
        assert s["max_orientation_error_rad"] <= EXACT
    np.testing.assert_allclose(with_objective.history.q, without.history.q, rtol=0, atol=1e-10)
    # while the gradient of the manipulability |det J| itself is not zero (central
    # differences), its null-space projection is
    q0 = robot.nominal

    def phi(q):
        return abs(np.linalg.det(robot.kinematics(q).task_jacobian("pose")))

    h = 1e-6
    grad = np.array([(phi(q0 + h * e) - phi(q0 - h * e)) / (2 * h) for e in np.eye(6)])
    assert np.linalg.norm(grad) > 1e-3
    J = robot.kinematics(q0).task_jacobian("pose")
    null = np.eye(6) - np.linalg.pinv(J) @ J
    assert np.linalg.norm(null @ grad) < 1e-12


# ------------------------------------------------------------ through the command line
def _cli(*args, cwd):
    return subprocess.run([sys.executable, str(RUN), *map(str, args)], cwd=cwd,
                          capture_output=True, text=True, timeout=300)


def test_cli_humanoid_arm_tracks_the_line_with_its_locked_joints(tmp_path):
    urdf = example_robot_data_dir() / "talos_data" / "robots" / "talos_reduced.urdf"
    q0 = ",".join(map(str, ARMS["talos_left"].q0))
    out = tmp_path / "talos"
    proc = _cli("--robot", urdf, "--base", "torso_2_link", "--ee", "wrist_left_ft_tool_link",
                "--lock", "arm_right_4_joint=-1.2", "--lock", "torso_1_joint=0.3",
                "--q0", q0, "--relative", "--duration", DURATION, "--dt", DT,
                "--no-html", "--no-plots", "--out", out, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr == ""
    s = json.loads((out / "summary.json").read_text())
    assert s["status"] == "ok" and s["max_position_error_m"] <= EXACT
    assert s["joints"] == [f"arm_left_{i}_joint" for i in range(1, 8)]
    assert s["base_frame"] == "torso_2_link" and s["relative"] is True
    assert s["locked_joints"]["arm_right_4_joint"] == -1.2
    assert s["locked_joints"]["torso_1_joint"] == 0.3
    # the recorded arm motion, put back into the full humanoid with the locked joints where
    # they were put, moves the tool along the recorded positions (in the torso's frame)
    rows = np.loadtxt(out / "trajectory.csv", delimiter=",", skiprows=1)
    model = pin.buildModelFromUrdf(str(urdf))
    data = model.createData()
    for row in rows[::25]:
        q = pin.neutral(model)
        for name, value in s["locked_joints"].items():
            q[model.joints[model.getJointId(name)].idx_q] = value
        for k, name in enumerate(s["joints"]):
            q[model.joints[model.getJointId(name)].idx_q] = row[1 + k]
        pin.framesForwardKinematics(model, data, q)
        torso = data.oMf[model.getFrameId("torso_2_link")]
        tool = data.oMf[model.getFrameId("wrist_left_ft_tool_link")]
        np.testing.assert_allclose((torso.inverse() * tool).translation, row[15:18],
                                   atol=1e-12)
    x0 = rows[0, 15:18]
    np.testing.assert_allclose(rows[-1, 18:21] - x0, np.subtract(POINT_B, POINT_A), atol=1e-12)


def _scene_commands(html: str) -> list[dict]:
    blobs = re.findall(r'projikCommand\("([A-Za-z0-9+/=]*)"\)', html)
    blobs += re.findall(r'data:application/octet-binary;base64,([A-Za-z0-9+/=]*)"', html)
    return [umsgpack.unpackb(base64.b64decode(b)) for b in blobs]


def test_cli_runs_a_urdf_whose_meshes_are_missing(tmp_path):
    source = example_robot_data_dir() / "ur_description" / "urdf" / "ur5_robot.urdf"
    urdf = tmp_path / "ur5_without_meshes.urdf"
    urdf.write_text(source.read_text().replace("package://example-robot-data/",
                                               "package://missing_pkg/"))
    q0 = ",".join(map(str, ARMS["ur5"].q0))
    out = tmp_path / "run"
    # 2 s (the same 100 steps): the 1 s circle takes the elbow above its velocity limit
    # (1.37 x), which is a warning of its own; this one stays below (0.68 x)
    proc = _cli("--robot", urdf, "--ee", "tool0", "--q0", q0, "--relative", "--traj", "curve",
                "--duration", 2 * DURATION, "--dt", 2 * DT, "--no-plots", "--out", out,
                cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    lines = proc.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("warning: "), proc.stderr
    assert "package://missing_pkg/robots/ur_description/meshes/ur5/visual/base.dae" in lines[0]
    s = json.loads((out / "summary.json").read_text())
    assert s["status"] == "ok" and s["max_position_error_m"] <= EXACT
    # the page draws the arm as capsules and spheres, one set per joint, and animates them
    commands = _scene_commands((out / "animation.html").read_text())
    drawn = {c["path"] for c in commands if c.get("type") == "set_object"
             and "projik_stick" in c.get("path", "")}
    joints = {re.search(r"projik_stick_(.*)_\d+$", p)[1] for p in drawn}
    assert joints == {"shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint",
                      "wrist_1_joint", "wrist_2_joint", "wrist_3_joint"}
    animated = [c for c in commands if c.get("type") == "set_animation"]
    assert animated and any("projik_stick" in json.dumps(c, default=str) for c in animated)


def test_relative_paths_start_at_the_given_point():
    origin = np.array([0.1, -0.4, 0.7])
    line = relative_trajectory("linear", origin, 2.0)
    np.testing.assert_allclose(line.sample(0.0)[0], origin, atol=1e-15)
    np.testing.assert_allclose(line.sample(2.0)[0], origin + np.subtract(POINT_B, POINT_A),
                               atol=1e-15)
    circle = relative_trajectory("curve", origin, 2.0, radius=0.1)
    t = np.linspace(0.0, 2.0, 41)
    x, xdot, _ = circle.sample_many(t)
    np.testing.assert_allclose(x[0], origin, atol=1e-15)
    np.testing.assert_allclose(x[-1], origin, atol=1e-15)  # once around
    # the plane x = origin_x, radius 0.1 m around a centre 0.1 m above the start (+z)
    np.testing.assert_allclose(x[:, 0], origin[0], atol=1e-15)
    np.testing.assert_allclose(np.linalg.norm(x - (origin + [0.0, 0.0, 0.1]), axis=1), 0.1,
                               atol=1e-15)
    h = 1e-6  # the velocity is the derivative of the position
    fd = (circle.sample(0.7 + h)[0] - circle.sample(0.7 - h)[0]) / (2 * h)
    np.testing.assert_allclose(circle.sample(0.7)[1], fd, atol=1e-8)
    with pytest.raises(ProjikError, match="linear and curve"):
        relative_trajectory("spiral", origin)
