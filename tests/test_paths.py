"""The line and the circle as paths of Target objects, turning the tool (``rotate``) once
anchored to a start orientation: velocities and accelerations, linear and angular, against
central finite differences of the position and of the rotation (Pinocchio's log3), the
vectorized ``targets`` against ``target``, and the semantics of ``anchored``."""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest

from projik.errors import InvalidParameter
from projik.paths.targets import Path, Target, anchor, sample_targets
from projik.paths.trajectories import (
    AnchoredPath,
    CircleTrajectory,
    LinearTrajectory,
    make_trajectory,
)

H = 1e-5  # central-difference step [s]
R_START = pin.exp3(np.array([0.3, -1.1, 0.7]))  # an arbitrary start orientation


def _times(duration: float, seed: int, n: int = 20) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.concatenate((rng.uniform(2 * H, duration - 2 * H, n),
                           [2 * H, duration - 2 * H, 0.5 * duration]))


def _finite_differences(path, t: float):
    """Central differences at ``t``: linear and angular velocity (world: log3 of
    R(t+h) R(t-h)^T), and the derivative of the target's own twist."""
    plus, minus = path.target(t + H), path.target(t - H)
    v = (plus.position - minus.position) / (2 * H)
    if plus.rotation is None:
        w = np.zeros(3)
    else:
        w = pin.log3(plus.rotation @ minus.rotation.T) / (2 * H)
    acc = (plus.velocity - minus.velocity) / (2 * H)
    return np.concatenate((v, w)), acc


def _paths():
    return {
        "line": make_trajectory("linear", duration=2.0),
        "line-rotate": make_trajectory("linear", duration=2.0, rotate=(0.0, 0.0, 1.0)),
        "circle": make_trajectory("curve", duration=3.0),
        "circle-rotate": make_trajectory("curve", duration=3.0, rotate=(0.5, 0.0, 0.0)),
        "line-big-turn": LinearTrajectory((0.1, 0.2, 0.3), (0.4, -0.2, 0.5), 1.5,
                                          rotate=(2.0, -2.5, 1.5)),
    }


PATHS = _paths()


@pytest.mark.parametrize("name", list(PATHS))
@pytest.mark.parametrize("anchored", [False, True])
def test_twist_and_acceleration_match_finite_differences(name, anchored):
    path = PATHS[name].anchored(R_START) if anchored else PATHS[name]
    worst_v = worst_a = 0.0
    for t in _times(path.duration, 1):
        target = path.target(t)
        fd_v, fd_a = _finite_differences(path, t)
        worst_v = max(worst_v, float(np.max(np.abs(target.velocity - fd_v))))
        worst_a = max(worst_a, float(np.max(np.abs(target.acceleration - fd_a))))
    # truncation ~h^2 |x'''| ~ 1e-9, round-off ~eps/h ~ 1e-11; a wrong factor gives > 1e-2
    assert worst_v <= 1e-8
    assert worst_a <= 1e-7


@pytest.mark.parametrize("name", list(PATHS))
def test_targets_equal_target(name):
    """The vectorized sampling (Rodrigues about a fixed axis) against the scalar one
    (Pinocchio's exp3), at the ends, beyond them and inside."""
    for path in (PATHS[name], PATHS[name].anchored(R_START)):
        times = np.concatenate(([-0.5, 0.0, path.duration, path.duration + 0.5],
                                _times(path.duration, 2)))
        many = path.targets(times)
        assert len(many) == len(times)
        for t, got in zip(times, many, strict=True):
            want = path.target(float(t))
            np.testing.assert_allclose(got.position, want.position, rtol=0, atol=1e-15)
            np.testing.assert_allclose(got.velocity, want.velocity, rtol=0, atol=1e-15)
            np.testing.assert_allclose(got.acceleration, want.acceleration, rtol=0,
                                       atol=1e-14)
            if want.rotation is None:
                assert got.rotation is None
            else:
                np.testing.assert_allclose(got.rotation, want.rotation, rtol=0, atol=1e-15)
            # the fast constructor's arrays are read-only, like a checked Target's
            assert not got.position.flags.writeable and not got.velocity.flags.writeable
        # sample_targets uses the vectorized method
        assert sample_targets(path, times[:3])[1].position.tolist() == many[1].position.tolist()


