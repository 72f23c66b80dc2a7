"""The limit reports of projik.report.limits against hand-made histories (numbers worked out by
hand), a URDF without velocity limits, a real collision checked pair by pair with coal, and
the stop reasons."""

from __future__ import annotations

import json
from types import SimpleNamespace

import coal
import numpy as np
import pinocchio as pin
import pytest
from script_helpers import run_trajectory

from projik.errors import ProjikError, RetimingError
from projik.model.loading import load_urdf
from projik.model.robot import Robot
from projik.paths.retiming import retime_and_track
from projik.paths.trajectories import LinearTrajectory
from projik.report.limits import (
    STOP_REASONS,
    collision_report,
    limit_summary,
    limit_warnings,
    range_report,
    stop_report,
    velocity_report,
)
from projik.solve.objectives import Sphere, make_objective
from projik.solve.tracking import TrackingConfig, track

#: A sphere beside cobot7's elbow on the paper's line, 1 cm bigger than the default scene's:
#: under the manipulability objective the arm passes 0.5 mm from the 5 cm one.
ELBOW_SPHERE = Sphere((0.25, 0.25, 0.20), 0.06)


def _robot(lower, upper, velocity, names=None):
    names = names or [f"j{i + 1}" for i in range(len(lower))]
    return SimpleNamespace(lower=np.array(lower, float), upper=np.array(upper, float),
                           velocity_limit=np.array(velocity, float), joint_names=names)


# ------------------------------------------------------------------------- velocities
def test_velocity_report_of_a_hand_made_history():
    robot = _robot([-1, -1, -1], [1, 1, 1], [1.0, 2.0, 0.5], ["a", "b", "c"])
    t = np.array([0.0, 0.1, 0.2, 0.3])
    qdot = np.array([[0.5, 1.0, 0.1],      # ratios 0.5, 0.5, 0.2
                     [-1.5, 1.0, 0.2],     # 1.5, 0.5, 0.4   <- a above its limit
                     [0.0, -1.0, -1.5],    # 0.0, 0.5, 3.0   <- c, the largest
                     [1.2, 3.0, 0.0]])     # 1.2, 1.5, 0.0   <- b above its limit
    r = velocity_report(t, qdot, robot)
    assert r.max_joint_velocity_ratio == pytest.approx(3.0)
    assert (r.joint, r.time_s, r.limit, r.velocity) == ("c", 0.2, 0.5, -1.5)
    assert [(e.joint, e.first_time_s, e.max_time_s) for e in r.exceeding] == [
        ("a", 0.1, 0.1), ("b", 0.3, 0.3), ("c", 0.2, 0.2)]
    assert [e.max_ratio for e in r.exceeding] == pytest.approx([1.5, 1.5, 3.0])
    assert r.unlimited == () and not r.within


def test_velocity_report_within_the_limits_and_a_nan_row():
    robot = _robot([-1, -1], [1, 1], [2.0, 4.0])
    t = np.array([0.0, 0.5, 1.0])
    qdot = np.array([[1.0, 1.0], [np.nan, np.nan], [-1.9, 3.0]])  # 0.5 0.25 / - / 0.95 0.75
    r = velocity_report(t, qdot, robot)
    assert r.max_joint_velocity_ratio == pytest.approx(0.95)
    assert (r.joint, r.time_s) == ("j1", 1.0)
    assert r.within and r.exceeding == ()


@pytest.mark.parametrize("missing", [0.0, np.inf, 1e30])
def test_joints_without_a_velocity_limit_are_left_out(missing):
    robot = _robot([-1, -1], [1, 1], [missing, 2.0])
    qdot = np.array([[100.0, 1.0], [50.0, 3.0]])
    r = velocity_report([0.0, 1.0], qdot, robot)
    assert r.max_joint_velocity_ratio == pytest.approx(1.5)  # joint 2 only
    assert r.unlimited == ("j1",)
    none = velocity_report([0.0, 1.0], qdot, _robot([-1, -1], [1, 1], [missing, missing]))
    assert none.max_joint_velocity_ratio is None and none.joint is None
    assert none.unlimited == ("j1", "j2") and none.within


