"""Projection correctors: coordinate projection (14) and velocity projection (15-16).

After each integration step the configuration :math:`q^*` and velocity :math:`\\dot q^*`
have drifted off the task manifolds :math:`f(q) = x` (3) and :math:`J\\dot q = \\dot x` (4).
The correctors pull them back to the nearest point in a metric (``P`` or ``Q``: identity or
the mass matrix), so the task error stays at machine precision instead of accumulating.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from .laws import WeightedPseudoInverse, apply_pseudoinverse
from .robot import KinematicState, Robot

#: Default tolerance of the coordinate projection on the task error [m] (and [rad]).
TOLERANCE = 1e-13
#: Default maximum number of Newton iterations of the coordinate projection.
MAX_ITERATIONS = 20


@dataclass(frozen=True, slots=True)
class Target:
    """A task-space target: position [m] and, for the pose task, orientation.

    It keeps its numbers as Python floats too, for the projection's error.
    """

    position: np.ndarray
    rotation: np.ndarray | None = None
    _floats: tuple = field(init=False, repr=False, compare=False)

    def __post_init__(self):
        floats = tuple(np.asarray(self.position, float).tolist())
        if self.rotation is not None:
            floats += tuple(np.asarray(self.rotation, float).ravel().tolist())
        object.__setattr__(self, "_floats", floats)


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


#: Beyond this angle [rad] the rotation vector is left to ``pinocchio.log3``.
_LOG3_PYTHON_MAX = 3.0


def _error_floats(state: KinematicState, target: Target) -> tuple[list[float], float]:
    """The task error as Python floats and its norm (:func:`error_norm`), in one pass.

    Rotation: with :math:`E = R_d R^T` and :math:`s = (E - E^T)^\\vee = 2 \\sin\\theta\\, u`,
    :math:`\\theta = \\operatorname{atan2}(\\lVert s\\rVert / 2, (\\operatorname{tr} E - 1)
    / 2)`, accurate over :math:`[0, \\pi]`, and :math:`\\log E = \\theta / (2 \\sin\\theta)\\, s`
    below ``_LOG3_PYTHON_MAX`` (``pinocchio.log3`` above, where :math:`\\sin\\theta` is
    small). For the small vectors of the projection, Python floats are several times cheaper
    than numpy calls.
    """
    t = target._floats
    if len(t) == 3:
        px, py, pz = state.position.tolist()
        dx, dy, dz = t[0] - px, t[1] - py, t[2] - pz
        return [dx, dy, dz], math.sqrt(dx * dx + dy * dy + dz * dz)
    (r00, r01, r02, px), (r10, r11, r12, py), (r20, r21, r22, pz), _ = (
        state.placement.tolist())
    x, y, z, a00, a01, a02, a10, a11, a12, a20, a21, a22 = t
    dx, dy, dz = x - px, y - py, z - pz
    # E_ij = sum_k Rd_ik R_jk
    e01 = a00 * r10 + a01 * r11 + a02 * r12
    e10 = a10 * r00 + a11 * r01 + a12 * r02
    e02 = a00 * r20 + a01 * r21 + a02 * r22
    e20 = a20 * r00 + a21 * r01 + a22 * r02
    e12 = a10 * r20 + a11 * r21 + a12 * r22
    e21 = a20 * r10 + a21 * r11 + a22 * r12
    trace = (a00 * r00 + a01 * r01 + a02 * r02 + a10 * r10 + a11 * r11 + a12 * r12
             + a20 * r20 + a21 * r21 + a22 * r22)
    sx, sy, sz = e21 - e12, e02 - e20, e10 - e01
    sin2 = math.sqrt(sx * sx + sy * sy + sz * sz)  # 2 sin(theta)
    angle = math.atan2(0.5 * sin2, 0.5 * (trace - 1.0))
    if angle < 1e-6:  # theta / (2 sin theta) = 1/2 + theta^2 / 12 + O(theta^4)
        k = 0.5 + angle * angle / 12.0
    elif angle < _LOG3_PYTHON_MAX:
        k = angle / sin2
    else:
        w = task_error(state, target).tolist()[3:]
        return [dx, dy, dz] + w, max(math.sqrt(dx * dx + dy * dy + dz * dz), angle)
    return ([dx, dy, dz, k * sx, k * sy, k * sz],
            max(math.sqrt(dx * dx + dy * dy + dz * dz), angle))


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
                        state: KinematicState | None = None,
                        hessian: bool = False) -> CoordinateProjection:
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
        hessian: Attach the kinematic Hessian to the returned state (for the next step's
            manipulability gradient), in the same Pinocchio pass that completes it.

    The iterates are evaluated by :meth:`Robot.frame_kinematics`; the configuration
    returned is then completed (:meth:`Robot.complete_kinematics`), so that Pinocchio's data
    holds the full kinematics at ``q``, as after :meth:`Robot.kinematics`.
    """
    rows = 3 if target.rotation is None else 6
    q = q_star
    computed = state is None
    if computed:
        state = robot.frame_kinematics(q)
    error, residual = _error_floats(state, target)
    iterations = 0
    while residual > tol and iterations < max_iterations and math.isfinite(residual):
        J = state.jacobian if rows == 6 else state.jacobian[:3]
        if iterations:
            y = (np.array(error) + J.dot(q - q_star)).tolist()
        else:  # q = q*: the right-hand side is the error itself
            y = error
        q = q_star + apply_pseudoinverse(J, P_inv, y)
        iterations += 1
        state = robot.frame_kinematics(q)
        computed = True
        error, residual = _error_floats(state, target)
    if computed:
        robot.complete_kinematics(state, hessian)
    elif hessian:
        robot.add_hessian(state)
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
