"""Retiming (projik.paths.retiming): the time warp by hand, the retimed path's derivatives against
finite differences (Trajectory and Path interfaces, linear and angular parts), toppra's
timing of the paper's line in 0.4 s within the velocity (and acceleration) limits, and
``--retime`` through run_trajectory.py."""

from __future__ import annotations

import json
import math
import re
from dataclasses import replace

import numpy as np
import pinocchio as pin
import pytest
from scipy.interpolate import CubicSpline
from script_helpers import REPO, run_trajectory

from projik.errors import RetimingError
from projik.model.description import load_description
from projik.model.loading import bundled_robot_file
from projik.model.robot import Robot
from projik.paths.retiming import (
    RATIO_TOLERANCE,
    RetimedPath,
    TimeWarp,
    retime,
    retime_and_track,
    warp_from_parameterization,
)
from projik.paths.targets import Target
from projik.paths.trajectories import CircleTrajectory, LinearTrajectory
from projik.report.limits import velocity_report
from projik.solve.objectives import make_objective
from projik.solve.tracking import TrackingConfig, track

EXACT = 1e-12


# -------------------------------------------------------------------------- the warp
def test_warp_by_hand():
    # constant path speed 2 over s in [0, 1]: t = s / 2
    w = warp_from_parameterization([0.0, 0.5, 1.0], [2.0, 2.0, 2.0])
    np.testing.assert_allclose(w.t, [0.0, 0.25, 0.5])
    tau, td, tdd = w(np.array([0.1, 0.4]))
    np.testing.assert_allclose(tau, [0.2, 0.8])
    np.testing.assert_allclose(td, [2.0, 2.0])
    np.testing.assert_allclose(tdd, [0.0, 0.0])
    # from rest to sdot = 2 over s in [0, 1]: sdot^2 = 4 s, so s = t^2 (t = 1 at s = 1)
    w = warp_from_parameterization([0.0, 1.0], [0.0, 2.0])
    np.testing.assert_allclose(w.t, [0.0, 1.0])
    tau, td, tdd = w(np.array([0.3, 0.7, 2.0]))
    np.testing.assert_allclose(tau, [0.09, 0.49, 1.0])  # clamped after the end
    np.testing.assert_allclose(td, [0.6, 1.4, 2.0])
    np.testing.assert_allclose(tdd, [2.0, 2.0, 2.0])
    with pytest.raises(RetimingError, match="zero path speed"):
        warp_from_parameterization([0.0, 1.0, 2.0], [1.0, 0.0, 0.0])


def _wavy_warp(duration: float) -> TimeWarp:
    """A warp with a varying path speed (between 0.5 and 1.5) over a path of ``duration``."""
    ss = np.linspace(0.0, duration, 41)
    sd = 1.0 + 0.5 * np.sin(2 * math.pi * ss / duration)
    return warp_from_parameterization(ss, sd)


def _inside_intervals(warp: TimeWarp, count: int) -> np.ndarray:
    """Times at the middle of grid intervals (the warp's acceleration jumps at the knots)."""
    mids = 0.5 * (warp.t[1:] + warp.t[:-1])
    return mids[np.linspace(1, len(mids) - 2, count).astype(int)]


@pytest.mark.parametrize("path", [LinearTrajectory(duration=2.0),
                                  CircleTrajectory(duration=2.0)], ids=["line", "circle"])
def test_retimed_trajectory_derivatives_against_finite_differences(path):
    warp = _wavy_warp(path.duration)
    retimed = RetimedPath(path, warp)
    assert retimed.duration == pytest.approx(warp.t[-1])
    assert retimed.original_duration == path.duration and retimed.name == path.name
    t = _inside_intervals(warp, 9)
    h = 1e-6
    x, v, a = retimed.sample_many(t)
    xp, vp, _ = retimed.sample_many(t + h)
    xm, vm, _ = retimed.sample_many(t - h)
    np.testing.assert_allclose((xp - xm) / (2 * h), v, atol=1e-7)
    np.testing.assert_allclose((vp - vm) / (2 * h), a, atol=2e-5)
    # the same points as the original path, at the warped times
    tau = warp(t)[0]
    np.testing.assert_allclose(x, path.sample_many(tau)[0], atol=1e-15)
    one = retimed.sample(float(t[3]))
    np.testing.assert_allclose(one[1], v[3], atol=1e-15)
    # the Path protocol answers with the same numbers
    target = retimed.target(float(t[3]))
    np.testing.assert_allclose(target.position, x[3], atol=1e-15)
    np.testing.assert_allclose(target.linear_velocity, v[3], atol=1e-15)
    np.testing.assert_allclose(target.linear_acceleration, a[3], atol=1e-12)


