"""Targets files: one pose (or position) target per row of a CSV file.

The file is a table (:mod:`projik.paths.tables`: header, optional byte order mark, ``#``
comments, blank lines, any case, every convention and refusal of that module) with the
columns :data:`TARGETS_FORMAT`: ``x,y,z`` [m], and optionally one orientation, either a
quaternion ``qw,qx,qy,qz`` (normalized here) or ``roll,pitch,yaw`` [rad]
(:math:`R = R_z(\\text{yaw}) R_y(\\text{pitch}) R_x(\\text{roll})`). Without an orientation
every row is a position target::

    # x [m], y [m], z [m], then a unit quaternion
    x, y, z, qw, qx, qy, qz
    0.4, -0.1, 0.5, 0, 1, 0, 0
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from ..errors import PathFileError, ProjikError
from .tables import TableFormat, read_table
from .targets import Target

#: The quaternion columns ``(w, x, y, z)``.
QUATERNION = ("qw", "qx", "qy", "qz")
#: The roll, pitch and yaw columns [rad].
RPY = ("roll", "pitch", "yaw")
#: The columns of a targets file.
TARGETS_FORMAT = TableFormat("a targets file", ("x", "y", "z"), (QUATERNION, RPY),
                             ("a quaternion", "roll, pitch and yaw"), exclusive=True,
                             row="target")


def unit_quaternion(q) -> np.ndarray | None:
    """``q`` (4,) divided by its norm, computed after scaling by its largest magnitude so
    that no square overflows or underflows; ``None`` for a zero or non-finite ``q``."""
    q = np.asarray(q, dtype=float)
    scale = float(np.max(np.abs(q)))
    if not (np.all(np.isfinite(q)) and scale > 0.0):
        return None
    q = q / scale
    return q / float(np.sqrt(q @ q))


def read_targets(path) -> tuple[list[Target], list[str]]:
    """The targets of a targets file, and its orientation columns (``[]``, the quaternion
    or roll, pitch, yaw).

    Raises:
        PathFileError: The file cannot be read or breaks a convention (see
            :mod:`projik.paths.tables`), or a row is not a target (a quaternion of zero
            norm); the message names the file, the line and the column.
    """
    table = read_table(path, TARGETS_FORMAT)
    orientation = (list(QUATERNION) if table.has(*QUATERNION)
                   else list(RPY) if table.has(*RPY) else [])
    positions = table.column("x", "y", "z")
    angles = table.column(*orientation) if orientation else None
    targets = []
    for row, (line, p) in enumerate(zip(table.lines, positions, strict=True)):
        try:
            if orientation == list(QUATERNION):
                q = unit_quaternion(angles[row])
                if q is None:
                    raise PathFileError(table.path, "a quaternion of zero norm: expected "
                                                    "w, x, y, z of a rotation", line=line,
                                        column=",".join(QUATERNION))
                targets.append(Target.from_quaternion(p, q))
            elif orientation:
                targets.append(Target(p, pin.rpy.rpyToMatrix(*angles[row].tolist())))
            else:
                targets.append(Target(p))
        except PathFileError:
            raise
        except ProjikError as exc:
            raise PathFileError(table.path, str(exc), line=line) from None
    return targets, orientation


__all__ = ["QUATERNION", "RPY", "TARGETS_FORMAT", "read_targets", "unit_quaternion"]
