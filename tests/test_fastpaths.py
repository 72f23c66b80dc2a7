"""The fast paths of the step: one-pass frame kinematics and its completion, the
single-vector pseudo-inverse, the 3x3 cofactors, the Hessian attached by the coordinate
projection, and the tracking loop's law (6) fed h xdot_d and h z0.

Every fast path is checked against an independent computation: Pinocchio on a separate
``model.createData()``, the textbook formulas in numpy, or central finite differences.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest

from projik._fast import cofactors3 as _cofactors3
from projik.model.robot import Robot
from projik.paths.targets import Target
from projik.paths.trajectories import POINT_A, LinearTrajectory
from projik.solve.correctors import project_coordinates
from projik.solve.objectives import Manipulability
from projik.solve.pinv import DAMPING, SINGULAR_THRESHOLD, WeightedPseudoInverse
from projik.solve.tracking import Tracker, TrackingConfig


def apply_pseudoinverse(J, W_inv, y, singular_threshold=SINGULAR_THRESHOLD, damping=DAMPING):
    """The Newton step (the pseudo-inverse applied once), with the defaults of the laws."""
    return WeightedPseudoInverse.apply_once(J, W_inv, y, singular_threshold, damping)

LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
EXACT = 1e-12
FD_STEP = 1e-6


# ------------------------------------------------------------------------------ helpers
def _configs(robot: Robot, seed: int, n: int = 20) -> np.ndarray:
    """Seeded configurations uniformly inside the joint limits."""
    rng = np.random.default_rng(seed)
    margin = 0.02 * (robot.upper - robot.lower)
    return rng.uniform(robot.lower + margin, robot.upper - margin, size=(n, robot.dof))


def _regular_configs(robot: Robot, seed: int, n: int = 4) -> np.ndarray:
    """Seeded configurations clear of singularities (sigma_min of the pose J > 0.05)."""
    out = [q for q in _configs(robot, seed, 10 * n)
           if np.linalg.svd(_frame_jacobian(robot, q), compute_uv=False)[-1] > 0.05]
    assert len(out) >= n
    return np.array(out[:n])


def _frame_jacobian(robot: Robot, q: np.ndarray, data=None) -> np.ndarray:
    """World-aligned end-effector Jacobian (6, n) on separate Pinocchio data."""
    data = robot.model.createData() if data is None else data
    return pin.computeFrameJacobian(robot.model, data, q, robot.ee_frame_id, LWA).copy()


def _ee_placement(robot: Robot, q: np.ndarray) -> np.ndarray:
    """End-effector placement (4, 4) on separate Pinocchio data."""
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, q)
    return data.oMf[robot.ee_frame_id].homogeneous.copy()


def _fd_hessian_matrix(robot: Robot, q: np.ndarray) -> np.ndarray:
    """``T[k, 6 i + r] = d J[r, i] / d q_k`` by central differences of the Jacobian."""
    n = robot.dof
    data = robot.model.createData()
    T = np.empty((n, 6 * n))
    for k in range(n):
        dq = np.zeros(n)
        dq[k] = FD_STEP
        dJ = (_frame_jacobian(robot, q + dq, data) - _frame_jacobian(robot, q - dq, data))
        T[k] = (dJ / (2 * FD_STEP)).T.reshape(-1)  # column i, then row r
    return T


def _manipulability(J: np.ndarray) -> float:
    return math.sqrt(max(np.linalg.det(J @ J.T), 0.0))


def _fd_manipulability_gradient(robot: Robot, q: np.ndarray) -> np.ndarray:
    """Gradient of sqrt(det(J J^T)) of the position Jacobian, by central differences."""
    n = robot.dof
    data = robot.model.createData()
    grad = np.empty(n)
    for k in range(n):
        dq = np.zeros(n)
        dq[k] = FD_STEP
        plus = _manipulability(_frame_jacobian(robot, q + dq, data)[:3])
        minus = _manipulability(_frame_jacobian(robot, q - dq, data)[:3])
        grad[k] = (plus - minus) / (2 * FD_STEP)
    return grad


def _exact_pinv_apply(J, W_inv, y) -> np.ndarray:
    """W^-1 J^T (J W^-1 J^T)^-1 y."""
    W_inv = np.eye(J.shape[1]) if W_inv is None else W_inv
    return W_inv @ J.T @ np.linalg.solve(J @ W_inv @ J.T, np.asarray(y))


def _damped_pinv_apply(J, W_inv, y, damping) -> np.ndarray:
    """W^-1 J^T (J W^-1 J^T + lambda^2 I)^-1 y."""
    W_inv = np.eye(J.shape[1]) if W_inv is None else W_inv
    A = J @ W_inv @ J.T + damping**2 * np.eye(len(J))
    return W_inv @ J.T @ np.linalg.solve(A, np.asarray(y))


def _assert_close(actual, expected, rtol):
    """Componentwise rtol, with an absolute floor of rtol * |expected|."""
    np.testing.assert_allclose(actual, expected, rtol=rtol,
                               atol=rtol * float(np.linalg.norm(expected)))


def _weight(robot: Robot, q: np.ndarray, weight: str):
    """(W_inv passed to the code, W^-1 for the reference: numpy's inverse of M(q))."""
    if weight == "identity":
        return None, None
    state = robot.kinematics(q)
    return robot.inverse_mass_matrix(state), np.linalg.inv(robot.mass_matrix(state))


# ------------------------------------------------------ 1. kinematics along the chain
def test_chain_kinematics_matches_kinematics(robot):
    for q in _configs(robot, 11):
        fast = robot.kinematics(q, chain=True)
        P_fast, J_fast = fast.placement.copy(), fast.jacobian.copy()
        full = robot.kinematics(q)
        np.testing.assert_allclose(P_fast, full.placement, rtol=0, atol=EXACT)
        np.testing.assert_allclose(J_fast, full.jacobian, rtol=0, atol=EXACT)
        assert fast.jacobian.shape == (6, robot.dof)
        # and both agree with Pinocchio on separate data
        np.testing.assert_allclose(P_fast, _ee_placement(robot, q), rtol=0, atol=EXACT)
        np.testing.assert_allclose(fast.position, P_fast[:3, 3], rtol=0, atol=0)
        np.testing.assert_allclose(fast.rotation, P_fast[:3, :3], rtol=0, atol=0)


def test_chain_kinematics_returns_a_copy_of_the_placement(robot):
    q1, q2 = _configs(robot, 12, 2)
    first = robot.kinematics(q1, chain=True)
    P1, J1 = first.placement.copy(), first.jacobian.copy()
    second = robot.kinematics(q2, chain=True)
    assert not np.allclose(second.placement, P1)  # the two configurations differ
    assert not np.shares_memory(first.placement, second.placement)
    np.testing.assert_array_equal(first.placement, P1)
    np.testing.assert_array_equal(first.position, P1[:3, 3])
    np.testing.assert_array_equal(first.jacobian, J1)
    robot.kinematics(q2, hessian=True)  # nor does any later full pass
    np.testing.assert_array_equal(first.placement, P1)
    np.testing.assert_array_equal(first.jacobian, J1)


def test_chain_pass_error_and_state_of_pass(robot):
    """The state-free pass of the projection's dropped iterates: its Jacobian and the task
    error read from the data's placement match Pinocchio on separate data; the error
    follows the next pass (full or not); state_of_pass keeps a copy."""
    q1, q2, q3 = _configs(robot, 13, 3)
    target = (0.3, -0.2, 0.5, 1.0, 0.0, 0.0, 0.0, 0.0, -1.0, 0.0, 1.0, 0.0)

    def expected_error(q):
        P = _ee_placement(robot, q)
        dp = np.array(target[:3]) - P[:3, 3]
        w = pin.log3(np.array(target[3:]).reshape(3, 3) @ P[:3, :3].T)
        return np.concatenate((dp, w)), max(np.linalg.norm(dp), np.linalg.norm(w))

    for q in (q1, q2):
        J = robot.chain_pass(q)
        assert robot.current is None  # the data holds no state
        error, norm = robot.ee_error(target)
        e_ref, norm_ref = expected_error(q)
        np.testing.assert_allclose(error, e_ref, rtol=0, atol=1e-10)
        assert norm == pytest.approx(norm_ref, abs=1e-10)
        position_error, position_norm = robot.ee_error(target[:3])
        np.testing.assert_allclose(position_error, e_ref[:3], rtol=0, atol=EXACT)
        np.testing.assert_allclose(J, robot.kinematics(q).jacobian, rtol=0, atol=EXACT)
    J = robot.chain_pass(q3)
    state = robot.state_of_pass(q3, J)
    assert robot.current is state and not state.complete
    P3 = _ee_placement(robot, q3)
    np.testing.assert_allclose(state.placement, P3, rtol=0, atol=EXACT)
    np.testing.assert_allclose(state.error(target)[0], expected_error(q3)[0], atol=1e-10)
    robot.kinematics(q1, hessian=True)  # the data's error follows it, the state does not
    np.testing.assert_allclose(robot.ee_error(target)[0], expected_error(q1)[0], atol=1e-10)
    np.testing.assert_allclose(state.placement, P3, rtol=0, atol=EXACT)


# --------------------------------------------------------------------- 2. complete
def _reference_data(robot: Robot, q: np.ndarray):
    data = robot.model.createData()
    pin.computeJointJacobians(robot.model, data, q)
    return data


def _assert_data_matches(robot: Robot, reference) -> None:
    np.testing.assert_allclose(robot.data.J, reference.J, rtol=0, atol=EXACT)
    for i in range(robot.model.njoints):
        np.testing.assert_allclose(robot.data.oMi[i].homogeneous, reference.oMi[i].homogeneous,
                                   rtol=0, atol=EXACT, err_msg=f"joint {i}")


@pytest.mark.parametrize("hessian", [False, True])
def test_complete_restores_the_full_data(robot, hessian):
    configs = _configs(robot, 21, 6)
    for q1, q2 in zip(configs[::2], configs[1::2], strict=True):
        robot.kinematics(q1)
        state = robot.kinematics(q2, chain=True)
        P, J = state.placement.copy(), state.jacobian.copy()
        assert robot.complete(state, hessian) is state
        reference = _reference_data(robot, q2)
        assert not np.allclose(_reference_data(robot, q1).J, reference.J)
        _assert_data_matches(robot, reference)
        np.testing.assert_array_equal(state.placement, P)
        np.testing.assert_array_equal(state.jacobian, J)
        if hessian:
            H = state.hessian_matrix
            assert H.shape == (robot.dof, 6 * robot.dof)
            robot.kinematics(q1, hessian=True)  # elsewhere, then back: H must not move
            expected = robot.kinematics(q2, hessian=True).hessian_matrix
            np.testing.assert_allclose(H, expected, rtol=0, atol=EXACT)
            np.testing.assert_allclose(H, _fd_hessian_matrix(robot, q2), rtol=0, atol=1e-9)
        else:
            assert state.hessian_matrix is None


def _points(robot: Robot, rng) -> list[tuple[int, np.ndarray]]:
    """A world point near every joint, from the current data."""
    return [(j, robot.data.oMi[j].translation + 0.1 * rng.standard_normal(3))
            for j in range(1, robot.model.njoints)]


def _fd_point_jacobian(robot: Robot, q: np.ndarray, joint_id: int, point) -> np.ndarray:
    """World Jacobian of a point fixed on joint ``joint_id``'s body, by central differences."""
    data = robot.model.createData()
    pin.forwardKinematics(robot.model, data, q)
    local = data.oMi[joint_id].actInv(np.asarray(point, float))
    J = np.empty((3, robot.dof))
    for k in range(robot.dof):
        dq = np.zeros(robot.dof)
        dq[k] = FD_STEP
        pin.forwardKinematics(robot.model, data, q + dq)
        plus = data.oMi[joint_id].act(local)
        pin.forwardKinematics(robot.model, data, q - dq)
        minus = data.oMi[joint_id].act(local)
        J[:, k] = (plus - minus) / (2 * FD_STEP)
    return J


@pytest.mark.parametrize("hessian", [False, True])
def test_point_jacobian_after_complete(robot, hessian):
    rng = np.random.default_rng(22)
    q1, q2 = _configs(robot, 23, 2)
    robot.kinematics(q1)
    state = robot.kinematics(q2, chain=True)
    robot.complete(state, hessian)
    points = _points(robot, rng)
    after_complete = [robot.point_jacobian(state, j, p) for j, p in points]
    fresh = robot.kinematics(q2)
    for (j, p), Jp in zip(points, after_complete, strict=True):
        np.testing.assert_allclose(Jp, robot.point_jacobian(fresh, j, p), rtol=0,
                                   atol=EXACT)
        np.testing.assert_allclose(Jp, _fd_point_jacobian(robot, q2, j, p), rtol=0,
                                   atol=1e-8)


# ------------------------------------------------------------ 3. the Newton step
@pytest.mark.parametrize("rows", [3, 6])
@pytest.mark.parametrize("weight", ["identity", "mass"])
def test_apply_pseudoinverse_matches_the_formula(robot, rows, weight):
    rng = np.random.default_rng(31)
    for q in _regular_configs(robot, 32):
        J = _frame_jacobian(robot, q)[:rows]
        W_inv, W_inv_ref = _weight(robot, q, weight)
        for _ in range(3):
            y = (0.1 * rng.standard_normal(rows)).tolist()
            result = apply_pseudoinverse(J, W_inv, y)
            assert result.shape == (robot.dof,)
            _assert_close(result, _exact_pinv_apply(J, W_inv_ref, y), 1e-10)


def _sigma_min(J, W_inv) -> float:
    """Smallest singular value of J W^(-1/2): sqrt of the smallest eigenvalue of J W^-1 J^T."""
    W_inv = np.eye(J.shape[1]) if W_inv is None else W_inv
    return float(np.sqrt(np.linalg.eigvalsh(J @ W_inv @ J.T)[0]))


@pytest.mark.parametrize("rows", [3, 6])
@pytest.mark.parametrize("weight", ["identity", "mass"])
def test_apply_pseudoinverse_damps_below_the_threshold(robot, rows, weight):
    rng = np.random.default_rng(33)
    damping = 0.05
    for q in _regular_configs(robot, 34):
        J = _frame_jacobian(robot, q)[:rows]
        W_inv, W_inv_ref = _weight(robot, q, weight)
        threshold = 1.5 * _sigma_min(J, W_inv_ref)
        y = (0.1 * rng.standard_normal(rows)).tolist()
        result = apply_pseudoinverse(J, W_inv, y, threshold, damping)
        pinv = WeightedPseudoInverse(J, W_inv, threshold, damping)
        assert pinv.singular
        _assert_close(result, pinv.apply(np.array(y)), 1e-12)
        _assert_close(result, _damped_pinv_apply(J, W_inv_ref, y, damping), 1e-10)
        exact = _exact_pinv_apply(J, W_inv_ref, y)
        assert np.linalg.norm(result - exact) > 1e-4 * np.linalg.norm(exact)


@pytest.mark.parametrize("weight", ["identity", "mass"])
def test_apply_pseudoinverse_exact_between_the_bound_and_sigma_min(robot, weight):
    # 3 rows: a threshold above the free bound 1/tr(A^-1) but below sigma_min must still
    # give the exact pseudo-inverse (the eigenvalue test decides, not the bound)
    rng = np.random.default_rng(35)
    for q in _regular_configs(robot, 36):
        J = _frame_jacobian(robot, q)[:3]
        W_inv, W_inv_ref = _weight(robot, q, weight)
        A = J @ (np.eye(robot.dof) if W_inv_ref is None else W_inv_ref) @ J.T
        bound = 1.0 / np.trace(np.linalg.inv(A))
        lam_min = np.linalg.eigvalsh(A)[0]
        assert bound < 0.99 * lam_min
        threshold = math.sqrt(0.5 * (bound + lam_min))
        y = (0.1 * rng.standard_normal(3)).tolist()
        result = apply_pseudoinverse(J, W_inv, y, threshold, 0.05)
        _assert_close(result, _exact_pinv_apply(J, W_inv_ref, y), 1e-10)


@pytest.mark.parametrize(("task", "rows"), [("position", 3), ("pose", 6)])
def test_apply_pseudoinverse_near_the_stretched_arm(cobot7, task, rows):
    # q = 0 stretches cobot7 (rank 1): close to it sigma_min is below the default threshold
    rng = np.random.default_rng(37)
    q = 1e-4 * rng.standard_normal(cobot7.dof)
    J = _frame_jacobian(cobot7, q)[:rows]
    assert _sigma_min(J, None) < 1e-3
    y = (0.1 * rng.standard_normal(rows)).tolist()
    result = apply_pseudoinverse(J, None, y)
    assert np.all(np.isfinite(result))
    _assert_close(result, WeightedPseudoInverse(J).apply(np.array(y)), 1e-12)
    _assert_close(result, _damped_pinv_apply(J, None, y, 1e-2), 1e-8)
    exact = _exact_pinv_apply(J, None, y)
    assert np.linalg.norm(result - exact) > 1e-3 * np.linalg.norm(exact)


@pytest.mark.parametrize("rows", [3, 6])
@pytest.mark.parametrize("where", ["all", "one"])
def test_apply_pseudoinverse_nan_jacobian_does_not_raise(cobot7, rows, where):
    J = _frame_jacobian(cobot7, cobot7.nominal)[:rows]
    if where == "all":
        J[:] = np.nan
    else:
        J[0, 0] = np.nan
    result = apply_pseudoinverse(J, None, [0.01] * rows)
    assert result.shape == (cobot7.dof,)


@pytest.mark.parametrize("rows", [3, 6])
def test_apply_pseudoinverse_nan_jacobian_gives_a_finite_result(cobot7, rows):
    # the 'stay finite' fallback: J_W^+ = 0 and the null space is everything
    J = np.full((rows, cobot7.dof), np.nan)
    y = [0.01] * rows
    z = np.arange(cobot7.dof, dtype=float)
    pinv = WeightedPseudoInverse(J)
    assert pinv.singular
    assert np.all(pinv.apply(np.array(y)) == 0.0)
    assert np.all(pinv.solve(np.array(y), z) == z)
    assert np.all(apply_pseudoinverse(J, None, y) == 0.0)


# -------------------------------------------------------------------- 4. _cofactors3
def _random_rotation(rng) -> np.ndarray:
    Q, R = np.linalg.qr(rng.standard_normal((3, 3)))
    return Q * np.sign(np.diag(R))


def _symmetric(eigenvalues, rng) -> np.ndarray:
    Q = _random_rotation(rng)
    A = Q @ np.diag(eigenvalues) @ Q.T
    return 0.5 * (A + A.T)


def _not_positive_definite():
    rng = np.random.default_rng(41)
    cases = {
        "negative definite": _symmetric([-1.0, -2.0, -0.5], rng),
        "negative diagonal": -np.diag([1.0, 2.0, 3.0]),
        "negative a only": np.diag([-1.0, -1.0, 1.0]),  # a < 0, c22 > 0, det > 0
        "indefinite leading 2x2": np.array([[1.0, 2.0, 0.0], [2.0, 1.0, 0.0],
                                            [0.0, 0.0, -1.0]]),  # a > 0, det > 0
        "singular diagonal": np.diag([1.0, 2.0, 0.0]),
        "singular rank 2": np.array([[1.0, 1.0, 0.0], [1.0, 1.0, 0.0], [0.0, 0.0, 1.0]]),
        "zero": np.zeros((3, 3)),
    }
    for k in range(5):  # eigenvalues (-1, -2, 0.5): det = 1 > 0
        cases[f"indefinite det>0 #{k}"] = _symmetric([-1.0, -2.0, 0.5], rng)
    spd = _symmetric([1.0, 2.0, 3.0], rng)
    for i, j in ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2)):
        A = spd.copy()
        A[i, j] = A[j, i] = np.nan
        cases[f"nan at {i}{j}"] = A
    return cases


