"""Projection correctors: coordinate projection (14) and velocity projection (15-16).

After each integration step the configuration :math:`q^*` and velocity :math:`\\dot q^*`
have drifted off the task manifolds :math:`f(q) = x` (3) and :math:`J\\dot q = \\dot x` (4).
The correctors pull them back to the nearest point in a metric (``P`` or ``Q``: identity or
the mass matrix), so the task error stays at machine precision instead of accumulating.

The coordinate projection solves :math:`\\min \\tfrac12 (q - q^*)^T P (q - q^*)` s.t.
:math:`f(q) = x` by the Newton/Lagrange iteration (``docs/paper-notes.md``)

.. math::

    q_{k+1} = q^* + J_P^+(q_k)\\,[x - f(q_k) - J(q_k)(q^* - q_k)],
    \\qquad J_P^+ = P^{-1}J^T(JP^{-1}J^T)^{-1},

from :math:`q_0 = q^*` until :math:`\\lVert x - f(q_k)\\rVert \\le` ``tol``. At the fixed
point :math:`P(q - q^*) = J^T\\lambda`: the optimality condition of (14). Every iterate's
error is read from Pinocchio's data (:attr:`Robot.ee_error`), and a kinematic state is made
only for the iterate that is returned.

**Damped fallback** (projik's own choice: the paper is silent). Near a singularity the
Newton iteration can stall or diverge. When it has not converged within its iterations,
damped ones take over (Levenberg-Marquardt in the projection's metric :math:`P`, from the
better of :math:`q^*` and the last Newton iterate):

.. math::

    q \\leftarrow q + P^{-1}J^T(JP^{-1}J^T + \\mu I)^{-1}(x - f(q)),

an iterate kept only when it lowers the task error, :math:`\\mu` adapted (smaller after a
kept iterate, larger after a rejected one). Below :data:`_LAST_STEP` the steps are undamped
(:math:`\\mu = 0`) until the tolerance: the result is exact, on the manifold near
:math:`q^*` though not necessarily the nearest point in :math:`P`.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
import pinocchio as pin

from .._fast import clip
from ..model.robot import KinematicState, Robot
from ..paths.targets import Target
from .pinv import DAMPING, SINGULAR_THRESHOLD, WeightedPseudoInverse

#: Default tolerance of the coordinate projection on the task error [m] (and [rad]).
TOLERANCE = 1e-13
#: Default maximum number of Newton iterations of the coordinate projection.
MAX_ITERATIONS = 20
#: Task error [m / rad] below which the next Newton iterate is expected to be the last.
_LAST_STEP = 1e-6
#: A Newton iterate clipped into the box that lowers the task error less than this factor
#: has stalled (:func:`project_in_box`); converging iterates lower it by orders of
#: magnitude.
STALL = 0.5
#: Iterations at most of the damped fallback of the coordinate projection.
DAMPED_ITERATIONS = 100
#: A task error within this factor of the tolerance that an undamped step no longer lowers
#: is at the rounding floor of float64 there: the tolerance, not the target, is the limit.
ROUNDING_MARGIN = 10.0
#: Damping the fallback starts with, relative to the mean eigenvalue of J P^-1 J^T.
_MU0 = 1e-3
#: Damping growth on a rejected iterate, and its decrease on an accepted one.
_MU_UP, _MU_DOWN = 8.0, 4.0
# the Newton step (13) for one task vector, looked up once
_newton_step = WeightedPseudoInverse.apply_once


def task_error(state: KinematicState, target: Target) -> np.ndarray:
    """:math:`x_d - f(q)`: position error [m], and for a pose target the world-frame rotation
    vector :math:`\\log(R_d R^T)` [rad] (so that ``J_ang dq`` closes it to first order)."""
    e = target.position - state.position
    if target.rotation is None:
        return e
    return np.concatenate((e, pin.log3(target.rotation.dot(state.rotation.T))))


def error_norm(error: np.ndarray) -> float:
    """Largest of the position error norm [m] and the rotation error norm [rad]."""
    e = np.asarray(error, float)
    position = float(np.linalg.norm(e[:3]))
    return position if len(e) == 3 else max(position, float(np.linalg.norm(e[3:])))


class CoordinateProjection(NamedTuple):
    """Result of :func:`project_coordinates`.

    Attributes:
        q: Projected configuration [rad].
        iterations: Iterations taken, the Newton ones then the damped fallback's (0 when
            ``q*`` was already on the manifold).
        residual: Final task error norm [m] (position) or max(position [m], angle [rad]).
        converged: Whether ``residual <= tol``.
        state: Kinematics at ``q`` (reused by the velocity projection and the next step).
        error: The final task error :math:`x_d - f(q)` as a tuple of floats: position [m]
            and, for the pose task, the rotation vector [rad].
        step: The last Newton step :math:`q - q^*` [rad] before it was clipped into the
            bounds (``None`` without one, or after the damped fallback).
    """

    q: np.ndarray
    iterations: int
    residual: float
    converged: bool
    state: KinematicState
    error: tuple
    step: np.ndarray | None = None


def project_coordinates(robot: Robot, q_star: np.ndarray, target: Target, P_inv=None,
                        tol=TOLERANCE, max_iterations=MAX_ITERATIONS, state=None,
                        hessian=False, rows=None, singular_threshold=SINGULAR_THRESHOLD,
                        damping=DAMPING, bounds=None,
                        damped_iterations=DAMPED_ITERATIONS) -> CoordinateProjection:
    """Coordinate projection (14): the point of :math:`f(q) = x` nearest to :math:`q^*` in
    the metric :math:`P`, by the Newton/Lagrange iteration of the module docstring.

    Args:
        robot: The robot. q_star: Configuration to project [rad].
        target: Task target (position, and orientation for the pose task).
        P_inv: :math:`P^{-1}` (n, n), ``None`` for P = I, or a constrained metric
            (:meth:`~projik.solve.pinv.ActiveSet.metric`: held joints at rest).
        tol: Tolerance on the task error [m] / [rad]. max_iterations: Newton iterations.
        state: Kinematics already computed at ``q_star`` (saves one evaluation).
        hessian: Attach the kinematic Hessian to the returned state (same Pinocchio pass).
        rows: 3 (position) or 6 (pose); by default 6 when the target has a rotation.
        singular_threshold, damping: Of the Newton step's pseudo-inverse (13). bounds:
            ``(lower, upper)`` [rad] every iterate is clipped to, or ``None``.
        damped_iterations: Iterations of the damped fallback (module docstring) when the
            Newton iteration has not converged; 0: none (with ``bounds``: :func:`project_in_box`).
    """
    if rows is None:
        rows = 3 if target.rotation is None else 6
    floats = target.floats if rows == 6 else target.position_floats
    if bounds is not None and not damped_iterations:  # the caller holds what reaches them
        return project_in_box(robot, q_star, floats, rows, P_inv, tol, max_iterations, state,
                              hessian, (singular_threshold, damping), bounds)
    if state is None:
        J6 = robot.chain_pass(q_star)
        error, residual = robot.ee_error(floats)
    else:
        J6 = state.jacobian
        error, residual = state.error(floats)
    q, iterations, dq = q_star, 0, None
    while residual > tol and iterations < max_iterations and math.isfinite(residual):
        J = J6 if rows == 6 else J6[:3]
        # the right-hand side x - f(q) - J (q* - q): at q = q*, the error itself
        y = (np.array(error) + J.dot(q - q_star)).tolist() if iterations else error
        dq = _newton_step(J, P_inv, y, singular_threshold, damping)
        q = q_star + dq
        if bounds is not None:
            clip(q, bounds[0], bounds[1], q)
        iterations += 1
        if hessian and residual <= _LAST_STEP:  # quadratic convergence: the last iterate,
            state = robot.kinematics(q, True)  # evaluated with all the caller needs
            J6 = state.jacobian
        else:
            state, J6 = None, robot.chain_pass(q)
        error, residual = robot.ee_error(floats)
    if not residual <= tol and damped_iterations:  # rare: near a singularity, or far
        q, J6, error, residual, iterations, state = _damped_projection(
            robot, q_star, (q, J6, error, residual), iterations, floats, rows, P_inv, tol,
            damped_iterations, bounds)
        dq = None
    state = robot.state_of_pass(q, J6) if state is None else state
    if not state.complete or (hessian and state.hessian_matrix is None):
        robot.complete(state, hessian)
    return tuple.__new__(CoordinateProjection,  # a tuple: no Python constructor call
                         (q, iterations, residual, residual <= tol, state, error, dq))


def project_in_box(robot: Robot, q_star: np.ndarray, floats: list, rows: int, P_inv,
                   tol: float, max_iterations: int, state, hessian: bool, pinv: tuple,
                   bounds: tuple) -> CoordinateProjection:
    """:func:`project_coordinates` with every iterate inside ``bounds`` = ``(lower,
    upper)`` [rad] and no damped fallback, for a caller that holds on the bounds the
    joints that reach them and projects again with the others (the joint speed limits'
    box): ``floats`` the target as :meth:`~projik.paths.targets.Target.floats` (or its
    position's), ``pinv`` = ``(singular_threshold, damping)``.

    A Newton iterate beyond the box is clipped into it. The clip undoes the part of the
    Newton step that those joints would take and that the others would need to do
    instead, so the next iterates repeat nearly the same correction and stay off the
    manifold; and joints held on a bound may leave the others too few to reach it. The
    iteration stops at an iterate on a bound that does not lower the task error below
    :data:`STALL` times the last one (the caller's next projection holds the joints on
    the bounds then). A clipped iterate is not expected to be the last: it is evaluated
    without the kinematic Hessian.
    """
    lower, upper = bounds[0].tolist(), bounds[1].tolist()
    J6 = robot.chain_pass(q_star) if state is None else state.jacobian
    error, residual = robot.ee_error(floats) if state is None else state.error(floats)
    q, iterations = q_star, 0
    while residual > tol and iterations < max_iterations and math.isfinite(residual):
        J = J6 if rows == 6 else J6[:3]
        # the right-hand side x - f(q) - J (q* - q): at q = q*, the error itself
        y = (np.array(error) + J.dot(q - q_star)).tolist() if iterations else error
        q = q_star + _newton_step(J, P_inv, y, *pinv)
        clipped = _outside(q.tolist(), lower, upper)
        if clipped:
            clip(q, bounds[0], bounds[1], q)
        iterations += 1
        if hessian and residual <= _LAST_STEP and not clipped:  # the last iterate,
            state = robot.kinematics(q, True)  # evaluated with all the caller needs
            J6 = state.jacobian
        else:
            state, J6 = None, robot.chain_pass(q)
        last, (error, residual) = residual, robot.ee_error(floats)
        if not residual <= STALL * last and _on_bound(q.tolist(), lower, upper):
            break  # stalled
    state = robot.state_of_pass(q, J6) if state is None else state
    if not state.complete or (hessian and state.hessian_matrix is None):
        robot.complete(state, hessian)
    return tuple.__new__(CoordinateProjection,  # every field given: no default applies
                         (q, iterations, residual, residual <= tol, state, error, None))


def _outside(q: list[float], lower: list[float], upper: list[float]) -> bool:
    """Whether some joint of ``q`` [rad] is beyond ``lower`` or ``upper``."""
    for x, lo, hi in zip(q, lower, upper):  # noqa: B905
        if x < lo or x > hi:
            return True
    return False


def _on_bound(q: list[float], lower: list[float], upper: list[float]) -> bool:
    """Whether some joint of ``q`` [rad] is on (or beyond) ``lower`` or ``upper``."""
    for x, lo, hi in zip(q, lower, upper):  # noqa: B905
        if not lo < x < hi:
            return True
    return False


def _damped_projection(robot: Robot, q_star: np.ndarray, last: tuple, iterations: int,
                       floats, rows: int, P_inv, tol: float, budget: int, bounds) -> tuple:
    """The damped fallback of :func:`project_coordinates` (module docstring), from the
    better of ``q*`` and ``last`` = ``(q, J6, error, residual)``, the last Newton
    iterate (returned when the fallback does not converge either): ``(q, J6, error,
    residual, iterations, None)`` (``iterations``: the Newton ones given, and the
    fallback's), the data left holding the chain pass of ``q``.

    Each iterate is :math:`q + \\Delta q`, :math:`\\Delta q = P^{-1}J^T(JP^{-1}J^T +
    \\mu I)^{-1}(x - f(q))` (:class:`~projik.solve.pinv.WeightedPseudoInverse`'s damped
    solve, damping :math:`\\sqrt\\mu`), kept only when it lowers the task error; ``mu``
    shrinks on success and grows on failure. Below :data:`_LAST_STEP` the step is
    undamped (:math:`\\mu = 0`) until the tolerance, so that the result is exact.
    """
    start = (q_star, robot.chain_pass(q_star), *robot.ee_error(floats))
    q, J6, error, residual = last if last[3] < start[3] else start
    mu, undamped, most, budget = -1.0, True, math.inf, iterations + budget
    while residual > tol and iterations < budget:
        J = J6 if rows == 6 else J6[:3]
        if mu < 0.0:  # scaled to the metric's own size of J P^-1 J^T
            JW = J if P_inv is None else J.dot(P_inv)
            mu = _MU0 * float(np.einsum("ij,ij->", JW, J)) / rows + 1e-300
            most = mu * 1e15  # beyond: the steps are below rounding, the error a minimum
        if undamped and residual <= _LAST_STEP:
            dq = _newton_step(J, P_inv, error, 0.0, 0.0)
        else:
            dq = WeightedPseudoInverse(J, P_inv, math.inf, math.sqrt(mu)).apply(
                np.array(error))
        trial = q + dq
        if bounds is not None:
            clip(trial, bounds[0], bounds[1], trial)
        iterations += 1
        trial_J6 = robot.chain_pass(trial)
        trial_error, trial_residual = robot.ee_error(floats)
        if trial_residual < residual:
            q, J6, error, residual = trial, trial_J6, trial_error, trial_residual
            mu, undamped = max(mu / _MU_DOWN, 1e-300), True
        elif undamped and residual <= ROUNDING_MARGIN * tol:  # at the rounding floor
            break
        else:  # rejected: damp more (and no undamped step from here until one succeeds)
            mu, undamped = mu * _MU_UP, False
            if not mu < most:
                break
    if not residual <= tol:  # not converged either: the Newton iteration's result stands
        q = last[0]  # (the joint ranges' recovery reads which joints it pushed on a limit)
    J6 = robot.chain_pass(q)  # the data holds the returned iterate
    error, residual = robot.ee_error(floats)
    return q, J6, error, residual, iterations, None


class VelocityProjection(NamedTuple):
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

    (the extracted eq. 16 is garbled; this is the form that solves (15), see
    ``docs/paper-notes.md``).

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
