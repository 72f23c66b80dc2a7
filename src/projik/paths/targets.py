"""Task-space targets and the path protocol.

A :class:`Target` is what the IK is asked to reach at one instant: a position [m] and,
for the 6-row pose task, a rotation, with the desired twist (linear velocity [m/s] and
angular velocity [rad/s], both in world axes) and its time derivative (linear
acceleration [m/s^2], angular acceleration [rad/s^2]). Missing derivatives are zero.

A *path* is any object with a ``duration`` [s] and a ``target(t)`` method that returns
the :class:`Target` at time ``t`` [s] (see :class:`Path`); the line and the circle of
:mod:`projik.paths.trajectories` and the waypoint paths of :mod:`projik.paths.waypoints` are
paths, and so is any user class with those two members.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from itertools import repeat
from typing import Protocol, runtime_checkable

import numpy as np
import pinocchio as pin

from ..errors import InvalidParameter

_ZERO6 = np.zeros(6)
_ZERO6.flags.writeable = False

#: Largest magnitude accepted for each component of a position [m], and for each joint
#: position [rad] or [m] given to the solvers (a posture, a seed).
POSITION_BOUND = 1e6
#: Largest magnitude accepted for each component of a velocity or an acceleration: a
#: target's twist and its derivative ([m/s], [rad/s], [m/s^2], [rad/s^2]) and a start's
#: joint velocity [rad/s]. Within these bounds the laws' products stay finite.
RATE_BOUND = 1e6
#: Largest deviation accepted of each entry of :math:`R^T R` from the identity's, for a
#: rotation matrix (a matrix rounded to six decimals passes).
ROTATION_TOLERANCE = 1e-5


def real_array(value, name: str, expected: str) -> np.ndarray:
    """``value`` as a float array, or :class:`~projik.errors.InvalidParameter` naming
    ``name`` and what was ``expected``: strings, booleans, complex numbers, ragged
    nestings and objects that are not numbers are refused (neither parsed nor truncated).
    The shape and the values are the caller's to check (see :func:`bounded_vector`)."""
    if isinstance(value, (str, bytes)):
        raise InvalidParameter(f"{name} must be {expected}, got the string {value!r}")
    if value is None:
        raise InvalidParameter(f"{name} must be {expected}, got None")
    try:
        arr = np.asarray(value)
        kind = arr.dtype.kind
        if kind == "O":
            arr, kind = arr.astype(float), "f"
    except (TypeError, ValueError, OverflowError):
        raise InvalidParameter(f"{name} must be {expected}, got {_shown(value)}") from None
    if kind not in "iuf":
        what = {"b": "booleans", "c": "complex numbers", "U": "strings", "S": "strings"}
        raise InvalidParameter(f"{name} must be {expected}, got "
                               f"{what.get(kind, arr.dtype.name)}: {_shown(value)}")
    return np.array(arr, dtype=float)


def bounded_vector(value, size: int, name: str, unit: str, bound: float,
                   error=InvalidParameter) -> np.ndarray:
    """``value`` as a new float array of shape ``(size,)`` whose entries are finite and at
    most ``bound`` in magnitude; ``error`` (a wrong shape) or
    :class:`~projik.errors.InvalidParameter` (anything else) otherwise."""
    v = real_array(value, name, f"{size} numbers {unit}".rstrip()).reshape(-1)
    if v.shape != (size,):
        raise error(f"{name} must be {size} numbers {unit}, got {v.size}: {_shown(value)}")
    _check_bounded(v, name, unit, bound)
    return v


def _check_bounded(v: np.ndarray, name: str, unit: str, bound: float) -> None:
    if not np.all(np.isfinite(v)):
        raise InvalidParameter(f"{name} is not finite: {_shown(v)}")
    if v.size and float(np.max(np.abs(v))) > bound:
        raise InvalidParameter(f"{name} must be at most {bound:g} {unit} in magnitude, "
                               f"got {_shown(v)}".replace("  ", " "))


def _shown(value) -> str:
    """``value`` for a message, cut short."""
    text = repr(value.tolist() if isinstance(value, np.ndarray) else value)
    return text if len(text) <= 120 else text[:117] + "..."


