"""One damped Levenberg-Marquardt attempt from one start, and the null-space improvement.

:func:`attempt` is the hot path of every single-pose solve (:mod:`projik.solve.ik` describes
the method): from one start, damped Gauss-Newton iterations on the task error until the
tolerances hold, the attempt stops making progress or its budget is spent. Per iteration it
makes one Pinocchio pass (the world-aligned frame Jacobian, which also updates the placement
read through the chain's live views) and one damped normal-equation solve
(:func:`projik._fast.damped_solve`, the kernel of
:meth:`projik.solve.pinv.WeightedPseudoInverse.damped_step`, called directly: this loop is
where a solve spends its time); the error, the rotation vector, the acceptance test and
the limit check are Python float arithmetic, cheaper than numpy calls on arrays this small.

:func:`improve` takes a solution and moves it along the solution set, in the null space of
the task, to increase an objective (eq. 9-12, or "stay close to the seed").
"""

from __future__ import annotations

import math
import operator
import time

import numpy as np
import pinocchio as pin

from .. import _fast
from .._fast import rotation_log_floats
from .pinv import WeightedPseudoInverse
from .starts import Chain

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED

#: Weight :math:`w` [m/rad] of the rotation error in :math:`E = \tfrac12 (|e_p|^2 + w^2
#: |e_r|^2)`.
ROTATION_WEIGHT = 0.3
#: Iterations of one attempt before the progress test applies.
PATIENCE = 2
#: Iterations of one attempt before a restart.
ATTEMPT_ITERATIONS = 40

# Tuning of the iteration, chosen on random reachable poses of the Panda, the UR5 and cobot7
# (1000 configurations uniform within the limits, random seed 12345; the benchmark uses 0).
_MU0 = 0.1             # initial damping factor (lambda = mu E + lambda_0)
_MU_DOWN = 0.5         # after a step that lowered E
_MU_UP = 4.0           # after a refused step
_LAMBDA0 = 1e-12       # floor of the damping, keeps J J^T + lambda I positive definite
_MAX_STEP = 1.0        # largest norm of the joint step of one iteration [rad]
_MAX_STEP2 = _MAX_STEP * _MAX_STEP
_WINDOW = 1            # E must fall over this many iterations, or restart
_RATIO = 0.6           # ... at least to this fraction
_OBJECTIVE_STEP = 0.2  # largest joint step of one null-space step [rad]


def attempt(chain: Chain, q: np.ndarray, position: np.ndarray, rotation: np.ndarray | None,
            tp2: float, tr2: float, deadline: float, budget, patience: int = PATIENCE,
            length: int = ATTEMPT_ITERATIONS) -> tuple:
    """One damped Gauss-Newton attempt from ``q``.

    Args:
        chain: The robot's :class:`~projik.solve.starts.Chain`.
        q: The start [rad], within the limits.
        position: Target position (3,) [m]. rotation: Target rotation (3, 3), or ``None``
            for the 3-row position task.
        tp2, tr2: The squared position [m^2] and orientation [rad^2] tolerances.
        deadline: ``time.perf_counter()`` value [s] at which the attempt stops.
        budget: Largest number of iterations (may be ``math.inf``).
        patience: Iterations before the progress test applies (it asks an iteration to
            leave :math:`E` below 0.6 times the previous one).
        length: Iterations before the attempt gives way to a restart.

    Returns:
        ``(converged, q, E, |e_p|^2, |e_r|^2, iterations)``, where ``q`` is the attempt's
        best configuration (every taken step lowers :math:`E`).
    """
    pose = rotation is not None
    rd = rotation.ravel().tolist() if pose else None
    # E = 1/2 (|e_p|^2 + w^2 |e_r|^2); the weight enters the step through the damping
    # only: (J^T W J + lambda I)^-1 J^T W e = J^T (J J^T + lambda W^-1)^-1 e
    w2 = ROTATION_WEIGHT * ROTATION_WEIGHT if pose else 1.0
    target = (*position.tolist(), rd)
    e, pe2, re2, J = _error(chain, q, target)
    E = 0.5 * (pe2 + w2 * re2)
    if pe2 <= tp2 and re2 <= tr2:
        return True, q, E, pe2, re2, 0
    return _iterate(chain, q, J, e, E, pe2, re2, target, w2, (tp2, tr2, deadline, budget),
                    patience, length)


def _error(chain: Chain, q: np.ndarray, target: tuple):
    """(e, |e_p|^2, |e_r|^2, J of the task) at ``q``, after one Pinocchio pass."""
    J = pin.computeFrameJacobian(chain.model, chain.data, q, chain.frame_id, _LWA)
    px, py, pz, rd = target
    x, y, z = chain.translation.tolist()
    ex, ey, ez = px - x, py - y, pz - z
    pe2 = ex * ex + ey * ey + ez * ez
    if rd is None:
        return [ex, ey, ez], pe2, 0.0, J[:3]
    wx, wy, wz, _ = rotation_log_floats(rd, chain.rotation_columns.tolist())
    return [ex, ey, ez, wx, wy, wz], pe2, wx * wx + wy * wy + wz * wz, J


