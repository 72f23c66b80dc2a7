"""Distances between the robot's collision geometry and itself or the world, by coal.

- :func:`self_collision_pairs`: the robot's own body. Every pair of collision geometries
  on two bodies is kept, except those on one body or on two adjacent bodies (a joint
  between them) and those the SRDF's ``disable_collisions`` lists (Pinocchio's
  ``removeCollisionPairs``). The SRDF is found beside the URDF (:func:`find_srdf`) or given;
  without one, the pairs in contact at the robot's nominal posture (nearer than
  :data:`DEFAULT_CLEARANCE`, the margin the step holds by default) are left out too.
- :func:`scene_pairs`: the robot's moving geometries against every object of a
  :class:`~projik.model.scene.Scene`.

Both are :class:`CollisionPairs`: :meth:`CollisionPairs.closest` gives the smallest signed
distance [m] at one posture, with its pair named by links (and objects);
:meth:`CollisionPairs.along` gives the smallest over a recorded path. The path minimum is
exact over the recorded samples but skips the pairs that cannot have come closer: between
two samples no point of a body moves, relative to another, more than
:math:`\\sum_i 2R\\,|\\Delta q_i|` over the joints between them, :math:`R` bounding every
point's distance from the base, so a pair at distance :math:`d` is computed again only
once that bound reaches :math:`d - \\max(d_{\\min}, 0)`, :math:`d_{\\min}` the smallest
distance found so far.
"""

from __future__ import annotations

import heapq
from pathlib import Path
from typing import NamedTuple

import coal
import numpy as np
import pinocchio as pin

from ..errors import ProjikError
from .robot import Robot
from .scene import Scene
from .srdf import generated_srdf, robot_file

#: The margin [m] the step keeps between the two geometries of every pair by default;
#: without an SRDF, a pair nearer than this at the nominal posture counts as in contact.
DEFAULT_CLEARANCE = 0.01
#: Tolerance [m] of coal's GJK on the convex hulls (:meth:`CollisionPairs.hulls`): the
#: distance, its witness points and their derivative are then steady to far below it.
GJK_TOLERANCE = 1e-10


class ClosestPair(NamedTuple):
    """The closest pair at one posture.

    Attributes:
        distance: Signed distance [m] (negative: the two penetrate this deep).
        first: The robot link of the pair.
        second: The other link (self-collision) or the scene object (world).
        first_geometry, second_geometry: The geometry objects of the pair.
    """

    distance: float
    first: str
    second: str
    first_geometry: str
    second_geometry: str


class PathClearance(NamedTuple):
    """The smallest distance along a recorded path.

    Attributes:
        distance: Smallest signed distance over the samples [m].
        first, second: Its pair (robot link, then the other link or the object).
        time_s: When it is reached [s].
        contact_time_s: First recorded time of a negative distance [s], or ``None``.
        pairs: Number of pairs checked.
        evaluations: Pair distances computed (the others were skipped by the bound).
    """

    distance: float
    first: str
    second: str
    time_s: float
    contact_time_s: float | None
    pairs: int
    evaluations: int


def find_srdf(urdf) -> Path | None:
    """The SRDF beside a URDF file: ``NAME.srdf`` in its folder or in ``../srdf/``, then
    the file there whose name is the URDF's up to its first ``_`` (``ur5_robot.urdf`` ->
    ``ur5.srdf``), then the only ``.srdf`` of ``../srdf/``; ``None`` when there is none
    (or ``urdf`` is not a file)."""
    if urdf is None:
        return None
    try:
        path = Path(urdf)
        if not path.is_file():
            return None
    except (OSError, ValueError):  # URDF text, not a path
        return None
    folders = [path.parent, path.parent.parent / "srdf"]
    stem = path.stem
    for name in (stem, stem.split("_")[0]):
        for folder in folders:
            candidate = folder / f"{name}.srdf"
            if candidate.is_file():
                return candidate
    found = sorted(folders[1].glob("*.srdf")) if folders[1].is_dir() else []
    return found[0] if len(found) == 1 else None


