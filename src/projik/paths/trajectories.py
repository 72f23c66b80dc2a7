"""Desired end-effector paths: the motion law (17) on a straight line or a circle.

Every trajectory answers :meth:`Trajectory.sample` with the desired position
:math:`x_d(t)` [m], velocity :math:`\\dot x_d(t)` [m/s] and acceleration
:math:`\\ddot x_d(t)` [m/s^2], exactly (analytic derivatives, no finite differences).

Every trajectory is also a :class:`~projik.paths.targets.Path`: :meth:`Trajectory.target` and
:meth:`Trajectory.targets` give :class:`~projik.paths.targets.Target` objects. The line and the
circle can turn the tool (``rotate``, a rotation vector [rad] in world axes applied with
the same law (17)); since the turn starts from the tool's orientation at the start posture,
which only the tracker knows, such a path gives its rotations once anchored:
``path.anchored(R_start)`` (see :class:`AnchoredPath`). Waypoint files are in
:mod:`projik.paths.waypoints`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from ..errors import InvalidParameter
from .targets import Target, as_rotation, make_targets, skew

TRAJECTORIES = ("linear", "curve")

#: The paper's picking points A and B [m] and duration [s] (section 3).
POINT_A = (0.52, -0.26, 0.28)
POINT_B = (0.52, 0.26, 0.478)
DURATION = 5.0
#: The project's circle (docs/paper-notes.md): radius [m], in the plane x = 0.52 m, centred
#: between A and B.
CURVE_RADIUS = 0.15


@dataclass(frozen=True)
class MotionLaw:
    """The motion law (17): ``s(t) = s_i + (s_f - s_i)/pi (pi t/t_f - 1/2 sin(2 pi t/t_f))``.

    Rest-to-rest: :math:`\\dot s(0) = \\dot s(t_f) = 0` and :math:`\\ddot s(0) = \\ddot s(t_f) = 0`.
    Outside ``[0, t_f]`` the law holds its end values.

    Attributes:
        duration: :math:`t_f` [s].
        start: :math:`s_i`. end: :math:`s_f` (any unit).
    """

    duration: float
    start: float = 0.0
    end: float = 1.0

    def __call__(self, t: float) -> tuple[float, float, float]:
        """``(s, sdot, sddot)`` at time ``t`` [s]."""
        tf = self.duration
        span = self.end - self.start
        if t <= 0.0:
            return self.start, 0.0, 0.0
        if t >= tf:
            return self.end, 0.0, 0.0
        w = 2.0 * math.pi / tf
        s = self.start + span / math.pi * (math.pi * t / tf - 0.5 * math.sin(w * t))
        sdot = span / tf * (1.0 - math.cos(w * t))
        sddot = span / tf * w * math.sin(w * t)
        return s, sdot, sddot

    def many(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Vectorized :meth:`__call__` over an array of times [s]."""
        tf = self.duration
        span = self.end - self.start
        tc = np.clip(np.asarray(t, dtype=float), 0.0, tf)
        w = 2.0 * math.pi / tf
        s = self.start + span / math.pi * (math.pi * tc / tf - 0.5 * np.sin(w * tc))
        inside = (t > 0.0) & (t < tf)
        sdot = np.where(inside, span / tf * (1.0 - np.cos(w * tc)), 0.0)
        sddot = np.where(inside, span / tf * w * np.sin(w * tc), 0.0)
        return s, sdot, sddot


def _vector(value, name: str) -> np.ndarray:
    v = np.asarray(value, dtype=float)
    if v.shape != (3,) or not np.all(np.isfinite(v)):
        raise InvalidParameter(f"{name} must be 3 finite numbers [m], got {value!r}")
    return v


def _rotate(value) -> np.ndarray | None:
    if value is None:
        return None
    try:
        r = np.array(value, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        r = np.empty(0)
    if r.shape != (3,) or not np.all(np.isfinite(r)):
        raise InvalidParameter(f"rotate must be a rotation vector of 3 finite numbers [rad], "
                               f"got {value!r}")
    r.flags.writeable = False
    return r


def _duration(value: float) -> float:
    if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0.0):
        raise InvalidParameter(f"duration must be a positive number of seconds, got {value!r}")
    return float(value)