class _Spinning:
    """A Path (target() only): a small circle in x-y with the frame turning about z by
    theta(t) = 0.8 sin(t), and about x by 0.3 t^2: twist and acceleration exact."""

    duration = 2.0

    def target(self, t):
        c, s = math.cos(t), math.sin(t)
        p = [0.5 + 0.05 * c, 0.05 * s, 0.4]
        v = [-0.05 * s, 0.05 * c, 0.0]
        a = [-0.05 * c, -0.05 * s, 0.0]
        th, thd, thdd = 0.8 * s, 0.8 * c, -0.8 * s
        R = pin.utils.rotate("z", th)
        # world angular velocity of Rz(th) Rx(ph): thd z + ph_dot Rz(th) x
        ph, phd, phdd = 0.3 * t * t, 0.6 * t, 0.6
        Rx = pin.utils.rotate("x", ph)
        ex = R @ np.array([1.0, 0.0, 0.0])
        w = thd * np.array([0.0, 0.0, 1.0]) + phd * ex
        dex = np.cross(thd * np.array([0.0, 0.0, 1.0]), ex)
        alpha = thdd * np.array([0.0, 0.0, 1.0]) + phdd * ex + phd * dex
        return Target(p, R @ Rx, np.concatenate((v, w)), np.concatenate((a, alpha)))


def test_retimed_path_angular_parts_against_finite_differences():
    path = _Spinning()
    warp = _wavy_warp(path.duration)
    retimed = RetimedPath(path, warp)
    h = 1e-6
    for t in _inside_intervals(warp, 5):
        g, gp, gm = retimed.target(t), retimed.target(t + h), retimed.target(t - h)
        # omega: log3(R(t+h) R(t-h)^T) / 2h in world axes
        omega = pin.log3(gp.rotation @ gm.rotation.T) / (2 * h)
        np.testing.assert_allclose(omega, g.angular_velocity, atol=1e-6)
        np.testing.assert_allclose((gp.position - gm.position) / (2 * h), g.linear_velocity,
                                   atol=1e-8)
        np.testing.assert_allclose((gp.velocity - gm.velocity) / (2 * h), g.acceleration,
                                   atol=1e-5)
        tau, td, _ = warp(np.array([t]))
        np.testing.assert_allclose(g.rotation, path.target(float(tau[0])).rotation, atol=1e-15)
        np.testing.assert_allclose(g.angular_velocity,
                                   path.target(float(tau[0])).angular_velocity * td[0],
                                   atol=1e-15)
    # without sample_many, the Trajectory interface is served from target()
    x, v, _ = retimed.sample_many(np.array([0.5]))
    np.testing.assert_allclose(v[0], retimed.target(0.5).linear_velocity, atol=1e-15)


# ----------------------------------------------------------------- the line in 0.4 s
@pytest.fixture(scope="module")
def fast_line(cobot7):
    path = LinearTrajectory(duration=0.4)
    config = TrackingConfig(dt=1e-3, limits="ranges")  # the speeds only reported
    geometric = track(cobot7, path, config, make_objective("manipulability", cobot7))
    return path, config, geometric


def test_the_fast_line_exceeds_the_velocity_limits(cobot7, fast_line):
    _, _, geometric = fast_line
    r = velocity_report(geometric.history.t, geometric.history.qdot, cobot7)
    assert r.max_joint_velocity_ratio > 2.0 and r.exceeding


def _joint_path(geometric):
    return CubicSpline(geometric.history.t, geometric.history.q, bc_type="clamped")