@pytest.mark.parametrize(("name", "A"), list(_not_positive_definite().items()))
def test_cofactors3_rejects_what_is_not_positive_definite(name, A):
    if "indefinite det>0" in name:
        assert np.linalg.det(A) > 0.0
    assert _cofactors3(A) is None


def test_cofactors3_of_spd_matrices():
    rng = np.random.default_rng(42)
    for k in range(50):
        # condition number <= 10 (rtol 1e-12 on det), scales from 1e-2 to 1e2
        eigenvalues = 10.0 ** rng.uniform(-0.5, 0.5, 3) * 10.0 ** (k % 5 - 2)
        A = _symmetric(eigenvalues, rng)
        result = _cofactors3(A)
        assert result is not None
        det, (c00, c01, c02, c11, c12, c22) = result
        adj = np.array([[c00, c01, c02], [c01, c11, c12], [c02, c12, c22]])
        np.testing.assert_allclose(det, np.linalg.det(A), rtol=1e-12)
        np.testing.assert_allclose(det, np.prod(eigenvalues), rtol=1e-12)
        _assert_close(adj, np.linalg.det(A) * np.linalg.inv(A), 1e-12)
        np.testing.assert_allclose(A @ adj, det * np.eye(3), rtol=0, atol=1e-12 * abs(det)
                                   * np.linalg.cond(A))