class CollisionPairs:
    """Pairs of geometries of one Pinocchio geometry model, with their distance by coal.

    Args:
        robot: The robot the geometry is attached to.
        geometry_model: The geometry model, its collision pairs set.
        labels: ``(first, second)`` names of each pair (links, or link and object).
        spans: Per pair, the boolean mask (n,) of the joints that move one of its
            geometries relative to the other.
        kind: ``self`` or ``scene``. srdf: The SRDF its pairs were filtered by, if any.

    Attributes:
        lipschitz: (k, n) bounds [m/rad, or m/m for a prismatic joint]: the distance of
            pair ``k`` changes by at most ``lipschitz[k] @ abs(q' - q)`` from ``q`` to
            ``q'`` (:func:`lipschitz_bounds`).
    """

    def __init__(self, robot: Robot, geometry_model: pin.GeometryModel, labels, spans,
                 kind: str, srdf: Path | None = None):
        self.geometry_model = geometry_model
        self.geometry_data = geometry_model.createData()
        self.labels = list(labels)
        self.spans = np.asarray(spans, dtype=float).reshape(len(self.labels), robot.dof)
        self.kind = kind
        self.srdf = srdf
        self.reach = reach_bound(robot)
        self.lipschitz = lipschitz_bounds(robot, geometry_model)

    def __len__(self) -> int:
        return len(self.labels)

    def hulls(self, robot: Robot) -> CollisionPairs:
        """The same pairs, each mesh replaced by its convex hull (coal's, built once):
        a hull contains its mesh, so its distance is never larger (a conservative
        distance), and coal's GJK computes it many times faster than a mesh's and as a
        smoother function of the posture. Boxes, spheres, cylinders and capsules stay."""
        gm = hull_model(self.geometry_model)
        hulls = CollisionPairs(robot, gm, self.labels, self.spans, self.kind, self.srdf)
        for request in hulls.geometry_data.distanceRequests:
            request.gjk_tolerance = GJK_TOLERANCE  # coal's default: 1e-6 m
        return hulls

    def _pair(self, k: int, distance: float) -> ClosestPair:
        pair = self.geometry_model.collisionPairs[k]
        objects = self.geometry_model.geometryObjects
        return ClosestPair(float(distance), *self.labels[k], objects[pair.first].name,
                           objects[pair.second].name)

    def closest(self, robot: Robot, q) -> ClosestPair | None:
        """The closest pair at the posture ``q`` [rad or m] (``None`` without pairs);
        overwrites the robot's Pinocchio data."""
        if not self.labels:
            return None
        gm, gd = self.geometry_model, self.geometry_data
        pin.updateGeometryPlacements(robot.model, robot.data, gm, gd,
                                     np.asarray(q, dtype=float))
        best = pin.computeDistances(gm, gd)
        return self._pair(best, gd.distanceResults[best].min_distance)

    def distance(self, robot: Robot, q, k: int) -> float:
        """Signed distance [m] of pair ``k`` at ``q``."""
        gm, gd = self.geometry_model, self.geometry_data
        pin.updateGeometryPlacements(robot.model, robot.data, gm, gd,
                                     np.asarray(q, dtype=float))
        return float(pin.computeDistance(gm, gd, k).min_distance)

    def witness(self, robot: Robot, data: pin.Data, q, k: int):
        """``(distance, p_first, p_second)`` of pair ``k`` at ``q``: the signed distance
        [m] and the two witness points [m] in the world frame, the nearest points of the
        two geometries (coal), their placements updated into ``data`` (a Pinocchio data
        of the robot's model: the robot's own is left alone); every pair of this object
        is placed at ``q`` by the call."""
        gm, gd = self.geometry_model, self.geometry_data
        pin.updateGeometryPlacements(robot.model, data, gm, gd, np.asarray(q, dtype=float))
        result = pin.computeDistance(gm, gd, int(k))
        return (float(result.min_distance), np.array(result.getNearestPoint1()),
                np.array(result.getNearestPoint2()))

    def joints(self, k: int) -> tuple[int, int]:
        """The Pinocchio joints (indices) carrying the two geometries of pair ``k`` (0: the
        world, for a scene object)."""
        pair = self.geometry_model.collisionPairs[k]
        objects = self.geometry_model.geometryObjects
        return objects[pair.first].parentJoint, objects[pair.second].parentJoint

    def clear(self, robot: Robot, q, margin: float) -> ClosestPair | None:
        """Whether every pair keeps ``margin`` [m] at ``q``: ``None`` when it does, else the
        closest pair (its distance below ``margin``); overwrites the robot's Pinocchio
        data."""
        closest = self.closest(robot, q)
        return None if closest is None or closest.distance >= margin else closest

    def profile(self, robot: Robot, t, q, cap: float) -> np.ndarray:
        """The smallest distance [m] over the pairs at every recorded posture ``q`` (N,
        n), capped at ``cap`` [m]: a sample where no pair is nearer than ``cap`` reads
        ``cap``. Only the pairs that the motion bound (:attr:`lipschitz`) does not keep
        beyond ``cap`` are computed; rows with a non-finite value read ``nan``."""
        q = np.asarray(q, dtype=float).reshape(len(t), -1)
        finite = np.isfinite(q).all(axis=1)
        out = np.where(finite, float(cap), np.nan)
        keep = np.flatnonzero(finite)
        qk = q[keep]
        if not self.labels:
            return out
        gm, gd = self.geometry_model, self.geometry_data
        for k in range(len(self.labels)):
            i = 0
            while i < len(qk):
                pin.updateGeometryPlacements(robot.model, robot.data, gm, gd, qk[i])
                d = float(pin.computeDistance(gm, gd, k).min_distance)
                out[keep[i]] = min(out[keep[i]], d)
                moved = np.abs(qk[i + 1:] - qk[i]).dot(self.lipschitz[k])
                later = np.flatnonzero(moved >= d - cap)
                i = i + 1 + int(later[0]) if len(later) else len(qk)
        return out

    def along(self, robot: Robot, t, q) -> PathClearance | None:
        """The smallest distance over the recorded postures ``q`` (N, n) at times ``t``
        (N,) [s] (rows with a non-finite value are left out); ``None`` without pairs or
        samples. Skips what the motion bound of the module docstring rules out."""
        t = np.asarray(t, dtype=float).reshape(-1)
        q = np.asarray(q, dtype=float)
        keep = np.isfinite(q).all(axis=1) if q.ndim == 2 else np.zeros(0, bool)
        t, q = t[keep], q[keep]
        if not self.labels or not len(q):
            return None
        moved = np.vstack((np.zeros((1, q.shape[1])), np.cumsum(np.abs(np.diff(q, axis=0)),
                                                                 axis=0)))
        # per pair, the bound on how much closer it may have come since the first sample [m]
        travel = np.ascontiguousarray(2.0 * max(self.reach, 0.5) * (self.spans @ moved.T))
        gm, gd = self.geometry_model, self.geometry_data
        due = [(0, k) for k in range(len(self.labels))]
        best, best_at, contact, count, placed = np.inf, (0, 0), None, 0, -1
        while due:
            i, k = heapq.heappop(due)
            if i != placed:
                pin.updateGeometryPlacements(robot.model, robot.data, gm, gd, q[i])
                placed = i
            d = float(pin.computeDistance(gm, gd, k).min_distance)
            count += 1
            if d < best:
                best, best_at = d, (i, k)
            if d < 0.0 and (contact is None or i < contact):
                contact = i
            floor = max(best, 0.0)
            nxt = int(np.searchsorted(travel[k], travel[k, i] + (d - floor), "left"))
            nxt = max(nxt, i + 1)
            if nxt < len(q):
                heapq.heappush(due, (nxt, k))
        i, k = best_at
        return PathClearance(best, *self.labels[k], float(t[i]),
                             None if contact is None else float(t[contact]),
                             len(self.labels), count)


