"""The robot's joint limits, read one way for every part of projik.

A URDF writes "no limit" in several ways: a velocity of 0 (urdfdom refuses a revolute joint
without the attribute, and Pinocchio reads 0), infinity, or a huge number such as 1e30. Here
each of them reads as no limit (NaN), so that no caller divides by zero or by 1e30.
"""

from __future__ import annotations

import numpy as np

#: A velocity limit above this [rad/s or m/s] is no limit (some URDFs write 1e30 or 1e9).
UNLIMITED_VELOCITY = 1e6
#: A position limit whose magnitude is above this [rad or m] is no limit.
UNLIMITED_POSITION = 1e3
#: A speed at most this share above its limit is at the limit (unitless): the rounding of
#: the recorded times and postures of a joint that moves at its limit.
SPEED_ROUNDING = 1e-9


def velocity_limits(robot) -> np.ndarray:
    """The robot's velocity limits [rad/s or m/s], (n,), NaN where a joint has none.

    Args:
        robot: Anything with ``velocity_limit`` (n,) [rad/s or m/s], such as a
            :class:`~projik.model.robot.Robot`.
    """
    v = np.asarray(robot.velocity_limit, dtype=float).reshape(-1)
    return np.where(np.isfinite(v) & (v > 0.0) & (v < UNLIMITED_VELOCITY), v, np.nan)


def velocity_ratios(qdot, limit) -> np.ndarray:
    """:math:`|\\dot q_{k,i}| / \\dot q_{i,\\max}` for every sample and joint (unitless).

    Args:
        qdot: Joint velocities [rad/s or m/s], (N, n).
        limit: The limits of :func:`velocity_limits` [rad/s or m/s], (n,).

    Returns:
        (N, n): the ratio, ``-inf`` for a joint without a limit and for a NaN velocity
        (an infinite velocity gives ``inf``).
    """
    qdot = np.asarray(qdot, dtype=float)
    has = np.isfinite(limit)
    ratio = np.full(qdot.shape, -np.inf)
    ratio[:, has] = np.abs(qdot[:, has]) / limit[has]
    return np.where(np.isfinite(ratio) | (ratio == np.inf), ratio, -np.inf)


def peak_velocity_ratio(qdot, robot) -> float | None:
    """The largest :func:`velocity_ratios` entry (unitless), ``None`` when the robot has no
    velocity limit or no sample has a finite one.

    Args:
        qdot: Joint velocities [rad/s or m/s], (N, n).
        robot: Has ``velocity_limit`` (n,).
    """
    limit = velocity_limits(robot)
    qdot = np.asarray(qdot, dtype=float).reshape(-1, limit.size)
    if not np.isfinite(limit).any() or qdot.shape[0] == 0:
        return None
    peak = float(velocity_ratios(qdot, limit).max())
    return None if peak == -np.inf else peak


def recorded_speeds(t, qdot, q) -> np.ndarray:
    """The speed of every sample [rad/s or m/s], (N, n), signed: the command ``qdot`` or,
    where it is faster, the motion since the sample before, :math:`(q_k - q_{k-1}) /
    (t_k - t_{k-1})` (none for the first sample, nor between two samples at the same time).
    Faster means by more than the rounding of that difference (a motion at its limit is
    not reported above it by one unit in the last place).

    Args:
        t: Times [s], (N,). qdot: Joint velocities [rad/s or m/s], (N, n).
        q: Joint positions [rad or m], (N, n).
    """
    qdot = np.array(qdot, dtype=float)
    if len(t) < 2:
        return qdot
    q = np.asarray(q, dtype=float)
    step = np.diff(np.asarray(t, dtype=float))
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        moved = np.diff(q, axis=0) / step[:, None]
        rounding = 4.0 * np.finfo(float).eps * (np.abs(q[1:]) + np.abs(q[:-1])) / step[:, None]
    moved[~(step > 0.0)] = np.nan
    speed = np.abs(qdot[1:])
    faster = np.abs(moved) > speed + rounding + 1e-12 * speed  # False where one is NaN
    qdot[1:] = np.where(faster, moved, qdot[1:])
    return qdot



__all__ = ["SPEED_ROUNDING", "UNLIMITED_POSITION", "UNLIMITED_VELOCITY", "peak_velocity_ratio",
           "recorded_speeds", "velocity_limits", "velocity_ratios"]