def _iterate(chain, q, J, e, E, pe2, re2, target, w2, limits, patience, length):
    """The iterations of :func:`attempt` from ``q`` (its task Jacobian ``J``, error ``e``
    and :math:`E`); ``limits`` is ``(tp2, tr2, deadline, budget)``. The error is written
    out here rather than called (:func:`_error`): the hot path saves a call."""
    tp2, tr2, deadline, budget = limits
    model, data, fid, lwa = chain.model, chain.data, chain.frame_id, _LWA
    t_view, rc_view = chain.translation, chain.rotation_columns
    lol, hil, bounded, capped = (chain.lower_list, chain.upper_list, chain.bounded,
                                 not chain.fully_bounded)
    cfj, perf, rotation_vector = pin.computeFrameJacobian, time.perf_counter, rotation_log_floats
    solve, dgemv, lt, gt = _fast.damped_solve, _fast.dgemv, operator.lt, operator.gt
    lambda0, ratio, window = _LAMBDA0, _RATIO, _WINDOW
    px, py, pz, rd = target
    pose = rd is not None
    work = chain.work(pose, w2)
    mu, history, k, JT = _MU0, [E], 0, J.T  # J.T: Fortran order, BLAS reads it as it is
    while k < budget:
        k += 1
        lam = mu * E + lambda0
        y = solve(work, JT, e, lam, 1)
        if y is None:  # not positive definite in floating point: damp more
            mu *= _MU_UP
            history.append(E)
            continue
        qn = _capped_step(q, y, J) if capped else dgemv(1.0, JT, y, 1.0, q)  # q + J^T y
        if bounded:
            qn_list = qn.tolist()  # any joint out of its limits (comparisons in C)
            if any(map(lt, qn_list, lol)) or any(map(gt, qn_list, hil)):
                qn = _limited_step(chain, q, qn_list, J, JT, e, lam, work)
        Jn = cfj(model, data, qn, fid, lwa)
        x, y, z = t_view.tolist()
        ex, ey, ez = px - x, py - y, pz - z
        pe2n = ex * ex + ey * ey + ez * ez
        if pose:
            wx, wy, wz, _ = rotation_vector(rd, rc_view.tolist())
            re2n = wx * wx + wy * wy + wz * wz
            en = [ex, ey, ez, wx, wy, wz]
            En = 0.5 * (pe2n + w2 * re2n)
        else:
            re2n, en, Jn, En = 0.0, [ex, ey, ez], Jn[:3], 0.5 * pe2n
        if pe2n <= tp2 and re2n <= tr2:
            return True, qn, En, pe2n, re2n, k
        if En < E:
            q, J, JT, e, E, pe2, re2 = qn, Jn, Jn.T, en, En, pe2n, re2n
            mu *= _MU_DOWN
        else:
            mu *= _MU_UP
        history.append(E)
        if perf() >= deadline or k >= length or (
                k >= patience and E > ratio * history[-1 - window]):
            break
    return False, q, E, pe2, re2, k


def _capped_step(q: np.ndarray, y: np.ndarray, J: np.ndarray) -> np.ndarray:
    """:math:`q + J^T y` with the step's norm capped at 1 rad (a robot with unbounded joints;
    the limits bound the others' steps)."""
    dq = y.dot(J)
    s = dq.dot(dq)
    if s > _MAX_STEP2:
        dq *= math.sqrt(_MAX_STEP2 / s)
    return q + dq


def _limited_step(chain, q, qn_list, J, JT, e, lam, work):
    """The step when some joints of ``qn_list`` leave the limits: those joints stop on their
    limits and the others solve for the rest of the error, with the same damping ``lam``
    (one active-set pass: :math:`(J_f J_f^T + \\lambda W^{-1}) y = e - J d`, ``J_f`` the
    Jacobian with the stopped joints' columns zeroed, ``d`` their steps onto the limits,
    and the free joints' step :math:`J_f^T y`); the result is clipped into the limits. The
    bookkeeping of these few joints is on Python floats."""
    lol, hil = chain.lower_list, chain.upper_list
    out = [i for i, (v, lo, hi) in enumerate(zip(qn_list, lol, hil, strict=True))
           if v < lo or v > hi]
    ql = q.tolist()
    fixed = [lol[i] if qn_list[i] < lol[i] else hil[i] for i in out]
    d = [0.0] * chain.n
    for i, v in zip(out, fixed, strict=True):
        d[i] = v - ql[i]
    rhs = _fast.dgemv(-1.0, JT, d, 1.0, e, 0, 1, 0, 1, 1)  # e - J d
    y, J_free = WeightedPseudoInverse.damped_multiplier(J, rhs, lam, work, out)
    JfT = J_free.T
    if y is None:
        new = list(qn_list)
    elif chain.fully_bounded:
        new = _fast.dgemv(1.0, JfT, y, 1.0, q).tolist()  # q + J_f^T y
    else:
        dql = _fast.dgemv(1.0, JfT, y).tolist()
        s = sum(x * x for x in dql)
        if s > _MAX_STEP2:
            f = math.sqrt(_MAX_STEP2 / s)
            dql = [x * f for x in dql]
        new = [a + b for a, b in zip(ql, dql, strict=True)]
    for i, v in zip(out, fixed, strict=True):
        new[i] = v
    return np.array([lo if v < lo else (hi if v > hi else v)
                     for v, lo, hi in zip(new, lol, hil, strict=True)])


