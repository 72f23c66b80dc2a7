"""The paper's inverse-kinematics laws: weighted pseudo-inverse (13), velocity law (6),
acceleration law (8), with the null-space term :math:`(I - J_W^+ J) z_0` (9).

All of them go through one :class:`WeightedPseudoInverse`, built once per configuration:
it factors :math:`A = J W^{-1} J^T` once and then applies :math:`J_W^+` and the null-space
projector as matrix-vector products, never forming an SVD-based ``pinv``. It is the one
public way to apply the weighted pseudo-inverse (the factorization itself lives in the
private module ``projik._fast``, with the other small-matrix speed-ups).

Near a singularity (smallest singular value of :math:`J W^{-1/2}`, i.e. of :math:`J` for
:math:`W = I`, below ``singular_threshold``) it falls back to damped least squares,
:math:`J_W^{+} = W^{-1}J^T(JW^{-1}J^T + \\lambda^2 I)^{-1}`,
and says so in :attr:`WeightedPseudoInverse.singular`; it never returns NaN.
"""

from __future__ import annotations

import numpy as np

from .. import _fast
from .._fast import SPDFactor, factor_spd

#: Default threshold on the smallest singular value of J [m/rad for position rows].
SINGULAR_THRESHOLD = 1e-3
#: Default damping :math:`\lambda` of the damped-least-squares fallback.
DAMPING = 1e-2


class WeightedPseudoInverse:
    """The weighted pseudo-inverse (13) of a full-row-rank Jacobian, and its null space.

    .. math::

        J_W^+ = W^{-1} J^T (J W^{-1} J^T)^{-1}

    ``W = I`` gives the minimum-norm solution, ``W = M(q)`` the kinetic-energy-optimal one.
    :math:`A = J W^{-1} J^T` is factorized once. :math:`(J_W^+)^T = A^{-1} J W^{-1}`
    (attribute :attr:`Pt`) is formed from it the first time it pays: when the
    pseudo-inverse is applied more than once (a law, a velocity projection, the
    manipulability gradient); a single :meth:`apply` (a Newton step of the coordinate
    projection) does without it. Products are written row-vector first (``y.dot(Pt)``), so
    that no transposed copy is ever made.

    Args:
        J: Task Jacobian, shape (m, n).
        W_inv: :math:`W^{-1}`, shape (n, n), symmetric positive definite; ``None`` for W = I.
        singular_threshold: Below this smallest singular value of :math:`J W^{-1/2}` use
            damped least squares. A free lower bound on :math:`\\lambda_{min}(A)` is tested
            first (:math:`1/\\mathrm{tr}(A^{-1})` for 3 rows, :math:`\\det A\\,((m-1)/
            \\mathrm{tr} A)^{m-1}` otherwise); the eigenvalues are computed only when it fails.
        damping: :math:`\\lambda` of the damped fallback.

    Attributes:
        JW: :math:`J W^{-1}`, (m, n) (``J`` itself for W = I).
        A: :math:`J W^{-1} J^T`, (m, m).
        singular: Whether the damped fallback is in use.
        sigma_min: Smallest singular value of :math:`J W^{-1/2}`, when it had to be computed.
    """

    __slots__ = ("J", "W_inv", "JW", "A", "factor", "_Pt", "singular", "sigma_min")

    def __init__(self, J: np.ndarray, W_inv: np.ndarray | None = None,
                 singular_threshold: float = SINGULAR_THRESHOLD, damping: float = DAMPING):
        self.J = J
        self.W_inv = W_inv
        self.JW = JW = J if W_inv is None else J.dot(W_inv)
        self.A = A = JW.dot(J.T)
        self.singular = False
        self.sigma_min = None  # only computed when the free bound cannot rule it out
        self._Pt = None
        factor = factor_spd(A)
        if factor is None or not factor.lambda_min_bound >= singular_threshold**2:
            eig = np.linalg.eigvalsh(A) if np.all(np.isfinite(A)) else np.zeros(1)
            self.sigma_min = float(np.sqrt(max(eig[0], 0.0)))
            if factor is None or not self.sigma_min >= singular_threshold:
                self.singular = True
                factor = factor_spd(A + (damping**2 + 1e-300) * np.eye(A.shape[0]))
                if factor is None:  # not even damping helps (NaN input): stay finite,
                    # with J_W^+ = 0 (no task motion) and the null space everything
                    factor = SPDFactor(0.0, 0.0, inv=np.zeros_like(A))
                    self.J = self.JW = np.zeros_like(JW)
        self.factor = factor

    @property
    def Pt(self) -> np.ndarray:
        """:math:`(J_W^+)^T = A^{-1} J W^{-1}`, (m, n), formed once from the factorization."""
        if self._Pt is None:
            factor = self.factor
            self._Pt = (factor.ldlt.solve(self.JW) if factor.ldlt is not None
                        else factor.inverse().dot(self.JW))
        return self._Pt

    @property
    def P(self) -> np.ndarray:
        """:math:`J_W^+`, (n, m) (a transposed view of :attr:`Pt`)."""
        return self.Pt.T

    @property
    def det(self) -> float:
        """:math:`\\det A` of the factorized (damped, when singular) matrix."""
        return self.factor.det

    def apply(self, y: np.ndarray) -> np.ndarray:
        """:math:`J_W^+ y`."""
        if self._Pt is None:
            return self.factor.solve(y).dot(self.JW)
        return y.dot(self._Pt)

    def nullspace(self, z: np.ndarray) -> np.ndarray:
        """:math:`(I - J_W^+ J) z`: the part of ``z`` that moves no task coordinate."""
        return z - self.J.dot(z).dot(self.Pt)

    def solve(self, y: np.ndarray, z: np.ndarray | None = None) -> np.ndarray:
        """:math:`J_W^+ y + (I - J_W^+ J) z = z + J_W^+ (y - J z)`."""
        if z is None:
            return y.dot(self.Pt)
        # two BLAS products, y - J z and z + Pt^T (y - J z): cheaper than four numpy calls
        w = _fast.dgemv(-1.0, self.J.T, z, 1.0, y, 0, 1, 0, 1, 1, 0)
        return _fast.dgemv(1.0, self.Pt.T, w, 1.0, z, 0, 1, 0, 1, 0, 0)

    def matrix(self) -> np.ndarray:
        """:math:`J_W^+` as an (n, m) array."""
        return self.P.copy()

    def nullspace_projector(self) -> np.ndarray:
        """:math:`N = I - J_W^+ J` as an (n, n) array (``J N = 0``, ``N N = N``)."""
        return np.eye(self.J.shape[1]) - self.P @ self.J


