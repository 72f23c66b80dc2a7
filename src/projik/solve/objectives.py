"""Null-space objectives :math:`\\phi(q)` with analytic gradients (eqs. 9-12).

The laws move along :math:`z_0 = \\alpha\\, \\partial\\phi/\\partial q` (9) in the null space,
so each objective is a quantity to *increase*:

- :class:`Manipulability` (10): :math:`\\phi = \\sqrt{\\det(J J^T)}`, gradient from the
  kinematic Hessian: :math:`\\partial\\phi/\\partial q_k = \\phi\\,\\mathrm{tr}\\big((JJ^T)^{-1}
  \\tfrac{\\partial J}{\\partial q_k} J^T\\big)`.
- :class:`JointLimitDistance` (11): :math:`\\phi = -\\tfrac12 \\sum_i c_i
  \\big((q_i - \\bar q_i)/(q_{iM} - q_{im})\\big)^2`.
- :class:`ObstacleDistance` (12): :math:`\\phi = \\min \\lVert p(q) - o \\rVert` between the
  robot's collision geometry and obstacle spheres, computed by coal through Pinocchio's
  geometry model; its gradient is :math:`n^T J_{p}`, the witness point's Jacobian along the
  unit normal from the obstacle to the robot.

Every objective reads the :class:`~projik.model.robot.KinematicState` of the current
configuration (and, for the obstacle distance, the Pinocchio data it was computed with,
which :meth:`~projik.model.robot.Robot.require` checks). The task an objective serves is the
tracker's: :meth:`Objective.for_task` binds it once, when the step is built.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import coal
import numpy as np
import pinocchio as pin

from ..errors import InvalidParameter
from ..model.robot import KinematicState, Robot
from .pinv import WeightedPseudoInverse

OBJECTIVES = ("manipulability", "joint-limits", "obstacle", "none")


class Objective:
    """Base class of a null-space objective :math:`\\phi(q)` to be increased."""

    name = "objective"
    #: Whether :meth:`evaluate` needs ``state.hessian``.
    needs_hessian = False
    #: Whether :meth:`evaluate` reuses the caller's unweighted pseudo-inverse (``pinv``);
    #: only then is it passed (a subclass may keep the three-argument signature).
    reuses_pinv = False

    def for_task(self, task: str) -> Objective:
        """This objective for the ``position`` (3 rows) or ``pose`` (6 rows) task; raises
        :class:`~projik.errors.InvalidParameter` when it was made for the other one."""
        return self

    def evaluate(self, robot: Robot, state: KinematicState, gain: float = 1.0,
                 pinv: WeightedPseudoInverse | None = None) -> tuple[float, np.ndarray]:
        """``(phi, gain * dphi/dq)`` at ``state``: the value and the null-space vector
        :math:`z_0 = \\alpha\\, \\partial\\phi/\\partial q` of (9), ``gain`` being
        :math:`\\alpha`. ``pinv``: the unweighted pseudo-inverse of the task Jacobian at
        ``state``, when the caller has one (the manipulability reuses its factorization).

        The gain is applied where it is cheapest (for the manipulability, to a scalar
        before the Hessian contraction). The gradient is a fresh array, which the caller
        may update in place.
        """
        raise NotImplementedError

    def value(self, robot: Robot, state: KinematicState) -> float:
        return self.evaluate(robot, state)[0]


class Manipulability(Objective):
    """Manipulability (10) of the task Jacobian, position (3 x n) or pose (6 x n).

    Args:
        task: ``position`` or ``pose``; by default the task of the tracker it is used in
            (:meth:`for_task`).
    """

    name = "manipulability"
    needs_hessian = True
    reuses_pinv = True

    def __init__(self, task: str | None = None):
        if task not in (None, "position", "pose"):
            raise InvalidParameter(f"unknown task {task!r}; choose position or pose")
        self.task = task
        self.rows = 6 if task == "pose" else 3

    def for_task(self, task: str) -> Manipulability:
        if self.task is None:
            return Manipulability(task)
        if self.task != task:
            raise InvalidParameter(f"the manipulability objective was made for the "
                                   f"{self.task} task, the tracker runs the {task} task")
        return self

    def evaluate(self, robot, state, gain=1.0, pinv=None):
        m = self.rows
        # the caller's unweighted pseudo-inverse of the same rows, when it is undamped
        if not (pinv is not None and pinv.W_inv is None and not pinv.singular
                and len(pinv.J) == m):
            pinv = WeightedPseudoInverse(state.jacobian[:m], None, 0.0)  # never damped
        det = pinv.det
        if pinv.singular or not det > 0.0:  # singular: phi = 0, no usable gradient
            return 0.0, np.zeros(state.jacobian.shape[1])
        phi = math.sqrt(det)
        # d phi / dq_k = phi tr(A^-1 dJ_k J^T) = phi sum_{r,i} [A^-1 J]_{ri} dJ_{ri}/dq_k,
        # and A^-1 J is (J^+)^T for W = I
        return phi, robot.hessian_contraction(state, pinv.Pt, gain * phi)


def manipulability(J: np.ndarray) -> float:
    """:math:`\\sqrt{\\det(J J^T)}` (10) of a Jacobian."""
    return float(np.sqrt(max(np.linalg.det(J @ J.T), 0.0)))


class JointLimitDistance(Objective):
    """Distance to the joint limits (11), maximal (zero) at the middle of every range.

    Args:
        lower, upper: Joint limits [rad]. Joints with an infinite range are ignored.
        weights: :math:`c_i` (default 1 for every joint).
    """

    name = "joint-limits"

    def __init__(self, lower, upper, weights=None):
        lower, upper = np.asarray(lower, float), np.asarray(upper, float)
        finite = np.isfinite(lower) & np.isfinite(upper) & (upper > lower)
        with np.errstate(invalid="ignore"):  # -inf + inf for an unbounded joint
            self.mean = np.where(finite, 0.5 * (lower + upper), 0.0)
        span = np.where(finite, upper - lower, 1.0)
        c = np.ones_like(lower) if weights is None else np.asarray(weights, float)
        if c.shape != lower.shape or np.any(c < 0) or not np.all(np.isfinite(c)):
            raise InvalidParameter(f"joint-limit weights must be {lower.size} non-negative "
                                   f"numbers, got {weights!r}")
        self.c_over_span2 = np.where(finite, c / span**2, 0.0)

    def evaluate(self, robot, state, gain=1.0, pinv=None):
        dq = state.q - self.mean
        grad = -self.c_over_span2 * dq
        phi = float(0.5 * (grad @ dq))
        if gain != 1.0:
            grad *= gain
        return phi, grad


@dataclass(frozen=True)
class Sphere:
    """An obstacle sphere: centre [m] and radius [m]."""

    centre: tuple[float, float, float]
    radius: float

    def __post_init__(self):
        c = np.asarray(self.centre, float)
        if c.shape != (3,) or not np.all(np.isfinite(c)):
            raise InvalidParameter(f"obstacle centre must be 3 finite numbers, got {self.centre}")
        if not (np.isfinite(self.radius) and self.radius > 0):
            raise InvalidParameter(f"obstacle radius must be positive [m], got {self.radius}")


@dataclass(frozen=True)
class Clearance:
    """The closest robot/obstacle pair.

    Attributes:
        distance: Signed distance [m] (negative when penetrating).
        point_robot: Witness point on the robot, world [m].
        point_obstacle: Witness point on the obstacle, world [m].
        normal: Unit vector from the obstacle to the robot.
        joint_id: Pinocchio joint that carries the robot's geometry.
        obstacle: Index of the obstacle sphere.
    """

    distance: float
    point_robot: np.ndarray
    point_obstacle: np.ndarray
    normal: np.ndarray
    joint_id: int
    obstacle: int


class ObstacleScene:
    """The robot's collision geometry plus obstacle spheres, in one Pinocchio geometry model.

    Each robot geometry on a moving body is paired with each obstacle; coal computes the
    distances (``pinocchio.computeDistances``).
    """

    def __init__(self, robot: Robot, spheres: list[Sphere]):
        self.spheres = list(spheres)
        gm = robot.collision_model.copy()
        robot_ids = [i for i, g in enumerate(gm.geometryObjects) if g.parentJoint != 0]
        if not robot_ids and self.spheres:
            raise InvalidParameter(f"robot '{robot.name}' has no collision geometry on its "
                                   "moving links (missing meshes, or loaded without "
                                   "geometry): the obstacle distance (12) cannot be computed")
        self.obstacle_ids = []
        for k, s in enumerate(self.spheres):
            obj = pin.GeometryObject(f"obstacle_{k}", 0, 0,
                                     pin.SE3(np.eye(3), np.asarray(s.centre, float)),
                                     coal.Sphere(float(s.radius)))
            self.obstacle_ids.append(gm.addGeometryObject(obj))
        for i in robot_ids:
            for j in self.obstacle_ids:
                gm.addCollisionPair(pin.CollisionPair(i, j))
        self.geometry_model = gm
        self.geometry_data = gm.createData()
        self._parent = [g.parentJoint for g in gm.geometryObjects]

    def closest(self, robot: Robot, state: KinematicState) -> Clearance | None:
        """The closest pair at ``state`` (whose joint placements Pinocchio's data must hold:
        checked)."""
        if not self.spheres:
            return None
        robot.require(state)
        gm, gd = self.geometry_model, self.geometry_data
        pin.updateGeometryPlacements(robot.model, robot.data, gm, gd)
        best = pin.computeDistances(gm, gd)  # index of the closest pair
        res = gd.distanceResults[best]
        pair = gm.collisionPairs[best]
        p_robot = np.array(res.getNearestPoint1())
        p_obstacle = np.array(res.getNearestPoint2())
        k = self.obstacle_ids.index(pair.second)
        sphere = self.spheres[k]
        # distance(shape, sphere) = distance(shape, centre) - r: its gradient is the unit
        # vector from the centre to the sphere's witness point, penetrating or not.
        normal = (p_obstacle - np.asarray(sphere.centre)) / sphere.radius
        return Clearance(float(res.min_distance), p_robot, p_obstacle, normal,
                         self._parent[pair.first], k)


class ObstacleDistance(Objective):
    """Obstacle distance (12): the clearance between the robot and the nearest sphere [m].

    The gradient is :math:`n^T J_p(q)`, where :math:`p` is the witness point on the robot,
    held fixed on its body, and :math:`n` the unit normal from the obstacle towards it.
    """

    name = "obstacle"

    def __init__(self, robot: Robot, spheres: list[Sphere]):
        if not spheres:
            raise InvalidParameter("the obstacle objective needs at least one obstacle sphere")
        self.scene = ObstacleScene(robot, spheres)

    def evaluate(self, robot, state, gain=1.0, pinv=None):
        c = self.scene.closest(robot, state)
        grad = (gain * c.normal) @ robot.point_jacobian(state, c.joint_id, c.point_robot)
        return c.distance, grad


class PairDistance(Objective):
    r"""Obstacle distance (12) over collision pairs: :math:`\phi` the smallest signed
    distance [m] among every pair of ``pairs``
    (:class:`~projik.model.collision.CollisionPairs`: the robot's own body, a scene, the
    obstacle spheres), by coal on each mesh's convex hull.

    The gradient is :math:`n^T (J_a(p_a) - J_b(p_b))` of the closest pair: :math:`p_a,
    p_b` its witness points (held fixed on their bodies; :math:`J_b = 0` on a scene
    object) and :math:`n` the unit normal from the second geometry towards the first
    (coal's, so that it holds in penetration too).

    Args:
        robot: The robot.
        pairs: Its collision pairs (``None`` and empty ones are left out).
    """

    name = "obstacle"

    def __init__(self, robot: Robot, pairs):
        self.sets = [p.hulls(robot) for p in (pairs or ()) if p is not None and len(p)]
        if not self.sets:
            raise InvalidParameter("the obstacle objective needs at least one obstacle "
                                   "sphere or collision pair")
        self.pair = None  # the labels of the closest pair at the last evaluation

    def evaluate(self, robot, state, gain=1.0, pinv=None):
        robot.require(state)
        best, where = math.inf, None
        for pairs in self.sets:
            gm, gd = pairs.geometry_model, pairs.geometry_data
            pin.updateGeometryPlacements(robot.model, robot.data, gm, gd)
            k = pin.computeDistances(gm, gd)
            d = gd.distanceResults[k].min_distance
            if d < best:
                best, where = d, (pairs, k)
        pairs, k = where
        res = pairs.geometry_data.distanceResults[k]
        normal = -np.asarray(res.normal, dtype=float)  # coal's: from the first to the second
        first, second = pairs.joints(k)
        grad = normal @ robot.point_jacobian(state, first, np.array(res.getNearestPoint1()))
        if second > 0:
            grad = grad - normal @ robot.point_jacobian(state, second,
                                                        np.array(res.getNearestPoint2()))
        self.pair = pairs.labels[k]
        return float(best), gain * grad


class NoObjective(Objective):
    """:math:`\\phi = 0`: the plain pseudo-inverse solution."""

    name = "none"

    def evaluate(self, robot, state, gain=1.0, pinv=None):
        return 0.0, np.zeros(robot.dof)


def make_objective(name: str, robot: Robot, task: str | None = None,
                   obstacles: list[Sphere] | None = None, weights=None,
                   pairs=None) -> Objective:
    """Build an objective by name (one of :data:`OBJECTIVES`). ``obstacle`` with ``pairs``
    (:class:`~projik.model.collision.CollisionPairs`, the spheres among them) acts on
    every pair (:class:`PairDistance`); without, on the ``obstacles`` spheres.

    ``task`` is best left out: the tracker binds the objective to its own task
    (:meth:`Objective.for_task`), and refuses one made for the other task.
    """
    if name == "manipulability":
        return Manipulability(task)
    if name == "joint-limits":
        return JointLimitDistance(robot.lower, robot.upper, weights)
    if name == "obstacle":
        if any(p is not None and len(p) for p in (pairs or ())):
            return PairDistance(robot, pairs)
        return ObstacleDistance(robot, obstacles or [])
    if name == "none":
        return NoObjective()
    raise InvalidParameter(f"unknown objective {name!r}; choose one of {', '.join(OBJECTIVES)}")