def test_retimed_joint_path_within_the_limits(cobot7, fast_line):
    path, _, geometric = fast_line
    retimed = retime(cobot7, path, geometric.history.t, geometric.history.q, margin=0.97)
    q = _joint_path(geometric)
    t = np.linspace(0.0, retimed.duration, 20001)
    tau, td, _ = retimed.warp(t)
    ratio = np.abs(q(tau, 1) * td[:, None]) / cobot7.velocity_limit
    assert ratio.max() <= 0.97 * (1 + 0.01)  # toppra checks its grid; between, 1 % more
    assert ratio.max() >= 0.95  # and it is time-optimal: some joint runs at the limit
    # rest to rest: the arm starts and stops at rest
    v = retimed.sample_many(np.array([0.0, retimed.duration]))[1]
    np.testing.assert_allclose(v, 0.0, atol=1e-12)
    assert retimed.duration > path.duration


def test_retiming_keeps_the_acceleration_limits(cobot7, fast_line):
    path, _, geometric = fast_line
    limit = np.full(cobot7.dof, 10.0)  # [rad/s^2]
    robot = Robot.from_description(replace(
        load_description(bundled_robot_file("cobot7")),
        joints=tuple(replace(j, acceleration=10.0) for j in
                     load_description(bundled_robot_file("cobot7")).joints)))
    np.testing.assert_array_equal(robot.acceleration_limit, limit)
    free = retime(cobot7, path, geometric.history.t, geometric.history.q)
    bounded = retime(robot, path, geometric.history.t, geometric.history.q)
    assert bounded.duration > free.duration
    q = _joint_path(geometric)
    t = np.linspace(0.0, bounded.duration, 40001)
    tau, td, tdd = bounded.warp(t)
    qdd = q(tau, 2) * (td * td)[:, None] + q(tau, 1) * tdd[:, None]
    assert np.abs(qdd).max() <= 10.0  # the margin covers what happens between grid points
    ratio = np.abs(q(tau, 1) * td[:, None]) / cobot7.velocity_limit
    assert ratio.max() <= 0.97 * 1.01


@pytest.mark.parametrize("level", ["velocity", "acceleration"])
def test_retime_and_track_the_fast_line(cobot7, fast_line, level):
    path, config, _ = fast_line
    config = replace(config, level=level)

    def track_path(p):
        return track(cobot7, p, config, make_objective("manipulability", cobot7))

    run = retime_and_track(cobot7, path, track_path)
    h = run.result.history
    assert run.result.status == "ok"
    assert h.t[-1] == pytest.approx(run.path.duration)
    assert run.path.duration > path.duration
    assert run.max_joint_velocity_ratio <= 1.0 + RATIO_TOLERANCE
    assert velocity_report(h.t, h.qdot, cobot7, q=h.q).max_joint_velocity_ratio == \
        run.max_joint_velocity_ratio
    assert h.position_error_norm.max() <= EXACT
    # the retimed run follows the same geometric path: its points lie on the segment A-B
    a, b = path.start, path.end
    s = (h.x - a) @ (b - a) / ((b - a) @ (b - a))
    np.testing.assert_allclose(a + s[:, None] * (b - a), h.x, atol=EXACT)
    assert np.all(np.diff(s) >= -EXACT)


def test_retimed_run_is_checked_on_its_recorded_motion_too(cobot7, fast_line):
    """A retimed run whose commands stay within the limits but whose recorded q jumps (as a
    projection can move q by more than qdot*dt) is not accepted as within the limits."""
    path, config, _ = fast_line
    passes = []

    def track_path(p):
        result = track(cobot7, p, config, make_objective("manipulability", cobot7))
        passes.append(result)
        if len(passes) > 1:  # the retimed passes: one sample of q moved by 0.01 rad
            k = len(result.history) // 2
            result.history.q[k:, 0] += 0.01
        return result

    with pytest.raises(RetimingError, match="no retimed run stayed within"):
        retime_and_track(cobot7, path, track_path)
    h = passes[-1].history
    assert np.abs(h.qdot[:, 0]).max() <= cobot7.velocity_limit[0] * (1 + RATIO_TOLERANCE)


def test_retiming_refuses_what_it_cannot_do(cobot7):
    far = LinearTrajectory(end=(3.0, 0.0, 0.0), duration=1.0)
    config = TrackingConfig(dt=0.01)
    with pytest.raises(RetimingError, match="geometric pass stopped"):
        retime_and_track(cobot7, far, lambda p: track(cobot7, p, config))
    with pytest.raises(RetimingError, match="margin"):
        retime(cobot7, far, [0.0, 1.0], np.zeros((2, 7)), margin=1.5)
    with pytest.raises(RetimingError, match="non-finite"):
        retime(cobot7, far, [0.0, 1.0], np.full((2, 7), np.nan))


