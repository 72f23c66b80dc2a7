"""Waypoint paths: poses to pass through, from Python or from a CSV file.

A :class:`WaypointPath` goes through positions :math:`x_i` [m] and, optionally,
orientations :math:`R_i`, in one of two ways:

- **stops** (the default): one motion law (17) per segment, rest to rest, so the tool
  stops at every waypoint. Between :math:`x_i` and :math:`x_{i+1}` the position is
  :math:`x_i + s (x_{i+1} - x_i)` and the orientation
  :math:`R_i \\operatorname{Exp}(s \\log(R_i^T R_{i+1}))` (the shortest way, whatever the
  sign of the quaternions), :math:`s \\in [0, 1]` the law's progress.
- **blend** (``blend=True``): one twice-differentiable curve through all the waypoints, so
  the tool does not stop, with zero velocity and zero acceleration at both ends (the
  acceleration law starts and ends smoothly). Without times it is a natural C2 cubic
  spline :math:`x(u)` through the waypoints in a parameter :math:`u \\in [0, 1]` (knots
  spaced like the segment durations the limits give), and :math:`u(t)` one motion law (17)
  over the whole duration, so that :math:`\\dot x_d = x'(u) \\dot u` and
  :math:`\\ddot x_d = x''(u) \\dot u^2 + x'(u) \\ddot u` are continuous. With times the
  parameter is the time itself: a C2 cubic spline :math:`x(t)` through :math:`x_i` at
  :math:`t_i`, with :math:`\\dot x = \\ddot x = 0` at both ends (one extra knot, of free
  value, in the middle of the first and of the last interval gives the two extra
  conditions). The orientation is
  :math:`R(u) = \\operatorname{Exp}(\\psi(u)) R_0` with :math:`\\psi(u)` a natural C2 cubic
  spline of rotation vectors (world axes) through :math:`\\psi_i`,
  :math:`\\operatorname{Exp}(\\psi_i) = R_i R_0^T`, each :math:`\\psi_i` chosen among its
  equivalents :math:`(\\theta + 2 \\pi k) n` as the nearest to :math:`\\psi_{i-1}` (no jump
  of a whole turn). Its angular velocity is :math:`\\omega = J_l(\\psi) \\dot\\psi` (world
  axes, :math:`J_l` the left Jacobian of SO(3)) and its angular acceleration the exact
  time derivative of that.

Timing (``times``, or the ``t`` column of a file):

- ``times`` given: absolute times [s], strictly increasing; the path is at waypoint *i* at
  ``times[i]``. When ``times[0] > 0`` the path holds the first waypoint from 0 to
  ``times[0]``. With ``blend`` the times are honoured exactly too: the spline in time
  passes waypoint *i* at :math:`t_i` (without stopping there).
- no ``times``: durations from the speed limits. The law's peak speed is
  :math:`2 L / T` for a segment of length :math:`L` and duration :math:`T`, so
  :math:`T_i = \\max(2 L_i / v_{max}, 2 \\theta_i / \\omega_{max})`, :math:`\\theta_i` the
  angle [rad] between the two orientations. ``speed_limit`` is required (unless no waypoint
  moves); ``angular_speed_limit`` defaults to :data:`DEFAULT_ANGULAR_SPEED_LIMIT`. With
  ``blend`` the knots are spaced in proportion to the same :math:`T_i`, and the total
  duration is the shortest for which the curve's peak speed and angular speed are within
  the limits (computed on a grid of :data:`BLEND_GRID` instants).
  ``duration`` [s], if given, stretches these times by one factor so that the whole path
  takes ``duration``; it cannot be shorter than what the limits allow.

A waypoint path is a :class:`~projik.paths.targets.Path` and a
:class:`~projik.paths.trajectories.Trajectory` (``sample``, ``sample_many``, ``points``).

The file format (:func:`load_waypoints`)::

    # a comment line; blank lines are skipped too
    x, y, z, qw, qx, qy, qz, t
    0.52, -0.26, 0.28, 0, 0.17, 0, 0.985, 0
    ...

``x,y,z`` [m] are required; ``qw,qx,qy,qz`` (a unit quaternion, all four or none) and
``t`` [s] are optional; any column order, spaces around cells allowed, no other column.
"""

from __future__ import annotations

import math
from pathlib import Path as _FilePath

import numpy as np
import pinocchio as pin

from ..errors import InvalidParameter, PathFileError
from .tables import TableFormat, read_table
from .targets import Target, make_targets, skew
from .trajectories import AnchoredPath, MotionLaw, Trajectory