# ------------------------------------------------------------------ shared helpers
_ZERO3 = np.zeros(3)
_ZERO3.flags.writeable = False


def _turn_many(rotation: np.ndarray, rotate: np.ndarray, s: np.ndarray) -> np.ndarray:
    """``Exp(s_k rotate) @ rotation`` for every ``s_k`` of ``s`` (N,): (N, 3, 3), by
    Rodrigues' formula about the fixed axis of ``rotate`` [rad]."""
    theta = float(np.linalg.norm(rotate))
    if theta == 0.0:
        return np.repeat(rotation[None], len(s), axis=0)
    K = skew(rotate / theta)
    KR = K @ rotation
    K2R = K @ KR
    angle = np.asarray(s, dtype=float) * theta
    return (rotation + np.sin(angle)[:, None, None] * KR
            + (1.0 - np.cos(angle))[:, None, None] * K2R)


def _one_target(x, rotation, v6, a6) -> Target:
    """A target from arrays this module made (finite, a proper rotation or ``None``):
    read-only copies through the trusted constructor, without the checks of ``Target``."""
    arrays = [np.array(x, dtype=float), v6, a6]
    if rotation is not None:
        rotation = np.array(rotation, dtype=float)
        arrays.append(rotation)
    for arr in arrays:
        arr.flags.writeable = False
    return Target.from_arrays(arrays[0], rotation, v6, a6)


