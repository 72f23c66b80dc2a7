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

from typing import NamedTuple

import numpy as np
import pinocchio as pin

from ..errors import PathFileError, ProjikError
from .tables import Table, TableFormat, read_table
from .targets import POSITION_BOUND, Target

_ZERO6 = np.zeros(6)
_ZERO6.flags.writeable = False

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


class TargetArrays(NamedTuple):
    """The targets of a targets file as arrays (:func:`read_target_arrays`).

    Attributes:
        positions: [m], (N, 3), read-only.
        rotations: Proper rotation matrices (N, 3, 3), read-only; ``None`` for a file of
            position targets.
        orientation: The file's orientation columns (``[]``, the quaternion or roll,
            pitch, yaw).
    """

    positions: np.ndarray
    rotations: np.ndarray | None
    orientation: list[str]


def read_target_arrays(path) -> TargetArrays:
    """The targets of a targets file as arrays, checked as :func:`read_targets` checks
    them (the rows together; the first row that fails read alone again, for its message).

    Raises:
        PathFileError: as :func:`read_targets`.
    """
    table = read_table(path, TARGETS_FORMAT)
    orientation = (list(QUATERNION) if table.has(*QUATERNION)
                   else list(RPY) if table.has(*RPY) else [])
    positions = np.array(table.column("x", "y", "z"), dtype=float).reshape(-1, 3)
    angles = table.column(*orientation) if orientation else None
    bad = ~np.all(np.abs(positions) <= POSITION_BOUND, axis=1)
    if orientation == list(QUATERNION):
        units, zero = _unit_quaternions(angles)
        bad |= zero
    if bad.any():  # the first row that fails, read alone: its error
        row = int(np.argmax(bad))
        _row_target(table, orientation, row, positions[row], angles)
    positions.flags.writeable = False
    if orientation == list(QUATERNION):
        rotations = [pin.Quaternion(*u).toRotationMatrix() for u in units.tolist()]
    elif orientation:
        rotations = [pin.rpy.rpyToMatrix(*a) for a in angles.tolist()]
    else:
        return TargetArrays(positions, None, orientation)
    stacked = np.array(rotations).reshape(-1, 3, 3)
    stacked.flags.writeable = False
    return TargetArrays(positions, stacked, orientation)


def read_targets(path) -> tuple[list[Target], list[str]]:
    """The targets of a targets file, and its orientation columns (``[]``, the quaternion
    or roll, pitch, yaw).

    The rows are checked together (positions within
    :data:`~projik.paths.targets.POSITION_BOUND`, quaternions of non-zero norm) and the
    targets made from the checked arrays; the first row that fails is read alone again,
    for its message.

    Raises:
        PathFileError: The file cannot be read or breaks a convention (see
            :mod:`projik.paths.tables`), or a row is not a target (a quaternion of zero
            norm, a position beyond the bound); the message names the file, the line and
            the column.
    """
    positions, rotations, orientation = read_target_arrays(path)
    make = Target.from_arrays
    if rotations is None:
        return [make(p, None, _ZERO6, _ZERO6) for p in positions], orientation
    return ([make(p, R, _ZERO6, _ZERO6) for p, R in zip(positions, rotations, strict=True)],
            orientation)


def _unit_quaternions(q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The rows of ``q`` (N, 4) divided by their norms (each scaled first by its largest
    magnitude, as :func:`unit_quaternion`), and which rows are zero."""
    scale = np.max(np.abs(q), axis=1)
    zero = ~(scale > 0.0)
    u = q / np.where(zero, 1.0, scale)[:, None]
    norm = np.sqrt(np.einsum("ij,ij->i", u, u))
    u /= np.where(zero, 1.0, norm)[:, None]
    return u, zero


def _row_target(table: Table, orientation: list[str], row: int, p: np.ndarray,
                angles) -> Target:
    """The target of one row, every check made: raises the :class:`PathFileError` of a
    row that is not a target, naming its line."""
    line = table.lines[row]
    try:
        if orientation == list(QUATERNION):
            q = unit_quaternion(angles[row])
            if q is None:
                raise PathFileError(table.path, "a quaternion of zero norm: expected "
                                                "w, x, y, z of a rotation", line=line,
                                    column=",".join(QUATERNION))
            return Target.from_quaternion(p, q)
        if orientation:
            return Target(p, pin.rpy.rpyToMatrix(*angles[row].tolist()))
        return Target(p)
    except PathFileError:
        raise
    except ProjikError as exc:
        raise PathFileError(table.path, str(exc), line=line) from None


__all__ = ["QUATERNION", "RPY", "TARGETS_FORMAT", "TargetArrays", "read_target_arrays",
           "read_targets", "unit_quaternion"]