def reach_bound(robot: Robot) -> float:
    """A bound [m] on the distance of any point of the robot's collision geometry from
    the base origin, at any posture: the joint offsets, the prismatic travel and the
    largest geometry's offset and radius."""
    model = robot.model
    total = sum(float(np.linalg.norm(model.jointPlacements[j].translation))
                for j in range(1, model.njoints))
    lo, hi = model.lowerPositionLimit, model.upperPositionLimit
    for j in range(1, model.njoints):
        if model.joints[j].shortname().startswith("JointModelP"):
            i = model.joints[j].idx_q
            total += max(abs(lo[i]), abs(hi[i])) if np.isfinite([lo[i], hi[i]]).all() else 0.0
    extent = 0.0
    for g in robot.collision_model.geometryObjects:
        g.geometry.computeLocalAABB()
        extent = max(extent, float(np.linalg.norm(g.placement.translation))
                     + float(g.geometry.aabb_radius))
    return total + extent


def hull_model(source: pin.GeometryModel) -> pin.GeometryModel:
    """A copy of ``source`` (its objects and collision pairs) with each mesh replaced by
    its convex hull (coal's, built once per mesh)."""
    gm = pin.GeometryModel()
    for g in source.geometryObjects:
        shape = g.geometry
        if isinstance(shape, coal.BVHModelBase):
            if shape.convex is None:
                shape.buildConvexHull(True, "Qt")
            shape = shape.convex
        gm.addGeometryObject(pin.GeometryObject(g.name, g.parentJoint, g.parentFrame,
                                                g.placement, shape))
    for pair in source.collisionPairs:
        gm.addCollisionPair(pin.CollisionPair(pair.first, pair.second))
    return gm


