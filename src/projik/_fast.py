r"""The fast linear algebra of the step, kept in one place.

Why this module exists: the tracking step works on 3 x 7 or 6 x 7 matrices, where the
arithmetic is nothing and the cost is per call: a numpy or Boost.Python call on such arrays
costs more than the arithmetic it does, a Python float operation far less. So a few small
computations are written here in Python floats or as direct BLAS calls, measured against
the plain formulas (``tests/test_fastpaths.py`` and ``tests/test_pinv.py`` hold each one
against numpy and Pinocchio; the measurements are in ``docs/performance.md``):

- :class:`SPDFactor` / :func:`factor_spd`: the factorization of :math:`A = J W^{-1} J^T`.
  For 3 x 3 it keeps the six cofactors and :math:`1/\det A` as floats (a solve is 9
  multiplications, no LAPACK call); other sizes use Eigen's :math:`LDL^T` through eigenpy.
  Both give a free lower bound on :math:`\lambda_{min}(A)` for the singularity test.
- :func:`clip`: numpy's clip ufunc called directly (``np.clip`` wraps it in Python); it
  keeps the projection's iterates inside the joint ranges.
- :func:`error_floats`: the task error and its norm in one pass of float arithmetic,
  with the rotation vector :math:`\log(R_d R^T)` written out.
- BLAS and LAPACK: :func:`daxpy` (:math:`y + a x` in place: the integration),
  :func:`dgemv` (:math:`\alpha\, op(a) x + \beta y`: the laws, the Hessian
  contraction), and :func:`damped_solve` (the damped normal equations of the single-pose
  solver, with :func:`dsyrk` and :func:`dposv`): scipy's wrappers with positional
  arguments, which at these sizes cost a fraction of the numpy expressions they replace
  (the callers pass the arguments themselves: a kernel wrapped in one more Python
  function costs as much as the arithmetic). scipy.linalg takes a noticeable
  time to import, so it is imported by the first call, not with projik. No module
  outside this one calls BLAS or LAPACK itself.

Nothing here is public: :mod:`projik.solve.pinv` and :mod:`projik.solve.correctors` are
the API.
"""

from __future__ import annotations

import functools
import math
import struct

import numpy as np
import pinocchio as pin

try:  # eigenpy comes with Pinocchio
    from eigenpy import LDLT as _LDLT
except ImportError:  # pragma: no cover
    _LDLT = None

# a 3x3 array made over packed bytes: cheaper than from a list of floats
_PACK9 = struct.Struct("9d").pack
_SHAPE33 = (3, 3)


@functools.cache
def identity(m: int) -> np.ndarray:
    """A read-only (m, m) identity, made once."""
    eye = np.eye(m)
    eye.flags.writeable = False
    return eye