#: Angular speed limit [rad/s] of a waypoint path without ``t`` when none is given.
DEFAULT_ANGULAR_SPEED_LIMIT = 0.5
#: Instants on which a blended path's peak speeds are evaluated to set its duration.
BLEND_GRID = 20001
_QUATERNION = ("qw", "qx", "qy", "qz")
#: The columns of a waypoint file: ``x,y,z`` [m], a quaternion and ``t`` [s] optional.
WAYPOINT_FORMAT = TableFormat("a waypoint file", ("x", "y", "z"), (_QUATERNION, ("t",)),
                              ("an orientation", "a time"), row="waypoint", min_rows=2)
#: The columns of a waypoint file.
COLUMNS = WAYPOINT_FORMAT.columns
#: A quaternion whose norm is further than this from 1 is refused (not normalized).
QUATERNION_NORM_TOLERANCE = 1e-2
#: Largest coordinate of a waypoint [m], in magnitude: beyond it lengths and speeds overflow.
MAX_COORDINATE = 1e6
#: Longest a waypoint path may last [s] (about 32 years), its times and ``duration`` too.
MAX_TIME = 1e9
#: Shortest time [s] between two waypoints, given or computed: below it the accelerations
#: (the inverse square of the interval) overflow. Given times are also at least
#: ``1e-12 t`` apart, so that the blend's knots between them stay distinct.
MIN_INTERVAL = 1e-9


class _RowError(InvalidParameter):
    """A problem at one waypoint (``row``, 0-based) and column, for the file's message."""

    def __init__(self, row: int, column: str | None, problem: str):
        self.row = row
        self.column = column
        self.problem = problem
        where = f"waypoint {row}" + (f", {column}" if column else "")
        super().__init__(f"{where}: {problem}")


# ------------------------------------------------------------------------ SO(3) helpers
def _quaternion_rotations(quaternions: np.ndarray) -> np.ndarray:
    """Rotation matrices (N, 3, 3) from unit quaternions (N, 4) ``(w, x, y, z)``."""
    out = np.empty((len(quaternions), 3, 3))
    for k, (w, x, y, z) in enumerate(quaternions.tolist()):
        out[k] = pin.Quaternion(w, x, y, z).toRotationMatrix()
    return out


_F = math.factorial
# even power series (coefficients of theta^0, theta^2, ...) of the functions of theta below,
# used under _SMALL_ANGLE where the closed forms lose digits to cancellation; six terms
# leave an error below 1e-16 there
_SERIES_SIN = tuple((-1) ** k / _F(2 * k + 1) for k in range(7))  # sin / theta
_SERIES_A = tuple((-1) ** k / _F(2 * k + 2) for k in range(6))  # (1 - cos) / theta^2
_SERIES_B = tuple((-1) ** k / _F(2 * k + 3) for k in range(6))  # (theta - sin) / theta^3
_SERIES_DA = tuple((-1) ** k * 2 * k / _F(2 * k + 2) for k in range(1, 7))  # a' / theta
_SERIES_DB = tuple((-1) ** k * 2 * k / _F(2 * k + 3) for k in range(1, 7))  # b' / theta
_SMALL_ANGLE = 0.25  # [rad]