# ------------------------------------------------- 5. project_coordinates with hessian
@pytest.mark.parametrize(("task", "metric"), [("position", "identity"), ("position", "mass"),
                                              ("pose", "identity")])
def test_projection_attaches_the_hessian_of_its_result(robot, task, metric):
    rng = np.random.default_rng(51)
    tol, max_it = 1e-12, 30
    for q_on in _regular_configs(robot, 52, 3):
        P_on = _ee_placement(robot, q_on)
        target = Target(P_on[:3, 3], P_on[:3, :3] if task == "pose" else None)
        direction = rng.standard_normal(robot.dof)
        q_star = q_on + 0.05 * direction / np.linalg.norm(direction)
        P_inv = (None if metric == "identity"
                 else robot.inverse_mass_matrix(robot.kinematics(q_star)))
        result = project_coordinates(robot, q_star, target, P_inv, tol, max_it, None, True)
        assert result.converged and result.iterations >= 1
        assert result.residual <= tol
        assert result.state.q is result.q
        # Pinocchio's data holds the full kinematics at the result
        _assert_data_matches(robot, _reference_data(robot, result.q))
        P = _ee_placement(robot, result.q)
        assert np.linalg.norm(P[:3, 3] - target.position) <= 2 * tol
        H = result.state.hessian_matrix
        robot.kinematics(q_on, hessian=True)  # elsewhere, then back: H must not move
        expected = robot.kinematics(result.q, hessian=True).hessian_matrix
        np.testing.assert_allclose(H, expected, rtol=0, atol=EXACT)
        np.testing.assert_allclose(H, _fd_hessian_matrix(robot, result.q), rtol=0, atol=1e-9)