class Trajectory:
    """Base class: a desired end-effector position as a function of time."""

    name: str = "trajectory"
    duration: float

    def sample(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(x_d, xdot_d, xddot_d)`` at ``t`` [s]: [m], [m/s], [m/s^2]."""
        raise NotImplementedError

    def sample_many(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`sample` at every time of ``t`` (shape (N,)): three (N, 3) arrays."""
        rows = [self.sample(float(ti)) for ti in t]
        return tuple(np.array([r[j] for r in rows]).reshape(len(rows), 3) for j in range(3))

    def points(self, count: int = 200) -> np.ndarray:
        """``count`` positions along the whole path, shape (count, 3) [m] (for drawing)."""
        return np.array([self.sample(t)[0] for t in np.linspace(0.0, self.duration, count)])

    #: Rotation vector [rad], world axes, that the path turns the tool by (``None``: the
    #: path does not turn the tool).
    rotate: np.ndarray | None = None

    def target(self, t: float) -> Target:
        """The position target at ``t`` [s]: ``rotation=None`` and no angular motion.

        A path that turns the tool (``rotate``) gives its rotations only once anchored to
        the start orientation (:meth:`anchored`)."""
        x, v, a = self.sample(t)
        return _one_target(x, None, np.concatenate((v, _ZERO3)), np.concatenate((a, _ZERO3)))

    def targets(self, times) -> list[Target]:
        """:meth:`target` at every time of ``times`` [s], vectorized (a few µs a target)."""
        x, v, a = self.sample_many(np.asarray(times, dtype=float))
        return make_targets(x, None, v, None, a, None)

    def anchored(self, rotation) -> AnchoredPath:
        """This path with rotations, starting from ``rotation`` (3, 3), the tool's
        orientation at the start posture: ``R_d(t) = Exp(s(t) r) rotation`` with ``r`` =
        :attr:`rotate` and ``s(t)`` the law (17) from 0 to 1 over the duration; a path
        without ``rotate`` holds ``rotation`` (zero angular velocity). See
        :class:`AnchoredPath`."""
        return AnchoredPath(self, rotation, self.rotate)


class LinearTrajectory(Trajectory):
    """Straight line from ``start`` to ``end`` under the motion law (17).

    Args:
        start: Point A [m]. end: Point B [m]. duration: :math:`t_f` [s].
        rotate: Optional rotation vector ``(rx, ry, rz)`` [rad], world axes: the tool turns
            by ``Exp(s(t) rotate)`` from its start orientation, ``s(t)`` the same law (17)
            as the position (see :meth:`Trajectory.anchored`).
    """

    name = "linear"

    def __init__(self, start=POINT_A, end=POINT_B, duration: float = DURATION, rotate=None):
        self.start = _vector(start, "start")
        self.end = _vector(end, "end")
        self.duration = _duration(duration)
        self.rotate = _rotate(rotate)
        self._law = MotionLaw(self.duration)

    def sample(self, t):
        s, sdot, sddot = self._law(t)
        delta = self.end - self.start
        return self.start + s * delta, sdot * delta, sddot * delta

    def sample_many(self, t):
        s, sdot, sddot = self._law.many(t)
        delta = self.end - self.start
        return (self.start + s[:, None] * delta, sdot[:, None] * delta,
                sddot[:, None] * delta)


class CircleTrajectory(Trajectory):
    """Circle in the plane ``x = centre_x``, run once, the angle following the law (17).

    The project's reading of the paper's "curvilinear trajectory" (docs/paper-notes.md): radius
    0.15 m, centred at the midpoint of A and B, starting at angle ``phase``.

    Args:
        centre: Centre [m]. radius: [m]. duration: [s].
        phase: Angle of the start point [rad], measured from +y towards +z.
        normal: Unit normal of the circle's plane (default +x).
        rotate: Optional rotation vector [rad], world axes, that the tool turns by over
            the run, with the law (17) progress from 0 to 1 (see :meth:`Trajectory.anchored`).
    """

    name = "curve"

    def __init__(self, centre=None, radius: float = CURVE_RADIUS, duration: float = DURATION,
                 phase: float = -math.pi / 2, normal=(1.0, 0.0, 0.0), rotate=None):
        self.rotate = _rotate(rotate)
        if centre is None:
            centre = 0.5 * (np.array(POINT_A) + np.array(POINT_B))
        self.centre = _vector(centre, "centre")
        if not (math.isfinite(radius) and radius > 0.0):
            raise InvalidParameter(f"radius must be a positive length [m], got {radius!r}")
        self.radius = float(radius)
        self.duration = _duration(duration)
        self.phase = float(phase)
        n = _vector(normal, "normal")
        n = n / np.linalg.norm(n)
        # In-plane axes: for the default normal +x these are +y and +z.
        helper = np.array([0.0, 0.0, 1.0]) if abs(n[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
        self.v = np.cross(n, np.cross(helper, n))
        self.v /= np.linalg.norm(self.v)
        self.u = np.cross(self.v, n)
        self._law = MotionLaw(self.duration, self.phase, self.phase + 2.0 * math.pi)

    def sample(self, t):
        s, sdot, sddot = self._law(t)
        c, si = math.cos(s), math.sin(s)
        radial = c * self.u + si * self.v        # d/ds of it is the tangent
        tangent = -si * self.u + c * self.v
        r = self.radius
        x = self.centre + r * radial
        xdot = r * sdot * tangent
        xddot = r * (sddot * tangent - sdot * sdot * radial)
        return x, xdot, xddot

    def sample_many(self, t):
        s, sdot, sddot = self._law.many(t)
        c, si = np.cos(s)[:, None], np.sin(s)[:, None]
        radial = c * self.u + si * self.v
        tangent = -si * self.u + c * self.v
        r = self.radius
        return (self.centre + r * radial, r * sdot[:, None] * tangent,
                r * (sddot[:, None] * tangent - (sdot * sdot)[:, None] * radial))


class AnchoredPath(Trajectory):
    """A path whose targets carry rotations: the positions of ``path``, and the tool turning
    from ``rotation`` by ``rotate``.

    ``R_d(t) = Exp(s(t) r) R_start``, with ``r`` = ``rotate`` [rad] (world axes),
    ``R_start`` = ``rotation`` and ``s(t)`` the motion law (17) from 0 to 1 over the path's
    duration (the law the line and the circle follow). The angular velocity is
    ``omega = sdot r`` [rad/s] and the angular acceleration ``sddot r`` [rad/s^2], world
    axes, both exact. Without ``rotate`` the targets hold ``rotation`` (zero angular
    velocity). Made by :meth:`Trajectory.anchored`; its own :meth:`anchored` returns itself
    (its rotations are absolute).

    Args:
        path: The path that gives the positions (any :class:`Trajectory`).
        rotation: The start orientation ``R_start``, world, (3, 3).
        rotate: Rotation vector [rad], world axes, or ``None``.
    """

    def __init__(self, path: Trajectory, rotation, rotate=None):
        self.path = path
        self.rotation = as_rotation(rotation).copy()
        self.rotation.flags.writeable = False
        self.rotate = _rotate(rotate)
        self.duration = path.duration
        self.name = path.name
        self._law = MotionLaw(self.duration)

    def sample(self, t):
        return self.path.sample(t)

    def sample_many(self, t):
        return self.path.sample_many(t)

    def points(self, count: int = 200) -> np.ndarray:
        return self.path.points(count)

    def target(self, t: float) -> Target:
        """The pose target at ``t`` [s] (rotation by Pinocchio's ``exp3``)."""
        x, v, a = self.path.sample(t)
        if self.rotate is None:
            return _one_target(x, self.rotation, np.concatenate((v, _ZERO3)),
                               np.concatenate((a, _ZERO3)))
        s, sdot, sddot = self._law(t)
        R = pin.exp3(s * self.rotate) @ self.rotation
        return _one_target(x, R, np.concatenate((v, sdot * self.rotate)),
                           np.concatenate((a, sddot * self.rotate)))

    def targets(self, times) -> list[Target]:
        """:meth:`target` at every time of ``times`` [s], vectorized (Rodrigues' formula
        about the fixed axis of ``rotate``)."""
        times = np.asarray(times, dtype=float)
        x, v, a = self.path.sample_many(times)
        if self.rotate is None:
            return make_targets(x, self.rotation, v, None, a, None)
        s, sdot, sddot = self._law.many(times)
        rotations = _turn_many(self.rotation, self.rotate, s)
        return make_targets(x, rotations, v, sdot[:, None] * self.rotate, a,
                             sddot[:, None] * self.rotate)

    def anchored(self, rotation) -> AnchoredPath:
        """Itself: its rotations are already absolute."""
        return self


def make_trajectory(name: str, start=None, end=None, duration: float | None = None,
                    centre=None, radius: float | None = None, rotate=None) -> Trajectory:
    """Build a trajectory by name (``linear`` or ``curve``) with optional overrides
    (``rotate``: rotation vector [rad], world axes, that the tool turns by)."""
    duration = DURATION if duration is None else duration
    if name == "linear":
        return LinearTrajectory(POINT_A if start is None else start,
                                POINT_B if end is None else end, duration, rotate)
    if name == "curve":
        return CircleTrajectory(centre, CURVE_RADIUS if radius is None else radius, duration,
                                rotate=rotate)
    raise InvalidParameter(f"unknown trajectory {name!r}; choose one of {', '.join(TRAJECTORIES)}")


def relative_trajectory(name: str, origin, duration: float | None = None,
                        radius: float | None = None, **options) -> Trajectory:
    """The path ``name`` placed where the tool is: it starts at ``origin`` [m].

    ``linear``: the line keeps the paper's displacement :math:`B - A` [m] and runs from
    ``origin`` to ``origin + (B - A)``. ``curve``: the circle keeps its radius (default
    :data:`CURVE_RADIUS`) and its plane's orientation (normal +x), and is moved so that its
    start point is ``origin``. Both follow the motion law (17) over ``duration`` [s].
    ``options`` go to the path's constructor as they are.

    Raises:
        InvalidParameter: for another path name or a bad origin, duration or radius.
    """
    origin = _vector(origin, "origin")
    duration = DURATION if duration is None else duration
    if name == "linear":
        return LinearTrajectory(origin, origin + (np.array(POINT_B) - np.array(POINT_A)),
                                duration, **options)
    if name == "curve":
        circle = CircleTrajectory(np.zeros(3), CURVE_RADIUS if radius is None else radius,
                                  duration)
        start = circle.sample(0.0)[0]  # the start point of a circle centred at the origin
        return CircleTrajectory(origin - start, circle.radius, duration, circle.phase,
                                **options)
    raise InvalidParameter(f"a path where the tool is (relative) is defined for linear and "
                           f"curve, not {name!r}")