def _vector(value, size: int, name: str, unit: str) -> np.ndarray:
    return bounded_vector(value, size, name, unit, POSITION_BOUND)


def as_rotation(value, name: str = "rotation") -> np.ndarray:
    """``value`` as a new (3, 3) float array, checked to be a finite proper rotation
    matrix: every entry of :math:`R^T R - I` within :data:`ROTATION_TOLERANCE`, and
    :math:`\\det R > 0` (so :math:`\\det R = +1`); :class:`~projik.errors.InvalidParameter`
    otherwise (a scaled matrix, a reflection, zeros, ...)."""
    R = real_array(value, name, "a 3x3 rotation matrix")
    if R.shape != (3, 3) or not np.all(np.isfinite(R)):
        raise InvalidParameter(f"{name} must be a finite 3x3 matrix, got shape {R.shape}")
    check_rotation_floats(R.ravel().tolist(), name)
    return R


def check_rotation_floats(r: list, name: str = "rotation") -> None:
    """Check the 9 finite floats ``r`` (a matrix row by row) to be a proper rotation (the
    test of :func:`as_rotation`, on Python floats: cheaper than numpy at this size)."""
    a, b, c, d, e, f, g, h, i = r
    tol = ROTATION_TOLERANCE
    gram = (a * a + d * d + g * g - 1.0, b * b + e * e + h * h - 1.0,
            c * c + f * f + i * i - 1.0, a * b + d * e + g * h, a * c + d * f + g * i,
            b * c + e * f + h * i)
    det = a * (e * i - f * h) - b * (d * i - f * g) + c * (d * h - e * g)
    if not (max(map(abs, gram)) <= tol and det > 0.0):
        raise InvalidParameter(f"{name} must be a proper rotation matrix (R^T R = I within "
                               f"{tol:g}, det R = +1), got {_shown(r)} (det {det:.3g})")


def _twist(value, name: str, unit: str) -> np.ndarray:
    if value is None:
        return _ZERO6
    expected = f"3 (linear) or 6 (linear, angular) numbers {unit}"
    v = real_array(value, name, expected).reshape(-1)
    if v.shape == (3,):
        v = np.concatenate((v, np.zeros(3)))
    if v.shape != (6,):
        raise InvalidParameter(f"{name} must be {expected}, got {v.size}: {_shown(value)}")
    _check_bounded(v, name, unit, RATE_BOUND)
    return v