@pytest.mark.parametrize("given_state", [True, False])
def test_projection_in_zero_iterations_attaches_the_hessian(robot, given_state):
    for q in _regular_configs(robot, 53, 3):
        robot.kinematics(_configs(robot, 54, 1)[0], hessian=True)  # stale data elsewhere
        state = robot.kinematics(q) if given_state else None
        target = Target(_ee_placement(robot, q)[:3, 3])
        result = project_coordinates(robot, q, target, None, 1e-12, 20, state, True)
        assert result.iterations == 0 and result.converged
        if given_state:
            assert result.state is state
        H = result.state.hessian_matrix
        assert H is not None
        robot.kinematics(np.zeros(robot.dof), hessian=True)
        expected = robot.kinematics(q, hessian=True).hessian_matrix
        np.testing.assert_allclose(H, expected, rtol=0, atol=EXACT)
        np.testing.assert_allclose(H, _fd_hessian_matrix(robot, q), rtol=0, atol=1e-9)


# ---------------------------------------------------- 6. the velocity-level tracking loop
ALPHA = 0.5
LINE = (np.array(POINT_A), np.array(POINT_A) + np.array([0.0, 0.03, 0.03]))


def _velocity_run(robot: Robot, dt: float, duration: float = 0.3):
    trajectory = LinearTrajectory(*LINE, duration)
    config = TrackingConfig(task="position", level="velocity", weight="identity",
                            projection="both", alpha=ALPHA, dt=dt)
    result = Tracker(robot, trajectory, config, Manipulability("position")).run()
    assert result.status == "ok", result.message
    return trajectory, result.history


