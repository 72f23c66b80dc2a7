"""Projection correctors: coordinate projection (14) and velocity projection (15-16).

After each integration step the configuration :math:`q^*` and velocity :math:`\\dot q^*`
have drifted off the task manifolds :math:`f(q) = x` (3) and :math:`J\\dot q = \\dot x` (4).
The correctors pull them back to the nearest point in a metric (``P`` or ``Q``: identity or
the mass matrix), so the task error stays at machine precision instead of accumulating.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from .laws import WeightedPseudoInverse
from .robot import KinematicState, Robot

#: Default tolerance of the coordinate projection on the task error [m] (and [rad]).
TOLERANCE = 1e-13
#: Default maximum number of Newton iterations of the coordinate projection.
MAX_ITERATIONS = 20


@dataclass(frozen=True, slots=True)
class Target:
    """A task-space target: position [m] and, for the pose task, orientation."""

    position: np.ndarray
    rotation: np.ndarray | None = None


def task_error(state: KinematicState, target: Target) -> np.ndarray:
    """:math:`x - f(q)`: position error [m], and for a pose target the world-frame rotation
    vector :math:`\\log(R_d R^T)` [rad] (so that ``J_ang dq`` closes it to first order)."""
    e = target.position - state.position
    if target.rotation is None:
        return e
    return np.concatenate((e, pin.log3(target.rotation.dot(state.rotation.T))))


def error_norm(error: np.ndarray) -> float:
    """Largest of the position error norm [m] and the rotation error norm [rad]."""
    e = error.tolist()
    position = math.sqrt(e[0] * e[0] + e[1] * e[1] + e[2] * e[2])
    if len(e) == 3:
        return position
    return max(position, math.sqrt(e[3] * e[3] + e[4] * e[4] + e[5] * e[5]))


@dataclass(slots=True)
class CoordinateProjection:
    """Result of :func:`project_coordinates`.

    Attributes:
        q: Projected configuration [rad].
        iterations: Newton iterations taken (0 when ``q*`` was already on the manifold).
        residual: Final task error norm [m] (position) or max(position [m], angle [rad]).
        converged: Whether ``residual <= tol``.
        state: Kinematics at ``q`` (reused by the velocity projection and the next step).
    """

    q: np.ndarray
    iterations: int
    residual: float
    converged: bool
    state: KinematicState


def project_coordinates(robot: Robot, q_star: np.ndarray, target: Target,
                        P_inv: np.ndarray | None = None, tol: float = TOLERANCE,
                        max_iterations: int = MAX_ITERATIONS,
                        state: KinematicState | None = None) -> CoordinateProjection:
    """Coordinate projection (14): the point of :math:`f(q) = x` nearest to :math:`q^*`.

    Solves :math:`\\min \\tfrac12 (q - q^*)^T P (q - q^*)` s.t. :math:`f(q) = x` by the
    Newton/Lagrange iteration (NOTES.md)

    .. math::

        q_{k+1} = q^* + J_P^+(q_k)\\,[x - f(q_k) - J(q_k)(q^* - q_k)],
        \\qquad J_P^+ = P^{-1}J^T(JP^{-1}J^T)^{-1},

    from :math:`q_0 = q^*` until :math:`\\lVert x - f(q_k)\\rVert \\le` ``tol``. At the fixed
    point :math:`P(q - q^*) = J^T\\lambda`: the optimality condition of (14).

    Args:
        robot: The robot.
        q_star: Configuration to project [rad].
        target: Task target (position, and orientation for the pose task).
        P_inv: :math:`P^{-1}` (n, n), or ``None`` for P = I.
        tol: Tolerance on the task error [m] / [rad].
        max_iterations: Newton iterations at most.
        state: Kinematics already computed at ``q_star`` (saves one evaluation).
    """
    rows = 3 if target.rotation is None else 6
    q = q_star
    if state is None:
        state = robot.kinematics(q)
    error = task_error(state, target)
    residual = error_norm(error)
    iterations = 0
    while residual > tol and iterations < max_iterations:
        J = state.jacobian[:rows]
        rhs = error + J.dot(q - q_star) if iterations else error
        q = q_star + WeightedPseudoInverse(J, P_inv).apply(rhs)
        iterations += 1
        state = robot.kinematics(q)
        error = task_error(state, target)
        residual = error_norm(error)
        if not math.isfinite(residual):
            break
    return CoordinateProjection(q, iterations, residual, bool(residual <= tol), state)


@dataclass(slots=True)
class VelocityProjection:
    """Result of :func:`project_velocity`.

    Attributes:
        qdot: Projected joint velocity [rad/s].
        iterations: Always 1 (the projection is exact and linear).
        residual: :math:`\\lVert J\\dot q - \\dot x\\rVert` after projection [m/s].
        converged: Whether the residual is at rounding level.
    """

    qdot: np.ndarray
    iterations: int
    residual: float
    converged: bool


def projected_velocity(pinv: WeightedPseudoInverse, qdot_star: np.ndarray,
                       xdot: np.ndarray) -> np.ndarray:
    """The joint velocity of :func:`project_velocity` alone, without the residual check
    (the tracking loop derives its residuals afterwards, for the whole run at once)."""
    return pinv.solve(xdot, qdot_star)


def project_velocity(pinv: WeightedPseudoInverse, qdot_star: np.ndarray,
                     xdot: np.ndarray) -> VelocityProjection:
    """Velocity projection (15-16): nearest :math:`\\dot q` to :math:`\\dot q^*` with
    :math:`J\\dot q = \\dot x`, in the metric :math:`Q`.

    .. math::

        \\dot q = J_Q^+ \\dot x + (I - J_Q^+ J)\\, \\dot q^*

    (the extracted eq. 16 is garbled; this is the form that solves (15), NOTES.md).

    Args:
        pinv: :math:`J_Q^+` at the projected configuration (``W_inv`` = :math:`Q^{-1}`).
        qdot_star: Integrated joint velocity [rad/s].
        xdot: Desired task velocity [m/s] (and [rad/s]).
    """
    qdot = projected_velocity(pinv, qdot_star, xdot)
    r = pinv.J.dot(qdot) - xdot
    residual = float(np.sqrt(r @ r))
    scale = 1.0 + float(np.sqrt(xdot @ xdot))
    return VelocityProjection(qdot, 1, residual, residual <= 1e-10 * scale)