@dataclass(frozen=True, slots=True, eq=False)
class Target:
    """A task-space target at one instant.

    Args:
        position: Desired position of the end-effector origin, world [m], (3,).
        rotation: Desired orientation, world, (3, 3); ``None`` for a position-only target
            (the 6-row pose task then refuses it).
        velocity: Desired twist ``[v; omega]``, world axes, [m/s] and [rad/s], (6,); a
            (3,) value is the linear part alone (zero angular velocity). Default zero.
        acceleration: Its time derivative ``[a; alpha]`` [m/s^2], [rad/s^2], (6,) or (3,).
            Default zero.

    Raises:
        InvalidParameter: for anything but real numbers of these shapes (a string, a
            complex number, booleans, ``None`` for the position), a non-finite value, a
            position component beyond :data:`POSITION_BOUND` [m], a velocity or
            acceleration component beyond :data:`RATE_BOUND`, or a rotation that is not a
            proper rotation matrix (see :func:`as_rotation`).

    Attributes:
        velocity, acceleration: Always (6,), read-only.
        floats: The position [m] and, for a pose target, the rotation matrix row by row,
            as a tuple of 3 or 12 Python floats (what the projection's error reads, e.g.
            :func:`projik._fast.error_floats`; float arithmetic on them is cheaper than a
            numpy call on arrays this small).
        position_floats: The position alone [m], 3 Python floats (``floats[:3]``).
    """

    position: np.ndarray
    rotation: np.ndarray | None = None
    velocity: np.ndarray = None
    acceleration: np.ndarray = None
    floats: tuple = field(init=False, repr=False)
    position_floats: tuple = field(init=False, repr=False)
    # (3,) views of the linear parts, for the position task
    _v3: np.ndarray = field(init=False, repr=False)
    _a3: np.ndarray = field(init=False, repr=False)

    def __post_init__(self):
        p = _vector(self.position, 3, "position", "[m]")
        R = None if self.rotation is None else as_rotation(self.rotation)
        v = _twist(self.velocity, "velocity", "[m/s, rad/s]")
        a = _twist(self.acceleration, "acceleration", "[m/s^2, rad/s^2]")
        for arr in (p, v, a) + ((R,) if R is not None else ()):
            arr.flags.writeable = False
        self._arrange(p, R, v, a)

    def _arrange(self, position, rotation, velocity, acceleration) -> None:
        """Set the fields from checked arrays, and the step's views and floats of them."""
        set_ = object.__setattr__
        set_(self, "position", position)
        set_(self, "rotation", rotation)
        set_(self, "velocity", velocity)
        set_(self, "acceleration", acceleration)
        set_(self, "_v3", velocity[:3])
        set_(self, "_a3", acceleration[:3])
        floats = tuple(position.tolist())
        if rotation is not None:
            floats += tuple(rotation.ravel().tolist())
        set_(self, "floats", floats)
        set_(self, "position_floats", floats[:3])

    # ------------------------------------------------------------- constructors
    @classmethod
    def from_arrays(cls, position: np.ndarray, rotation: np.ndarray | None,
                    velocity: np.ndarray, acceleration: np.ndarray) -> Target:
        """A target from arrays the caller has already made and checked, without
        validation or copies (for the vectorized sampling of a whole path).

        Args:
            position: [m], (3,), finite, float. rotation: A proper rotation matrix (3, 3)
                or ``None``. velocity: [m/s, rad/s], (6,). acceleration: [m/s^2, rad/s^2],
                (6,). The target keeps these arrays (make them read-only first); nothing
                is checked, so wrong shapes or values fail later, in the step.
        """
        self = object.__new__(cls)
        self._arrange(position, rotation, velocity, acceleration)
        return self

    @classmethod
    def from_se3(cls, placement: pin.SE3, velocity=None, acceleration=None) -> Target:
        """A pose target from a Pinocchio placement."""
        return cls(placement.translation, placement.rotation, velocity, acceleration)

    @classmethod
    def from_quaternion(cls, position, quaternion_wxyz, velocity=None,
                        acceleration=None) -> Target:
        """A pose target from a position [m] and a unit quaternion ``(w, x, y, z)``
        (normalized here; a quaternion of zero norm is an error)."""
        q = bounded_vector(quaternion_wxyz, 4, "quaternion (w, x, y, z)", "", math.inf)
        scale = float(np.max(np.abs(q)))  # scaled first: a huge one's norm stays finite
        if not scale > 1e-12:
            raise InvalidParameter("quaternion has zero norm")
        u = q / scale
        w, x, y, z = (u / math.sqrt(float(u @ u))).tolist()
        R = pin.Quaternion(w, x, y, z).toRotationMatrix()
        return cls(position, R, velocity, acceleration)

    # --------------------------------------------------------------- accessors
    @property
    def is_pose(self) -> bool:
        """Whether the target has an orientation."""
        return self.rotation is not None

    # the parts of the twist and of its derivative, world axes
    linear_velocity = property(lambda self: self._v3, doc="[m/s], (3,).")
    angular_velocity = property(lambda self: self.velocity[3:], doc="[rad/s], (3,).")
    linear_acceleration = property(lambda self: self._a3, doc="[m/s^2], (3,).")
    angular_acceleration = property(lambda self: self.acceleration[3:],
                                    doc="[rad/s^2], (3,).")

    def task_velocity(self, rows: int) -> np.ndarray:
        """The desired task velocity of a 3-row (position) or 6-row (pose) task."""
        return self._v3 if rows == 3 else self.velocity

    def task_acceleration(self, rows: int) -> np.ndarray:
        """The desired task acceleration of a 3-row or 6-row task."""
        return self._a3 if rows == 3 else self.acceleration

    def placement(self) -> pin.SE3:
        """The target as a Pinocchio placement (identity rotation for a position target)."""
        return pin.SE3(np.eye(3) if self.rotation is None else self.rotation.copy(),
                       self.position.copy())

    def with_rotation(self, rotation) -> Target:
        """The same target holding ``rotation`` (zero angular velocity and acceleration)."""
        v = np.concatenate((self._v3, np.zeros(3)))
        a = np.concatenate((self._a3, np.zeros(3)))
        return Target(self.position, rotation, v, a)


