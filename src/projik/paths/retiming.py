"""Retiming: the same geometric path, with the fastest timing that keeps the joint speeds
within their limits (time-optimal path parameterization by toppra).

A path :math:`x(\\tau)` is given with its own time :math:`\\tau \\in [0, T]` (e.g. the motion
law (17) on a line). A tracked run of it (the *geometric pass*) gives the joint path
:math:`q(\\tau)`. toppra (reachability analysis, Pham and Pham 2018) then finds the fastest
:math:`\\tau(t)` with

.. math:: |q_i'(\\tau)\\,\\dot\\tau| \\le m\\,\\dot q_{i,\\max}, \\qquad
          |q_i''(\\tau)\\,\\dot\\tau^2 + q_i'(\\tau)\\,\\ddot\\tau| \\le m\\,\\ddot q_{i,\\max}

(the second only where the robot gives acceleration limits: the optional ``acceleration``
[rad/s^2] of a joint in the robot file; the bundled robots give none), where
:math:`m < 1` is a safety margin (:data:`VELOCITY_MARGIN`): toppra checks the constraints
at its grid points only, and the tracked run of the retimed path adds the null-space
motion of the objective, which the geometric pass ran at the old timing.

:class:`RetimedPath` wraps the original path as a time warp:
:math:`x(\\tau(t))`, velocity :math:`\\dot x(\\tau)\\dot\\tau`, acceleration
:math:`\\ddot x(\\tau)\\dot\\tau^2 + \\dot x(\\tau)\\ddot\\tau`, and the same for the angular
parts (:math:`\\omega\\dot\\tau`, :math:`\\alpha\\dot\\tau^2 + \\omega\\ddot\\tau`). It is a
:class:`~projik.paths.targets.Path` (``duration``, ``target``, ``targets``) and reads the
wrapped path through that protocol only; as a
:class:`~projik.paths.trajectories.Trajectory` it also answers ``sample``, ``sample_many``
and ``points``.

The rest-to-rest ends. Law (17) starts and stops at rest, so :math:`q'(\\tau) = 0` at both
ends and the velocity bound :math:`m\\dot q_{\\max}/|q'(\\tau)|` on :math:`\\dot\\tau` grows
without limit there: with velocity limits alone the "time-optimal" warp would cross the
slow ends of the law in no time and with unbounded :math:`\\ddot\\tau`. projik caps the
path speed at :math:`\\dot\\tau \\le` ``max_path_speed`` (default :data:`MAX_PATH_SPEED`,
ten times the original), as a velocity limit of a virtual joint :math:`q_{n+1} = \\tau`
handed to toppra with the others, and starts and ends the warp at the largest path speed
the limits allow there (the cap, or less where an acceleration limit binds:
:math:`|q''|\\dot\\tau^2 \\le m\\,\\ddot q_{\\max}`) rather than at rest: from rest, toppra's
constraints, checked at the grid points, let the first interval overshoot the acceleration
limits, since :math:`q' = 0` there leaves :math:`\\ddot\\tau` unconstrained. Because
:math:`q'` vanishes at the ends, the retimed motion still starts and ends at rest
(:math:`\\dot x = \\dot x(\\tau)\\dot\\tau = 0`), and :math:`\\dot\\tau` stays continuous.
Without acceleration limits the timing is limited by the velocities alone, and the joints
reach their speed limits within a few milliseconds.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

import numpy as np

from ..errors import RetimingError
from ..model.limits import peak_velocity_ratio, recorded_speeds, velocity_limits
from .targets import Target, make_targets, sample_targets
from .trajectories import Trajectory

#: Fraction of each limit toppra is given (toppra checks the constraints at its grid
#: points; the tracked run adds the objective's null-space motion).
VELOCITY_MARGIN = 0.97
#: The margins tried in turn by :func:`retime_and_track` until the tracked run keeps
#: every joint within its velocity limit.
MARGINS = (0.97, 0.9, 0.8, 0.65, 0.5)
#: Largest path speed :math:`\\dot\\tau` of the warp (the original timing is 1).
MAX_PATH_SPEED = 10.0
#: Grid points of the parameterization (uniform in the path's own time).
GRID_POINTS = 2001
#: Slack on the velocity ratio of the verified run (float noise of the ratio itself).
RATIO_TOLERANCE = 1e-9


@dataclass(frozen=True)
class TimeWarp:
    """:math:`\\tau(t)`: piecewise quadratic in ``t`` (toppra's constant path acceleration
    on each grid interval), so :math:`\\dot\\tau` is continuous and :math:`\\ddot\\tau`
    piecewise constant.

    Attributes:
        t: Knot times [s], (K,). tau: Path times at the knots [s]. tau_dot: Path speed
            :math:`\\dot\\tau` at the knots [-].
    """

    t: np.ndarray
    tau: np.ndarray
    tau_dot: np.ndarray

    @property
    def duration(self) -> float:
        return float(self.t[-1])

    def __call__(self, t) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(tau, tau_dot, tau_ddot)`` at the times ``t`` [s] (clamped to the warp)."""
        t = np.clip(np.asarray(t, dtype=float), 0.0, self.duration)
        k = np.clip(np.searchsorted(self.t, t, side="right") - 1, 0, len(self.t) - 2)
        h = np.diff(self.t)[k]
        r = t - self.t[k]
        v0, v1 = self.tau_dot[k], self.tau_dot[k + 1]
        a = np.where(h > 0.0, (v1 - v0) / np.where(h > 0.0, h, 1.0), 0.0)
        tau = self.tau[k] + v0 * r + 0.5 * a * r * r
        return np.minimum(tau, self.tau[-1]), v0 + a * r, a


