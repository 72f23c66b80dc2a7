"""The weighted pseudo-inverse (13), its null-space projector, and the laws (6) and (8).

The projector is checked by its algebra (J N = 0, N N = N, J J_W^+ = I), J_W^+ against
the textbook formula computed independently with numpy, its minimum-W-norm property
against null-space perturbations, and the laws by the task constraints (4) and (5) they
must satisfy. W = I and W = M(q), position and pose tasks, cobot7 and the Panda."""

from __future__ import annotations

import numpy as np
import pytest

from projik.model.robot import Robot
from projik.solve.laws import (
    DAMPING,
    SINGULAR_THRESHOLD,
    WeightedPseudoInverse,
    acceleration_law,
    velocity_law,
    weighted_pseudoinverse,
)

N_CONFIGS = 6
TASK_ROWS = {"position": 3, "pose": 6}


def _configs(robot: Robot, seed: int, n: int = N_CONFIGS) -> np.ndarray:
    """Seeded configurations inside the limits and clear of singularities."""
    rng = np.random.default_rng(seed)
    margin = 0.1 * (robot.upper - robot.lower)
    out = []
    while len(out) < n:
        q = rng.uniform(robot.lower + margin, robot.upper - margin)
        if np.linalg.svd(robot.kinematics(q).jacobian, compute_uv=False)[-1] > 0.05:
            out.append(q)
    return np.array(out)


def _weights(robot: Robot, q: np.ndarray, weight: str):
    """(W, W_inv) with W_inv from Pinocchio's Cholesky of M(q), or (I, None)."""
    if weight == "identity":
        return np.eye(robot.dof), None
    return robot.mass_matrix(robot.kinematics(q)), robot.inverse_mass_matrix(robot.kinematics(q))


def _cases(robot: Robot, seed: int):
    for q in _configs(robot, seed):
        for task, rows in TASK_ROWS.items():
            J = robot.kinematics(q).task_jacobian(task)
            assert J.shape == (rows, robot.dof)
            for weight in ("identity", "mass"):
                W, W_inv = _weights(robot, q, weight)
                yield q, task, J, W, W_inv


# --------------------------------------------------------------------- projector algebra
def test_projector_algebra(robot):
    n = robot.dof
    for _, _, J, _, W_inv in _cases(robot, 1):
        m = J.shape[0]
        pinv = WeightedPseudoInverse(J, W_inv)
        assert not pinv.singular
        Jp, N = pinv.matrix(), pinv.nullspace_projector()
        assert Jp.shape == (n, m)
        assert N.shape == (n, n)
        np.testing.assert_allclose(J @ Jp, np.eye(m), atol=1e-12)
        np.testing.assert_allclose(J @ N, np.zeros((m, n)), atol=1e-12)
        np.testing.assert_allclose(N @ N, N, atol=1e-12)
        np.testing.assert_allclose(N @ Jp, np.zeros((n, m)), atol=1e-12)
        # rank n - m: the self-motion space of a redundant arm
        assert np.linalg.matrix_rank(N, tol=1e-9) == n - m


def test_pseudoinverse_matches_independent_formula(robot):
    rng = np.random.default_rng(2)
    for _, _, J, W, W_inv in _cases(robot, 2):
        m = J.shape[0]
        # textbook (13) with W^-1 from numpy's inverse of robot.mass_matrix, not Minverse
        W_inv_np = np.linalg.inv(W)
        expected = W_inv_np @ J.T @ np.linalg.inv(J @ W_inv_np @ J.T)
        pinv = WeightedPseudoInverse(J, W_inv)
        np.testing.assert_allclose(pinv.matrix(), expected, rtol=0, atol=1e-11)
        np.testing.assert_allclose(weighted_pseudoinverse(J, W if W_inv is not None else None),
                                   expected, rtol=0, atol=1e-11)
        if W_inv is None:
            np.testing.assert_allclose(pinv.matrix(), np.linalg.pinv(J), rtol=0, atol=1e-12)
        # the matrix-free products agree with the matrices
        y, z = rng.standard_normal(m), rng.standard_normal(robot.dof)
        Jp, N = pinv.matrix(), pinv.nullspace_projector()
        np.testing.assert_allclose(pinv.apply(y), Jp @ y, atol=1e-12)
        np.testing.assert_allclose(pinv.nullspace(z), N @ z, atol=1e-12)
        np.testing.assert_allclose(pinv.solve(y, z), Jp @ y + N @ z, atol=1e-12)
        np.testing.assert_allclose(pinv.solve(y), Jp @ y, atol=1e-12)


