"""The README's Python example runs as printed, the step API in a closed loop
(examples/closed_loop.py) tracks a target that is only known as the loop runs, and the
step API gives what the full-path runner gives."""

from __future__ import annotations

import math
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import projik
from projik.errors import InvalidParameter, JointLimitError, ProjectionError

ROOT = Path(__file__).resolve().parents[1]


def _readme_example() -> str:
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    section = text.split("## Use it from Python", 1)[1]
    return re.search(r"```python\n(.*?)```", section, re.S).group(1)


def test_readme_python_example_runs(capsys):
    code = _readme_example()
    assert len(code.strip().splitlines()) <= 12
    namespace: dict = {}
    exec(compile(code, "README.md", "exec"), namespace)
    out = capsys.readouterr().out.split()
    assert out[0] == "ok" and float(out[1]) <= 1e-12
    step = namespace["step"]
    assert isinstance(step, projik.StepResult)
    assert step.position_error <= 1e-12 and step.t == pytest.approx(0.001)
    sol = namespace["sol"]  # the single-pose solver, from the top of the package
    assert sol.success and sol.position_error <= 1e-12


def test_closed_loop_example():
    out = subprocess.run([sys.executable, str(ROOT / "examples" / "closed_loop.py"),
                          "--duration", "0.4", "--dt", "0.002"], capture_output=True,
                         text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    worst = float(re.search(r"max \|x_part - x_tool\| = (\S+) m", out.stdout).group(1))
    assert worst <= 1e-12
    assert "200 cycles" in out.stdout


@pytest.mark.parametrize("level", ["velocity", "acceleration"])
def test_step_api_is_the_full_path_runner(cobot7, level):
    """Handing the targets over one at a time gives the runner's history bit for bit."""
    path = projik.LinearTrajectory(duration=0.3)
    config = projik.TrackingConfig(level=level, weight="mass", dt=0.01, limits="hard")
    history = projik.track(cobot7, path, config, projik.Manipulability()).history
    ik = projik.ProjectedIK(cobot7, config, projik.Manipulability())
    results = [ik.reset(cobot7.nominal, path.target(0.0))]
    # the runner's steps, each target at the path's own time (the speed limits slow the
    # path: a step of dt advances it by the last step's scale times dt, the last step
    # shortened to end at the path's duration)
    assert history.t[-1] > path.duration
    tau = 0.0
    for tau_next in history.path_time[1:]:
        s, left = results[-1].scale, path.duration - tau
        h = left / s if s * config.dt >= left else config.dt
        results.append(ik.step(path.target(float(tau_next)), h))
        tau = float(tau_next)
    np.testing.assert_array_equal(np.array([r.q for r in results]), history.q)
    np.testing.assert_array_equal(np.array([r.qdot for r in results]), history.qdot)
    np.testing.assert_allclose(np.array([r.qddot for r in results]), history.qddot,
                               rtol=0, atol=1e-9)
    # J qdot = s xdot where a scale fits (where none does, the step keeps the limits and
    # the path, not the velocity: docs/limits.md)
    assert max(r.velocity_residual for r in results if r.scale > 0.0) <= 1e-12
    assert max(r.position_error for r in results) <= 1e-12


def test_velocity_law_returns_rad_per_s(cobot7):
    """qdot is a velocity: without projection the next posture is q + dt qdot exactly, and
    qddot is the change of qdot over the step."""
    path = projik.LinearTrajectory(duration=0.5)
    config = projik.TrackingConfig(projection="none")
    ik = projik.ProjectedIK(cobot7, config, projik.Manipulability())
    first = ik.reset(cobot7.nominal, path.target(0.0))
    second = ik.step(path.target(0.002), 0.002)
    third = ik.step(path.target(0.004), 0.002)
    assert np.linalg.norm(second.qdot) > 1e-3
    np.testing.assert_array_equal(third.q, second.q + 0.002 * second.qdot)
    np.testing.assert_allclose(second.qddot, (second.qdot - first.qdot) / 0.002)
    np.testing.assert_array_equal(first.qddot, np.zeros(cobot7.dof))


def test_step_errors_leave_the_tracker_in_place(cobot7):
    ik = projik.ProjectedIK(cobot7, projik.TrackingConfig(), projik.Manipulability())
    with pytest.raises(InvalidParameter, match="reset"):
        ik.step(projik.Target([0.5, 0.0, 0.4]), 0.001)
    path = projik.LinearTrajectory(duration=1.0)
    start = ik.reset(cobot7.nominal, path.target(0.0))
    with pytest.raises(ProjectionError, match="out of reach") as info:
        ik.step(projik.Target([3.0, 0.0, 0.0]), 0.001)
    assert info.value.status == "unreachable" and info.value.time == pytest.approx(0.001)
    assert ik.last is start  # nothing moved: the next target is taken from the same place
    nxt = ik.step(path.target(0.001), 0.001)
    assert nxt.position_error <= 1e-12
    with pytest.raises(InvalidParameter, match="positive"):
        ik.step(path.target(0.002), 0.0)
    with pytest.raises(InvalidParameter, match="rotation"):
        projik.ProjectedIK(cobot7, projik.TrackingConfig(task="pose")).reset(
            cobot7.nominal, projik.Target([0.5, 0.0, 0.4]))


def test_the_task_is_given_once(cobot7):
    config = projik.TrackingConfig(task="position")
    with pytest.raises(InvalidParameter, match="made for the pose task"):
        projik.ProjectedIK(cobot7, config, projik.Manipulability("pose"))
    bound = projik.ProjectedIK(cobot7, config, projik.Manipulability()).objective
    assert bound.rows == 3
    pose = projik.ProjectedIK(cobot7, projik.TrackingConfig(task="pose"),
                              projik.Manipulability()).objective
    assert pose.rows == 6


def test_no_start_inside_the_ranges_is_a_joint_limit(cobot7):
    """A vertical line above the base: every posture that reaches its start leaves the
    joint ranges. The run says so (joint_limit, not unreachable) and records nothing
    outside them; with soft limits the arm crosses them."""
    path = projik.LinearTrajectory((0.0, 0.0, 0.9), (0.0, 0.0, 1.2), 5.0)
    hard = projik.track(cobot7, path, projik.TrackingConfig(dt=0.01),
                        projik.Manipulability())
    assert hard.status == "joint_limit", hard.message
    assert "inside the joint ranges" in hard.message and len(hard.history) == 0
    soft = projik.track(cobot7, path, projik.TrackingConfig(dt=0.01, limits="soft"),
                        projik.Manipulability())
    assert soft.status == "unreachable"
    assert np.any(soft.history.q > cobot7.upper)
    with pytest.raises(JointLimitError) as info:
        projik.ProjectedIK(cobot7, projik.TrackingConfig(), projik.Manipulability()).reset(
            cobot7.nominal, path.target(0.0))
    assert info.value.status == "joint_limit" and info.value.joint in cobot7.joint_names


@pytest.mark.parametrize("level", ["velocity", "acceleration"])
def test_a_joint_is_held_at_its_limit_and_the_others_do_the_task(level):
    """Joint 3 of cobot7 turns from 0.14 to -0.21 rad along the paper's line; with its range
    cut at -0.05 rad it is held there, the six others keep the line exact, and it is never
    beyond its limit."""
    robot = projik.load_robot("cobot7")  # its own copy: the range is changed below
    robot.model.lowerPositionLimit[2] = -0.05
    path = projik.LinearTrajectory(duration=2.0)
    # without an acceleration limit: no braking before the limit, the joint runs onto it
    ik = projik.ProjectedIK(robot, projik.TrackingConfig(level=level,
                                                         acceleration_limit=math.inf),
                            projik.Manipulability())
    results = [ik.reset(robot.nominal, path.target(0.0))]
    times = np.arange(1, 201) * 0.01
    for t in times:
        results.append(ik.step(path.target(float(t)), 0.01))
    q = np.array([r.q for r in results])
    assert q[:, 2].min() >= -0.05  # never beyond, not even by rounding
    held = [k for k, r in enumerate(results) if 2 in r.held]
    assert len(held) > 20  # it was held for a good part of the path
    assert np.all(np.abs(q[held, 2] + 0.05) <= 1e-12)  # on its limit while held
    assert max(r.position_error for r in results) <= 1e-12
    assert max(r.velocity_residual for r in results) <= 1e-12
    soft = projik.track(robot, path, projik.TrackingConfig(level=level, dt=0.01,
                                                           limits="soft"),
                        projik.Manipulability())
    assert soft.history.q[:, 2].min() < -0.1  # the paper's law alone goes through it