def warp_from_parameterization(ss: np.ndarray, sd: np.ndarray) -> TimeWarp:
    """The warp of a parameterization ``sd`` = :math:`\\dot s` at the grid ``ss``, with
    :math:`\\dot s^2` linear in ``s`` on each interval (TOPP-RA's model): interval ``i``
    takes :math:`2\\Delta s/(\\dot s_i + \\dot s_{i+1})`."""
    ss = np.asarray(ss, float)
    sd = np.maximum(np.asarray(sd, float), 0.0)
    pair = sd[1:] + sd[:-1]
    if np.any(pair <= 0.0):
        raise RetimingError("the parameterization stops inside the path (zero path speed "
                            "on a grid interval)")
    t = np.concatenate(([0.0], np.cumsum(2.0 * np.diff(ss) / pair)))
    return TimeWarp(t, ss, sd)


class RetimedPath(Trajectory):
    """A path run along a time warp :math:`\\tau(t)`: the same geometry, a new timing.

    Args:
        path: The original path (any :class:`~projik.paths.targets.Path`).
        warp: The :class:`TimeWarp` from the new time ``t`` [s] to the path's own time.

    Attributes:
        name: The original path's name. duration: The new duration [s].
        original_duration: The original path's duration [s].
    """

    def __init__(self, path, warp: TimeWarp):
        self.path = path
        self.warp = warp
        self.name = getattr(path, "name", "path")
        self.duration = warp.duration
        self.original_duration = float(path.duration)

    def anchored(self, rotation) -> RetimedPath:
        """The pose task's anchoring at the start orientation ``rotation`` (3, 3): the
        wrapped path anchored (when it can be), under the same warp."""
        anchored = getattr(self.path, "anchored", None)
        return RetimedPath(anchored(rotation), self.warp) if anchored is not None else self

    def sample(self, t):
        x, v, a = self.sample_many(np.array([float(t)]))
        return x[0], v[0], a[0]

    def sample_many(self, t):
        """``(x_d, xdot_d, xddot_d)`` at the times ``t`` [s]: [m], [m/s], [m/s^2], (N, 3)."""
        targets = self.targets(t)
        x = np.array([g.position for g in targets], float).reshape(-1, 3)
        v = np.array([g.linear_velocity for g in targets], float).reshape(-1, 3)
        a = np.array([g.linear_acceleration for g in targets], float).reshape(-1, 3)
        return x, v, a

    def points(self, count: int = 200) -> np.ndarray:
        return self.sample_many(np.linspace(0.0, self.duration, count))[0]

    def targets(self, times) -> list[Target]:
        """:meth:`target` at every time of ``times`` [s], vectorized: the wrapped path's
        targets at the warped times, read through the path protocol
        (:func:`~projik.paths.targets.sample_targets`), their derivatives scaled."""
        times = np.asarray(times, float).reshape(-1)
        tau, td, tdd = self.warp(times)
        original = sample_targets(self.path, tau)
        if not original:
            return []
        v = np.array([g.velocity for g in original], float).reshape(-1, 6)
        a = np.array([g.acceleration for g in original], float).reshape(-1, 6)
        v, a = v * td[:, None], a * (td * td)[:, None] + v * tdd[:, None]
        x = np.array([g.position for g in original], float).reshape(-1, 3)
        rotations = [g.rotation for g in original]
        if all(R is None for R in rotations):
            return make_targets(x, None, v[:, :3], v[:, 3:], a[:, :3], a[:, 3:])
        if any(R is None for R in rotations):  # a path that mixes both kinds: one by one
            return [Target(xi, R, vi, ai)
                    for xi, R, vi, ai in zip(x, rotations, v, a, strict=True)]
        return make_targets(x, np.array(rotations, float), v[:, :3], v[:, 3:], a[:, :3],
                            a[:, 3:])

    def target(self, t: float) -> Target:
        """The :class:`~projik.paths.targets.Target` at ``t`` [s]: position (and rotation) at
        :math:`\\tau(t)`, twist times :math:`\\dot\\tau`, acceleration
        :math:`a\\dot\\tau^2 + v\\ddot\\tau`."""
        return self.targets([t])[0]