# ------------------------------------------------------------------------------ the CLI
def test_cli_warns_on_the_fast_line_and_retime_fixes_it(tmp_path):
    fast = run_trajectory("--duration", "0.4", "--limits", "ranges", "--no-plots",
                          "--no-html", "--out", str(tmp_path / "fast"), cwd=tmp_path)
    assert fast.returncode == 0, fast.stderr
    lines = [line for line in fast.stderr.splitlines() if line.strip()]
    assert len(lines) == 1, fast.stderr
    summary = json.loads((tmp_path / "fast" / "summary.json").read_text())
    assert summary["max_joint_velocity_ratio"] > 2.0
    assert lines[0] == (f"warning: joint '{summary['velocity_limit_joint']}' reaches "
                        f"{summary['max_joint_velocity_ratio']:.3g} x its velocity limit "
                        f"({summary['velocity_limit_rad_s']:.3g} rad/s) at t = "
                        f"{summary['velocity_limit_time_s']:.3f} s")
    assert "<-- above the limit" in fast.stdout

    slow = run_trajectory("--duration", "0.4", "--retime", "--no-plots", "--no-html", "--out",
                          str(tmp_path / "retimed"), cwd=tmp_path)
    assert slow.returncode == 0, slow.stderr
    assert slow.stderr.strip() == ""
    summary = json.loads((tmp_path / "retimed" / "summary.json").read_text())
    assert summary["original_duration_s"] == 0.4
    assert summary["retimed_duration_s"] > 0.4
    assert summary["final_time_s"] == pytest.approx(summary["retimed_duration_s"])
    assert summary["max_joint_velocity_ratio"] <= 1.0 + RATIO_TOLERANCE
    assert summary["max_position_error_m"] <= EXACT
    assert summary["stop_reason"] is None and summary["velocity_crossings"] == []
    assert f"{summary['retimed_duration_s']:.4f} (path: 0.4)" in slow.stdout


def test_cli_retime_without_velocity_limits_is_refused(tmp_path):
    urdf = tmp_path / "no_limits.urdf"
    text = (REPO / "robots" / "cobot7.urdf").read_text()
    urdf.write_text(re.sub(r'velocity="[^"]*"', 'velocity="0"', text))
    out = tmp_path / "out"
    proc = run_trajectory("--robot", str(urdf), "--ee", "ee", "--retime", "--out", str(out),
                          cwd=tmp_path)
    assert proc.returncode == 2
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: "), proc.stderr
    assert "no velocity limits" in lines[0]
    assert not out.exists() and proc.stdout == ""


def test_cli_retime_of_a_path_the_arm_cannot_follow(tmp_path):
    """The geometric pass stops: that run is written and reported (exit 1), not retimed."""
    out = tmp_path / "out"
    proc = run_trajectory("--end", "3,0,0", "--retime", "--dt", "0.01", "--no-plots", "--no-html",
                          "--out", str(out), cwd=tmp_path)
    assert proc.returncode == 1, proc.stderr
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert lines[-1].startswith("error: ") and "out of reach" in lines[-1]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["retimed_duration_s"] is None and summary["original_duration_s"] == 5.0
    assert summary["stop_reason"] == "unreachable"
    assert 0.0 < summary["stop_time_s"] < 5.0


def test_anchoring_passes_through_the_warp():
    class Anchorable(LinearTrajectory):
        def anchored(self, rotation):
            self.anchored_at = rotation
            return _Spinning()

    base = Anchorable(duration=2.0)
    warp = _wavy_warp(2.0)
    R = pin.utils.rotate("y", 0.3)
    anchored = RetimedPath(base, warp).anchored(R)
    assert isinstance(anchored, RetimedPath) and anchored.warp is warp
    np.testing.assert_array_equal(base.anchored_at, R)
    tau = warp(np.array([0.7]))[0][0]
    np.testing.assert_allclose(anchored.target(0.7).rotation, _Spinning().target(tau).rotation)
    plain = RetimedPath(_Spinning(), warp)
    assert plain.anchored(R) is plain  # nothing to anchor