class SPDFactor:
    """A factorized small SPD matrix :math:`A`: its adjugate in closed form (3 x 3) or
    Eigen's :math:`LDL^T` (other sizes).

    Attributes:
        adj: The cofactors ``(c00, c01, c02, c11, c12, c22)`` (3 x 3), or ``None``.
        r: :math:`1 / \\det A` (3 x 3).
        ldlt: The LDLT factorization, or ``None`` (3 x 3).
        det: Determinant.
        lambda_min_bound: A lower bound on the smallest eigenvalue, free to compute:
            ``1 / tr(A^-1)`` (3 x 3) or ``det ((m-1)/tr A)^(m-1)`` (AM-GM on the others).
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

    def inverse(self) -> np.ndarray:
        """:math:`A^{-1}` as an array (read-only for 3 x 3)."""
        if self.inv is None:
            if self.adj is not None:
                a, b, c, d, e, f = self.adj
                r = self.r
                self.inv = np.ndarray(_SHAPE33, np.float64, _PACK9(
                    a * r, b * r, c * r, b * r, d * r, e * r, c * r, e * r, f * r))
            else:
                self.inv = self.ldlt.solve(identity(self.ldlt.rows()))
        return self.inv


def cofactors3(A: np.ndarray) -> tuple[float, tuple[float, ...]] | None:
    """``(det, (c00, c01, c02, c11, c12, c22))``: the determinant and the six distinct
    cofactors (adjugate entries) of a symmetric 3 x 3 matrix, as Python floats; ``None``
    when it is not positive definite (Sylvester's criterion, which NaN fails too)."""
    (a, b, c), (_, d, e), (_, _, f) = A.tolist()
    c00 = d * f - e * e
    c01 = c * e - b * f
    c02 = b * e - c * d
    c22 = a * d - b * b
    det = a * c00 + b * c01 + c * c02
    if not (det > 0.0 and c22 > 0.0 and a > 0.0):
        return None
    return det, (c00, c01, c02, a * f - c * c, b * c - a * e, c22)


def solve3(adj: tuple[float, ...], r: float, y: list[float]) -> list[float]:
    """:math:`A^{-1} y = \\operatorname{adj}(A)\\, y / \\det A` for a symmetric 3 x 3
    :math:`A` given by its six cofactors ``adj`` and ``r`` = :math:`1/\\det A`: Python
    floats in, Python floats out."""
    a, b, c, d, e, f = adj
    y0, y1, y2 = y
    return [(a * y0 + b * y1 + c * y2) * r, (b * y0 + d * y1 + e * y2) * r,
            (c * y0 + e * y1 + f * y2) * r]


def factor_spd(A: np.ndarray) -> SPDFactor | None:
    """Factorize a small symmetric matrix; ``None`` when it is not positive definite."""
    m = len(A)
    if m == 3:
        cofactors = cofactors3(A)
        if cofactors is None:
            return None
        det, adj = cofactors
        trace = adj[0] + adj[3] + adj[5]  # tr adj(A) > 0 for an SPD A, unless it underflows
        return SPDFactor(det, det / trace if trace > 0.0 else 0.0, adj, 1.0 / det)
    if _LDLT is not None:
        ldlt = _LDLT(A)
        d = ldlt.vectorD().tolist()
        if not min(d) > 0.0:  # also false for NaN: no need to ask info()
            return None
        det = math.prod(d)
        trace = math.fsum(A.diagonal().tolist())  # cheaper than the A.trace() call
        bound = det * ((m - 1) / trace) ** (m - 1) if m > 1 else det
        return SPDFactor(det, bound, None, 0.0, ldlt)
    try:  # pragma: no cover
        inv = np.linalg.inv(A)
    except np.linalg.LinAlgError:  # pragma: no cover
        return None
    trace_inv = float(inv.trace())  # pragma: no cover
    if not (trace_inv > 0.0 and math.isfinite(trace_inv)):  # pragma: no cover
        return None
    return SPDFactor(float(np.linalg.det(A)), 1.0 / trace_inv, inv=inv)  # pragma: no cover


def daxpy(*args):
    """``daxpy(x, y, n, a)``: :math:`y + a x`, written into ``y`` (pass a copy to keep it)
    and returned; scipy's BLAS wrapper, which replaces this function on the first call."""
    load_blas()
    return daxpy(*args)


def dgemv(*args):
    """``dgemv(alpha, a, x, beta, y, 0, 1, 0, 1, trans, overwrite_y)``:
    :math:`\\alpha\\, op(a)\\, x + \\beta y`, ``op(a)`` = ``a`` or, with ``trans=1``,
    :math:`a^T`. Pass ``a`` Fortran-ordered (a C-ordered matrix's ``.T``), or it is copied.
    scipy's BLAS wrapper, which replaces this function on the first call."""
    load_blas()
    return dgemv(*args)


def dsyrk(*args):
    """``dsyrk(alpha, a, beta, c, trans, lower, overwrite_c)``: :math:`\\alpha\\, a^T a`
    (``trans=1``) or :math:`a a^T` into the upper triangle of ``c``; scipy's wrapper."""
    load_blas()
    return dsyrk(*args)


def dposv(*args):
    """``dposv(a, b, lower, overwrite_a)``: the Cholesky solve :math:`a^{-1} b` of an SPD
    ``a`` given by its upper triangle; scipy's LAPACK wrapper."""
    load_blas()
    return dposv(*args)


def dnrm2(*args):
    """``dnrm2(x)``: the Euclidean norm of ``x`` as a float (scaled: finite entries do not
    overflow before the norm does), ``inf`` or ``nan`` when an entry is not finite (the
    step's finiteness test); scipy's BLAS wrapper, which replaces this function on the
    first call."""
    load_blas()
    return dnrm2(*args)


def load_blas() -> None:
    """Import scipy's BLAS and LAPACK wrappers now (the first kernel call does
    otherwise): before anything that measures the memory or the time of a step."""
    global daxpy, dgemv, dnrm2, dsyrk, dposv
    from scipy.linalg.blas import daxpy, dgemv, dnrm2, dsyrk  # noqa: F811
    from scipy.linalg.lapack import dposv  # noqa: F811


def damped_solve(work, JT: np.ndarray, e, lam: float, trans: int) -> np.ndarray | None:
    """The damped normal equations, solved in place on ``work``
    (:class:`~projik.solve.pinv.DampedWork`: ``A``, ``flat``, ``diagonal`` D, ``size``,
    ``stride``), for ``JT`` = :math:`J^T` (n, m), Fortran-ordered (a C-ordered Jacobian's
    ``.T``).

    ``trans=1``: :math:`(J J^T + \\lambda D)^{-1} e` (task space, ``e`` (m,));
    ``trans=0``: :math:`(J^T J + \\lambda D)^{-1} e` (joint space, ``e`` (n,)). ``None``
    when the matrix is not positive definite in floating point.
    """
    A = work.A
    dsyrk(1.0, JT, 0.0, A, trans, 0, 1)  # its upper triangle
    daxpy(work.diagonal, work.flat, work.size, lam, 0, 1, 0, work.stride)  # + lambda D
    _, x, info = dposv(A, e, 0, 1)
    return x if info == 0 else None


try:  # numpy's clip ufunc itself: np.clip and ndarray.clip wrap it in Python
    from numpy._core.umath import clip
except ImportError:  # numpy < 2
    from numpy.core.umath import clip  # noqa: F401


#: Beyond this angle [rad] the rotation vector is left to ``pinocchio.log3``.
LOG3_FLOAT_MAX = 3.0


def error_floats(translation: np.ndarray, rotation_columns: np.ndarray | None,
                 target_floats: tuple) -> tuple[tuple[float, ...], float]:
    """The task error :math:`x_d - f(q)` as a tuple of Python floats and its norm, in one
    pass (a tuple: the step's record keeps it as it is).

    Args:
        translation: The end-effector position [m], (3,) (a state's ``position``, or the
            robot's live view of its data, :attr:`~projik.model.robot.Robot.ee_error`).
        rotation_columns: The end-effector rotation matrix column by column, (9,) (the
            robot's live view, or ``R.T.ravel()``); read for a pose target only.
        target_floats: The target's position (3 floats) and, for a pose, its rotation
            matrix row by row (9 floats more).

    Returns:
        ``(error, norm)``: the position error [m] (3 floats) and, for a pose, the world
        rotation vector :math:`\\log(R_d R^T)` [rad] (3 more, :func:`rotation_log_floats`);
        ``norm`` is the position error norm, or the largest of it and the rotation angle.
    """
    t = target_floats
    px, py, pz = translation.tolist()
    dx, dy, dz = t[0] - px, t[1] - py, t[2] - pz
    position = math.sqrt(dx * dx + dy * dy + dz * dz)
    if len(t) == 3:
        return (dx, dy, dz), position
    wx, wy, wz, angle = rotation_log_floats(t[3:], rotation_columns.tolist())
    return (dx, dy, dz, wx, wy, wz), angle if angle > position else position


def rotation_log_floats(rd, rc) -> tuple[float, float, float, float]:
    """The world rotation vector :math:`\\log(R_d R^T)` [rad] (3 floats) and its angle
    [rad], from :math:`R_d` row by row and :math:`R` column by column (the order of
    Pinocchio's storage, read without a copy), 9 Python floats each.

    With :math:`E = R_d R^T` and :math:`s = (E - E^T)^\\vee = 2 \\sin\\theta\\, u`,
    :math:`\\theta = \\operatorname{atan2}(\\lVert s\\rVert / 2, (\\operatorname{tr} E - 1)
    / 2)`, accurate over :math:`[0, \\pi]`, and :math:`\\log E = \\theta / (2
    \\sin\\theta)\\, s` below :data:`LOG3_FLOAT_MAX` (``pinocchio.log3`` above, where
    :math:`\\sin\\theta` is small).
    """
    a00, a01, a02, a10, a11, a12, a20, a21, a22 = rd
    r00, r10, r20, r01, r11, r21, r02, r12, r22 = rc
    # E_ij = sum_k Rd_ik R_jk: its antisymmetric part and its trace
    sx = a20 * r10 + a21 * r11 + a22 * r12 - (a10 * r20 + a11 * r21 + a12 * r22)
    sy = a00 * r20 + a01 * r21 + a02 * r22 - (a20 * r00 + a21 * r01 + a22 * r02)
    sz = a10 * r00 + a11 * r01 + a12 * r02 - (a00 * r10 + a01 * r11 + a02 * r12)
    trace = (a00 * r00 + a01 * r01 + a02 * r02 + a10 * r10 + a11 * r11 + a12 * r12
             + a20 * r20 + a21 * r21 + a22 * r22)
    sin2 = math.sqrt(sx * sx + sy * sy + sz * sz)  # 2 sin(theta)
    angle = math.atan2(0.5 * sin2, 0.5 * (trace - 1.0))
    if angle < 1e-6:  # theta / (2 sin theta) = 1/2 + theta^2 / 12 + O(theta^4)
        k = 0.5 + angle * angle / 12.0
    elif angle < LOG3_FLOAT_MAX:
        k = angle / sin2
    else:  # R_d (R^T): the columns of R, read row by row, are the rows of R^T
        wx, wy, wz = pin.log3(np.array(rd).reshape(3, 3).dot(np.array(rc).reshape(3, 3)))
        return wx, wy, wz, angle
    return k * sx, k * sy, k * sz, angle


