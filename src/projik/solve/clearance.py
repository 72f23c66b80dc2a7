r"""Collision pairs held in the step: a margin :math:`d_s` no pair goes below, and the
velocity damper that slows the pairs that come near.

A :class:`Clearance` owns the collision pairs of a run
(:class:`~projik.model.collision.CollisionPairs`: the robot's own body and the scene), a
bound on each pair's distance that saves computing the far ones, and the distance rows of
the pairs within the influence distance :math:`d_i = d_s + ` ``influence``.

**Distance rows.** For a pair at distance :math:`d > 0` with witness points :math:`p_a`
(on the robot link) and :math:`p_b` (on the other link, or on the scene object), the
normal :math:`n = (p_a - p_b) / \lVert p_a - p_b\rVert` and the point Jacobians
:math:`J_a(p_a)`, :math:`J_b(p_b)` (zero for a scene object),

.. math::

    \dot d = n^T \big(J_a(p_a) - J_b(p_b)\big)\, \dot q = C\, \dot q .

**Velocity damper** (Faverjon and Tournassoud). Within :math:`d_i` a pair may not close
faster than

.. math::

    \dot d \ge -\xi\, \frac{d - d_s}{d_i - d_s} = -\lambda (d - d_s), \qquad
    \lambda = \frac{\xi}{d_i - d_s},

:math:`\xi` [m/s] the speed allowed at :math:`d_i` (``speed``, default
:data:`DAMPER_SPEED`). At the acceleration level its second-order form bounds
:math:`\ddot d \approx C \ddot q` (the curvature term :math:`\dot C \dot q` left out: the
velocity damper on the next velocity and the margin in the coordinate projection hold
what it misses): keeping :math:`h = \dot d + \lambda (d - d_s) \ge 0` by
:math:`\dot h \ge -\lambda h`,

.. math::

    \ddot d \ge -2\lambda\, \dot d - \lambda^2 (d - d_s).

A row that the law's motion :math:`u` breaks is made active: the motion is moved to the
nearest one, in the law's own metric :math:`W` (the held joints at rest), that keeps the
task's part :math:`J u` and meets the active rows with equality,
:math:`u' = u + M A^T (A M A^T)^{-1} [0;\ b - C u]`, :math:`A = [J; C]`,
:math:`M = W_C^{-1}` of the held joints (:meth:`Clearance.correct`); the rows it then
breaks join, until none does.

**Margin.** The coordinate projection must not put a pair below :math:`d_s`; when it
would, the pair's distance is held as an active row of the projection (the metric of
:class:`~projik.solve.pinv.ActiveSet` with the rows :math:`C`) from a :math:`q^*` moved
so that the linearised distance is :math:`d_s` (:meth:`Clearance.shift`), and the
projection is done again with the other directions, as the joint ranges are held
(:meth:`projik.solve.step.ProjectedIK.step`).

**Geometry.** The distances held are those of each mesh's convex hull
(:meth:`~projik.model.collision.CollisionPairs.hulls`): it contains the mesh, so a hull
kept at :math:`d_s` keeps the mesh at :math:`d_s` or more, and coal computes it by GJK
many times faster, as a smoother function of the posture.

**Cost.** A pair's distance changes by at most :math:`L_k^T |\Delta q|`
(:attr:`~projik.model.collision.CollisionPairs.lipschitz`), so from where it was last
computed it can have come nearer by at most :math:`L_k^T` times the joints' path length
since then; a pair is computed again only when that lets it be nearer than :math:`d_i`.
The pairs that share a row :math:`L_k` (one link against every object of a scene) are
tested together through their smallest threshold, so a far pair costs almost nothing,
however many objects the scene has.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import pinocchio as pin

from ..errors import InvalidParameter
from ..model.collision import DEFAULT_CLEARANCE, CollisionPairs
from ..model.robot import Robot
from .pinv import DAMPING, SINGULAR_THRESHOLD, WeightedPseudoInverse
from .saturation import saturate

#: Default influence: the damper acts on the pairs nearer than :math:`d_s` plus this [m].
DEFAULT_INFLUENCE = 0.05
#: Speed :math:`\xi` [m/s] at which a pair may close at the influence distance.
DAMPER_SPEED = 0.5
#: A held pair is aimed this far above the margin [m] at first (the linearisation's
#: second order, and a mesh's distance, smooth only piecewise).
HOLD_ABOVE = 1e-5
#: A damper row counts as broken below its bound by more than this [m/s or m/s^2].
ROW_SLACK = 1e-12
#: The linear program's box is narrowed by this share of its width on each side, so that
#: its solution, exact to the solver's tolerance only, stays within the limits.
PROGRAM_INSET = 1e-5


class NearPairs(NamedTuple):
    """The pairs within the influence distance at one posture.

    Attributes:
        q: The posture [rad].
        keys: ``(set, pair)`` of each: the index of its
            :class:`~projik.model.collision.CollisionPairs` and of the pair in it.
        distance: Their distances [m], (k,).
        rows: Their distance rows :math:`C` (:math:`\\dot d = C \\dot q`), (k, n) [m/rad].
        labels: Their ``(link, link or object)`` names.
    """

    q: np.ndarray
    keys: list
    distance: np.ndarray
    rows: np.ndarray
    labels: list


class Clearance:
    """The collision pairs of a run, held in the step (module docstring).

    Args:
        robot: The robot.
        pairs: Its :class:`~projik.model.collision.CollisionPairs` (``None`` and empty
            ones are left out).
        margin: :math:`d_s` [m], positive.
        influence: :math:`d_i - d_s` [m], positive.
        speed: :math:`\\xi` [m/s], positive.
    """

    def __init__(self, robot: Robot, pairs, margin: float = DEFAULT_CLEARANCE,
                 influence: float = DEFAULT_INFLUENCE, speed: float = DAMPER_SPEED):
        for name, value in (("margin", margin), ("influence", influence), ("speed", speed)):
            if not (isinstance(value, (int, float)) and 0.0 < value < np.inf):
                raise InvalidParameter(f"{name} must be a positive number, got {value!r}")
        self.robot = robot
        # the constraints are on the convex hulls of the meshes (a conservative distance)
        self.sets: list[CollisionPairs] = [p.hulls(robot) for p in (pairs or ())
                                           if p is not None and len(p)]
        self.margin, self.influence = float(margin), float(margin) + float(influence)
        self.rate = float(speed) / float(influence)  # lambda [1/s]
        self.data = robot.model.createData()  # the robot's own data is left to the step
        self._travel = np.zeros(robot.dof)  # joint path length over the postures seen
        self._seen: np.ndarray | None = None  # the last posture seen
        self._bounds = [_MotionBound(p.lipschitz) for p in self.sets]
        self._near: NearPairs | None = None
        model = robot.model
        self._joints = [[pairs.joints(k) for k in range(len(pairs))] for pairs in self.sets]
        # per Pinocchio joint, the velocity coordinates of the joints that carry its body
        self._carries = np.zeros((model.njoints, model.nv), dtype=bool)
        for j in range(1, model.njoints):
            for i in model.supports[j]:
                if i > 0:
                    joint = model.joints[i]
                    self._carries[j, joint.idx_v:joint.idx_v + joint.nv] = True

    def __len__(self) -> int:
        return sum(len(p) for p in self.sets)

    def near(self, q: np.ndarray) -> NearPairs:
        """The pairs nearer than the influence distance at ``q`` [rad], with their rows
        (the last answer again when ``q`` is the same array). Computes only the pairs
        whose motion bound lets them be that near."""
        cached = self._near
        if cached is not None and cached.q is q:
            return cached
        keys, distance, first, second = [], [], [], []
        reach, model, data = self.influence, self.robot.model, self.data
        if self._seen is not None:
            self._travel += np.abs(q - self._seen)
        self._seen = q
        for s, pairs in enumerate(self.sets):
            bound = self._bounds[s]
            due = bound.due(self._travel)
            if not due:
                continue
            gm, gd = pairs.geometry_model, pairs.geometry_data
            pin.updateGeometryPlacements(model, data, gm, gd, q)
            found = []
            for k in due:
                result = pin.computeDistance(gm, gd, k)
                d = result.min_distance
                found.append(d)
                if d < reach:
                    keys.append((s, k))
                    distance.append(d)
                    first.append(result.getNearestPoint1())
                    second.append(result.getNearestPoint2())
            bound.computed(due, np.array(found) - reach, self._travel)
        rows = (self._rows(q, keys, np.array(first), np.array(second)) if keys
                else np.zeros((0, len(q))))
        labels = [self.sets[s].labels[k] for s, k in keys]
        self._near = NearPairs(q, keys, np.array(distance), rows, labels)
        return self._near

    def _rows(self, q, keys, first: np.ndarray, second: np.ndarray) -> np.ndarray:
        """The distance rows :math:`n^T (J_a(p_a) - J_b(p_b))` of ``keys`` at ``q``, the
        witness points ``first`` and ``second`` (k, 3) [m]: with the world-frame joint
        Jacobian :math:`(v_j, \\omega_j)`, a point :math:`p` of a body moves at
        :math:`\\sum_j v_j + \\omega_j \\times p` over the joints that carry it, so
        its row is :math:`n^T v_j + (p \\times n)^T \\omega_j` on those joints."""
        J = pin.computeJointJacobians(self.robot.model, self.data, q)
        gap = first - second
        norm = np.sqrt(np.einsum("ki,ki->k", gap, gap))
        normal = gap / np.where(norm > 0.0, norm, np.inf)[:, None]  # touching: no row
        along = normal.dot(J[:3])
        joints = np.array([self._joints[s][k] for s, k in keys])
        carries = self._carries
        return (carries[joints[:, 0]] * (along + _cross(first, normal).dot(J[3:]))
                - carries[joints[:, 1]] * (along + _cross(second, normal).dot(J[3:])))

    def below(self, near: NearPairs) -> list[int]:
        """Indices (into ``near``) of the pairs below the margin."""
        return np.flatnonzero(near.distance < self.margin).tolist()

    def select(self, near: NearPairs, keys) -> list[int]:
        """Indices (into ``near``) of the pairs of ``keys`` that are still near."""
        wanted = set(keys)
        return [i for i, key in enumerate(near.keys) if key in wanted]

    def shift(self, q_star: np.ndarray, near: NearPairs, active: list[int], goals,
              metric: np.ndarray | None) -> np.ndarray:
        """:math:`q^*` moved, nearest in ``metric`` (:math:`W^{-1}`, the held joints at
        rest; ``None``: I), so that the distances of ``active`` linearised at
        ``near.q`` read ``goals`` [m] (the margin and a little more, :data:`HOLD_ABOVE`):
        :math:`q^* + M C^T (C M C^T)^{-1} (g - d - C (q^* - q))`."""
        C = near.rows[active]
        rhs = np.asarray(goals, dtype=float) - near.distance[active] - C.dot(q_star - near.q)
        pinv = WeightedPseudoInverse(C, metric, SINGULAR_THRESHOLD, DAMPING)
        return q_star + np.asarray(pinv.apply(rhs)).reshape(-1)

    def rate_bounds(self, near: NearPairs) -> np.ndarray:
        """The velocity damper's lower bounds on :math:`\\dot d` [m/s]:
        :math:`-\\lambda (d - d_s)`."""
        return -self.rate * (near.distance - self.margin)

    def acceleration_bounds(self, near: NearPairs, qdot: np.ndarray) -> np.ndarray:
        """Its second-order form's lower bounds on :math:`\\ddot d` [m/s^2]:
        :math:`-2\\lambda \\dot d - \\lambda^2 (d - d_s)`, :math:`\\dot d = C \\dot q`."""
        lam = self.rate
        return -2.0 * lam * near.rows.dot(qdot) - lam * lam * (near.distance - self.margin)

    def correct(self, u: np.ndarray, J: np.ndarray, metric: np.ndarray | None,
                rows: np.ndarray, bounds: np.ndarray, threshold: float = SINGULAR_THRESHOLD,
                damping: float = DAMPING) -> tuple[np.ndarray, list[int]]:
        """``(u', active)``: ``u`` moved to meet ``rows @ u' >= bounds``, keeping ``J u``
        (module docstring), nearest in ``metric`` (:math:`W^{-1}`, the held joints at
        rest; ``None``: I); ``u`` itself when no row is broken."""
        active: list[int] = []
        corrected = u
        worst = _most_broken(rows, corrected, bounds, active)
        while worst >= 0:  # one row at a time: two pairs of one link pair are near twins
            active.append(worst)
            A = np.vstack((J, rows[active]))
            rhs = np.concatenate((np.zeros(len(J)), bounds[active] - rows[active].dot(u)))
            corrected = u + WeightedPseudoInverse(A, metric, threshold, damping).apply(rhs)
            worst = _most_broken(rows, corrected, bounds, active)
        return corrected, active

    def within(self, u: np.ndarray, J: np.ndarray, W_inv: np.ndarray | None, held,
               rows: np.ndarray, bounds: np.ndarray, active: list[int], box,
               previous: np.ndarray | None = None, threshold: float = SINGULAR_THRESHOLD,
               damping: float = DAMPING) -> Within:
        r"""The corrected motion ``u`` (:meth:`correct`, its ``active`` rows) brought back
        into ``box`` (lo, hi), the speed and acceleration limits of the law.

        First the saturation in the null space
        (:func:`~projik.solve.saturation.saturate`) of the task :math:`J u`, the
        ``active`` rows held with equality at their ``bounds`` (unscaled), in the law's
        metric (``W_inv``, the ``held`` joints at rest); the rows it then breaks join, the
        worst first. When that breaks a row, or scales the task down (rows held with
        equality may hold back a task that, slower, would leave them free), the linear
        program: the largest task scale
        :math:`s \in [0, 1]` with :math:`J u' = s J u`, every row met and :math:`u'` in
        the box (a vertex of that set: the nearest motion is no longer sought). When no
        scale meets every row, the motion in the box that breaks them least (the
        largest :math:`t \le 0` with every :math:`C_i u' - b_i \ge t`), ``ok`` false: the
        limits are kept, and the pair may close faster than the damper allows (the
        margin is still held by the coordinate projection)."""
        lo, hi = box
        y, active = J.dot(u), list(active)
        for _ in range(len(rows) + 1):
            sat = saturate(J, W_inv, y, u, lo, hi, tuple(held or ()), threshold, damping,
                           True, previous, rows[active], bounds[active])
            worst = _most_broken(rows, sat.u, bounds, active)
            if worst < 0 and sat.scale < 1.0:
                # the rows were held at their bounds with equality: a slower task may
                # leave some of them free, which only the program can find
                found = _within_by_program(J, y, rows, bounds, lo, hi, held)
                if found.ok and found.scale > sat.scale:
                    return found
            if worst < 0:
                return Within(sat.u, sat.scale, sat.saturated, active, True)
            active.append(worst)
        return _within_by_program(J, y, rows, bounds, lo, hi, held)


def _within_by_program(J, y, rows, bounds, lo, hi, held) -> Within:
    """The linear programs of :meth:`Clearance.within`: variables :math:`(u', s, t)`."""
    # scipy's optimiser (a quarter second to import) only on this rare path
    from scipy.optimize import linprog

    m, n = J.shape
    lo, hi = np.array(lo, dtype=float), np.array(hi, dtype=float)
    for i in held or ():
        lo[i] = hi[i] = 0.0
    lo, hi = np.minimum(lo, hi), np.maximum(lo, hi)
    inset = PROGRAM_INSET * (hi - lo)  # the solver's own tolerance kept inside the box
    lo, hi = lo + inset, hi - inset
    equal = np.hstack((J, -y[:, None], np.zeros((m, 1))))  # J u' = s y
    upper = np.hstack((-rows, np.zeros((len(rows), 1)), np.ones((len(rows), 1))))
    limits = [*zip(lo.tolist(), hi.tolist(), strict=True), (0.0, 1.0)]
    for t_bounds, cost in (((0.0, 0.0), [0.0] * n + [-1.0, 0.0]),
                           ((None, 0.0), [0.0] * n + [-1e-3, -1.0])):
        found = linprog(cost, A_ub=upper, b_ub=-bounds, A_eq=equal, b_eq=np.zeros(m),
                        bounds=[*limits, t_bounds], method="highs")
        if found.status == 0:
            u = np.minimum(np.maximum(found.x[:n], lo), hi)
            fixed = tuple(i for i in range(n) if i not in (held or ())
                          and (u[i] <= lo[i] or u[i] >= hi[i]))
            return Within(u, float(found.x[n]), fixed, list(range(len(rows))),
                          t_bounds[0] == 0.0)
    return Within(np.clip(np.zeros(n), lo, hi), 0.0, (), [], False)


class Within(NamedTuple):
    r"""The damped motion brought inside the joint limits (:meth:`Clearance.within`).

    Attributes:
        u: The motion [rad/s, or rad/s^2], (n,), inside the box.
        scale: The task scale :math:`s` of it (:math:`J u = s\, J u_0`).
        saturated: The joints fixed at a bound of the box.
        active: The damper rows held with equality.
        ok: Whether every damper row holds (when false, no scale keeps both).
    """

    u: np.ndarray
    scale: float
    saturated: tuple
    active: list
    ok: bool


def _most_broken(rows: np.ndarray, u: np.ndarray, bounds: np.ndarray, active) -> int:
    """The row (not in ``active``) that ``u`` breaks the most, or -1."""
    gap = rows.dot(u) - bounds
    gap[list(active)] = 0.0
    k = int(np.argmin(gap))
    return k if gap[k] < -ROW_SLACK else -1


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row by row :math:`a \\times b` of two (k, 3) arrays (numpy's ``cross`` costs
    several times more on small arrays)."""
    out = np.empty_like(a)
    out[:, 0] = a[:, 1] * b[:, 2] - a[:, 2] * b[:, 1]
    out[:, 1] = a[:, 2] * b[:, 0] - a[:, 0] * b[:, 2]
    out[:, 2] = a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]
    return out