def lipschitz_bounds(robot: Robot, gm: pin.GeometryModel) -> np.ndarray:
    r"""Per pair of ``gm`` and per coordinate, a bound [m/rad] on how fast the pair's
    distance can change with that coordinate, at any posture: a joint on the chain between
    the two geometries turns the one on its far side about its axis, so no point of it
    moves more than :math:`r_i |\Delta q_i|`, :math:`r_i` the chain's length from the
    joint to the geometry's joint plus the geometry's own offset and bounding radius (1
    for a prismatic joint [m/m]); the other joints move both geometries alike (0).
    Summed over the joints, the bound holds for any change of posture."""
    model, objects = robot.model, list(gm.geometryObjects)
    offset = [float(np.linalg.norm(model.jointPlacements[j].translation))
              for j in range(model.njoints)]
    extent = []
    for g in objects:
        g.geometry.computeLocalAABB()
        centre = g.placement.act(np.asarray(g.geometry.aabb_center, dtype=float))
        extent.append(float(np.linalg.norm(centre)) + float(g.geometry.aabb_radius))
    bounds = np.zeros((len(gm.collisionPairs), model.nq))
    for k, pair in enumerate(gm.collisionPairs):
        for a, b in ((pair.first, pair.second), (pair.second, pair.first)):
            ja, jb = objects[a].parentJoint, objects[b].parentJoint
            chain = [j for j in model.supports[ja] if j > 0 and j not in model.supports[jb]]
            for j in chain:  # the joints that move geometry a relative to b
                joint = model.joints[j]
                beyond = [i for i in model.supports[ja] if i > j]
                r = (1.0 if joint.shortname().startswith("JointModelP")
                     else sum(offset[i] for i in beyond) + extent[a])
                bounds[k, joint.idx_q:joint.idx_q + joint.nq] = r
    return bounds


def _link(model: pin.Model, geometry: pin.GeometryObject) -> str:
    frame = geometry.parentFrame
    if 0 <= frame < len(model.frames) and model.frames[frame].name:
        return model.frames[frame].name
    return model.names[geometry.parentJoint]


def _span(model: pin.Model, a: int, b: int) -> np.ndarray:
    """Mask of the joints (by coordinate) on the tree path between joints ``a`` and ``b``."""
    mask = np.zeros(model.nq)
    for j in set(model.supports[a]) ^ set(model.supports[b]):
        if j > 0:
            mask[model.joints[j].idx_q] = 1.0
    return mask


