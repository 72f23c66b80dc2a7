"""The self-collision pairs of a robot without an SRDF, found by sampling, written as one.

MoveIt's setup assistant makes the SRDF of a new robot by sampling its postures; this module
does the same from the robot's collision geometry, so that cobot7 (whose capsules come
from its DH table) and a URDF of one's own get the list example-robot-data ships for its
arms. Every pair of links that both carry collision geometry is looked at, and is left out
(a ``disable_collisions`` entry, with its reason) when it is, two links counting as in
contact when they are nearer than the margin the step keeps (:data:`CONTACT_MARGIN`):

- ``Adjacent``: the two links are joined by a joint (Pinocchio puts links joined by a fixed
  joint on one body, which is no pair at all);
- ``Default``: in contact at the robot's nominal posture;
- ``Always``: in contact at every sampled posture;
- ``Never``: in contact at none of the sampled postures.

A mesh is sampled as its convex hull, which holds it, is much quicker to check and is what
the step holds (:meth:`~projik.model.collision.CollisionPairs.hulls`): a pair is ``Never``
only when even the hulls never come within the margin, so no pair that the meshes bring into
contact is left out.

The postures are drawn uniformly within the joint ranges (a joint without a finite range
over :math:`[-\\pi, \\pi]`), ``samples`` of them (10,000 by default) from a seeded generator,
so that the same robot gives the same file. A pair that is never in contact in that many
postures is taken to be out of reach of itself, as MoveIt takes it; a pair that is
sometimes in contact is kept, and is what the run checks. The file is read back by
Pinocchio (``removeCollisionPairs``) like any other SRDF.
"""

from __future__ import annotations

import hashlib
import math
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import NamedTuple

import numpy as np
import pinocchio as pin

from ..errors import InvalidParameter
from .hulls import hull_model
from .loading import cache_folder
from .robot import Robot

#: Postures sampled by default.
SAMPLES = 10000
#: Two links nearer than this [m] count as in contact: the margin the step keeps between
#: the two geometries of every pair by default (``projik.model.collision.DEFAULT_CLEARANCE``),
#: so that a pair always within it, which the step could never hold, is left out as well.
CONTACT_MARGIN = 0.01
#: The reasons of a left-out pair, in the order they are checked.
REASONS = ("Adjacent", "Default", "Always", "Never")


class LinkPair(NamedTuple):
    """A pair of links and what the sampling found.

    Attributes:
        first, second: The two links (frame names).
        contacts: Postures in which the two were in contact, of ``samples``, as convex
            hulls (0 for an adjacent pair, which is not sampled).
        reason: Why the pair is left out (one of :data:`REASONS`), ``None`` when it is kept.
    """

    first: str
    second: str
    contacts: int
    reason: str | None


class GeneratedSrdf(NamedTuple):
    """The outcome of :func:`generate_srdf`.

    Attributes:
        robot: The robot's name.
        pairs: Every pair of links with collision geometry, kept or left out.
        samples: Postures sampled. seed: The generator's seed.
    """

    robot: str
    pairs: tuple[LinkPair, ...]
    samples: int
    seed: int

    @property
    def kept(self) -> list[LinkPair]:
        """The pairs a run checks."""
        return [p for p in self.pairs if p.reason is None]

    @property
    def disabled(self) -> list[LinkPair]:
        """The pairs left out, with their reasons."""
        return [p for p in self.pairs if p.reason is not None]

    def counts(self) -> dict[str, int]:
        """How many pairs are kept and how many are left out for each reason."""
        out = {"kept": len(self.kept)}
        out.update({r: sum(p.reason == r for p in self.pairs) for r in REASONS})
        return out

    def text(self) -> str:
        """The SRDF: one ``disable_collisions`` element per left-out pair."""
        root = ET.Element("robot", name=self.robot)
        root.append(ET.Comment(f" self-collision pairs left out, from {self.samples} postures "
                               f"drawn within the joint ranges (seed {self.seed}); "
                               f"{len(self.kept)} pairs are kept "))
        for p in self.disabled:
            ET.SubElement(root, "disable_collisions", link1=p.first, link2=p.second,
                          reason=p.reason)
        ET.indent(root)
        return '<?xml version="1.0" ?>\n' + ET.tostring(root, encoding="unicode") + "\n"