def test_velocity_report_checks_shapes():
    with pytest.raises(ProjikError, match=r"shape \(2, 2\)"):
        velocity_report([0.0, 1.0], np.zeros((2, 3)), _robot([-1, -1], [1, 1], [1, 1]))


# ----------------------------------------------------------------------------- ranges
def test_range_report_of_a_hand_made_history():
    robot = _robot([-1.0, -2.0, 0.0], [1.0, 2.0, np.inf], [1, 1, 1], ["a", "b", "c"])
    t = np.array([0.0, 1.0, 2.0, 3.0])
    q = np.array([[0.0, 0.0, -5.0],    # margins 1.0, 2.0 (c has no upper limit: ignored)
                  [0.9, -2.25, -5.0],   # 0.1, -0.25  <- b below its range
                  [1.3, -1.0, -5.0],    # -0.3, 1.0   <- a above its range
                  [1.1, 1.5, -5.0]])    # -0.1, 0.5
    r = range_report(t, q, robot)
    assert r.min_margin == pytest.approx(-0.3)
    assert (r.joint, r.time_s) == ("a", 2.0)
    assert [(c.joint, c.first_time_s, c.worst_time_s, c.side) for c in r.crossings] == [
        ("a", 2.0, 2.0, "upper"), ("b", 1.0, 1.0, "lower")]
    assert [c.worst_excess for c in r.crossings] == pytest.approx([0.3, 0.25])
    inside = range_report(t[:1], q[:1], robot)
    assert inside.inside and inside.min_margin == pytest.approx(1.0)


# ------------------------------------------------------------------ a URDF without limits
TINY_URDF = """<robot name="tiny">
  <link name="base"/>
  <link name="l1"/>
  <link name="l2"><collision><origin xyz="0 0 0.15"/>
    <geometry><cylinder radius="0.03" length="0.3"/></geometry></collision></link>
  <link name="l3"/>
  <link name="tip"/>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/>
    <origin xyz="0 0 0.2"/><axis xyz="0 0 1"/>
    <limit lower="-3" upper="3" effort="10" velocity="0"/></joint>
  <joint name="j2" type="revolute"><parent link="l1"/><child link="l2"/>
    <axis xyz="0 1 0"/><limit lower="-2" upper="2" effort="10" velocity="0"/></joint>
  <joint name="j3" type="revolute"><parent link="l2"/><child link="l3"/>
    <origin xyz="0 0 0.3"/><axis xyz="0 1 0"/>
    <limit lower="-2" upper="2" effort="10" velocity="0"/></joint>
  <joint name="tool" type="fixed"><parent link="l3"/><child link="tip"/>
    <origin xyz="0 0 0.3"/></joint>
</robot>
"""


@pytest.fixture(scope="module")
def tiny(tmp_path_factory) -> Robot:
    path = tmp_path_factory.mktemp("tiny") / "tiny.urdf"
    path.write_text(TINY_URDF)
    return load_urdf(path, "tip", q0=[0.0, 0.5, 1.0])


def test_a_urdf_without_velocity_limits_reports_none(tiny):
    # Pinocchio reads a missing limit (velocity="0") as 0: no division by zero
    np.testing.assert_array_equal(tiny.velocity_limit, 0.0)
    start = tiny.kinematics(tiny.nominal).position.copy()
    path = LinearTrajectory(start, start + [0.02, 0.01, -0.02], 0.5)
    result = track(tiny, path, TrackingConfig(dt=0.01), make_objective("none", tiny))
    assert result.status == "ok"
    assert np.abs(result.history.qdot).max() > 0.01  # the joints did move
    r = velocity_report(result.history.t, result.history.qdot, tiny)
    assert r.max_joint_velocity_ratio is None and r.unlimited == ("j1", "j2", "j3")
    s = limit_summary(result, tiny, duration=path.duration)
    assert s["velocity_limits"] == "none" and s["max_joint_velocity_ratio"] is None
    assert s["velocity_unlimited_joints"] == ["j1", "j2", "j3"]
    assert s["stop_reason"] is None and s["range_crossings"] == []
    assert limit_warnings(s) == []
    with pytest.raises(RetimingError, match="no velocity limits"):
        retime_and_track(tiny, path, lambda p: track(tiny, p, TrackingConfig(dt=0.01)))


