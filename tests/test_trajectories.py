"""Desired paths: the motion law (17), the straight line A->B and the project's circle.

Positions against their definitions, analytic derivatives against central finite
differences, and typed errors for bad input."""

from __future__ import annotations

import math

import numpy as np
import pytest

from projik.errors import InvalidParameter
from projik.paths.trajectories import (
    CURVE_RADIUS,
    DURATION,
    POINT_A,
    POINT_B,
    CircleTrajectory,
    LinearTrajectory,
    MotionLaw,
    make_trajectory,
)

H = 1e-6  # central-difference step [s]
FD_TOL = 1e-7  # truncation ~h^2, round-off ~eps/h: both well below this
A = np.array(POINT_A)
B = np.array(POINT_B)


def _times(duration: float, seed: int, n: int = 25) -> np.ndarray:
    """Seeded instants strictly inside (0, t_f), away from the ends by more than H."""
    rng = np.random.default_rng(seed)
    return rng.uniform(10 * H, duration - 10 * H, n)


def _central(f, t: float) -> np.ndarray:
    return (np.asarray(f(t + H)) - np.asarray(f(t - H))) / (2 * H)


# ------------------------------------------------------------------------ motion law (17)
@pytest.mark.parametrize(("duration", "start", "end"),
                         [(5.0, 0.0, 1.0), (1.3, -0.4, 2.2), (2.0, 1.0, -3.0)])
def test_motion_law_is_equation_17(duration, start, end):
    law = MotionLaw(duration, start, end)
    for t in _times(duration, 1):
        s, _, _ = law(t)
        expected = start + (end - start) / math.pi * (
            math.pi * t / duration - 0.5 * math.sin(2 * math.pi * t / duration))
        assert s == pytest.approx(expected, abs=1e-14)


@pytest.mark.parametrize(("duration", "start", "end"),
                         [(5.0, 0.0, 1.0), (1.3, -0.4, 2.2), (2.0, 1.0, -3.0)])
def test_motion_law_is_rest_to_rest(duration, start, end):
    law = MotionLaw(duration, start, end)
    assert law(0.0) == (start, 0.0, 0.0)
    assert law(duration) == (end, 0.0, 0.0)
    # The formula itself (not only the held end values) tends to the rest states.
    eps = 1e-7
    span = abs(end - start)
    for t, s_end in ((eps, start), (duration - eps, end)):
        s, sdot, sddot = law(t)
        assert abs(s - s_end) <= 1e-12 * max(1.0, span)
        assert abs(sdot) <= 1e-12 * max(1.0, span)  # O(eps^2)
        assert abs(sddot) <= 1e-5 * max(1.0, span)  # O(eps)
    # Outside [0, t_f] the law holds its end values.
    assert law(-1.0) == (start, 0.0, 0.0)
    assert law(duration + 1.0) == (end, 0.0, 0.0)


def test_motion_law_derivatives_match_finite_differences():
    law = MotionLaw(5.0, -0.3, 1.7)
    for t in _times(5.0, 2):
        _, sdot, sddot = law(t)
        assert sdot == pytest.approx(_central(lambda u: law(u)[0], t), abs=FD_TOL)
        assert sddot == pytest.approx(_central(lambda u: law(u)[1], t), abs=FD_TOL)


def test_motion_law_is_monotonic_with_peak_speed_at_mid_time():
    law = MotionLaw(5.0, 0.0, 1.0)
    t = np.linspace(0.0, 5.0, 1001)
    s = np.array([law(u)[0] for u in t])
    assert np.all(np.diff(s) > 0.0)
    assert law(2.5)[0] == pytest.approx(0.5, abs=1e-15)
    # peak sdot = 2 (s_f - s_i) / t_f, at t_f / 2
    assert law(2.5)[1] == pytest.approx(0.4, abs=1e-15)
    assert max(law(u)[1] for u in t) == pytest.approx(0.4, abs=1e-15)