def _series(t2: np.ndarray, coefficients) -> np.ndarray:
    out = np.full_like(t2, coefficients[-1])
    for c in coefficients[-2::-1]:
        out = out * t2 + c
    return out


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise cross product of two (N, 3) arrays (np.cross costs more on small N)."""
    a0, a1, a2 = a[:, 0], a[:, 1], a[:, 2]
    b0, b1, b2 = b[:, 0], b[:, 1], b[:, 2]
    return np.column_stack((a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0))


def _jacobian_terms(t2: np.ndarray):
    """``sin/theta, a, b, a'/theta, b'/theta`` at ``theta^2 = t2`` (N,): closed forms at
    and above ``_SMALL_ANGLE``, power series below."""
    small = t2 < _SMALL_ANGLE**2
    any_small = bool(small.any())
    if any_small:
        series = [_series(t2, c) for c in (_SERIES_SIN, _SERIES_A, _SERIES_B, _SERIES_DA,
                                           _SERIES_DB)]
        if bool(small.all()):
            return series
    t = np.sqrt(np.where(small, 1.0, t2))  # the closed forms, where used, see no zero
    sin, cos = np.sin(t), np.cos(t)
    tt = t * t
    closed = [sin / t, (1.0 - cos) / tt, (t - sin) / (tt * t),
              (t * sin - 2.0 * (1.0 - cos)) / (tt * tt),
              (t * (1.0 - cos) - 3.0 * (t - sin)) / (tt * tt * t)]
    if not any_small:
        return closed
    return [np.where(small, s_, c_) for s_, c_ in zip(series, closed, strict=True)]


def _rotation_motion(psi: np.ndarray, psi_dot: np.ndarray, psi_ddot: np.ndarray):
    """``Exp(psi)`` (N, 3, 3) and the world angular velocity and acceleration (N, 3) of
    ``R(t) = Exp(psi(t)) R_0``, for rotation vectors ``psi`` (N, 3) [rad] and their first
    and second time derivatives.

    ``omega = J_l(psi) psi_dot``, ``J_l = I + a K + b K^2`` the left Jacobian of SO(3)
    (``K`` the skew matrix of ``psi``, ``a = (1 - cos theta)/theta^2``,
    ``b = (theta - sin theta)/theta^3``), and its exact time derivative
    ``J_l psi_ddot + a_dot (psi x psi_dot) + b_dot psi x (psi x psi_dot)
    + b psi_dot x (psi x psi_dot)`` (the terms in ``K_dot psi_dot`` vanish).
    """
    t2 = np.einsum("ij,ij->i", psi, psi)
    sinc, a, b, da, db = _jacobian_terms(t2)
    # Exp(psi) = I + sinc K + a K^2, with K^2 = psi psi^T - theta^2 I
    R = (a[:, None, None] * psi[:, :, None] * psi[:, None, :]
         + (1.0 - a * t2)[:, None, None] * np.eye(3))
    R[:, 0, 1] -= sinc * psi[:, 2]
    R[:, 1, 0] += sinc * psi[:, 2]
    R[:, 0, 2] += sinc * psi[:, 1]
    R[:, 2, 0] -= sinc * psi[:, 1]
    R[:, 1, 2] -= sinc * psi[:, 0]
    R[:, 2, 1] += sinc * psi[:, 0]
    a, b = a[:, None], b[:, None]
    c = _cross(psi, psi_dot)
    pc = _cross(psi, c)
    omega = psi_dot + a * c + b * pc
    c2 = _cross(psi, psi_ddot)
    rate = np.einsum("ij,ij->i", psi, psi_dot)[:, None]  # theta * theta_dot
    alpha = (psi_ddot + a * c2 + b * _cross(psi, c2) + (da[:, None] * rate) * c
             + (db[:, None] * rate) * pc + b * _cross(psi_dot, c))
    return R, omega, alpha


def _nearest_rotation_vector(R: np.ndarray, previous: np.ndarray) -> np.ndarray:
    """The rotation vector ``psi`` with ``Exp(psi) = R`` nearest to ``previous``."""
    psi = pin.log3(R)
    theta = float(np.linalg.norm(psi))
    if theta < 1e-12:
        norm_prev = float(np.linalg.norm(previous))
        if norm_prev < math.pi:
            return np.zeros(3)
        n = previous / norm_prev
        theta = 0.0
    else:
        n = psi / theta
    k = round((float(n @ previous) - theta) / (2.0 * math.pi))
    return (theta + 2.0 * math.pi * k) * n


# ----------------------------------------------------------------------- cubic spline
def _tridiagonal(lower, diag, upper, rhs):
    """Solve a tridiagonal system (Thomas): row ``i`` is ``lower[i] x[i-1] + diag[i] x[i]
    + upper[i] x[i+1] = rhs[i]`` (``rhs`` (m, d); ``lower[0]`` and ``upper[-1]`` unused)."""
    m = len(diag)
    c = np.zeros(m)
    d = np.array(rhs, dtype=float)
    denom = diag[0]
    c[0] = upper[0] / denom if m > 1 else 0.0
    d[0] = d[0] / denom
    for i in range(1, m):
        denom = diag[i] - lower[i] * c[i - 1]
        if i < m - 1:
            c[i] = upper[i] / denom
        d[i] = (d[i] - lower[i] * d[i - 1]) / denom
    for i in range(m - 2, -1, -1):
        d[i] -= c[i] * d[i + 1]
    return d


def _inner_rows(h: np.ndarray, y: np.ndarray):
    """The C2 conditions at the inner knots of a cubic spline with knot spacings ``h``
    (K-1,) and knot values ``y`` (K, d), in its second derivatives ``M_1 .. M_{K-2}``:
    ``h_{j-1} M_{j-1} + 2 (h_{j-1} + h_j) M_j + h_j M_{j+1} = 6 (slope_j - slope_{j-1})``."""
    slope = np.diff(y, axis=0) / h[:, None]
    lower = np.concatenate(([0.0], h[1:-1]))
    upper = np.concatenate((h[1:-1], [0.0]))
    return lower, 2.0 * (h[:-1] + h[1:]), upper, 6.0 * np.diff(slope, axis=0)


class _Spline:
    """A C2 cubic spline by its knots (K,), values (K, d) and second derivatives (K, d)."""

    def __init__(self, knots: np.ndarray, values: np.ndarray, second: np.ndarray):
        self.u, self.y, self.M = knots, values, second
        self.h = np.diff(knots)

    @classmethod
    def natural(cls, u: np.ndarray, values: np.ndarray) -> _Spline:
        """Through ``values`` at ``u``, zero second derivative at both ends."""
        M = np.zeros_like(values)
        if len(u) > 2:
            M[1:-1] = _tridiagonal(*_inner_rows(np.diff(u), values))
        return cls(u, values, M)

    @classmethod
    def resting(cls, times: np.ndarray, values: np.ndarray) -> _Spline:
        """Through ``values`` at ``times`` with zero first and second derivatives at both
        ends: one extra knot, of free value, in the middle of the first and of the last
        interval (thirds when there is one interval) gives the two extra conditions."""
        if len(times) == 2:
            t0, t1 = times
            knots = np.array([t0, t0 + (t1 - t0) / 3.0, t0 + 2.0 * (t1 - t0) / 3.0, t1])
        else:
            knots = np.concatenate(([times[0], 0.5 * (times[0] + times[1])], times[1:-1],
                                    [0.5 * (times[-2] + times[-1]), times[-1]]))
        K = len(knots)
        y = np.concatenate((values[:1], values[:1], values[1:-1], values[-1:], values[-1:]))
        h = np.diff(knots)
        lower, diag, upper, rhs = _inner_rows(h, y)
        # y_1 = y_0 + c0 M_1 (zero slope at the start, M_0 = 0) and
        # y_{K-2} = y_{K-1} + c1 M_{K-2} (zero slope at the end, M_{K-1} = 0): the
        # unknown values move into the (still tridiagonal) matrix
        c0, c1 = h[0] ** 2 / 6.0, h[-1] ** 2 / 6.0
        diag = diag.copy()
        diag[0] += 6.0 * c0 * (1.0 / h[1] + 1.0 / h[0])
        diag[-1] += 6.0 * c1 * (1.0 / h[-1] + 1.0 / h[-2])
        if K > 3:
            lower[1] -= 6.0 * c0 / h[1]
            upper[-2] -= 6.0 * c1 / h[-2]
        M = np.zeros_like(y)
        M[1:-1] = _tridiagonal(lower, diag, upper, rhs)
        y[1] = y[0] + c0 * M[1]
        y[-2] = y[-1] + c1 * M[-2]
        return cls(knots, y, M)

    def __call__(self, u: np.ndarray):
        """Value, first and second derivative in ``u`` at every ``u``: three (N, d)."""
        i = np.clip(np.searchsorted(self.u, u, side="right") - 1, 0, len(self.h) - 1)
        h = self.h[i][:, None]
        a = ((self.u[i + 1] - u) / self.h[i])[:, None]
        b = 1.0 - a
        y0, y1, M0, M1 = self.y[i], self.y[i + 1], self.M[i], self.M[i + 1]
        value = a * y0 + b * y1 + ((a**3 - a) * M0 + (b**3 - b) * M1) * h * h / 6.0
        first = (y1 - y0) / h + ((1.0 - 3.0 * a * a) * M0 + (3.0 * b * b - 1.0) * M1) * h / 6.0
        second = a * M0 + b * M1
        return value, first, second


# ------------------------------------------------------------------------ the path
def _positive_or_none(value, name: str, unit: str):
    if value is None:
        return None
    if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0.0):
        raise InvalidParameter(f"{name} must be a positive number {unit}, got {value!r}")
    return float(value)


def _total(duration: float | None, shortest: float) -> float:
    """The path's duration [s]: ``duration`` if given (not shorter than ``shortest``, what
    the speed limits allow), else ``shortest``, within ``[MIN_INTERVAL, MAX_TIME]``."""
    if not shortest <= MAX_TIME:  # also NaN
        raise InvalidParameter(f"the speed limits give a duration of {shortest:.6g} s, longer "
                               f"than the {MAX_TIME:g} s a path may last: give higher "
                               "limits or a t column")
    if duration is None:
        if not shortest >= MIN_INTERVAL:
            raise InvalidParameter(f"the speed limits give a duration of {shortest:.6g} s, "
                                   f"shorter than {MIN_INTERVAL:g} s: give lower limits, "
                                   "a duration or a t column")
        return shortest
    if duration < shortest * (1.0 - 1e-12):
        raise InvalidParameter(f"duration {duration:g} s is shorter than the {shortest:.6g} s "
                               "the speed limits allow")
    return duration


class WaypointPath(Trajectory):
    """A path through waypoints, stopping at each (default) or blended (``blend=True``).

    See the module docstring for the curves and the timing rules.

    Args:
        positions: Waypoint positions, world [m], (N, 3), N >= 2.
        orientations: ``None`` (a position path), unit quaternions ``(w, x, y, z)`` (N, 4)
            or rotation matrices (N, 3, 3), world.
        times: Absolute times [s] at the waypoints (N,), strictly increasing, the first
            >= 0; or ``None`` (durations from the speed limits).
        speed_limit: Peak linear speed [m/s] without ``times``.
        angular_speed_limit: Peak angular speed [rad/s] without ``times`` (default
            :data:`DEFAULT_ANGULAR_SPEED_LIMIT`).
        blend: One C2 curve through the waypoints instead of stops.
        duration: Total duration [s] without ``times`` (at least what the limits allow).
        name: The path's name in summaries.

    Raises:
        InvalidParameter: Bad values; the message names the waypoint (0-based) and what
            to give.

    Attributes:
        positions (N, 3), rotations (N, 3, 3) or ``None``, times (N,) [s] (the waypoints'
        times, computed when not given), duration [s], blend.
    """

    def __init__(self, positions, orientations=None, times=None, *, speed_limit=None,
                 angular_speed_limit=None, blend: bool = False, duration=None,
                 name: str = "waypoints"):
        self.name = name
        self.blend = bool(blend)
        x = self._positions(positions)
        n = len(x)
        self.positions = x
        self.rotations = None if orientations is None else self._rotations(orientations, n)
        speed_limit = _positive_or_none(speed_limit, "speed_limit", "[m/s]")
        angular_speed_limit = _positive_or_none(angular_speed_limit, "angular_speed_limit",
                                                "[rad/s]")
        duration = _positive_or_none(duration, "duration", "[s]")
        if duration is not None and duration > MAX_TIME:
            raise InvalidParameter(f"duration must be at most {MAX_TIME:g} s, got "
                                   f"{duration:g}")
        lengths, local, angles = self._segments()
        weights = None
        if times is not None:
            if speed_limit is not None or angular_speed_limit is not None \
                    or duration is not None:
                raise InvalidParameter(
                    "the waypoints have their times (a t column); speed limits and a "
                    "duration apply only without them: drop one or the other")
            times = self._times(times, n)
        else:
            weights = self._untimed_weights(lengths, angles, speed_limit, angular_speed_limit)
        times = self._setup_timing(times, weights, local, duration, speed_limit,
                                   angular_speed_limit)
        self.times = np.asarray(times, dtype=float)
        self.duration = float(self.times[-1])
        for arr in (self.positions, self.times) + (() if self.rotations is None
                                                   else (self.rotations,)):
            arr.flags.writeable = False

    @staticmethod
    def _positions(positions) -> np.ndarray:
        """The waypoints' positions as a checked (N, 3) float array [m], N >= 2."""
        x = np.array(positions, dtype=float)
        if x.ndim != 2 or x.shape[1] != 3:
            raise InvalidParameter(f"positions must be an (N, 3) array [m], got shape "
                                   f"{x.shape}")
        n = len(x)
        if n < 2:
            raise InvalidParameter(f"a waypoint path needs at least two waypoints, got {n}")
        for i in range(n):
            if not np.all(np.isfinite(x[i])):
                raise _RowError(i, "x,y,z", f"position must be finite, got {x[i].tolist()}")
            if np.max(np.abs(x[i])) > MAX_COORDINATE:
                raise _RowError(i, "x,y,z", f"position must be within {MAX_COORDINATE:g} m "
                                            f"of the origin on each axis, got {x[i].tolist()}")
        return x

    def _segments(self):
        """``(lengths [m], local rotation vectors [rad] (N-1, 3), angles [rad])`` of the
        segments; the rotations the shortest way (log3 angle <= pi), zero without them."""
        x, n = self.positions, len(self.positions)
        lengths = np.linalg.norm(np.diff(x, axis=0), axis=1)  # [m]
        if self.rotations is not None:
            R = self.rotations
            local = np.array([pin.log3(R[i].T @ R[i + 1]) for i in range(n - 1)])
            return lengths, local, np.linalg.norm(local, axis=1)
        return lengths, np.zeros((n - 1, 3)), np.zeros(n - 1)

    def _untimed_weights(self, lengths, angles, speed_limit, angular_speed_limit):
        """The segments' relative durations of waypoints without times (checked: every
        segment moves, and a speed limit is given when any has a length)."""
        for i in range(len(lengths)):
            if lengths[i] == 0.0 and angles[i] == 0.0:
                raise _RowError(i + 1, None,
                                f"same pose as waypoint {i}: without a t column a segment "
                                "needs a length or a turn (give times to hold a pose)")
        if speed_limit is None and np.any(lengths > 0.0):
            raise InvalidParameter(
                "the waypoints have no times (no t column), so the segment durations "
                "come from a speed limit: give --speed-limit M_PER_S (speed_limit= in "
                "Python) or a t column")
        weights = self._weights(lengths, angles, speed_limit, angular_speed_limit)
        if not float(np.sum(weights)) <= MAX_TIME:  # the blend's knots would be NaN
            _total(None, float(np.sum(weights)))
        return weights

    def _setup_timing(self, times, weights, local, duration, speed_limit,
                      angular_speed_limit) -> np.ndarray:
        """Set up the stops or the blend; return the waypoints' times [s] (computed from
        ``weights`` when ``times`` is ``None``)."""
        if not self.blend:
            if times is None:
                times = np.concatenate(([0.0], np.cumsum(weights)))
                times = times * (_total(duration, float(times[-1])) / times[-1])
                self._check_segments(np.diff(times))
            self._setup_stops(times, local)
            return times
        if times is not None:  # the spline's parameter is the time itself
            self._setup_blend(times, _Spline.resting)
            self._law = None
            return times
        u = np.concatenate(([0.0], np.cumsum(weights)))
        u /= u[-1]
        self._setup_blend(u, _Spline.natural)
        shortest = self._blend_duration(speed_limit, angular_speed_limit
                                        or DEFAULT_ANGULAR_SPEED_LIMIT)
        total = _total(duration, shortest)
        self._law = MotionLaw(total)
        return self._knot_times(total)

    # ------------------------------------------------------------- construction
    @staticmethod
    def _rotations(orientations, n: int) -> np.ndarray:
        q = np.array(orientations, dtype=float)
        if q.shape == (n, 4):
            for i in range(n):
                if not np.all(np.isfinite(q[i])):
                    raise _RowError(i, "qw,qx,qy,qz", f"quaternion must be finite, got "
                                                      f"{q[i].tolist()}")
                scale = float(np.max(np.abs(q[i])))  # no square overflows
                norm = scale * float(np.linalg.norm(q[i] / scale)) if scale > 0.0 else 0.0
                if norm < 1e-9:
                    raise _RowError(i, "qw,qx,qy,qz", "quaternion has zero norm")
                if abs(norm - 1.0) > QUATERNION_NORM_TOLERANCE:
                    raise _RowError(i, "qw,qx,qy,qz",
                                    f"not a unit quaternion (norm {norm:.6g}); give w, x, y, z "
                                    "of a unit quaternion")
                q[i] /= norm
            return _quaternion_rotations(q)
        if q.shape == (n, 3, 3):
            for i in range(n):
                R = q[i]
                if not (np.all(np.isfinite(R)) and np.allclose(R.T @ R, np.eye(3), atol=1e-9)
                        and np.linalg.det(R) > 0.0):
                    raise _RowError(i, "rotation", "not a rotation matrix")
            return q.copy()
        raise InvalidParameter(f"orientations must be N = {n} quaternions (w, x, y, z), "
                               f"shape ({n}, 4), or rotation matrices ({n}, 3, 3); got shape "
                               f"{q.shape}")

    @staticmethod
    def _times(times, n: int) -> np.ndarray:
        t = np.array(times, dtype=float).reshape(-1)
        if t.shape != (n,):
            raise InvalidParameter(f"times must be {n} numbers [s], one per waypoint, got "
                                   f"shape {t.shape}")
        for i in range(n):
            if not math.isfinite(t[i]):
                raise _RowError(i, "t", f"time must be finite, got {t[i]}")
            if i == 0 and t[0] < 0.0:
                raise _RowError(0, "t", f"the first time must be >= 0 s, got {t[0]:g}")
            if i > 0 and not t[i] > t[i - 1]:
                raise _RowError(i, "t", f"times must increase strictly: {t[i]:g} s after "
                                        f"{t[i - 1]:g} s")
            if i > 0 and t[i] - t[i - 1] < max(MIN_INTERVAL, 1e-12 * t[i]):
                raise _RowError(i, "t", f"{t[i]:.17g} s is only {t[i] - t[i - 1]:.3g} s after "
                                        f"{t[i - 1]:.17g} s; waypoints must be at least "
                                        f"{MIN_INTERVAL:g} s (and 1e-12 times their time) "
                                        "apart")
            if t[i] > MAX_TIME:
                raise _RowError(i, "t", f"time must be at most {MAX_TIME:g} s, got {t[i]:g}")
        return t

    @staticmethod
    def _check_segments(durations: np.ndarray) -> None:
        """Refuse a segment shorter than :data:`MIN_INTERVAL` [s] at the limits' timing."""
        for i, T in enumerate(durations.tolist()):
            if not T >= MIN_INTERVAL:
                raise _RowError(i + 1, None, f"the segment from waypoint {i} lasts {T:.3g} s "
                                             f"at these speed limits, less than "
                                             f"{MIN_INTERVAL:g} s: give lower limits, a "
                                             "duration or a t column")

    @staticmethod
    def _weights(lengths, angles, speed_limit, angular_speed_limit) -> np.ndarray:
        """Segment durations [s] at the limits: ``max(2 L / v, 2 theta / omega)``."""
        omega = angular_speed_limit or DEFAULT_ANGULAR_SPEED_LIMIT
        with np.errstate(over="ignore"):  # an infinite duration is refused by _total
            T = 2.0 * angles / omega
            if speed_limit is not None:
                T = np.maximum(T, 2.0 * lengths / speed_limit)
        return T

    def _setup_stops(self, times: np.ndarray, local: np.ndarray) -> None:
        x = self.positions
        self._delta = np.diff(x, axis=0)
        self._seg_T = np.diff(times)
        self._knots = times
        if self.rotations is not None:
            R = self.rotations[:-1]
            world = np.einsum("nij,nj->ni", R, local)  # the turn's axis * angle, world
            theta = np.linalg.norm(world, axis=1)
            axis = np.divide(world, theta[:, None], out=np.zeros_like(world),
                             where=theta[:, None] > 0.0)
            K = np.array([skew(a) for a in axis])
            self._turn = world
            self._turn_angle = theta
            self._KR = K @ R
            self._K2R = K @ self._KR

    def _setup_blend(self, u: np.ndarray, spline) -> None:
        self._u = u
        self._xs = spline(u, self.positions)
        if self.rotations is not None:
            R0 = self.rotations[0]
            psi = [np.zeros(3)]
            for R in self.rotations[1:]:
                psi.append(_nearest_rotation_vector(R @ R0.T, psi[-1]))
            self._psi = np.array(psi)
            self._rs = spline(u, self._psi)

    def _blend_duration(self, speed_limit, angular_limit: float) -> float:
        """Shortest duration [s] that keeps the blended curve's peak speeds within the
        limits: with ``tau = t / T`` the speed is ``|x'(u(tau))| (1 - cos 2 pi tau) / T``."""
        tau = np.linspace(0.0, 1.0, BLEND_GRID)
        u, du, _ = MotionLaw(1.0).many(tau)  # du = 1 - cos(2 pi tau)
        shortest = 0.0
        _, xu, _ = self._xs(u)
        if speed_limit is not None:
            shortest = float(np.max(np.linalg.norm(xu, axis=1) * du)) / speed_limit
        if self.rotations is not None:
            psi, psi_u, _ = self._rs(u)
            _, omega, _ = _rotation_motion(psi, psi_u * du[:, None], np.zeros_like(psi))
            shortest = max(shortest, float(np.max(np.linalg.norm(omega, axis=1)))
                           / angular_limit)
        if not shortest > 0.0:
            raise InvalidParameter("the waypoints do not move: nothing to blend")
        return shortest

    def _knot_times(self, total: float) -> np.ndarray:
        """The time [s] at which the one law reaches each knot ``u_i`` (bisection)."""
        law = MotionLaw(total)
        lo = np.zeros_like(self._u)
        hi = np.full_like(self._u, total)
        for _ in range(80):
            mid = 0.5 * (lo + hi)
            below = law.many(mid)[0] < self._u
            lo = np.where(below, mid, lo)
            hi = np.where(below, hi, mid)
        t = 0.5 * (lo + hi)
        t[0], t[-1] = 0.0, total
        return t

    # ------------------------------------------------------------------ sampling
    def _evaluate(self, t: np.ndarray):
        """Positions, velocities, accelerations (N, 3), and rotations (N, 3, 3), angular
        velocities and accelerations (N, 3) (``None`` without orientations)."""
        t = np.asarray(t, dtype=float).reshape(-1)
        return self._evaluate_blend(t) if self.blend else self._evaluate_stops(t)

    def _evaluate_stops(self, t):
        knots, T = self._knots, self._seg_T
        i = np.clip(np.searchsorted(knots, t, side="right") - 1, 0, len(T) - 1)
        Ti = T[i]
        local = t - knots[i]
        inside = (local > 0.0) & (local < Ti)
        tau = np.clip(local, 0.0, Ti)
        w = 2.0 * math.pi / Ti
        s = np.where(local >= Ti, 1.0, tau / Ti - np.sin(w * tau) / (2.0 * math.pi))
        sdot = np.where(inside, (1.0 - np.cos(w * tau)) / Ti, 0.0)
        sddot = np.where(inside, w * np.sin(w * tau) / Ti, 0.0)
        d = self._delta[i]
        x = self.positions[i] + s[:, None] * d
        v = sdot[:, None] * d
        a = sddot[:, None] * d
        if self.rotations is None:
            return x, v, a, None, None, None
        ang = s * self._turn_angle[i]
        R = (self.rotations[i] + np.sin(ang)[:, None, None] * self._KR[i]
             + (1.0 - np.cos(ang))[:, None, None] * self._K2R[i])
        # at the end of a segment, its end waypoint exactly (not Exp(log) of it)
        R = np.where((local >= Ti)[:, None, None], self.rotations[i + 1], R)
        turn = self._turn[i]
        return x, v, a, R, sdot[:, None] * turn, sddot[:, None] * turn

    def _evaluate_blend(self, t):
        if self._law is not None:  # u in [0, 1] by the one law (17) over the duration
            u, udot, uddot = self._law.many(t)
        else:  # u = t inside [t_0, t_n], held outside
            t0, tn = self._u[0], self._u[-1]
            u = np.clip(t, t0, tn)
            udot = ((t > t0) & (t < tn)).astype(float)
            uddot = np.zeros_like(u)
        p, p1, p2 = self._xs(u)
        ud, udd = udot[:, None], uddot[:, None]
        x, v, a = p, p1 * ud, p2 * ud * ud + p1 * udd
        if self.rotations is None:
            return x, v, a, None, None, None
        psi, psi1, psi2 = self._rs(u)
        psi_dot = psi1 * ud
        psi_ddot = psi2 * ud * ud + psi1 * udd
        E, omega, alpha = _rotation_motion(psi, psi_dot, psi_ddot)
        return x, v, a, E @ self.rotations[0], omega, alpha

    def sample(self, t):
        x, v, a, *_ = self._evaluate(np.array([float(t)]))
        return x[0], v[0], a[0]

    def sample_many(self, t):
        x, v, a, *_ = self._evaluate(t)
        return x, v, a

    def target(self, t: float) -> Target:
        """The target at ``t`` [s]: a pose target when the waypoints have orientations,
        else a position target (``rotation=None``, no angular motion)."""
        return self.targets(np.array([float(t)]))[0]

    def targets(self, times) -> list[Target]:
        """:meth:`target` at every time of ``times`` [s], vectorized."""
        x, v, a, R, w, alpha = self._evaluate(times)
        return make_targets(x, R, v, w, a, alpha)

    def anchored(self, rotation):
        """Itself when the waypoints have orientations (absolute); else the same path
        holding ``rotation`` (3, 3) (zero angular velocity)."""
        if self.rotations is not None:
            return self
        return AnchoredPath(self, rotation, None)