@pytest.mark.parametrize("name", ["line-rotate", "circle-rotate", "line-big-turn"])
def test_rotation_follows_the_motion_law(name):
    path = PATHS[name]
    r = path.rotate
    anchored = path.anchored(R_START)
    # rest to rest: at the start R_start, at the end Exp(r) R_start, no angular motion
    first, last = anchored.target(0.0), anchored.target(path.duration)
    np.testing.assert_allclose(first.rotation, R_START, rtol=0, atol=1e-15)
    np.testing.assert_allclose(last.rotation, pin.exp3(r) @ R_START, rtol=0, atol=1e-14)
    for target in (first, last):
        np.testing.assert_array_equal(target.velocity, np.zeros(6))
        np.testing.assert_array_equal(target.acceleration, np.zeros(6))
    # half-way in time the law (17) is half-way: R = Exp(r / 2) R_start, and the angular
    # speed peaks at 2 |r| / t_f about the fixed axis r
    mid = anchored.target(path.duration / 2)
    np.testing.assert_allclose(mid.rotation, pin.exp3(0.5 * r) @ R_START, rtol=0, atol=1e-14)
    np.testing.assert_allclose(mid.angular_velocity, 2 * r / path.duration, rtol=0,
                               atol=1e-14)
    for t in _times(path.duration, 3):
        w = anchored.target(t).angular_velocity
        assert np.linalg.norm(np.cross(w, r)) <= 1e-14
        assert w @ r >= 0.0


def test_positions_do_not_depend_on_the_rotation():
    for name in ("line-rotate", "circle-rotate"):
        path = PATHS[name]
        anchored = path.anchored(R_START)
        plain = make_trajectory("linear" if name.startswith("line") else "curve",
                                duration=path.duration)
        for t in _times(path.duration, 4):
            a, b = anchored.target(t), plain.target(t)
            np.testing.assert_array_equal(a.position, b.position)
            np.testing.assert_array_equal(a.linear_velocity, b.linear_velocity)
            np.testing.assert_array_equal(a.linear_acceleration, b.linear_acceleration)
        # and the Trajectory interface of the anchored path is the base path's
        t = np.array([0.3, 1.7])
        for got, want in zip(anchored.sample_many(t), plain.sample_many(t), strict=True):
            np.testing.assert_array_equal(got, want)
        np.testing.assert_array_equal(anchored.points(7), plain.points(7))


def test_anchored_semantics():
    line = make_trajectory("linear", duration=1.0)
    turning = make_trajectory("linear", duration=1.0, rotate=(0.0, 0.2, 0.0))
    # before anchoring: position targets, no angular motion (even when the path turns)
    for path in (line, turning):
        target = path.target(0.4)
        assert target.rotation is None and not target.is_pose
        np.testing.assert_array_equal(target.angular_velocity, np.zeros(3))
    # a path without rotate holds R_start
    held = line.anchored(R_START)
    assert isinstance(held, AnchoredPath) and held.rotate is None
    for t in (0.0, 0.3, 1.0):
        target = held.target(t)
        np.testing.assert_array_equal(target.rotation, R_START)
        np.testing.assert_array_equal(target.angular_velocity, np.zeros(3))
        np.testing.assert_array_equal(target.angular_acceleration, np.zeros(3))
    # a turning path turns from R_start; an anchored path is absolute: anchored() is itself
    turned = turning.anchored(R_START)
    assert turned.anchored(np.eye(3)) is turned
    assert anchor(turned, np.eye(3)) is turned
    assert not np.allclose(turned.target(0.5).rotation, R_START)
    assert turned.name == "linear" and turned.duration == 1.0
    # the Path protocol and the anchor() helper on a user path without anchored()
    assert isinstance(turned, Path) and isinstance(line, Path)

    class Still:
        duration = 1.0

        def target(self, t):
            return Target([0.5, 0.0, 0.4])

    still = Still()
    assert anchor(still, R_START) is still
    assert sample_targets(still, np.array([0.0, 0.5]))[1].position.tolist() == [0.5, 0.0, 0.4]


def test_anchored_refuses_a_non_rotation():
    line = make_trajectory("linear", rotate=(0.0, 0.0, 1.0))
    for bad in (np.eye(3) * 2.0, np.ones((3, 3)), np.eye(2), np.diag([1.0, 1.0, -1.0])):
        with pytest.raises(InvalidParameter, match="rotation"):
            line.anchored(bad)


@pytest.mark.parametrize("rotate", [(0.0, 1.0), (math.nan, 0.0, 0.0), "x", (0, 0, math.inf)])
def test_bad_rotate_is_rejected(rotate):
    with pytest.raises(InvalidParameter, match="rotate must be a rotation vector"):
        LinearTrajectory(rotate=rotate)
    with pytest.raises(InvalidParameter, match="rotate must be a rotation vector"):
        CircleTrajectory(rotate=rotate)


def test_zero_rotate_holds_the_start_orientation():
    path = make_trajectory("curve", duration=1.0, rotate=(0.0, 0.0, 0.0)).anchored(R_START)
    for target in path.targets(np.linspace(0.0, 1.0, 5)):
        np.testing.assert_allclose(target.rotation, R_START, rtol=0, atol=1e-15)
        np.testing.assert_array_equal(target.angular_velocity, np.zeros(3))
