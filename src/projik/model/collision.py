"""Distances between the robot's collision geometry and itself or the world, by coal.

- :func:`self_collision_pairs`: the robot's own body. Every pair of collision geometries
  on two bodies is kept, except those on one body or on two adjacent bodies (a joint
  between them) and those the SRDF's ``disable_collisions`` lists (Pinocchio's
  ``removeCollisionPairs``). The SRDF is found beside the URDF (:func:`find_srdf`) or given;
  without one, the pairs in contact at the robot's nominal posture (nearer than
  :data:`DEFAULT_CLEARANCE`, the margin the step holds by default) are left out too.
- :func:`scene_pairs`: the robot's moving geometries against every object of a
  :class:`~projik.model.scene.Scene`.

Both are :class:`CollisionPairs` (:func:`merge_pairs` joins them into one;
:class:`CollisionSpec` says which to build, as plain data a worker process can receive):
:meth:`CollisionPairs.closest` gives the smallest signed distance [m] at one posture, with
its pair named by links (and objects); :meth:`CollisionPairs.clear` the same, faster, for
the single-pose solver (convex hulls and a bound per pair, see there);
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
import math
from dataclasses import dataclass
from pathlib import Path
from typing import NamedTuple

import numpy as np
import pinocchio as pin

from ..errors import ProjikError
from .hulls import hull_model
from .robot import Robot
from .scene import Scene, load_scene
from .srdf import generated_srdf, link_name, robot_file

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
        self._hulls: _HullPairs | None = None  # built by the first clear()

    def __len__(self) -> int:
        return len(self.labels)

    def hulls(self, robot: Robot) -> CollisionPairs:
        """The same pairs, each mesh replaced by its convex hull (coal's, built once):
        a hull contains its mesh, so its distance is never larger (a conservative
        distance), and coal's GJK computes it many times faster than a mesh's and as a
        smoother function of the posture. Boxes, spheres, cylinders and capsules stay."""
        gm, _ = hull_model(self.geometry_model)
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

    def clear(self, robot: Robot, q, margin: float) -> ClosestPair | None:
        """The closest pair at ``q`` [rad or m] when every pair is at least ``margin`` [m]
        apart; otherwise a pair closer than ``margin`` (the first found, not always the
        closest). ``None`` without pairs. A posture keeps the margin exactly when the
        returned ``distance >= margin``.

        Faster than :meth:`closest`, with the same distances: a mesh is taken as its convex
        hull (exact for a convex mesh, as the bundled robots' are; for another, a pair whose
        hull distance is below the smallest found is computed again on the mesh), and a
        pair is computed only while a lower bound on its distance (bounding spheres on the
        moving bodies, boxes on the fixed ones) is below the smallest distance found. Uses
        its own Pinocchio data (the robot's is left as it is)."""
        if not self.labels:
            return None
        if self._hulls is None:
            self._hulls = _HullPairs(robot, self)
        return self._hulls.clear(np.asarray(q, dtype=float), float(margin))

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


class _HullPairs:
    """What :meth:`CollisionPairs.clear` reads: a copy of the pairs' geometry with every
    mesh replaced by its convex hull (coal's GJK on a convex shape is several times faster
    than the distance of two meshes), its own Pinocchio data, a bound per geometry (a
    sphere about its box's centre on a moving body; its box, placed, on a fixed one) and the
    pairs whose hull is not their geometry (a non-convex mesh), computed again on the mesh
    when they count."""

    def __init__(self, robot: Robot, pairs: CollisionPairs):
        self.owner = pairs
        self.model, self.data = robot.model, robot.model.createData()
        gm, convex = hull_model(pairs.geometry_model)  # convex: the hull is the geometry
        self.geometry_model, self.geometry_data = gm, gm.createData()
        self.mesh_data = None  # the owner's geometry, placed only for the pairs below
        self.hull_only = {k for k, p in enumerate(gm.collisionPairs)
                          if not (convex[p.first] and convex[p.second])}
        self._bounds(gm)

    def _bounds(self, gm: pin.GeometryModel) -> None:
        """The bounding spheres and boxes of the geometries, and which pair uses which."""
        objects = list(gm.geometryObjects)
        centre, radius, boxes = [], [], []
        for g in objects:
            g.geometry.computeLocalAABB()
            aabb = g.geometry.aabb_local
            centre.append(g.placement.act(np.asarray(g.geometry.aabb_center, float)))
            radius.append(float(g.geometry.aabb_radius))
            half = 0.5 * (np.asarray(aabb.max_, float) - np.asarray(aabb.min_, float))
            boxes.append((g.placement.rotation, half))
        moving = [i for i, g in enumerate(objects) if g.parentJoint != 0]
        self.joints = sorted({int(objects[i].parentJoint) for i in moving})
        slot = {j: n for n, j in enumerate(self.joints)}
        self.moving = np.array(moving, dtype=int)
        self.moving_slot = np.array([slot[int(objects[i].parentJoint)] for i in moving],
                                    dtype=int)
        local = np.array([centre[i] for i in moving]).reshape(-1, 3)
        self.moving_local = np.hstack((local, np.ones((len(moving), 1))))
        self.centres = np.array(centre).reshape(-1, 3)  # fixed ones stay as they are
        first = np.array([p.first for p in gm.collisionPairs], dtype=int)
        second = np.array([p.second for p in gm.collisionPairs], dtype=int)
        fixed = np.array([g.parentJoint == 0 for g in objects])
        # each pair as a ball (centre, radius) against a box (its rotation, centre, half
        # sides): a moving second geometry is a ball too, a box of no size, unrotated
        box = np.where(fixed[first] & ~fixed[second], first, second)
        ball = np.where(box == first, second, first)
        radius = np.array(radius)
        is_box = fixed[box]
        self.ball, self.box = ball, box
        self.reach = radius[ball] + np.where(is_box, 0.0, radius[box])
        self.box_rotation = np.array([boxes[i][0] if is_box[k] else np.eye(3)
                                      for k, i in enumerate(box)]).reshape(-1, 3, 3)
        self.box_half = np.array([boxes[i][1] if is_box[k] else np.zeros(3)
                                  for k, i in enumerate(box)]).reshape(-1, 3)

    def lower_bounds(self, q: np.ndarray) -> np.ndarray:
        """Per pair, a lower bound [m] on its distance at ``q``; places the joints."""
        pin.forwardKinematics(self.model, self.data, q)
        oMi = self.data.oMi
        if len(self.joints):
            H = np.array([oMi[j].np for j in self.joints])[self.moving_slot]
            self.centres[self.moving] = (H[:, :3] @ self.moving_local[:, :, None])[..., 0]
        c = self.centres
        local = np.abs(np.einsum("kji,kj->ki", self.box_rotation, c[self.ball] - c[self.box]))
        out = np.maximum(local - self.box_half, 0.0)
        return np.sqrt(np.einsum("ij,ij->i", out, out)) - self.reach

    def clear(self, q: np.ndarray, margin: float) -> ClosestPair:
        """See :meth:`CollisionPairs.clear`."""
        bound = self.lower_bounds(q)
        gm, gd = self.geometry_model, self.geometry_data
        pin.updateGeometryPlacements(self.model, self.data, gm, gd)
        best, best_k, meshes = math.inf, 0, False
        for k in np.argsort(bound).tolist():
            if bound[k] >= best:
                break
            d = pin.computeDistance(gm, gd, k).min_distance
            if d < best and k in self.hull_only:  # the mesh, not its hull
                mesh = self.owner.geometry_model
                if not meshes:
                    self.mesh_data = self.mesh_data or mesh.createData()
                    pin.updateGeometryPlacements(self.model, self.data, mesh, self.mesh_data)
                    meshes = True
                d = pin.computeDistance(mesh, self.mesh_data, k).min_distance
            if d < best:
                best, best_k = d, k
                if d < margin:
                    break
        return self.owner._pair(best_k, best)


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
        labels.append((link_name(model, ga), link_name(model, gb)))
        spans.append(_span(model, ga.parentJoint, gb.parentJoint))
    return CollisionPairs(robot, gm, labels, spans, "self", path)


def _drop_default_contacts(robot: Robot, gm: pin.GeometryModel) -> None:
    """Remove from ``gm`` the pairs nearer than :data:`DEFAULT_CLEARANCE` [m] at
    ``robot.nominal``, their meshes taken as their convex hulls (as the step holds them,
    :meth:`CollisionPairs.hulls`)."""
    if not len(gm.collisionPairs):
        return
    hulls, _ = hull_model(gm)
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
            labels.append((link_name(model, g), obj.name))
            spans.append(_span(model, 0, g.parentJoint))
    return CollisionPairs(robot, gm, labels, spans, "scene")


def merge_pairs(robot: Robot, *parts: CollisionPairs | None) -> CollisionPairs | None:
    """One :class:`CollisionPairs` holding the pairs of every part (``None`` parts left
    out), in the order given: the robot's geometries and every scene object in one
    geometry model, so that one pass of coal gives all the distances. ``None`` when no
    part is given; the part itself when only one is.

    Raises:
        ProjikError: parts built on different collision geometries.
    """
    parts = [p for p in parts if p is not None]
    if len(parts) <= 1:
        return parts[0] if parts else None
    gm = robot.collision_model.copy()
    gm.removeAllCollisionPairs()
    base = len(gm.geometryObjects)
    labels, spans, kinds = [], [], []
    for part in parts:
        objects = part.geometry_model.geometryObjects
        if [o.name for o in objects[:base]] != [o.name for o in gm.geometryObjects[:base]]:
            raise ProjikError("collision pairs of different robots cannot be merged")
        index = list(range(base))  # the part's geometry index -> the merged one
        for obj in list(objects)[base:]:
            index.append(gm.addGeometryObject(obj.copy()))
        for pair in part.geometry_model.collisionPairs:
            gm.addCollisionPair(pin.CollisionPair(index[pair.first], index[pair.second]))
        labels += part.labels
        spans.append(part.spans)
        kinds.append(part.kind)
    srdf = next((p.srdf for p in parts if p.srdf is not None), None)
    return CollisionPairs(robot, gm, labels, np.vstack(spans), "+".join(kinds), srdf)


@dataclass(frozen=True)
class CollisionSpec:
    """Which collision pairs to build for a robot, as plain picklable values (what a batch's
    worker processes receive, each building its pairs once: :meth:`pairs`).

    Attributes:
        scene: A :class:`~projik.model.scene.Scene`, a scene file (TOML or YAML), or
            ``None`` for no world.
        srdf: The SRDF of the self-collision pairs to leave out (``None``: the one beside
            the URDF, :func:`find_srdf`; ``False``: none).
        self_collision: Whether the robot's own pairs are checked.
    """

    scene: Scene | str | Path | None = None
    srdf: str | Path | bool | None = None
    self_collision: bool = True

    def pairs(self, robot: Robot) -> CollisionPairs | None:
        """The self pairs and the scene pairs of ``robot``, merged (:func:`merge_pairs`);
        ``None`` when neither is asked for.

        Raises:
            SceneFileError: a scene file that cannot be read.
            ProjikError: a bad SRDF, or a scene with a robot without collision geometry.
        """
        scene = self.scene
        if scene is not None and not isinstance(scene, Scene):
            scene = load_scene(scene)
        own = self_collision_pairs(robot, self.srdf) if self.self_collision else None
        world = scene_pairs(robot, scene) if scene is not None else None
        return merge_pairs(robot, own, world)


__all__ = ["DEFAULT_CLEARANCE", "ClosestPair", "CollisionPairs", "CollisionSpec",
           "PathClearance", "find_srdf", "lipschitz_bounds", "merge_pairs",
           "reach_bound", "scene_pairs", "self_collision_pairs"]
