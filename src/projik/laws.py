"""The paper's inverse-kinematics laws: weighted pseudo-inverse (13), velocity law (6),
acceleration law (8), with the null-space term :math:`(I - J_W^+ J) z_0` (9).

All of them go through one :class:`WeightedPseudoInverse`, built once per configuration:
it factors :math:`A = J W^{-1} J^T` once and then applies :math:`J_W^+` and the null-space
projector as matrix-vector products, never forming an SVD-based ``pinv``. A single
application to one vector (the coordinate projection's Newton step) goes through
:func:`apply_pseudoinverse`, which solves the same system without keeping the object.

Near a singularity (smallest singular value of :math:`J W^{-1/2}`, i.e. of :math:`J` for
:math:`W = I`, below ``singular_threshold``) it falls back to damped least squares,
:math:`J_W^{+} = W^{-1}J^T(JW^{-1}J^T + \\lambda^2 I)^{-1}`,
and says so in :attr:`WeightedPseudoInverse.singular`; it never returns NaN.
"""

from __future__ import annotations

import functools
import math
import struct

import numpy as np

try:  # eigenpy comes with Pinocchio
    from eigenpy import LDLT as _LDLT
except ImportError:  # pragma: no cover
    _LDLT = None

_PACK9 = struct.Struct("9d").pack
_SHAPE33 = (3, 3)

#: Default threshold on the smallest singular value of J [m/rad for position rows].
SINGULAR_THRESHOLD = 1e-3
#: Default damping :math:`\lambda` of the damped-least-squares fallback.
DAMPING = 1e-2


@functools.cache
def _identity(m: int) -> np.ndarray:
    identity = np.eye(m)
    identity.flags.writeable = False
    return identity


class _SPDFactor:
    """A factorized small SPD matrix :math:`A`: its adjugate in closed form (3x3) or Eigen's
    :math:`LDL^T` (other sizes).

    For 3x3, :math:`A^{-1} = \\operatorname{adj}(A) / \\det A` is kept as the six distinct
    cofactors and :math:`1/\\det A`, Python floats: for a 3x3 this is several times
    cheaper than a call into LAPACK, and a single solve needs no inverse at all.

    Attributes:
        adj: The cofactors ``(c00, c01, c02, c11, c12, c22)`` (3x3), or ``None``.
        r: :math:`1 / \\det A` (3x3).
        ldlt: The LDLT factorization, or ``None`` (3x3).
        det: Determinant.
        lambda_min_bound: A lower bound on the smallest eigenvalue, free to compute:
            ``1 / tr(A^-1)`` (3x3) or ``det ((m-1)/tr A)^(m-1)`` (AM-GM on the others).
    """

    __slots__ = ("adj", "r", "ldlt", "det", "lambda_min_bound", "inv")

    def __init__(self, det, lambda_min_bound, adj=None, r=0.0, ldlt=None, inv=None):
        self.det = det
        self.lambda_min_bound = lambda_min_bound
        self.adj = adj
        self.r = r
        self.ldlt = ldlt
        self.inv = inv  # A^-1 as an array, made when first needed

    def solve(self, y: np.ndarray) -> np.ndarray:
        """:math:`A^{-1} y` for a vector or a matrix ``y``."""
        if self.ldlt is not None:
            return self.ldlt.solve(y)
        return self.inverse().dot(y)

    def solve_floats(self, y: list[float]) -> list[float]:
        """:math:`A^{-1} y` for a task vector given as Python floats, as Python floats
        (3 rows: from the cofactors, no numpy call)."""
        if self.adj is None:
            return self.solve(np.array(y)).tolist()
        a, b, c, d, e, f = self.adj
        y0, y1, y2 = y
        r = self.r
        return [(a * y0 + b * y1 + c * y2) * r, (b * y0 + d * y1 + e * y2) * r,
                (c * y0 + e * y1 + f * y2) * r]

    def inverse(self) -> np.ndarray:
        """:math:`A^{-1}` as an array (read-only for 3x3)."""
        if self.inv is None:
            if self.adj is not None:  # an array over packed bytes: cheaper than from a list
                a, b, c, d, e, f = self.adj
                r = self.r
                self.inv = np.ndarray(_SHAPE33, np.float64, _PACK9(
                    a * r, b * r, c * r, b * r, d * r, e * r, c * r, e * r, f * r))
            else:
                self.inv = self.ldlt.solve(_identity(self.ldlt.rows()))
        return self.inv


def _cofactors3(A: np.ndarray) -> tuple[float, tuple[float, ...]] | None:
    """``(det, (c00, c01, c02, c11, c12, c22))``: the determinant and the six distinct
    cofactors (adjugate entries) of a symmetric 3x3 matrix, as Python floats; ``None`` when
    it is not positive definite (Sylvester's criterion, which NaN fails too)."""
    (a, b, c), (_, d, e), (_, _, f) = A.tolist()
    c00 = d * f - e * e
    c01 = c * e - b * f
    c02 = b * e - c * d
    c22 = a * d - b * b
    det = a * c00 + b * c01 + c * c02
    if not (det > 0.0 and c22 > 0.0 and a > 0.0):
        return None
    return det, (c00, c01, c02, a * f - c * c, b * c - a * e, c22)