def link_name(model: pin.Model, geometry: pin.GeometryObject) -> str:
    """The link a collision geometry is on: its parent frame's name (its joint's when
    that frame has none); what SRDFs and the collision reports name."""
    frame = geometry.parentFrame
    if 0 <= frame < len(model.frames) and model.frames[frame].name:
        return model.frames[frame].name
    return model.names[geometry.parentJoint]


def _candidates(robot: Robot) -> tuple[pin.GeometryModel, list, np.ndarray, list[bool]]:
    """Every geometry pair on two bodies, grouped by link pair: ``(geometry model with
    those pairs, one after the other by link pair, the link pairs, the index of each
    group's first pair, whether each link pair is adjacent)``."""
    model = robot.model
    gm = robot.collision_model.copy()
    gm.removeAllCollisionPairs()
    objects = list(gm.geometryObjects)
    groups: dict[tuple[str, str], list[tuple[int, int]]] = {}
    adjacent: dict[tuple[str, str], bool] = {}
    for a in range(len(objects)):
        for b in range(a + 1, len(objects)):
            ja, jb = objects[a].parentJoint, objects[b].parentJoint
            la, lb = link_name(model, objects[a]), link_name(model, objects[b])
            if ja == jb or la == lb:
                continue
            key = (la, lb) if la < lb else (lb, la)
            adjacent[key] = model.parents[ja] == jb or model.parents[jb] == ja
            groups.setdefault(key, []).append((a, b))
    keys, starts = sorted(groups), []
    for key in keys:
        starts.append(len(gm.collisionPairs))
        for a, b in groups[key]:
            gm.addCollisionPair(pin.CollisionPair(a, b))
    return gm, keys, np.array(starts, dtype=np.intp), [adjacent[k] for k in keys]


class _Contacts:
    """Which link pairs are in contact (nearer than ``margin`` [m]) at a posture. A
    geometry pair is first checked by the spheres that bound its two geometries (coal's
    local bounding boxes), and by coal only when those come within the margin; with
    ``hulls``, a mesh is replaced by its convex hull, which holds it: a pair never in
    contact as hulls is never in contact as meshes."""

    def __init__(self, robot: Robot, gm: pin.GeometryModel, starts: np.ndarray,
                 hulls: bool, margin: float):
        if hulls:
            gm = hull_model(gm)[0]
        self.robot, self.gm, self.gd, self.starts = robot, gm, gm.createData(), starts
        for request in self.gd.collisionRequests:
            request.security_margin = margin  # nearer than the margin: a contact
        self.margin = margin
        centres, radii = [], []
        for g in gm.geometryObjects:
            g.geometry.computeLocalAABB()
            centres.append(np.array(g.geometry.aabb_center, dtype=float))
            radii.append(float(g.geometry.aabb_radius))
        self.centres, self.radii = centres, np.array(radii)
        self.first = np.array([p.first for p in gm.collisionPairs], dtype=np.intp)
        self.second = np.array([p.second for p in gm.collisionPairs], dtype=np.intp)
        sizes = np.diff(np.append(starts, len(gm.collisionPairs)))
        self.group = np.repeat(np.arange(len(starts)), sizes)  # link pair of each pair

    def at(self, q: np.ndarray, only: np.ndarray | None = None) -> np.ndarray:
        """The link pairs in contact at ``q`` (bool per link pair; with ``only``, a mask
        of link pairs, the others are not checked and come back ``False``)."""
        pin.updateGeometryPlacements(self.robot.model, self.robot.data, self.gm, self.gd, q)
        world = np.array([M.act(c) for M, c in zip(self.gd.oMg, self.centres, strict=True)])
        gap = (np.linalg.norm(world[self.first] - world[self.second], axis=1)
               - self.radii[self.first] - self.radii[self.second])
        near = gap < self.margin
        if only is not None:
            near &= only[self.group]
        hit = np.zeros(len(gap), dtype=bool)
        for k in np.flatnonzero(near).tolist():
            if not hit[self.starts[self.group[k]]:k].any():  # its link pair not yet hit
                hit[k] = pin.computeCollision(self.gm, self.gd, k)
        return np.logical_or.reduceat(hit, self.starts)