def self_collision_pairs(robot: Robot, srdf=None) -> CollisionPairs:
    """The self-collision pairs of ``robot``'s collision geometry.

    Args:
        robot: The robot (its ``collision_model``; its ``urdf`` path to find the SRDF).
        srdf: The SRDF file whose ``disable_collisions`` are left out; ``None`` looks for
            one beside the robot's file (:func:`find_srdf`), and without one generates it
            once by sampling (:func:`~projik.model.srdf.generated_srdf`); ``False`` uses
            none.

    Returns:
        The :class:`CollisionPairs` (kind ``self``), its ``srdf`` the file used. Pairs on
        one body or on two bodies joined by a joint are never kept; with ``srdf=False``
        (or nowhere to write a generated one), nor are those already in contact at the
        robot's ``nominal`` posture, nearer than :data:`DEFAULT_CLEARANCE` (as MoveIt's
        setup assistant disables the pairs in
        collision in the default state).

    Raises:
        ProjikError: an SRDF that does not exist or that Pinocchio cannot read.
    """
    model, source = robot.model, robot.collision_model
    gm = source.copy()
    gm.removeAllCollisionPairs()
    objects = list(gm.geometryObjects)
    for a in range(len(objects)):
        for b in range(a + 1, len(objects)):
            ja, jb = objects[a].parentJoint, objects[b].parentJoint
            if ja == jb or model.parents[ja] == jb or model.parents[jb] == ja:
                continue
            gm.addCollisionPair(pin.CollisionPair(a, b))
    if srdf is None:  # beside the robot's file, else the one generated for it
        path = find_srdf(robot_file(robot)) or generated_srdf(robot)
    else:
        path = None if srdf is False else Path(srdf)
    if path is not None:
        if not path.is_file():
            raise ProjikError(f"SRDF file not found: {path}")
        try:
            pin.removeCollisionPairs(model, gm, str(path))
        except (RuntimeError, ValueError) as exc:
            raise ProjikError(f"{path}: Pinocchio cannot read this SRDF: {exc}") from None
    else:
        _drop_default_contacts(robot, gm)
    labels, spans = [], []
    for pair in gm.collisionPairs:
        ga, gb = objects[pair.first], objects[pair.second]
        labels.append((_link(model, ga), _link(model, gb)))
        spans.append(_span(model, ga.parentJoint, gb.parentJoint))
    return CollisionPairs(robot, gm, labels, spans, "self", path)


def _drop_default_contacts(robot: Robot, gm: pin.GeometryModel) -> None:
    """Remove from ``gm`` the pairs nearer than :data:`DEFAULT_CLEARANCE` [m] at
    ``robot.nominal``, their meshes taken as their convex hulls (as the step holds them,
    :meth:`CollisionPairs.hulls`)."""
    if not len(gm.collisionPairs):
        return
    hulls = hull_model(gm)
    gd = hulls.createData()
    pin.updateGeometryPlacements(robot.model, robot.data, hulls, gd, robot.nominal)
    pin.computeDistances(hulls, gd)
    touching = [pin.CollisionPair(pair.first, pair.second)  # copies: removal shifts them
                for pair, result in zip(gm.collisionPairs, gd.distanceResults, strict=True)
                if result.min_distance < DEFAULT_CLEARANCE]
    for pair in touching:
        gm.removeCollisionPair(pair)


def scene_pairs(robot: Robot, scene: Scene) -> CollisionPairs:
    """Every geometry of ``robot`` on a moving body against every object of ``scene``.

    Raises:
        ProjikError: a scene with objects and a robot without collision geometry on its
            moving links (no distance can be computed).
    """
    model = robot.model
    gm = robot.collision_model.copy()
    gm.removeAllCollisionPairs()
    moving = [i for i, g in enumerate(gm.geometryObjects) if g.parentJoint != 0]
    if scene.objects and not moving:
        raise ProjikError(f"robot '{robot.name}' has no collision geometry on its moving "
                          "links (missing meshes, or loaded without geometry): its distance "
                          "to the scene cannot be computed")
    labels, spans = [], []
    for obj in scene.objects:
        j = gm.addGeometryObject(obj.geometry_object())
        for i in moving:
            g = gm.geometryObjects[i]
            gm.addCollisionPair(pin.CollisionPair(i, j))
            labels.append((_link(model, g), obj.name))
            spans.append(_span(model, 0, g.parentJoint))
    return CollisionPairs(robot, gm, labels, spans, "scene")


__all__ = ["DEFAULT_CLEARANCE", "ClosestPair", "CollisionPairs", "PathClearance", "find_srdf",
           "hull_model", "lipschitz_bounds", "reach_bound", "scene_pairs", "self_collision_pairs"]