# -------------------------------------------------------------------------- linear path
def test_linear_default_is_the_papers_line():
    line = make_trajectory("linear")
    assert isinstance(line, LinearTrajectory)
    assert line.duration == DURATION == 5.0
    np.testing.assert_array_equal(line.start, [0.52, -0.26, 0.28])
    np.testing.assert_array_equal(line.end, [0.52, 0.26, 0.478])


@pytest.mark.parametrize(("start", "end", "duration"),
                         [(POINT_A, POINT_B, 5.0), ((0.1, 0.2, 0.3), (-0.4, 0.5, 0.9), 1.5)])
def test_linear_path_ends_and_is_straight(start, end, duration):
    line = LinearTrajectory(start, end, duration)
    start, end = np.array(start), np.array(end)
    x0, v0, a0 = line.sample(0.0)
    x1, v1, a1 = line.sample(duration)
    np.testing.assert_allclose(x0, start, atol=1e-15)
    np.testing.assert_allclose(x1, end, atol=1e-15)
    for v in (v0, a0, v1, a1):
        np.testing.assert_array_equal(v, np.zeros(3))
    direction = (end - start) / np.linalg.norm(end - start)
    length = np.linalg.norm(end - start)
    for t in _times(duration, 3):
        x, xdot, xddot = line.sample(t)
        along = (x - start) @ direction
        # collinear: no component off the line A->B, and between A and B
        assert np.linalg.norm((x - start) - along * direction) <= 1e-15
        assert -1e-15 <= along <= length + 1e-15
        # velocity and acceleration along the line too
        assert np.linalg.norm(np.cross(xdot, direction)) <= 1e-15
        assert np.linalg.norm(np.cross(xddot, direction)) <= 1e-14
    points = line.points(50)
    assert points.shape == (50, 3)
    np.testing.assert_allclose(points[0], start, atol=1e-15)
    np.testing.assert_allclose(points[-1], end, atol=1e-15)


def test_linear_derivatives_match_finite_differences():
    line = make_trajectory("linear")
    for t in _times(line.duration, 4):
        _, xdot, xddot = line.sample(t)
        np.testing.assert_allclose(xdot, _central(lambda u: line.sample(u)[0], t), atol=FD_TOL)
        np.testing.assert_allclose(xddot, _central(lambda u: line.sample(u)[1], t), atol=FD_TOL)


# ------------------------------------------------------------------------------ circle
def test_circle_default_geometry():
    circle = make_trajectory("curve")
    assert isinstance(circle, CircleTrajectory)
    assert circle.radius == CURVE_RADIUS == 0.15
    centre = 0.5 * (A + B)
    np.testing.assert_allclose(circle.centre, centre, atol=1e-15)
    ts = np.concatenate(([0.0, circle.duration], _times(circle.duration, 5, 100)))
    for t in ts:
        x, xdot, _ = circle.sample(t)
        assert np.linalg.norm(x - centre) == pytest.approx(0.15, abs=1e-15)
        assert x[0] == pytest.approx(0.52, abs=1e-15)  # in the plane x = 0.52 m
        assert abs(xdot[0]) <= 1e-15
        assert abs(xdot @ (x - centre)) <= 1e-15  # tangent
    # closed and at rest at both ends
    x0, v0, a0 = circle.sample(0.0)
    x1, v1, a1 = circle.sample(circle.duration)
    np.testing.assert_allclose(x0, x1, atol=1e-15)
    for v in (v0, a0, v1, a1):
        np.testing.assert_allclose(v, np.zeros(3), atol=1e-15)
    # it goes once round: the samples cover every direction from the centre
    angles = np.array([math.atan2(*(circle.sample(t)[0] - centre)[[2, 1]])
                       for t in np.linspace(0.0, circle.duration, 721)])
    assert np.ptp(np.unwrap(angles)) == pytest.approx(2 * math.pi, abs=1e-12)