def require_velocity_limits(robot) -> np.ndarray:
    """The robot's velocity limits [rad/s] (NaN where a joint has none).

    Raises:
        RetimingError: when no joint has one.
    """
    vmax = velocity_limits(robot)
    if not np.isfinite(vmax).any():
        raise RetimingError(f"robot '{getattr(robot, 'name', '?')}' gives no velocity limits "
                            "(URDF <limit velocity> is 0 on every joint): there is nothing "
                            "to retime against")
    return vmax


def _acceleration_limits(robot, given):
    if given is not None:
        a = np.asarray(given, float).reshape(-1)
    else:
        a = getattr(robot, "acceleration_limit", None)
        if a is None:
            return None
        a = np.asarray(a, float).reshape(-1)
    if a.size != np.asarray(robot.lower).size:
        raise RetimingError(f"acceleration limits must be {np.asarray(robot.lower).size} "
                            f"numbers [rad/s^2], got {a.size}")
    ok = np.isfinite(a) & (a > 0.0)
    return np.where(ok, a, np.inf) if ok.any() else None


def retime(robot, path, tau, q, *, margin: float = VELOCITY_MARGIN,
           max_path_speed: float = MAX_PATH_SPEED, acceleration_limit=None,
           grid_points: int = GRID_POINTS) -> RetimedPath:
    """The time-optimal timing of a joint path :math:`q(\\tau)` under the velocity limits.

    Args:
        robot: Has ``velocity_limit`` [rad/s] (and optionally ``acceleration_limit``
            [rad/s^2]) and ``lower``.
        path: The original path, sampled by the geometric pass at its own times ``tau``.
        tau: Path times of the samples [s], (N,), increasing, from 0 to the path's duration.
        q: Joint positions at those times [rad], (N, n) (a tracked run's history).
        margin: Fraction of every limit given to toppra, ``0 < margin <= 1``.
        max_path_speed: Cap on :math:`\\dot\\tau` (see the module's note on the ends).
        acceleration_limit: Joint acceleration limits [rad/s^2] (n,); default the robot's
            ``acceleration_limit`` if it has one, else none.
        grid_points: Grid points of the parameterization.

    Returns:
        The :class:`RetimedPath`.

    Raises:
        RetimingError: without velocity limits, for a bad joint path, or when toppra finds
            no parameterization.
    """
    import toppra  # toppra (and its scipy parts): imported only when a path is retimed
    import toppra.constraint

    tau, q, vmax = _joint_path(robot, tau, q, margin, max_path_speed)
    span = float(tau[-1] - tau[0])
    # the joint path, and the virtual joint q_{n+1} = tau that carries the path-speed cap
    ends = _rest_ends(path, tau)
    qa = np.column_stack((q, tau))
    d_end = np.zeros(vmax.size + 1)
    d_end[-1] = 1.0
    bc = ((1, d_end), (1, d_end)) if ends else "not-a-knot"
    spline = toppra.SplineInterpolator(tau, qa, bc_type=bc)
    vlim = np.append(np.where(np.isfinite(vmax), margin * vmax, 1e12), max_path_speed)
    constraints = [toppra.constraint.JointVelocityConstraint(vlim)]
    amax = _acceleration_limits(robot, acceleration_limit)
    if amax is not None:
        alim = np.append(np.where(np.isfinite(amax), margin * amax, 1e12), 1e12)
        constraints.append(toppra.constraint.JointAccelerationConstraint(alim))
    grid = np.linspace(tau[0], tau[-1], int(max(grid_points, 2)))
    grid[-1] = tau[-1]
    # where the path rests (q' = 0) the warp starts and ends at the largest feasible path
    # speed (the arm still starts at rest); else at rest
    boundaries = ((_boundary_speed(spline, tau[0], vlim, amax, margin),
                   _boundary_speed(spline, tau[-1], vlim, amax, margin)), (0.0, 0.0))
    sd = _parameterize(constraints, spline, grid, boundaries if ends else boundaries[1:])
    if sd is None:
        raise RetimingError(f"toppra found no feasible timing of the {span:.3g} s path "
                            "under the joint limits")
    return RetimedPath(path, warp_from_parameterization(grid, sd))