def test_mass_weight_differs_from_identity(cobot7):
    # guards the test above against W = M(q) silently being treated as I
    q = _configs(cobot7, 3, 1)[0]
    J = cobot7.kinematics(q).task_jacobian("position")
    M_inv = cobot7.inverse_mass_matrix(cobot7.kinematics(q))
    difference = np.abs(WeightedPseudoInverse(J, M_inv).matrix()
                        - WeightedPseudoInverse(J).matrix()).max()
    assert difference > 1e-2


def test_pseudoinverse_is_the_minimum_W_norm_solution(robot):
    rng = np.random.default_rng(4)
    for _, _, J, W, W_inv in _cases(robot, 4):
        pinv = WeightedPseudoInverse(J, W_inv)
        y = rng.standard_normal(J.shape[0])
        x = pinv.apply(y)
        np.testing.assert_allclose(J @ x, y, atol=1e-12)
        best = x @ W @ x
        for _ in range(20):
            other = x + pinv.nullspace(rng.standard_normal(robot.dof))
            np.testing.assert_allclose(J @ other, y, atol=1e-12)  # also a solution
            assert other @ W @ other >= best * (1 - 1e-12)
            # W-orthogonal split: ||other||_W^2 = ||x||_W^2 + ||other - x||_W^2
            d = other - x
            assert other @ W @ other == pytest.approx(best + d @ W @ d, rel=1e-10)


# ----------------------------------------------------------------------------- laws
def test_velocity_law_satisfies_the_velocity_constraint(robot):
    rng = np.random.default_rng(5)
    for _, _, J, _, W_inv in _cases(robot, 5):
        pinv = WeightedPseudoInverse(J, W_inv)
        xdot = rng.uniform(-0.5, 0.5, J.shape[0])
        z0 = rng.standard_normal(robot.dof)
        qdot = velocity_law(pinv, xdot)
        qdot_z = velocity_law(pinv, xdot, z0)
        assert qdot.shape == (robot.dof,)
        assert np.abs(J @ qdot - xdot).max() <= 1e-12
        assert np.abs(J @ qdot_z - xdot).max() <= 1e-12
        # the null-space term moves no task coordinate, and is exactly N z0
        assert np.abs(J @ (qdot_z - qdot)).max() <= 1e-12
        np.testing.assert_allclose(qdot_z - qdot, pinv.nullspace_projector() @ z0, atol=1e-12)
        assert np.linalg.norm(qdot_z - qdot) > 1e-3  # and it does move the joints


def test_acceleration_law_satisfies_the_acceleration_constraint(robot):
    rng = np.random.default_rng(6)
    for q, _, J, _, W_inv in _cases(robot, 6):
        pinv = WeightedPseudoInverse(J, W_inv)
        qdot = rng.uniform(-0.5, 0.5, robot.dof) * robot.velocity_limit
        jdot_qdot = robot.jdot_qdot(robot.kinematics(q), qdot, J.shape[0])
        assert jdot_qdot.shape == (J.shape[0],)
        assert np.linalg.norm(jdot_qdot) > 1e-3  # the drift term is not negligible here
        xddot = rng.uniform(-1.0, 1.0, J.shape[0])
        z0 = rng.standard_normal(robot.dof)
        for z in (None, z0):
            qddot = acceleration_law(pinv, xddot, jdot_qdot, z)
            assert np.abs(J @ qddot + jdot_qdot - xddot).max() <= 1e-12
        delta = acceleration_law(pinv, xddot, jdot_qdot, z0) - acceleration_law(
            pinv, xddot, jdot_qdot)
        assert np.abs(J @ delta).max() <= 1e-12


