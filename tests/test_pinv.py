"""The one weighted pseudo-inverse (projik.solve.pinv): its active constraint rows and its
damped solve of the normal equations, each against the plain formula in numpy
(np.linalg.pinv, np.linalg.solve, the KKT system of the constrained problem)."""

from __future__ import annotations

import numpy as np
import pytest

from projik.solve.pinv import FREE, ActiveSet, DampedWork, WeightedPseudoInverse


def _jacobian(robot, seed: int, rows: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    q = robot.nominal + rng.uniform(-0.3, 0.3, robot.dof)
    state = robot.kinematics(q)
    return state.task_jacobian("position" if rows == 3 else "pose").copy(), q


def _kkt(J, W, C, y, b=None):
    """min qdot^T W qdot s.t. J qdot = y, C qdot = b, by its KKT system."""
    n, m, k = J.shape[1], len(J), len(C)
    K = np.block([[W, J.T, C.T], [J, np.zeros((m, m)), np.zeros((m, k))],
                  [C, np.zeros((k, m)), np.zeros((k, k))]])
    rhs = np.concatenate((np.zeros(n), y, np.zeros(k) if b is None else b))
    return np.linalg.solve(K, rhs)[:n]


@pytest.mark.parametrize("rows", [3, 6])
@pytest.mark.parametrize("weighted", [False, True])
def test_identity_weight_is_numpys_pinv(cobot7, rows, weighted):
    J, q = _jacobian(cobot7, 1, rows)
    W_inv = cobot7.inverse_mass_matrix(cobot7.kinematics(q)) if weighted else None
    pinv = WeightedPseudoInverse(J, W_inv)
    if not weighted:
        np.testing.assert_allclose(pinv.matrix(), np.linalg.pinv(J), atol=1e-10)
    else:  # W^-1/2 (J W^-1/2)^+ is the weighted pseudo-inverse
        w, V = np.linalg.eigh(W_inv)
        root = V @ np.diag(np.sqrt(w)) @ V.T
        np.testing.assert_allclose(pinv.matrix(), root @ np.linalg.pinv(J @ root),
                                   atol=1e-8)
    assert pinv.active is FREE


@pytest.mark.parametrize("weighted", [False, True])
@pytest.mark.parametrize(("rows", "held"), [(3, (2,)), (3, (0, 5)), (6, (2,))])
def test_held_joints_are_active_rows(cobot7, rows, weighted, held):
    """A held joint is the row e_i^T: J_C^+ y solves the KKT system with C qdot = 0, the
    held joints stay exactly at rest, and solve(y, z) is the W-nearest point to z of
    {J qdot = y, C qdot = 0}."""
    J, q = _jacobian(cobot7, 2, rows)
    n = cobot7.dof
    assert rows + len(held) <= n  # else no motion does the task and holds the rows
    W = cobot7.mass_matrix(cobot7.kinematics(q)) if weighted else np.eye(n)
    W_inv = np.linalg.inv(W) if weighted else None
    active = ActiveSet(held)
    pinv = WeightedPseudoInverse(J, W_inv, active=active)
    rng = np.random.default_rng(3)
    y, z = rng.normal(size=rows), rng.normal(size=n)
    C = active.matrix(n)
    expected = _kkt(J, W, C, y)
    qdot = pinv.apply(y)
    np.testing.assert_allclose(qdot, expected, rtol=1e-9, atol=1e-12)
    assert np.all(qdot[list(held)] == 0.0)
    # the nearest point to z (in W) that does the task and holds the rows
    nearest = z + _kkt(J, W, C, y - J @ z, -C @ z)
    np.testing.assert_allclose(pinv.solve(y, z), nearest, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(J @ pinv.nullspace(z), 0.0, atol=1e-12)
    assert np.all(pinv.nullspace(z)[list(held)] == 0.0)
    # the metric itself: the inverse of the free joints' block of W, zero elsewhere
    free = [i for i in range(n) if i not in held]
    metric = active.metric(W_inv, n)
    np.testing.assert_allclose(metric[np.ix_(free, free)],
                               np.linalg.inv(W[np.ix_(free, free)]), rtol=1e-9, atol=1e-12)
    assert np.all(metric[list(held)] == 0.0) and np.all(metric[:, list(held)] == 0.0)


@pytest.mark.parametrize("weighted", [False, True])
def test_general_rows_hold_exactly(cobot7, weighted):
    """Rows that are not joints (e.g. a collision normal n^T J_p, a future constraint):
    C qdot = 0 holds and the solution is the KKT one."""
    J, q = _jacobian(cobot7, 4, 3)
    n = cobot7.dof
    W = cobot7.mass_matrix(cobot7.kinematics(q)) if weighted else np.eye(n)
    W_inv = np.linalg.inv(W) if weighted else None
    rng = np.random.default_rng(5)
    rows = rng.normal(size=(2, n))
    active = ActiveSet((1,), rows)
    pinv = WeightedPseudoInverse(J, W_inv, active=active)
    y, z = rng.normal(size=3), rng.normal(size=n)
    C = active.matrix(n)
    assert C.shape == (3, n)
    np.testing.assert_allclose(pinv.apply(y), _kkt(J, W, C, y), rtol=1e-8, atol=1e-11)
    np.testing.assert_allclose(C @ pinv.solve(y, z), 0.0, atol=1e-11)
    np.testing.assert_allclose(J @ pinv.solve(y, z), y, atol=1e-11)
    np.testing.assert_allclose(pinv.solve(y, z), z + _kkt(J, W, C, y - J @ z, -C @ z),
                               rtol=1e-8, atol=1e-11)


def test_apply_once_with_a_constrained_metric(cobot7):
    """The Newton step of the coordinate projection with held joints: apply_once on the
    constrained metric is the object's apply."""
    J, _ = _jacobian(cobot7, 6, 3)
    metric = ActiveSet((3,)).metric(None, cobot7.dof)
    y = [0.01, -0.02, 0.005]
    np.testing.assert_allclose(WeightedPseudoInverse.apply_once(J, metric, y),
                               WeightedPseudoInverse(J, metric).apply(np.array(y)),
                               rtol=0, atol=1e-14)


@pytest.mark.parametrize("rows", [3, 6])
@pytest.mark.parametrize("space", ["task", "joint"])
@pytest.mark.parametrize("held", [(), (4,)])
def test_damped_step_is_the_damped_normal_equations(cobot7, rows, space, held):
    """The single-pose solver's Levenberg-Marquardt step, on reusable work arrays, against
    np.linalg.solve of the same normal equations (held joints: their columns zeroed)."""
    J, _ = _jacobian(cobot7, 7, rows)
    n = cobot7.dof
    rng = np.random.default_rng(8)
    e = rng.normal(size=rows) * 0.01
    Jf = J.copy()
    Jf[:, list(held)] = 0.0
    size = rows if space == "task" else n
    diagonal = rng.uniform(0.5, 2.0, size)
    work = DampedWork(size, diagonal)
    for lam in (1e-6, 1e-2, 3.0):  # the same work arrays, several dampings
        dq = WeightedPseudoInverse.damped_step(J, e, lam, diagonal, space, work, held)
        if space == "task":
            expected = Jf.T @ np.linalg.solve(Jf @ Jf.T + lam * np.diag(diagonal), e)
        else:
            expected = np.linalg.solve(Jf.T @ Jf + lam * np.diag(diagonal), Jf.T @ e)
        # the joint-space matrix has rank m + lambda D: rounding grows like 1 / lambda
        np.testing.assert_allclose(dq, expected, rtol=1e-9, atol=1e-14 + 1e-15 / lam)
        assert np.all(dq[list(held)] == 0.0)
    # with D = I the two spaces give the same step (push-through identity)
    task = WeightedPseudoInverse.damped_step(J, e, 0.1)
    joint = WeightedPseudoInverse.damped_step(J, e, 0.1, space="joint")
    np.testing.assert_allclose(task, joint, rtol=1e-9, atol=1e-14)


def test_damped_step_refuses_a_matrix_that_is_not_positive_definite(cobot7):
    J, _ = _jacobian(cobot7, 9, 6)
    assert WeightedPseudoInverse.damped_step(J, np.ones(6), -1e3) is None
