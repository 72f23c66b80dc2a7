"""The paper's inverse-kinematics laws: weighted pseudo-inverse (13), velocity law (6),
acceleration law (8), with the null-space term :math:`(I - J_W^+ J) z_0` (9).

All of them go through one :class:`WeightedPseudoInverse`, built once per configuration:
it factors :math:`A = J W^{-1} J^T` once and then applies :math:`J_W^+` and the null-space
projector as matrix-vector products, never forming an SVD-based ``pinv``.

Near a singularity (smallest singular value of :math:`J` below ``singular_threshold``) it
falls back to damped least squares, :math:`J_W^{+} = W^{-1}J^T(JW^{-1}J^T + \\lambda^2 I)^{-1}`,
and says so in :attr:`WeightedPseudoInverse.singular`; it never returns NaN.
"""

from __future__ import annotations

import numpy as np

#: Default threshold on the smallest singular value of J [m/rad for position rows].
SINGULAR_THRESHOLD = 1e-3
#: Default damping :math:`\lambda` of the damped-least-squares fallback.
DAMPING = 1e-2


def _inverse_spd(A: np.ndarray) -> np.ndarray:
    """Inverse of a small symmetric positive definite matrix (closed form for 3x3)."""
    if A.shape == (3, 3):
        a, b, c = A[0]
        _, d, e = A[1]
        f = A[2, 2]
        m00 = d * f - e * e
        m01 = c * e - b * f
        m02 = b * e - c * d
        det = a * m00 + b * m01 + c * m02
        if det > 0.0:
            m11 = a * f - c * c
            m12 = b * c - a * e
            m22 = a * d - b * b
            return np.array([[m00, m01, m02], [m01, m11, m12], [m02, m12, m22]]) / det
    return np.linalg.inv(A)


class WeightedPseudoInverse:
    """The weighted pseudo-inverse (13) of a full-row-rank Jacobian, and its null space.

    .. math::

        J_W^+ = W^{-1} J^T (J W^{-1} J^T)^{-1}

    ``W = I`` gives the minimum-norm solution, ``W = M(q)`` the kinetic-energy-optimal one.

    Args:
        J: Task Jacobian, shape (m, n).
        W_inv: :math:`W^{-1}`, shape (n, n), symmetric positive definite; ``None`` for W = I.
        singular_threshold: Below this smallest singular value of ``J`` use damped least
            squares.
        damping: :math:`\\lambda` of the damped fallback.
    """

    __slots__ = ("J", "W_inv", "WJt", "A_inv", "singular", "sigma_min")

    def __init__(self, J: np.ndarray, W_inv: np.ndarray | None = None,
                 singular_threshold: float = SINGULAR_THRESHOLD, damping: float = DAMPING):
        self.J = J
        self.W_inv = W_inv
        self.WJt = J.T if W_inv is None else W_inv @ J.T
        A = J @ self.WJt
        self.sigma_min = None  # computed only when the cheap test cannot rule out a singularity
        self.singular = False
        JJt = A if W_inv is None else J @ J.T
        m = JJt.shape[0]
        det = np.linalg.det(JJt) if m != 3 else _det3(JJt)
        trace = JJt.trace()
        # lambda_min >= det / trace^(m-1): a cheap sufficient test for sigma_min >= threshold
        if not det >= singular_threshold**2 * trace ** (m - 1):
            eig = np.linalg.eigvalsh(JJt)
            self.sigma_min = float(np.sqrt(max(eig[0], 0.0)))
            if not self.sigma_min >= singular_threshold:
                self.singular = True
                A = A + damping**2 * np.eye(m)
        self.A_inv = _inverse_spd(A)

    def apply(self, y: np.ndarray) -> np.ndarray:
        """:math:`J_W^+ y`."""
        return self.WJt @ (self.A_inv @ y)

    def nullspace(self, z: np.ndarray) -> np.ndarray:
        """:math:`(I - J_W^+ J) z`: the part of ``z`` that moves no task coordinate."""
        return z - self.WJt @ (self.A_inv @ (self.J @ z))

    def solve(self, y: np.ndarray, z: np.ndarray | None = None) -> np.ndarray:
        """:math:`J_W^+ y + (I - J_W^+ J) z` with one product chain."""
        if z is None:
            return self.apply(y)
        return z + self.WJt @ (self.A_inv @ (y - self.J @ z))

    def matrix(self) -> np.ndarray:
        """:math:`J_W^+` as an (n, m) array."""
        return self.WJt @ self.A_inv

    def nullspace_projector(self) -> np.ndarray:
        """:math:`N = I - J_W^+ J` as an (n, n) array (``J N = 0``, ``N N = N``)."""
        return np.eye(self.J.shape[1]) - self.matrix() @ self.J


def _det3(A: np.ndarray) -> float:
    a, b, c = A[0]
    d, e, f = A[1]
    g, h, i = A[2]
    return a * (e * i - f * h) - b * (d * i - f * g) + c * (d * h - e * g)


def weighted_pseudoinverse(J: np.ndarray, W: np.ndarray | None = None) -> np.ndarray:
    """:math:`J_W^+ = W^{-1} J^T (J W^{-1} J^T)^{-1}` (13) as an explicit (n, m) matrix.

    Args:
        J: Jacobian (m, n). W: weight (n, n), symmetric positive definite; ``None`` for I.
    """
    W_inv = None if W is None else np.linalg.inv(W)
    return WeightedPseudoInverse(J, W_inv, singular_threshold=0.0).matrix()


def velocity_law(pinv: WeightedPseudoInverse, xdot: np.ndarray,
                 z0: np.ndarray | None = None) -> np.ndarray:
    """Velocity law (6) with a null-space term: :math:`\\dot q = J_W^+ \\dot x + (I - J_W^+ J) z_0`.

    Args:
        pinv: :math:`J_W^+` at the current configuration.
        xdot: Desired task velocity [m/s] (and [rad/s] for the pose rows).
        z0: Null-space vector [rad/s], e.g. :math:`\\alpha\\, \\partial\\phi/\\partial q` (9).

    Returns:
        Joint velocities :math:`\\dot q` [rad/s].
    """
    return pinv.solve(xdot, z0)


def acceleration_law(pinv: WeightedPseudoInverse, xddot: np.ndarray, jdot_qdot: np.ndarray,
                     z0: np.ndarray | None = None) -> np.ndarray:
    """Acceleration law (8).

    .. math:: \\ddot q = J_W^+(\\ddot x - \\dot J \\dot q) + (I - J_W^+J) z_0

    With :math:`z_0 = \\alpha\\, \\partial\\phi/\\partial q - k_d \\dot q` the self-motion is
    damped; ``k_d = 0`` is the paper's law literally (NOTES.md).

    Args:
        pinv: :math:`J_W^+` at the current configuration.
        xddot: Desired task acceleration [m/s^2].
        jdot_qdot: :math:`\\dot J \\dot q` at the current state [m/s^2].
        z0: Null-space vector [rad/s^2].

    Returns:
        Joint accelerations :math:`\\ddot q` [rad/s^2].
    """
    return pinv.solve(xddot - jdot_qdot, z0)
