"""What a run did to the robot's limits: joint ranges, joint speeds, obstacles, and why it stopped.

These functions read a run's history after the fact (times ``t`` (N,), positions ``q``
(N, n), velocities ``qdot`` (N, n)) against the robot's limits, so that no limit is crossed
in silence:

- :func:`range_report`: the smallest margin to the joint ranges and every joint that left
  its range (first time, worst excess [rad]);
- :func:`velocity_report`: :math:`\\max_{k,i} |\\dot q_i(t_k)| / \\dot q_{i,\\max}` (the
  ``max_joint_velocity_ratio``), where and when it is reached, and every joint above its
  limit; given the positions too, the speed of a sample is the larger of the command
  :math:`|\\dot q_i(t_k)|` and the motion recorded since the sample before,
  :math:`|q_i(t_k) - q_i(t_{k-1})| / (t_k - t_{k-1})` (a coordinate projection that moves
  the joints more than their command is then reported, not only the command). A joint
  whose limit is 0, not finite or above :data:`UNLIMITED_VELOCITY` has no velocity limit
  (a URDF ``<limit velocity="0">``: urdfdom refuses a revolute joint without the
  attribute, and Pinocchio reads 0); a robot with none reports ``None``;
- :func:`collision_report`: a negative obstacle clearance is a collision: the link, the
  obstacle, the first time and the depth;
- :func:`stop_report`: why a run stopped (``None`` when it finished, else one of
  :data:`STOP_REASONS`), kept apart from what it measured;
- :func:`limit_summary`: all of the above as the JSON-ready fields of ``summary.json``.

The robot is anything with ``lower``, ``upper`` [rad or m], ``velocity_limit`` [rad/s or m/s]
and ``joint_names`` (a :class:`~projik.model.robot.Robot`).
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np
import pinocchio as pin

from ..errors import DimensionError
from ..model.limits import (
    SPEED_ROUNDING,
    UNLIMITED_POSITION,
    recorded_speeds,
    velocity_limits,
    velocity_ratios,
)
from ..solve.objectives import ObstacleScene

#: Why a run can stop before the end of its path (``stop_reason`` in ``summary.json``).
STOP_REASONS = ("unreachable", "joint_limit", "singular", "diverged")


@dataclass(frozen=True)
class _JointEvent:
    """A joint that broke one of its limits: its name, index (0-based) and the first
    recorded time it did [s]; subclasses add what and when it was worst."""

    joint: str
    index: int
    first_time_s: float

    def as_dict(self) -> dict:
        """Every field but ``index``, in field order (the summary's form)."""
        return {f.name: getattr(self, f.name) for f in fields(self) if f.name != "index"}


# ------------------------------------------------------------------------------ ranges
@dataclass(frozen=True)
class RangeCrossing(_JointEvent):
    """A joint that left its range.

    Attributes:
        joint: Joint name. index: Its index (0-based).
        first_time_s: First recorded time outside the range [s].
        worst_excess: Largest distance outside the range [rad or m] (positive).
        worst_time_s: When that largest excess was reached [s].
        side: ``lower`` or ``upper``: the limit crossed at the worst excess.
    """

    worst_excess: float
    worst_time_s: float
    side: str


@dataclass(frozen=True)
class RangeReport:
    """Joint positions against the joint ranges.

    Attributes:
        min_margin: :math:`\\min_{k,i} \\min(q_i - q_{i,\\min}, q_{i,\\max} - q_i)` [rad or
            m]; negative when a joint left its range; ``None`` without samples or limits.
        joint: The joint of the smallest margin. time_s: When [s].
        crossings: Every joint that left its range, in joint order.
    """

    min_margin: float | None
    joint: str | None
    time_s: float | None
    crossings: tuple[RangeCrossing, ...]

    @property
    def inside(self) -> bool:
        """Whether every recorded posture is inside the ranges."""
        return not self.crossings


def _check(t, values, n, name):
    t = np.asarray(t, dtype=float).reshape(-1)
    values = np.asarray(values, dtype=float)
    if values.ndim != 2 or values.shape != (t.size, n):
        raise DimensionError(f"{name} must have shape ({t.size}, {n}) to match t and the "
                             f"robot's {n} joints, got {values.shape}")
    return t, values


def range_report(t, q, robot) -> RangeReport:
    """The margins of ``q`` to the robot's joint ranges, and every crossing.

    Args:
        t: Times [s], (N,).
        q: Joint positions [rad or m], (N, n).
        robot: Has ``lower``, ``upper`` (n,) and ``joint_names``.

    Returns:
        The :class:`RangeReport`. Joints with an infinite or huge range are ignored; rows
        with a NaN (a diverged step) are skipped.
    """
    lower = np.asarray(robot.lower, dtype=float)
    upper = np.asarray(robot.upper, dtype=float)
    names = list(robot.joint_names)
    t, q = _check(t, q, lower.size, "q")
    limited = (np.isfinite(lower) & np.isfinite(upper) & (np.abs(lower) < UNLIMITED_POSITION)
               & (np.abs(upper) < UNLIMITED_POSITION))
    below = q - lower  # [rad], negative below the range
    above = upper - q  # negative above the range
    margin = np.minimum(below, above)
    margin = np.where(limited[None, :] & np.isfinite(margin), margin, np.inf)
    if margin.size == 0 or not np.isfinite(margin).any():
        return RangeReport(None, None, None, ())
    k, i = np.unravel_index(int(np.argmin(margin)), margin.shape)
    crossings = []
    for j in range(lower.size):
        out = margin[:, j] < 0.0
        if not out.any():
            continue
        first = int(np.argmax(out))
        worst = int(np.argmin(margin[:, j]))
        side = "lower" if below[worst, j] < above[worst, j] else "upper"
        crossings.append(RangeCrossing(names[j], j, float(t[first]),
                                       float(-margin[worst, j]), float(t[worst]), side))
    return RangeReport(float(margin[k, i]), names[i], float(t[k]), tuple(crossings))


# -------------------------------------------------------------------------- velocities
@dataclass(frozen=True)
class VelocityExcess(_JointEvent):
    """A joint faster than its velocity limit.

    Attributes:
        joint: Joint name. index: Its index (0-based).
        first_time_s: First recorded time above the limit [s].
        max_ratio: Its largest :math:`|\\dot q_i| / \\dot q_{i,\\max}`. max_time_s: When [s].
        limit: Its velocity limit [rad/s or m/s].
    """

    max_ratio: float
    max_time_s: float
    limit: float


@dataclass(frozen=True)
class VelocityReport:
    """Joint velocities against the velocity limits.

    Attributes:
        max_joint_velocity_ratio: :math:`\\max_{k,i} |\\dot q_i(t_k)| / \\dot q_{i,\\max}`
            over the joints that have a limit (the speed of a sample: see
            :func:`velocity_report`); ``None`` when no joint has one (or there are
            no samples).
        joint: The joint where it is reached. time_s: When [s].
        limit: That joint's velocity limit [rad/s or m/s].
        velocity: Its speed there [rad/s or m/s] (signed): the command, or the recorded
            motion when that is faster.
        exceeding: Every joint above its limit (ratio > 1), in joint order.
        unlimited: Names of the joints without a velocity limit.
    """

    max_joint_velocity_ratio: float | None
    joint: str | None
    time_s: float | None
    limit: float | None
    velocity: float | None
    exceeding: tuple[VelocityExcess, ...]
    unlimited: tuple[str, ...]

    @property
    def within(self) -> bool:
        """Whether no joint exceeded its limit (true without limits)."""
        return not self.exceeding


def velocity_report(t, qdot, robot, q=None) -> VelocityReport:
    """The largest ratio of joint speed to velocity limit, and every joint above 1 (by more
    than :data:`~projik.model.limits.SPEED_ROUNDING`).

    Args:
        t: Times [s], (N,).
        qdot: Joint velocities [rad/s or m/s], (N, n).
        robot: Has ``velocity_limit`` (n,) and ``joint_names``.
        q: Joint positions [rad or m], (N, n), optional: the speed of sample ``k > 0`` is
            then the larger of :math:`|\\dot q_i(t_k)|` and the recorded motion
            :math:`|q_i(t_k) - q_i(t_{k-1})| / (t_k - t_{k-1})` (:func:`recorded_speeds`).

    Returns:
        The :class:`VelocityReport`; its ratio is ``None`` when the robot gives no velocity
        limit (0, infinite or above :data:`UNLIMITED_VELOCITY`), never a division by zero.
    """
    limit = velocity_limits(robot)
    names = list(robot.joint_names)
    t, qdot = _check(t, qdot, limit.size, "qdot")
    if q is not None:
        qdot = recorded_speeds(t, qdot, _check(t, q, limit.size, "q")[1])
    has = np.isfinite(limit)
    unlimited = tuple(names[j] for j in range(limit.size) if not has[j])
    if not has.any() or t.size == 0:
        return VelocityReport(None, None, None, None, None, (), unlimited)
    ratio = velocity_ratios(qdot, limit)
    if not (ratio > -np.inf).any():
        return VelocityReport(None, None, None, None, None, (), unlimited)
    k, i = np.unravel_index(int(np.argmax(ratio)), ratio.shape)
    exceeding = []
    for j in np.flatnonzero(has):
        over = ratio[:, j] > 1.0 + SPEED_ROUNDING
        if not over.any():
            continue
        worst = int(np.argmax(ratio[:, j]))
        exceeding.append(VelocityExcess(names[j], int(j), float(t[int(np.argmax(over))]),
                                        float(ratio[worst, j]), float(t[worst]),
                                        float(limit[j])))
    return VelocityReport(float(ratio[k, i]), names[i], float(t[k]), float(limit[i]),
                          float(qdot[k, i]), tuple(exceeding), unlimited)


# --------------------------------------------------------------------------- obstacles
@dataclass(frozen=True)
class Collision:
    """The robot inside an obstacle (a negative clearance).

    Attributes:
        first_time_s: First recorded time of a negative clearance [s].
        link: The robot's body (link) that enters the obstacle first.
        geometry: Its collision geometry object.
        obstacle: Index of the obstacle sphere. centre: Its centre [m]. radius: [m].
        depth_m: Deepest penetration over the run [m] (positive).
        worst_time_s: When the penetration is deepest [s].
    """

    first_time_s: float
    link: str
    geometry: str
    obstacle: int
    centre: tuple[float, float, float]
    radius: float
    depth_m: float
    worst_time_s: float

    def as_dict(self) -> dict:
        return {"first_time_s": self.first_time_s, "link": self.link,
                "geometry": self.geometry, "obstacle": self.obstacle,
                "centre": list(self.centre), "radius": self.radius,
                "depth_m": self.depth_m, "worst_time_s": self.worst_time_s}


def closest_link(robot, scene, q) -> tuple[float, str, str, int]:
    """The closest robot/obstacle pair at ``q``, with the robot's link named.

    Args:
        robot: The robot (its Pinocchio data is overwritten).
        scene: An :class:`~projik.solve.objectives.ObstacleScene` of that robot.
        q: Joint positions [rad], (n,).

    Returns:
        ``(distance [m], link, geometry, obstacle index)``; the link is the body (frame)
        that carries the collision geometry.
    """
    robot.kinematics(np.asarray(q, dtype=float))
    gm, gd = scene.geometry_model, scene.geometry_data
    pin.updateGeometryPlacements(robot.model, robot.data, gm, gd)
    best = pin.computeDistances(gm, gd)
    pair = gm.collisionPairs[best]
    geometry = gm.geometryObjects[pair.first]
    frame = geometry.parentFrame
    link = (robot.model.frames[frame].name if 0 <= frame < len(robot.model.frames)
            else robot.model.names[geometry.parentJoint])
    return (float(gd.distanceResults[best].min_distance), link, geometry.name,
            scene.obstacle_ids.index(pair.second))


def collision_report(t, q, clearance, robot, obstacles, scene=None) -> Collision | None:
    """The first collision of a run, from its recorded clearances.

    Args:
        t: Times [s], (N,). q: Joint positions [rad], (N, n).
        clearance: Recorded distance to the nearest obstacle [m], (N,) (NaN without one).
        robot: The robot. obstacles: The obstacle spheres
            (:class:`~projik.solve.objectives.Sphere`).
        scene: The run's :class:`~projik.solve.objectives.ObstacleScene` (built when omitted).

    Returns:
        ``None`` when the clearance never goes below zero, else the :class:`Collision`; the
        link is found again from the geometry at the first colliding posture.
    """
    clearance = np.asarray(clearance, dtype=float).reshape(-1)
    t, q = _check(t, q, np.asarray(robot.lower).size, "q")
    inside = np.isfinite(clearance) & (clearance < 0.0)
    if not obstacles or not inside.any():
        return None
    if scene is None:
        scene = ObstacleScene(robot, list(obstacles))
    first = int(np.argmax(inside))
    worst = int(np.nanargmin(np.where(inside, clearance, np.nan)))
    _, link, geometry, k = closest_link(robot, scene, q[first])
    sphere = obstacles[k]
    return Collision(float(t[first]), link, geometry, k,
                     tuple(float(c) for c in sphere.centre), float(sphere.radius),
                     float(-clearance[worst]), float(t[worst]))


def clearance_summary(t, q, robot, self_pairs=None, scene_pairs=None) -> dict:
    """The self and scene distance fields of ``summary.json``, computed on the recorded
    postures (the run's own cost is unchanged).

    Args:
        t: Times [s], (N,). q: Joint positions [rad or m], (N, n).
        robot: The robot (its Pinocchio data is overwritten).
        self_pairs, scene_pairs: :class:`~projik.model.collision.CollisionPairs` of the
            robot's own body and of the scene, or ``None`` when not checked.

    Returns:
        For ``self`` and ``scene``: ``min_<kind>_distance_m`` (signed [m], negative in
        contact), ``<kind>_pair`` (``[link, link]`` or ``[link, object]``),
        ``min_<kind>_distance_time_s``, ``<kind>_contact_time_s`` (first time below 0)
        and ``<kind>_pairs`` (how many pairs were checked; ``None`` when not checked);
        ``srdf``: the SRDF the self pairs were filtered by.
    """
    fields = {}
    for kind, pairs in (("self", self_pairs), ("scene", scene_pairs)):
        c = pairs.along(robot, t, q) if pairs is not None else None
        fields[f"min_{kind}_distance_m"] = None if c is None else c.distance
        fields[f"{kind}_pair"] = None if c is None else [c.first, c.second]
        fields[f"min_{kind}_distance_time_s"] = None if c is None else c.time_s
        fields[f"{kind}_contact_time_s"] = None if c is None else c.contact_time_s
        fields[f"{kind}_pairs"] = None if pairs is None else len(pairs)
    srdf = getattr(self_pairs, "srdf", None)
    fields["srdf"] = None if srdf is None else str(srdf)
    return fields


def clearance_warnings(summary: dict) -> list[str]:
    """The ``warning:`` lines of :func:`clearance_summary`'s fields: one per kind whose
    smallest distance is below 0 (a contact); none for an ``--obstacle`` sphere whose
    ``collision`` (:func:`collision_report`) has its line already."""
    lines = []
    d, pair = summary.get("min_self_distance_m"), summary.get("self_pair")
    if d is not None and d < 0.0:
        lines.append(f"warning: links '{pair[0]}' and '{pair[1]}' are {-d:.4f} m inside "
                     f"each other at t = {summary['min_self_distance_time_s']:.3f} s "
                     f"(self-collision from t = {summary['self_contact_time_s']:.3f} s)")
    d, pair = summary.get("min_scene_distance_m"), summary.get("scene_pair")
    col = summary.get("collision")
    if col and pair is not None and pair[1] == f"obstacle_{col['obstacle']}":
        d = None  # that obstacle sphere's collision has its own line
    if d is not None and d < 0.0:
        lines.append(f"warning: link '{pair[0]}' is {-d:.4f} m inside scene object "
                     f"'{pair[1]}' at t = {summary['min_scene_distance_time_s']:.3f} s "
                     f"(in contact from t = {summary['scene_contact_time_s']:.3f} s)")
    return lines


# ------------------------------------------------------------------------------- stops
@dataclass(frozen=True)
class StopReport:
    """Why a run stopped.

    Attributes:
        reason: ``None`` when the run reached the end of its path, else one of
            :data:`STOP_REASONS`.
        time_s: The time of the target the run could not reach [s] (``None`` when it
            finished): the step after the last recorded one, 0 when the start failed.
        message: The run's own explanation (``""`` when it finished).
    """

    reason: str | None
    time_s: float | None
    message: str


def stop_report(result, duration: float | None = None) -> StopReport:
    """Map a run's status to why it stopped, apart from what it measured.

    The status ``ok`` and ``singular`` of a run that reached its last step are a finished
    run (``reason`` ``None``; the damped steps of ``singular`` are a measurement, counted
    in ``singular_steps``). A run that stopped early is ``diverged`` when its message or
    its last posture says so (non-finite numbers), else its status (``unreachable``,
    ``joint_limit``, ``singular``). A result that carries ``stop_reason`` itself (the step
    loop's) is taken at its word.

    Args:
        result: A :class:`~projik.solve.tracking.TrackingResult`.
        duration: The path's duration [s], to tell a finished run from a stopped one when
            the status alone cannot (optional).
    """
    h = result.history
    own = getattr(result, "stop_reason", None)
    message = result.message or ""
    dt = float(result.config.dt)
    last = float(h.t[-1]) if len(h) else None
    if own is not None:
        time_s = getattr(result, "stop_time_s", None)
        return StopReport(own, time_s if time_s is not None else _next(last, dt, duration),
                          message)
    finished = result.status in ("ok", "singular") and last is not None  # none: the start
    if finished and duration is not None:  # the path's own time: the limits may stretch it
        reached = float(h.path_time[-1]) if hasattr(h, "path_time") else last
        finished = reached >= duration - 1e-9 * max(1.0, duration)
    diverged = ("diverge" in message.lower()
                or (len(h) > 0 and not np.isfinite(h.q[-1]).all()))
    if finished and not diverged:
        return StopReport(None, None, "")
    if diverged:
        reason = "diverged"
    elif result.status in STOP_REASONS:
        reason = result.status
    else:  # an unknown status: say it as it is rather than hide it
        reason = str(result.status)
    return StopReport(reason, _next(last, dt, duration), message)


def _next(last, dt, duration):
    if last is None:
        return 0.0
    t = last + dt
    return float(min(t, duration)) if duration is not None else float(t)


# ----------------------------------------------------------------------------- summary
def limit_summary(result, robot, obstacles=None, duration: float | None = None,
                  scene=None) -> dict:
    """The limit fields of ``summary.json`` for one run (JSON-ready).

    Args:
        result: A :class:`~projik.solve.tracking.TrackingResult`.
        robot: The robot of the run.
        obstacles: The obstacle spheres, for the collision report (optional).
        duration: The path's duration [s], for :func:`stop_report` (optional).
        scene: The run's obstacle scene (built from ``obstacles`` when omitted).

    Returns:
        ``max_joint_velocity_ratio``, ``velocity_limit_joint``, ``velocity_limit_time_s``,
        ``velocity_limit_rad_s`` (that joint's limit), ``velocity_limits`` (``"all"``,
        ``"partial"`` or ``"none"``: which joints have one), ``velocity_unlimited_joints``,
        ``velocity_crossings`` (list of
        ``joint, first_time_s, max_ratio, max_time_s, limit``),
        ``min_joint_limit_margin_joint``, ``min_joint_limit_margin_time_s``,
        ``range_crossings`` (list of ``joint, first_time_s, worst_excess, worst_time_s,
        side``), ``collision`` (``None`` or ``first_time_s, link, geometry, obstacle,
        centre, radius, depth_m, worst_time_s``), ``stop_reason``, ``stop_time_s``,
        ``stop_message``.
    """
    h = result.history
    vel = velocity_report(h.t, h.qdot, robot, h.q)
    rng = range_report(h.t, h.q, robot)
    collision = (collision_report(h.t, h.q, h.clearance, robot, list(obstacles), scene)
                 if obstacles else None)
    stop = stop_report(result, duration)
    return {
        "max_joint_velocity_ratio": vel.max_joint_velocity_ratio,
        "velocity_limit_joint": vel.joint,
        "velocity_limit_time_s": vel.time_s,
        "velocity_limit_rad_s": vel.limit,
        "velocity_limits": ("all" if not vel.unlimited else "none"
                            if len(vel.unlimited) == len(robot.joint_names) else "partial"),
        "velocity_unlimited_joints": list(vel.unlimited),
        "velocity_crossings": [e.as_dict() for e in vel.exceeding],
        "min_joint_limit_margin_joint": rng.joint,
        "min_joint_limit_margin_time_s": rng.time_s,
        "range_crossings": [c.as_dict() for c in rng.crossings],
        "collision": collision.as_dict() if collision is not None else None,
        "stop_reason": stop.reason,
        "stop_time_s": stop.time_s,
        "stop_message": stop.message,
    }


def limit_warnings(summary: dict) -> list[str]:
    """The ``warning:`` lines of a summary that holds :func:`limit_summary`'s fields:
    velocity above its limit, range crossings, collision, self and scene contacts (one
    line each)."""
    lines = []
    ratio = summary.get("max_joint_velocity_ratio")
    if ratio is not None and ratio > 1.0 + SPEED_ROUNDING:
        lines.append(f"warning: joint '{summary['velocity_limit_joint']}' reaches "
                     f"{ratio:.3g} x its velocity limit ({summary['velocity_limit_rad_s']:.3g}"
                     f" rad/s) at t = {summary['velocity_limit_time_s']:.3f} s")
    crossings = summary.get("range_crossings") or []
    if crossings:
        c = max(crossings, key=lambda c: c["worst_excess"])
        others = len(crossings) - 1
        more = f"; {others} other joint{'s' if others != 1 else ''} too" if others else ""
        lines.append(f"warning: joint '{c['joint']}' leaves its range at t = "
                     f"{c['first_time_s']:.3f} s, {c['worst_excess']:.4f} rad past its "
                     f"{c['side']} limit at worst{more}")
    col = summary.get("collision")
    if col:
        cen = ", ".join(f"{v:.3f}" for v in col["centre"])
        lines.append(f"warning: link '{col['link']}' enters obstacle {col['obstacle']} "
                     f"(centre {cen} m, radius {col['radius']:.3f} m) at t = "
                     f"{col['first_time_s']:.3f} s, {col['depth_m']:.4f} m deep at worst")
    return lines + clearance_warnings(summary)


__all__ = ["STOP_REASONS", "Collision", "RangeCrossing", "RangeReport",
           "StopReport", "VelocityExcess", "VelocityReport", "clearance_summary",
           "clearance_warnings", "closest_link", "collision_report", "limit_summary",
           "limit_warnings", "range_report", "recorded_speeds", "stop_report", "velocity_report"]