def _law6(robot: Robot, q: np.ndarray, xdot: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(qdot of law (6) with z0 = alpha grad phi, its null-space part), independently."""
    J = _frame_jacobian(robot, q)[:3]
    Jp = J.T @ np.linalg.inv(J @ J.T)
    null = (np.eye(robot.dof) - Jp @ J) @ (ALPHA * _fd_manipulability_gradient(robot, q))
    return Jp @ xdot + null, null


def _check_law_rows(robot, trajectory, history, rows) -> None:
    for k in rows:
        xdot = trajectory.sample(float(history.t[k]))[1]
        expected, null = _law6(robot, history.q[k], xdot)
        assert np.linalg.norm(null) > 1e-4  # the objective's term is really tested
        np.testing.assert_allclose(history.qdot[k], expected, rtol=0, atol=1e-8,
                                   err_msg=f"row {k}, t = {history.t[k]}")


def test_velocity_loop_records_law_6(cobot7):
    trajectory, h = _velocity_run(cobot7, 0.01)
    assert len(h) == 31
    _check_law_rows(cobot7, trajectory, h, [0, 1, 7, 15, 29, 30])


def test_velocity_loop_with_a_short_last_step(cobot7):
    dt, duration = 0.0007, 0.3
    steps = math.ceil(duration / dt)
    assert steps * dt > duration + 1e-6  # dt does not divide the duration
    trajectory, h = _velocity_run(cobot7, dt, duration)
    assert len(h) == steps + 1
    assert h.t[-1] == pytest.approx(duration, abs=1e-15)
    assert h.t[-1] - h.t[-2] < dt - 1e-6  # the last step is shorter
    assert np.all(h.velocity_residual <= EXACT), h.velocity_residual.max()
    # the residual computed independently, on a few rows including the last ones
    for k in [0, 1, steps // 2, steps - 1, steps]:
        J = _frame_jacobian(cobot7, h.q[k])[:3]
        xdot = trajectory.sample(float(h.t[k]))[1]
        assert np.linalg.norm(J @ h.qdot[k] - xdot) <= EXACT
    _check_law_rows(cobot7, trajectory, h, [0, steps - 1, steps])


# ------------------------------------------------------------ BLAS, loaded lazily
def test_blas_wrappers_match_numpy_and_load_scipy_on_first_call():
    from projik import _fast

    rng = np.random.default_rng(5)
    x, y = rng.standard_normal(7), rng.standard_normal(7)
    expected = y + 0.37 * x
    kept = y.copy()
    np.testing.assert_allclose(_fast.daxpy(x, y.copy(), 7, 0.37), expected, rtol=0,
                               atol=1e-15)
    np.testing.assert_array_equal(y, kept)  # the copy was written, not y
    from scipy.linalg import blas

    assert _fast.daxpy is blas.daxpy and _fast.dgemv is blas.dgemv  # replaced the stubs
    J = rng.standard_normal((3, 7))
    z, v = rng.standard_normal(7), rng.standard_normal(3)
    np.testing.assert_allclose(_fast.dgemv(-1.0, J.T, z, 1.0, v, 0, 1, 0, 1, 1, 0),
                               v - J @ z, rtol=0, atol=1e-14)
    np.testing.assert_allclose(_fast.dgemv(2.0, J.T, v, 1.0, z, 0, 1, 0, 1, 0, 0),
                               z + 2.0 * J.T @ v, rtol=0, atol=1e-14)