# ------------------------------------------------------------------------ singularities
def _singular_configuration(robot: Robot) -> np.ndarray:
    """cobot7 at q = 0: every link along one vertical line, the position Jacobian of rank 1."""
    return np.zeros(robot.dof)


def test_q_zero_is_singular_for_cobot7(cobot7):
    q = _singular_configuration(cobot7)
    sigma = np.linalg.svd(cobot7.kinematics(q).task_jacobian("position"), compute_uv=False)
    assert sigma[0] > 0.5
    assert sigma[-1] < 1e-12  # the smallest singular value vanishes (rank 1 in fact)
    assert sigma[1] < 1e-12


@pytest.mark.parametrize("task", ["position", "pose"])
@pytest.mark.parametrize("weight", ["identity", "mass"])
@pytest.mark.parametrize("offset", [0.0, 1e-5, 1e-4])
def test_near_singularity_is_flagged_and_stays_finite(cobot7, task, weight, offset):
    rng = np.random.default_rng(7)
    q = _singular_configuration(cobot7) + offset * rng.standard_normal(cobot7.dof)
    J = cobot7.kinematics(q).task_jacobian(task)
    assert np.linalg.svd(J, compute_uv=False)[-1] < SINGULAR_THRESHOLD
    _, W_inv = _weights(cobot7, q, weight)
    pinv = WeightedPseudoInverse(J, W_inv)
    assert pinv.singular is True
    assert pinv.sigma_min is not None and pinv.sigma_min < SINGULAR_THRESHOLD
    y = rng.standard_normal(J.shape[0])
    z = rng.standard_normal(cobot7.dof)
    for value in (pinv.matrix(), pinv.nullspace_projector(), pinv.apply(y),
                  pinv.nullspace(z), pinv.solve(y, z), velocity_law(pinv, y, z),
                  acceleration_law(pinv, y, np.zeros_like(y), z)):
        assert np.all(np.isfinite(value))
    if W_inv is None:
        # damped least squares J^T (J J^T + lambda^2 I)^-1: gain at most 1 / (2 lambda)
        gain = np.linalg.svd(pinv.matrix(), compute_uv=False)[0]
        assert gain <= 1 / (2 * DAMPING) * (1 + 1e-9)


def test_far_from_singularity_is_not_flagged(robot):
    for q in [robot.nominal, *_configs(robot, 8)]:
        for task in TASK_ROWS:
            J = robot.kinematics(q).task_jacobian(task)
            assert np.linalg.svd(J, compute_uv=False)[-1] > 10 * SINGULAR_THRESHOLD
            for weight in ("identity", "mass"):
                W_inv = _weights(robot, q, weight)[1]
                pinv = WeightedPseudoInverse(J, W_inv)
                assert pinv.singular is False
                # the tested quantity: smallest singular value of J W^(-1/2) (J for W = I)
                A = J @ (np.eye(robot.dof) if W_inv is None else W_inv) @ J.T
                sigma_min = np.sqrt(np.linalg.eigvalsh(A)[0])
                assert sigma_min > 10 * SINGULAR_THRESHOLD
                if pinv.sigma_min is not None:  # only computed when the cheap test fails
                    assert pinv.sigma_min == pytest.approx(sigma_min, rel=1e-9)