def newton_step(J: np.ndarray, W_inv: np.ndarray | None, y: list[float],
                singular_threshold: float, damping: float) -> np.ndarray:
    """:math:`J_W^+ y` (13) for one task vector ``y`` (Python floats).

    :math:`A = J W^{-1} J^T` is factorized and, when it passes the free singularity test
    of :class:`WeightedPseudoInverse` (the lower bound on
    :math:`\\lambda_{min}(A)`), solved once. A Jacobian that fails it goes through
    :class:`WeightedPseudoInverse` (exact test, damped fallback): rare, near
    singularities only.
    """
    JW = J if W_inv is None else J.dot(W_inv)
    A = JW.dot(J.T)
    if len(A) == 3:  # no SPDFactor object for one solve: about 2k instructions
        cofactors = _fast.cofactors3(A)
        if cofactors is not None:
            det, adj = cofactors
            if det / (adj[0] + adj[3] + adj[5]) >= singular_threshold**2:  # the free bound
                return np.array(_fast.solve3(adj, 1.0 / det, y)).dot(JW)
    else:
        factor = _fast.factor_spd(A)
        if factor is not None and factor.lambda_min_bound >= singular_threshold**2:
            return _fast.apply_factor(factor, JW, y)
    return WeightedPseudoInverse(J, W_inv, singular_threshold, damping).apply(np.array(y))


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
    damped; ``k_d = 0`` is the paper's law literally (``docs/paper-notes.md``).

    Args:
        pinv: :math:`J_W^+` at the current configuration.
        xddot: Desired task acceleration [m/s^2].
        jdot_qdot: :math:`\\dot J \\dot q` at the current state [m/s^2].
        z0: Null-space vector [rad/s^2].

    Returns:
        Joint accelerations :math:`\\ddot q` [rad/s^2].
    """
    return pinv.solve(xddot - jdot_qdot, z0)