def _joint_path(robot, tau, q, margin, max_path_speed):
    """``(tau, q, vmax)``: the joint path as float arrays and the velocity limits, checked."""
    if not (0.0 < margin <= 1.0):
        raise RetimingError(f"margin must be in (0, 1], got {margin}")
    if not (math.isfinite(max_path_speed) and max_path_speed > 0.0):
        raise RetimingError(f"max_path_speed must be positive, got {max_path_speed}")
    tau = np.asarray(tau, float).reshape(-1)
    q = np.asarray(q, float)
    vmax = require_velocity_limits(robot)
    if q.ndim != 2 or q.shape != (tau.size, vmax.size) or tau.size < 2:
        raise RetimingError(f"the joint path must be ({tau.size}, {vmax.size}) with at least "
                            f"2 samples, got {q.shape}")
    if not (np.all(np.isfinite(q)) and np.all(np.diff(tau) > 0.0)):
        raise RetimingError("the joint path has non-finite postures or non-increasing times")
    return tau, q, vmax


def _parameterize(constraints, spline, grid, boundaries):
    """toppra's path speeds :math:`\\dot s` at the grid, for the first pair of boundary
    speeds that is feasible (``None`` when none is)."""
    import toppra.algorithm  # toppra: imported only when a path is retimed

    logging.getLogger("toppra").setLevel(logging.ERROR)
    for start, end in boundaries:
        instance = toppra.algorithm.TOPPRA(constraints, spline, gridpoints=grid,
                                           parametrizer="ParametrizeConstAccel")
        try:
            sd = instance.compute_parameterization(start, end)[1]
        except Exception:  # noqa: BLE001  (toppra raises bare exceptions on infeasibility)
            sd = None
        if sd is not None and np.all(np.isfinite(sd)):
            return sd
    return None


def _boundary_speed(spline, s, vlim, amax, margin) -> float:
    """The largest path speed at an end ``s`` of the path that keeps the velocity limits
    ``vlim`` (the last is the path-speed cap) and, with :math:`\\ddot\\tau` free there
    (:math:`q' = 0`), the acceleration limits: :math:`|q''|\\dot\\tau^2 \\le m\\,\\ddot q_{\\max}`;
    one per mille below it, so that toppra's controllable set holds it."""
    d1 = np.abs(spline(np.array([s]), 1)[0])
    speed = float(np.min(np.where(d1 > 0.0, vlim / np.where(d1 > 0.0, d1, 1.0), np.inf)))
    if amax is not None:
        d2 = np.abs(spline(np.array([s]), 2)[0][:-1])
        bound = np.where(d2 > 0.0, margin * amax / np.where(d2 > 0.0, d2, 1.0), np.inf)
        speed = min(speed, float(np.sqrt(np.min(bound))))
    return 0.999 * speed