# ---------------------------------------------------------------------------- files
def load_waypoints(path, *, speed_limit=None, angular_speed_limit=None, blend: bool = False,
                   duration=None) -> WaypointPath:
    """Read a waypoint file (CSV) into a :class:`WaypointPath`.

    The file is a table (:mod:`projik.paths.tables`: header, optional byte order mark,
    ``#`` comments, blank lines, any case) with the columns :data:`WAYPOINT_FORMAT`:
    ``x,y,z`` [m] and optionally ``qw,qx,qy,qz`` (a unit quaternion, all four) and ``t``
    [s], in any order. See :mod:`projik.paths.waypoints` for the curves and the timing.

    Args:
        path: The CSV file.
        speed_limit: Peak linear speed [m/s], required without a ``t`` column.
        angular_speed_limit: Peak angular speed [rad/s] without a ``t`` column (default
            :data:`DEFAULT_ANGULAR_SPEED_LIMIT`).
        blend: Join the waypoints with one C2 curve instead of stopping at each.
        duration: Total duration [s] without a ``t`` column (stretches the limits' timing).

    Raises:
        PathFileError: The file cannot be read or breaks a convention of
            :mod:`projik.paths.tables` (unknown, repeated or missing column, part of a
            quaternion, a cell that is not a finite number, a row of the wrong length, not
            UTF-8, too large), a value is out of its range (non-increasing ``t``, a
            quaternion of zero norm, a coordinate or a time beyond :data:`MAX_COORDINATE`
            or :data:`MAX_TIME`), fewer than two waypoints, or the timing options do not
            fit it; the message gives the file, the line and the column.
    """
    table = read_table(path, WAYPOINT_FORMAT)
    quaternions = table.column(*_QUATERNION) if table.has(*_QUATERNION) else None
    times = table.column("t") if table.has("t") else None
    file = _FilePath(path)
    try:
        return WaypointPath(table.column("x", "y", "z"), quaternions, times,
                            speed_limit=speed_limit, angular_speed_limit=angular_speed_limit,
                            blend=blend, duration=duration, name=file.name)
    except _RowError as exc:
        raise PathFileError(file, exc.problem, line=table.lines[exc.row],
                            column=exc.column) from None
    except InvalidParameter as exc:
        raise PathFileError(file, str(exc)) from None


__all__ = ["DEFAULT_ANGULAR_SPEED_LIMIT", "WaypointPath", "load_waypoints"]