def test_circle_derivatives_match_finite_differences():
    circle = make_trajectory("curve", duration=3.0, radius=0.2)
    for t in _times(circle.duration, 6):
        _, xdot, xddot = circle.sample(t)
        np.testing.assert_allclose(xdot, _central(lambda u: circle.sample(u)[0], t),
                                   atol=FD_TOL)
        np.testing.assert_allclose(xddot, _central(lambda u: circle.sample(u)[1], t),
                                   atol=FD_TOL)


def test_circle_with_another_normal_stays_in_its_plane():
    normal = np.array([1.0, 2.0, 2.0]) / 3.0
    centre = np.array([0.3, -0.1, 0.5])
    circle = CircleTrajectory(centre, 0.1, 2.0, normal=normal)
    for t in _times(2.0, 7):
        x, xdot, xddot = circle.sample(t)
        assert abs((x - centre) @ normal) <= 1e-15
        assert np.linalg.norm(x - centre) == pytest.approx(0.1, abs=1e-15)
        np.testing.assert_allclose(xdot, _central(lambda u: circle.sample(u)[0], t),
                                   atol=FD_TOL)


# ------------------------------------------------------------------------- bad input
@pytest.mark.parametrize("duration", [-1.0, 0.0, math.nan, math.inf])
def test_bad_duration_is_rejected(duration):
    with pytest.raises(InvalidParameter, match="duration must be a positive"):
        make_trajectory("linear", duration=duration)
    with pytest.raises(InvalidParameter, match="duration must be a positive"):
        make_trajectory("curve", duration=duration)


@pytest.mark.parametrize("point", [(math.nan, 0.0, 0.3), (0.1, math.inf, 0.2), (0.1, 0.2)])
def test_bad_point_is_rejected(point):
    with pytest.raises(InvalidParameter, match="start must be 3 finite numbers"):
        make_trajectory("linear", start=point)
    with pytest.raises(InvalidParameter, match="end must be 3 finite numbers"):
        make_trajectory("linear", end=point)
    with pytest.raises(InvalidParameter, match="centre must be 3 finite numbers"):
        make_trajectory("curve", centre=point)


@pytest.mark.parametrize("radius", [-0.1, 0.0, math.nan])
def test_bad_radius_is_rejected(radius):
    with pytest.raises(InvalidParameter, match="radius must be a positive"):
        make_trajectory("curve", radius=radius)


def test_unknown_trajectory_lists_the_choices():
    with pytest.raises(InvalidParameter, match=r"unknown trajectory 'spiral'.*linear, curve"):
        make_trajectory("spiral")


# ------------------------------------------------------------- vectorized sampling
def _sample_times(duration: float) -> np.ndarray:
    # the tracking loop samples the whole grid at once: ends, beyond the ends, and inside
    return np.concatenate(([-0.5, 0.0, duration, duration + 0.5],
                           np.linspace(0.0, duration, 101), _times(duration, 8)))


def test_motion_law_many_matches_the_scalar_law():
    law = MotionLaw(2.5, -1.0, 3.0)
    t = _sample_times(2.5)
    s, sdot, sddot = law.many(t)
    assert s.shape == sdot.shape == sddot.shape == t.shape
    expected = np.array([law(float(u)) for u in t])
    np.testing.assert_allclose(s, expected[:, 0], rtol=0, atol=1e-15)
    np.testing.assert_allclose(sdot, expected[:, 1], rtol=0, atol=1e-15)
    np.testing.assert_allclose(sddot, expected[:, 2], rtol=0, atol=1e-15)


@pytest.mark.parametrize("name", ["linear", "curve"])
def test_sample_many_matches_sample(name):
    trajectory = make_trajectory(name, duration=2.0)
    t = _sample_times(2.0)
    x, xdot, xddot = trajectory.sample_many(t)
    assert x.shape == xdot.shape == xddot.shape == (len(t), 3)
    for k, u in enumerate(t):
        ex, ev, ea = trajectory.sample(float(u))
        np.testing.assert_allclose(x[k], ex, rtol=0, atol=1e-15)
        np.testing.assert_allclose(xdot[k], ev, rtol=0, atol=1e-15)
        np.testing.assert_allclose(xddot[k], ea, rtol=0, atol=1e-15)