def test_a_urdf_limit_without_the_velocity_attribute_is_a_projik_error(tmp_path):
    path = tmp_path / "bad.urdf"
    path.write_text(TINY_URDF.replace(' velocity="0"', "", 1))
    with pytest.raises(ProjikError, match="cannot load this URDF"):
        load_urdf(path, "tip")


# ------------------------------------------------------------------------------ stops
class _History(SimpleNamespace):
    def __len__(self):
        return len(self.t)


def _run(status, message="", t=(0.0, 0.1, 0.2), q=None, **extra):
    t = np.asarray(t, float)
    q = np.zeros((t.size, 2)) if q is None else np.asarray(q, float)
    return SimpleNamespace(status=status, message=message, config=SimpleNamespace(dt=0.1),
                           history=_History(t=t, q=q), **extra)


def test_stop_reasons():
    assert stop_report(_run("ok"), duration=0.2).reason is None
    # singular: finished with damped steps, which is a measurement, not a stop
    assert stop_report(_run("singular", "damped at 3 steps"), duration=0.2).reason is None
    stopped = stop_report(_run("unreachable", "projection did not converge"), duration=1.0)
    assert (stopped.reason, stopped.time_s) == ("unreachable", pytest.approx(0.3))
    assert stopped.message == "projection did not converge"
    start = stop_report(_run("unreachable", "start out of reach", t=()), duration=1.0)
    assert (start.reason, start.time_s) == ("unreachable", 0.0)
    diverged = stop_report(_run("unreachable", "the integration diverged at t = 0.3000 s"))
    assert diverged.reason == "diverged"
    nan = stop_report(_run("ok", q=[[0, 0], [0, 0], [np.nan, 0]]), duration=0.2)
    assert nan.reason == "diverged"
    held = stop_report(_run("joint_limit", "joint2 held"), duration=1.0)
    assert held.reason == "joint_limit"
    # a run that stopped early with a finished status is not finished
    assert stop_report(_run("singular"), duration=1.0).reason == "singular"
    own = stop_report(_run("ok", stop_reason="joint_limit", stop_time_s=0.15), duration=1.0)
    assert (own.reason, own.time_s) == ("joint_limit", 0.15)
    assert set(STOP_REASONS) == {"unreachable", "joint_limit", "singular", "diverged"}


# -------------------------------------------------------------------------- collisions
def _pairwise_closest(robot, q, sphere):
    """The robot's geometry closest to the sphere, each pair computed with coal alone."""
    robot.kinematics(q)
    gm = robot.collision_model
    gd = gm.createData()
    pin.updateGeometryPlacements(robot.model, robot.data, gm, gd)
    ball = coal.Sphere(sphere.radius)
    at = coal.Transform3s(np.eye(3), np.asarray(sphere.centre, float))
    best = (np.inf, None)
    for i, g in enumerate(gm.geometryObjects):
        if g.parentJoint == 0:
            continue
        M = gd.oMg[i]
        res = coal.DistanceResult()
        coal.distance(g.geometry, coal.Transform3s(M.rotation, M.translation), ball, at,
                      coal.DistanceRequest(), res)
        if res.min_distance < best[0]:
            best = (res.min_distance, robot.model.frames[g.parentFrame].name)
    return best


