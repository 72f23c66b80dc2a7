"""What the collision tests share: the distances coal finds on recorded postures, with a
Pinocchio and geometry data of the test's own (nothing of the run's bookkeeping)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin


def distances_along(robot, geometry_model, q) -> np.ndarray:
    """The smallest distance [m] over every collision pair of ``geometry_model`` at each
    row of ``q`` [rad], by coal, with fresh data."""
    data, gd = robot.model.createData(), geometry_model.createData()
    out = []
    for qk in np.atleast_2d(q):
        pin.updateGeometryPlacements(robot.model, data, geometry_model, gd, qk)
        pin.computeDistances(geometry_model, gd)
        out.append(min(r.min_distance for r in gd.distanceResults))
    return np.array(out)