def _rest_ends(path, tau) -> bool:
    """Whether the path starts and ends at rest (zero velocity)."""
    try:
        v = np.array([g.velocity for g in sample_targets(path, np.array([tau[0], tau[-1]]))])
    except Exception:  # noqa: BLE001  (a path that cannot say is treated as moving)
        return False
    return bool(np.all(np.abs(v) < 1e-12))


@dataclass
class RetimedRun:
    """The outcome of :func:`retime_and_track`.

    Attributes:
        geometric: The run of the original path (the joint path that was retimed).
        path: The :class:`RetimedPath`. result: The tracked run of the retimed path.
        margin: The margin that was kept. attempts: Margins tried, in order.
        max_joint_velocity_ratio: Of ``result`` (``None`` without limits).
    """

    geometric: object
    path: RetimedPath
    result: object
    margin: float
    attempts: tuple[float, ...]
    max_joint_velocity_ratio: float | None


def retime_and_track(robot, path, track_path, *, margins=MARGINS,
                     max_path_speed: float = MAX_PATH_SPEED, acceleration_limit=None,
                     geometric=None) -> RetimedRun:
    """Track once, retime the joint path, track the retimed path, and check it.

    The tracked run of the retimed path is not exactly the retimed joint path: the null
    space moves with the objective at the new timing. So the run is checked, and the path
    is retimed again with the next, smaller margin of ``margins`` until every joint stays
    within :math:`(1 + ` :data:`RATIO_TOLERANCE` :math:`)` times its velocity limit, read
    from the command and from the recorded motion between two samples
    (:func:`~projik.model.limits.recorded_speeds`).

    Args:
        robot: The robot.
        path: The original path (its own time is the parameter).
        track_path: ``track_path(path) -> TrackingResult``: one tracked run (same
            configuration, objective and obstacles each time).
        margins: Margins to try, in order.
        max_path_speed: See :func:`retime`.
        acceleration_limit: See :func:`retime`.
        geometric: The geometric pass if already run.

    Raises:
        RetimingError: when the geometric pass stopped early or no margin keeps the run
            within its limits.
    """
    require_velocity_limits(robot)
    geometric = geometric if geometric is not None else track_path(path)
    h = geometric.history
    duration = float(path.duration)
    # the path's own time of each sample (the run's time, unless the limits slowed it)
    tau = getattr(h, "path_time", h.t)
    if len(h) < 2 or float(tau[-1]) < duration - 1e-9 * max(1.0, duration):
        reached = float(tau[-1]) if len(h) else 0.0
        raise RetimingError(f"the geometric pass stopped at t = {reached:.4f} s of "
                            f"{duration:g} s ({geometric.status}): only a path the arm can "
                            "follow can be retimed")
    tried = []
    ratio = None
    for m in margins:
        tried.append(float(m))
        retimed = retime(robot, path, tau, h.q, margin=m, max_path_speed=max_path_speed,
                         acceleration_limit=acceleration_limit)
        result = track_path(retimed)
        # the command and the recorded motion between two samples, the faster of the two
        run = result.history
        ratio = peak_velocity_ratio(recorded_speeds(run.t, run.qdot, run.q), robot)
        finished = len(result.history) and float(result.history.t[-1]) >= (
            retimed.duration - 1e-9 * max(1.0, retimed.duration))
        if finished and (ratio is None or ratio <= 1.0 + RATIO_TOLERANCE):
            return RetimedRun(geometric, retimed, result, float(m), tuple(tried), ratio)
    shown = "-" if ratio is None else f"{ratio:.3g}"
    raise RetimingError(f"no retimed run stayed within the velocity limits (margins "
                        f"{', '.join(f'{m:g}' for m in tried)}; last ratio {shown})")


__all__ = ["GRID_POINTS", "MARGINS", "MAX_PATH_SPEED", "RATIO_TOLERANCE", "VELOCITY_MARGIN",
           "RetimedPath", "RetimedRun", "RetimingError", "TimeWarp", "require_velocity_limits",
           "retime", "retime_and_track", "warp_from_parameterization"]