def test_collision_report_names_the_link(cobot7):
    path = LinearTrajectory(duration=5.0)
    result = track(cobot7, path, TrackingConfig(dt=0.02), make_objective("manipulability",
                                                                           cobot7),
                   [ELBOW_SPHERE])
    h = result.history
    c = collision_report(h.t, h.q, h.clearance, cobot7, [ELBOW_SPHERE])
    assert c is not None and c.obstacle == 0 and c.radius == 0.06
    first = int(np.flatnonzero(h.t == c.first_time_s)[0])
    assert h.clearance[first] < 0.0 <= h.clearance[first - 1]
    distance, link = _pairwise_closest(cobot7, h.q[first], ELBOW_SPHERE)
    assert link == c.link and distance == pytest.approx(h.clearance[first], abs=1e-9)
    assert c.depth_m == pytest.approx(-np.nanmin(h.clearance))
    assert c.worst_time_s == h.t[int(np.nanargmin(h.clearance))]
    s = limit_summary(result, cobot7, [ELBOW_SPHERE], path.duration)
    assert s["collision"]["link"] == link
    assert s["velocity_limits"] == "all" and s["velocity_unlimited_joints"] == []
    lines = [line for line in limit_warnings(s) if "obstacle" in line]
    assert len(lines) == 1 and f"link '{link}' enters obstacle 0" in lines[0]
    # the default 5 cm sphere is not touched: no collision
    clear = collision_report(h.t, h.q, h.clearance + 0.01, cobot7, [ELBOW_SPHERE])
    assert clear is None


# ------------------------------------------------------------------------------ the CLI
def test_cli_names_the_colliding_link(tmp_path):
    s = ELBOW_SPHERE
    proc = run_trajectory("--obstacle", f"{s.centre[0]},{s.centre[1]},{s.centre[2]},{s.radius}",
                          "--dt", "0.01", "--limits", "soft", "--no-plots", "--no-html",
                          "--out", str(tmp_path), cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("warning: link '"), proc.stderr
    summary = json.loads((tmp_path / "summary.json").read_text())
    col = summary["collision"]
    assert f"link '{col['link']}' enters obstacle 0" in lines[0]
    assert col["depth_m"] == pytest.approx(-summary["min_obstacle_clearance_m"])
    assert "<-- inside an obstacle" in proc.stdout
    for key in ("max_joint_velocity_ratio", "velocity_limit_joint", "velocity_limit_time_s",
                "range_crossings", "velocity_crossings", "stop_reason", "stop_time_s",
                "stop_message"):
        assert key in summary, key
    assert summary["stop_reason"] is None and summary["max_joint_velocity_ratio"] < 1.0


def test_the_table_flags_what_crossed_a_limit(cobot7, tmp_path):
    from projik.cli.run_trajectory import _table
    from projik.report.results import write_results

    path = LinearTrajectory(duration=2.0)  # slow enough for the velocity limits
    result = track(cobot7, path, TrackingConfig(dt=0.05))
    summary = write_results(tmp_path, result, {"robot": "cobot7", "traj": "linear"},
                            cobot7.joint_names, robot=cobot7, duration=path.duration)
    assert "<--" not in _table(summary)  # inside every limit
    lines = _table({**summary, "min_joint_limit_margin_rad": -0.25,
                    "max_joint_velocity_ratio": 1.5, "min_obstacle_clearance_m": -0.01}
                   ).splitlines()
    flagged = {line.split("  <-- ")[1] for line in lines if "  <-- " in line}
    assert flagged == {"outside the range", "above the limit", "inside an obstacle"}
    assert any("-0.2500  <-- outside the range" in line for line in lines)
    none = _table({**summary, "max_joint_velocity_ratio": None, "velocity_limits": "none"})
    assert "- (no velocity limits)" in none
    saved = json.loads((tmp_path / "summary.json").read_text())
    assert saved["max_joint_velocity_ratio"] == summary["max_joint_velocity_ratio"] < 1.0