@runtime_checkable
class Path(Protocol):
    """What the tracker needs of a desired end-effector path.

    Any object with these two members is a path::

        class Wiggle:
            duration = 2.0  # [s]

            def target(self, t):
                y = 0.05 * math.sin(math.pi * t)
                return Target([0.5, y, 0.4], velocity=[0, 0.05 * math.pi * math.cos(
                    math.pi * t), 0])

    ``target(t)`` must give consistent derivatives (``velocity`` the time derivative of
    the pose, ``acceleration`` that of ``velocity``): the laws feed them forward, and the
    projections hold the pose and the velocity they are given.

    Optional members, used when present:

    - ``targets(times)``: the targets at every time of an array [s], vectorized (the
      full-path runner samples the whole path at once; the paths of projik do it in a few
      µs a target). :func:`sample_targets` calls it, or ``target`` in a loop.
    - ``anchored(R_start)``: the path with its rotations, given the tool's orientation
      ``R_start`` (3, 3) at the start posture, which only the tracker knows. A line or a
      circle built with ``rotate=r`` (a rotation vector [rad], world axes) returns a path
      whose targets hold ``R_d(t) = Exp(s(t) r) R_start``, ``omega = sdot r`` and
      ``alpha = sddot r``, ``s`` its motion law (17) from 0 to 1; without ``rotate`` a path
      whose targets hold ``R_start`` (zero angular velocity); a path whose rotations are
      absolute (waypoints with quaternions, an anchored path) returns itself.
      :func:`anchor` calls it when it exists. Before anchoring, the line and the circle
      give position targets (``rotation=None``, no angular motion).

    Position-only targets (``rotation=None``) suit the 3-row task; for the 6-row task the
    tracker anchors the path first.
    """

    duration: float

    def target(self, t: float) -> Target:
        """The target at ``t`` [s], ``0 <= t <= duration``."""
        ...


def sample_targets(path: Path, times: np.ndarray) -> list[Target]:
    """``path.target(t)`` at every time of ``times`` [s] (the path's own vectorized
    ``targets`` method when it has one)."""
    many = getattr(path, "targets", None)
    if many is not None:
        return many(times)
    return [path.target(float(t)) for t in times]


def anchor(path: Path, rotation) -> Path:
    """``path.anchored(rotation)`` when the path has that method, else ``path`` itself.

    Args:
        path: Any path.
        rotation: The tool's orientation at the start posture, world, (3, 3).
    """
    anchored = getattr(path, "anchored", None)
    return path if anchored is None else anchored(rotation)


def skew(v: np.ndarray) -> np.ndarray:
    """The skew matrix of the 3-vector ``v``: ``skew(v) @ w == cross(v, w)``."""
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def make_targets(x, rotations, v, w, a, alpha) -> list[Target]:
    """Targets from (N, 3) positions, velocities, accelerations, optional (N, 3) angular
    velocities and accelerations, and rotations: ``None``, one (3, 3) for every target, or
    (N, 3, 3). The arrays are made read-only and every target holds views of them."""
    n = len(x)
    v6 = np.empty((n, 6))
    a6 = np.empty((n, 6))
    v6[:, :3] = v
    a6[:, :3] = a
    if w is None:
        v6[:, 3:] = 0.0
        a6[:, 3:] = 0.0
    else:
        v6[:, 3:] = w
        a6[:, 3:] = alpha
    x = np.array(x, dtype=float)
    for arr in (x, v6, a6):
        arr.flags.writeable = False
    make = Target.from_arrays
    if rotations is None:
        return list(map(make, x, repeat(None), v6, a6))
    rotations = np.array(rotations, dtype=float)
    rotations.flags.writeable = False
    if rotations.ndim == 2:
        return list(map(make, x, repeat(rotations), v6, a6))
    return list(map(make, x, rotations, v6, a6))


__all__ = ["POSITION_BOUND", "RATE_BOUND", "ROTATION_TOLERANCE", "Path", "Target", "anchor",
           "as_rotation", "bounded_vector", "check_rotation_floats", "make_targets",
           "real_array", "sample_targets", "skew"]
