"""Convex hulls of collision geometry, one way for every part of projik.

A mesh is replaced by its convex hull where a distance or a contact test may be
conservative: the hull contains the mesh, so a pair kept apart as hulls is at least as far
apart as meshes, and coal's GJK on a convex shape is many times faster than the distance
of two meshes (and a smoother function of the posture). The step holds its pairs on the
hulls, the single-pose solver screens with them, and the SRDF sampler tests contacts on
them.
"""

from __future__ import annotations

import coal
import pinocchio as pin


def convex_hull(shape) -> tuple[object, bool]:
    """``(hull, exact)``: the convex hull of a coal mesh (a BVH model of four vertices or
    more; coal's, built once per mesh and kept on it), and whether the hull is the mesh
    itself (every vertex on the hull: a convex mesh). Any other shape (a box, a sphere, a
    capsule, a convex) comes back as it is, exact."""
    if not isinstance(shape, coal.BVHModelBase) or shape.num_vertices < 4:
        return shape, True
    if shape.convex is None:
        shape.buildConvexHull(True, "Qt")
    return shape.convex, shape.convex.num_points == shape.num_vertices


def hull_model(source: pin.GeometryModel) -> tuple[pin.GeometryModel, list[bool]]:
    """A copy of ``source`` (its objects and collision pairs) with each mesh replaced by
    its :func:`convex_hull`, and per geometry whether its hull is the geometry itself."""
    gm, exact = pin.GeometryModel(), []
    for g in source.geometryObjects:
        shape, same = convex_hull(g.geometry)
        exact.append(same)
        gm.addGeometryObject(pin.GeometryObject(g.name, g.parentJoint, g.parentFrame,
                                                g.placement, shape))
    for pair in source.collisionPairs:
        gm.addCollisionPair(pin.CollisionPair(pair.first, pair.second))
    return gm, exact


__all__ = ["convex_hull", "hull_model"]