def sample_postures(robot: Robot, samples: int, seed: int = 0) -> np.ndarray:
    """``samples`` postures (samples, nq) [rad], uniform within the joint ranges (a joint
    without a finite range within :math:`[-\\pi, \\pi]`)."""
    lower, upper = robot.lower.copy(), robot.upper.copy()
    unbounded = ~(np.isfinite(lower) & np.isfinite(upper) & (upper - lower < 1e3))
    lower[unbounded], upper[unbounded] = -math.pi, math.pi
    return np.random.default_rng(seed).uniform(lower, upper, (samples, robot.dof))


def generate_srdf(robot: Robot, samples: int = SAMPLES, seed: int = 0,
                  margin: float = CONTACT_MARGIN) -> GeneratedSrdf:
    """Sample ``robot``'s postures and sort its link pairs (see the module's reasons).

    Args:
        robot: A robot with collision geometry on at least two bodies.
        samples: Postures to sample (at least 100). seed: The generator's seed.
        margin: Two links nearer than this [m] are in contact (:data:`CONTACT_MARGIN`).

    Raises:
        InvalidParameter: a robot with no pair of collision geometries on two bodies, or
            fewer than 100 samples.
    """
    if isinstance(samples, bool) or not isinstance(samples, int) or samples < 100:
        raise InvalidParameter(f"samples must be an integer of at least 100, got {samples!r}")
    gm, keys, starts, adjacent = _candidates(robot)
    if not keys:
        raise InvalidParameter(f"robot '{robot.name}' has no two bodies with collision "
                               "geometry: there is no self-collision pair to sort")
    contacts_at = _Contacts(robot, gm, starts, True, margin).at
    sampled = ~np.array(adjacent)  # adjacent pairs are left out whatever they do
    at_default = contacts_at(robot.nominal, sampled)
    count = np.zeros(len(keys), dtype=np.int64)
    for q in sample_postures(robot, samples, seed):
        count += contacts_at(q, sampled)
    pairs = []
    for k, (first, second) in enumerate(keys):
        contacts = int(count[k])
        reason = ("Adjacent" if adjacent[k] else "Default" if at_default[k]
                  else "Always" if contacts == samples else "Never" if contacts == 0
                  else None)
        pairs.append(LinkPair(first, second, contacts, reason))
    return GeneratedSrdf(robot.name, tuple(pairs), samples, seed)


def write_srdf(generated: GeneratedSrdf, path) -> Path:
    """Write ``generated``'s SRDF to ``path`` (through a temporary file); returns it."""
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    try:
        tmp.write_text(generated.text())
        tmp.replace(path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return path




def robot_file(robot: Robot) -> Path | None:
    """The file ``robot`` was loaded from: its URDF, or the ``.toml`` of a robot made from a
    DH table (cobot7); ``None`` for a robot made from text."""
    for source in (robot.urdf, getattr(robot.description, "source", None)):
        try:
            if source is not None and len(str(source)) < 4096 and Path(source).is_file():
                return Path(source)
        except (OSError, ValueError):  # URDF text, not a path
            continue
    return None


def generated_srdf(robot: Robot, samples: int = SAMPLES) -> Path | None:
    """The SRDF generated for ``robot`` (a robot without one), made on first use.

    It is written beside the robot's own file as ``NAME.srdf`` (where the self-collision
    pairs look for an SRDF next time), unless that file lies in an installed package
    (example-robot-data's arms) or there is none: then in projik's cache
    (:func:`~projik.model.loading.cache_folder`), named by a digest of the robot's model.
    ``None`` when the robot has no pair to sort, or there is nowhere to write it.
    """
    folder = cache_folder()
    source = robot_file(robot)
    installed = source is None or "site-packages" in source.parts \
        or "dist-packages" in source.parts
    if not installed:
        target = source.with_suffix(".srdf")
    elif folder is not None:
        digest = hashlib.sha256(robot.model.__str__().encode()
                                + str(sorted(g.name for g in robot.collision_model
                                             .geometryObjects)).encode()).hexdigest()[:16]
        target = Path(folder) / f"{robot.name}-{digest}.srdf"
    else:
        return None
    if target.is_file():
        return target
    try:
        generated = generate_srdf(robot, samples)
    except InvalidParameter:  # no pair to sort
        return None
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        return write_srdf(generated, target)
    except OSError:
        return None


__all__ = ["REASONS", "SAMPLES", "GeneratedSrdf", "LinkPair", "generate_srdf",
           "generated_srdf", "link_name", "robot_file", "sample_postures", "write_srdf"]