def test_threshold_decides_the_fallback(cobot7):
    # the same Jacobian, flagged or not depending on the threshold around its sigma_min
    q = _configs(cobot7, 9, 1)[0]
    J = cobot7.kinematics(q).task_jacobian("position")
    sigma_min = np.linalg.svd(J, compute_uv=False)[-1]
    below = WeightedPseudoInverse(J, singular_threshold=0.9 * sigma_min)
    above = WeightedPseudoInverse(J, singular_threshold=1.1 * sigma_min)
    assert below.singular is False
    assert above.singular is True
    assert above.sigma_min == pytest.approx(sigma_min, rel=1e-9)
    # damped: no longer an exact right inverse, but close to it (lambda = 1e-2)
    residual = np.abs(J @ above.matrix() - np.eye(3)).max()
    assert 1e-6 < residual < 1e-2 / sigma_min**2


def test_every_way_of_applying_the_pseudoinverse_agrees(robot):
    """apply (with and without J_W^+ formed), apply_once (the Newton step: Python floats
    for 3 rows), solve, nullspace and the explicit matrix give the same
    numbers, W = I and W = M."""
    rng = np.random.default_rng(11)
    for _, _, J, _, W_inv in _cases(robot, seed=11):
        m = J.shape[0]
        y, z = rng.normal(size=m), rng.normal(size=J.shape[1])
        reference = W_inv if W_inv is not None else np.eye(J.shape[1])
        exact = reference @ J.T @ np.linalg.solve(J @ reference @ J.T, y)
        fresh = WeightedPseudoInverse(J, W_inv)
        first = fresh.apply(y)  # J_W^+ not formed yet
        floats = WeightedPseudoInverse.apply_once(J, W_inv, y.tolist(), 1e-3, 1e-2)
        formed = WeightedPseudoInverse(J, W_inv)
        matrix = formed.matrix()
        for value in (first, floats, formed.apply(y), matrix @ y, formed.solve(y)):
            assert np.allclose(value, exact, rtol=1e-10, atol=1e-12)
        assert np.allclose(formed.solve(y, z), exact + formed.nullspace(z), atol=1e-12)
        assert np.allclose(J @ formed.nullspace(z), 0.0, atol=1e-12)
        assert np.allclose(fresh.factor.solve(y), np.linalg.solve(fresh.A, y), rtol=1e-10,
                           atol=1e-12)


@pytest.mark.parametrize("weighted", [False, True])
def test_held_rows_give_the_metric_of_the_free_joints(cobot7, weighted):
    """With joints held (active rows e_i^T), J_W^+ solves min qdot^T W qdot s.t.
    J qdot = xdot and qdot_held = 0, checked against the KKT system of that problem solved
    directly, both through the constrained metric and through the active rows."""
    from projik.solve.pinv import ActiveSet

    rng = np.random.default_rng(3)
    q = cobot7.nominal + rng.uniform(-0.3, 0.3, cobot7.dof)
    J = cobot7.kinematics(q).task_jacobian("position")
    W = cobot7.mass_matrix(cobot7.kinematics(q)) if weighted else np.eye(cobot7.dof)
    held = [1, 4]
    W_inv = np.linalg.inv(W) if weighted else None
    metric = ActiveSet(tuple(held)).metric(W_inv, cobot7.dof)
    xdot = rng.normal(size=3)
    qdot = WeightedPseudoInverse(J, metric).apply(xdot)
    np.testing.assert_allclose(
        WeightedPseudoInverse(J, W_inv, active=ActiveSet(tuple(held))).apply(xdot), qdot,
        rtol=0, atol=1e-13)
    # KKT: [W J^T S^T; J 0 0; S 0 0] [qdot; lambda; mu] = [0; xdot; 0], S selects the held
    n, m, h = cobot7.dof, 3, len(held)
    S = np.eye(n)[held]
    K = np.block([[W, J.T, S.T], [J, np.zeros((m, m)), np.zeros((m, h))],
                  [S, np.zeros((h, m)), np.zeros((h, h))]])
    expected = np.linalg.solve(K, np.concatenate((np.zeros(n), xdot, np.zeros(h))))[:n]
    np.testing.assert_allclose(qdot, expected, rtol=1e-9, atol=1e-12)
    assert np.all(qdot[held] == 0.0)
    np.testing.assert_allclose(J @ qdot, xdot, atol=1e-12)