def _factor_spd(A: np.ndarray) -> _SPDFactor | None:
    """Factorize a small symmetric matrix; ``None`` when it is not positive definite."""
    m = len(A)
    if m == 3:
        cofactors = _cofactors3(A)
        if cofactors is None:
            return None
        det, adj = cofactors
        return _SPDFactor(det, det / (adj[0] + adj[3] + adj[5]), adj, 1.0 / det)
    if _LDLT is not None:  # Eigen's LDL^T through eigenpy: a few times cheaper than LAPACK
        ldlt = _LDLT(A)
        d = ldlt.vectorD().tolist()
        if not min(d) > 0.0:  # also false for NaN: no need to ask info()
            return None
        det = math.prod(d)
        trace = math.fsum(A.diagonal().tolist())
        bound = det * ((m - 1) / trace) ** (m - 1) if m > 1 else det
        return _SPDFactor(det, bound, None, 0.0, ldlt)
    try:  # pragma: no cover
        inv = np.linalg.inv(A)
    except np.linalg.LinAlgError:  # pragma: no cover
        return None
    trace_inv = float(inv.trace())  # pragma: no cover
    if not (trace_inv > 0.0 and math.isfinite(trace_inv)):  # pragma: no cover
        return None
    return _SPDFactor(float(np.linalg.det(A)), 1.0 / trace_inv, inv=inv)  # pragma: no cover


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
        factor = _factor_spd(A)
        if factor is None or not factor.lambda_min_bound >= singular_threshold**2:
            eig = np.linalg.eigvalsh(A) if np.all(np.isfinite(A)) else np.zeros(1)
            self.sigma_min = float(np.sqrt(max(eig[0], 0.0)))
            if factor is None or not self.sigma_min >= singular_threshold:
                self.singular = True
                factor = _factor_spd(A + (damping**2 + 1e-300) * np.eye(A.shape[0]))
                if factor is None:  # not even damping helps (NaN input): stay finite,
                    # with J_W^+ = 0 (no task motion) and the null space everything
                    factor = _SPDFactor(0.0, 0.0, inv=np.zeros_like(A))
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

    def apply_floats(self, y: list[float]) -> np.ndarray:
        """:math:`J_W^+ y` for a task vector given as Python floats (a Newton step of the
        coordinate projection): :math:`A^{-1} y` (in floats for 3 rows), then one product
        with :math:`J W^{-1}`."""
        if self._Pt is None:
            return _apply_factor(self.factor, self.JW, y)
        return np.array(y).dot(self._Pt)

    def nullspace(self, z: np.ndarray) -> np.ndarray:
        """:math:`(I - J_W^+ J) z`: the part of ``z`` that moves no task coordinate."""
        return z - self.J.dot(z).dot(self.Pt)

    def solve(self, y: np.ndarray, z: np.ndarray | None = None) -> np.ndarray:
        """:math:`J_W^+ y + (I - J_W^+ J) z = z + J_W^+ (y - J z)`."""
        if z is None:
            return y.dot(self.Pt)
        return (y - self.J.dot(z)).dot(self.Pt) + z

    def matrix(self) -> np.ndarray:
        """:math:`J_W^+` as an (n, m) array."""
        return self.P.copy()

    def nullspace_projector(self) -> np.ndarray:
        """:math:`N = I - J_W^+ J` as an (n, n) array (``J N = 0``, ``N N = N``)."""
        return np.eye(self.J.shape[1]) - self.P @ self.J


def _apply_factor(factor: _SPDFactor, JW: np.ndarray, y: list[float]) -> np.ndarray:
    """:math:`J_W^+ y = (A^{-1} y)^T J W^{-1}` from a factorization of :math:`A`, for a task
    vector given as Python floats (3 rows: :math:`A^{-1} y` from the cofactors)."""
    if factor.adj is not None:
        return np.array(factor.solve_floats(y)).dot(JW)
    return factor.solve(np.array(y)).dot(JW)


def apply_pseudoinverse(J: np.ndarray, W_inv: np.ndarray | None, y: list[float],
                        singular_threshold: float = SINGULAR_THRESHOLD,
                        damping: float = DAMPING) -> np.ndarray:
    """:math:`J_W^+ y` (13) for a single task vector ``y`` (Python floats), without keeping a
    :class:`WeightedPseudoInverse`: the coordinate projection's Newton step.

    :math:`A = J W^{-1} J^T` is factorized and, when it passes the same free singularity
    test as :class:`WeightedPseudoInverse` (the lower bound on :math:`\\lambda_{min}(A)`),
    solved once. A Jacobian that fails that test goes through :class:`WeightedPseudoInverse`
    (exact test, damped fallback), which factorizes again: rare, near singularities only.
    """
    JW = J if W_inv is None else J.dot(W_inv)
    factor = _factor_spd(JW.dot(J.T))
    if factor is not None and factor.lambda_min_bound >= singular_threshold**2:
        return _apply_factor(factor, JW, y)
    return WeightedPseudoInverse(J, W_inv, singular_threshold, damping).apply_floats(y)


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