def improve(chain: Chain, phi_of, q: np.ndarray, position: np.ndarray,
            rotation: np.ndarray | None, tp2: float, tr2: float, deadline: float, budget,
            steps: int) -> tuple:
    """Improve an objective over the solution set from the solution ``q``: steps of
    :math:`(I - J^+ J) z`, :math:`z` the objective's gradient (9), each projected back onto
    :math:`f(q) = x` by :func:`attempt`; a step is kept when the objective improves and the
    tolerances still hold, else the gain halves.

    Args:
        chain: The robot's :class:`~projik.solve.starts.Chain`.
        phi_of: ``phi_of(q) -> (phi, dphi/dq)`` of the objective to increase (see
            :func:`objective_function`).
        q: A solution [rad]. position, rotation, tp2, tr2, deadline, budget: As for
            :func:`attempt`.
        steps: Largest number of null-space steps.

    Returns:
        ``(q, |e_p|^2, |e_r|^2, iterations)``: the improved solution (it meets the
        tolerances), its squared residuals and the iterations spent.
    """
    m = 6 if rotation is not None else 3
    phi, grad = phi_of(q)
    pe2, re2 = _residuals(chain, q, position, rotation)
    gain = 1.0
    k = 0
    for _ in range(steps):
        if time.perf_counter() >= deadline or k >= budget or gain < 1e-3:
            break
        J = pin.computeFrameJacobian(chain.model, chain.data, q, chain.frame_id, _LWA)[:m]
        pinv = WeightedPseudoInverse(J)
        if pinv.singular:  # no reliable null space here: keep the solution found
            break
        dq = gain * pinv.nullspace(grad)
        s = float(np.abs(dq).max()) if dq.size else 0.0
        if s < 1e-12:
            break
        if s > _OBJECTIVE_STEP:
            dq *= _OBJECTIVE_STEP / s
        trial = np.minimum(np.maximum(q + dq, chain.lower), chain.upper)
        ok, trial, _, pe2t, re2t, it = attempt(chain, trial, position, rotation, tp2, tr2,
                                               deadline, budget - k, patience=10**9,
                                               length=10)
        k += it + 1
        if ok:
            phi_t, grad_t = phi_of(trial)
            if phi_t > phi:
                q, phi, grad, pe2, re2 = trial, phi_t, grad_t, pe2t, re2t
                gain = min(1.0, 2.0 * gain)
                continue
        gain *= 0.5
    return q, pe2, re2, k


def objective_function(objective, robot, seed: np.ndarray):
    """``phi_of(q) -> (phi, dphi/dq)`` of the objective to increase: for ``"seed"``,
    :math:`-\\tfrac12 \\lVert q_{seed} - q \\rVert^2` [rad^2]; else the projik objective's
    ``evaluate`` (eq. 10-12) on ``robot``'s kinematics at ``q``."""
    if isinstance(objective, str):  # "seed"
        def phi_of(q):
            d = seed - q
            return -0.5 * float(d @ d), d
        return phi_of

    def phi_of(q):
        state = robot.kinematics(q, hessian=getattr(objective, "needs_hessian", False))
        phi, grad = objective.evaluate(robot, state)
        return float(phi), np.array(grad, dtype=float)
    return phi_of


def _residuals(chain: Chain, q, position, rotation) -> tuple[float, float]:
    """(|e_p|^2 [m^2], |e_r|^2 [rad^2]) at ``q``, by numpy and ``pinocchio.log3``."""
    pin.computeFrameJacobian(chain.model, chain.data, q, chain.frame_id, _LWA)
    dp = position - chain.translation
    pe2 = float(dp @ dp)
    if rotation is None:
        return pe2, 0.0
    w = pin.log3(rotation.dot(chain.rotation.T))
    return pe2, float(w @ w)


__all__ = ["ATTEMPT_ITERATIONS", "PATIENCE", "ROTATION_WEIGHT", "attempt", "improve",
           "objective_function"]