class _MotionBound:
    r"""Which pairs of one set may have come within the influence distance: pair ``k``,
    at distance :math:`d_k` when the joints had travelled :math:`s_k` (path length per
    joint), is no nearer than :math:`d_k - L_k^T (s - s_k)` now, so it is due once
    :math:`L_k^T s \ge (d_k - d_i) + L_k^T s_k`, its threshold. The pairs that share a
    row :math:`L` (a link against every object of a scene) are tested together through
    their smallest threshold: a step costs one small product and a comparison per
    distinct row, however many objects."""

    def __init__(self, lipschitz: np.ndarray):
        rows, group = np.unique(lipschitz, axis=0, return_inverse=True)
        self.rows, self.group = rows, group.reshape(-1)
        self.members = [np.flatnonzero(self.group == g) for g in range(len(rows))]
        self.threshold = np.full(len(self.group), -np.inf)  # every pair due at first
        self.lowest = np.full(len(rows), -np.inf)

    def due(self, travel: np.ndarray) -> list[int]:
        """The pairs the bound does not keep beyond the influence distance."""
        reached = self.rows.dot(travel)
        out: list[int] = []
        for g in np.flatnonzero(reached >= self.lowest).tolist():
            members = self.members[g]
            out.extend(members[reached[g] >= self.threshold[members]].tolist())
        return out

    def computed(self, pairs: list[int], slack: np.ndarray, travel: np.ndarray) -> None:
        """Record the distances of ``pairs`` less the influence distance (``slack`` [m])
        at the joint path length ``travel``."""
        index = np.asarray(pairs)
        self.threshold[index] = slack + self.rows[self.group[index]].dot(travel)
        for g in np.unique(self.group[index]).tolist():
            self.lowest[g] = self.threshold[self.members[g]].min()


__all__ = ["DAMPER_SPEED", "DEFAULT_INFLUENCE", "HOLD_ABOVE",
           "Clearance", "NearPairs", "Within"]
