"""The weighted pseudo-inverse (13): the one way projik applies :math:`J_W^+`.

Every law, both correctors, the held joint ranges and the single-pose solver's damped
steps go through :class:`WeightedPseudoInverse`:

- **Factor.** :math:`A = J W^{-1} J^T` is factorized once per configuration
  (:func:`projik._fast.factor_spd`: closed-form cofactors for 3 rows, Eigen's
  :math:`LDL^T` otherwise), never an SVD-based ``pinv``.
- **Apply.** :math:`J_W^+ y = W^{-1} J^T A^{-1} y` (:meth:`~WeightedPseudoInverse.apply`),
  the null-space projection :math:`(I - J_W^+ J) z`
  (:meth:`~WeightedPseudoInverse.nullspace`) and both at once,
  :math:`J_W^+ y + (I - J_W^+ J) z = z + J_W^+ (y - J z)`
  (:meth:`~WeightedPseudoInverse.solve`: laws (6), (8) and the velocity projection (16)).
  :meth:`WeightedPseudoInverse.apply_once` is :math:`J_W^+ y` for a single task vector
  without keeping the object (the Newton step of the coordinate projection (14)).
- **Singularities.** Below ``singular_threshold`` on the smallest singular value of
  :math:`J W^{-1/2}` the object damps:
  :math:`J_W^+ = W^{-1} J^T (J W^{-1} J^T + \\lambda^2 I)^{-1}`, and says so in
  :attr:`~WeightedPseudoInverse.singular`; it never returns NaN.
- **Damped solve.** The single-pose solver's Levenberg-Marquardt step is the damped
  solve of the normal equations, in task space :math:`\\Delta q = J^T (J J^T + \\lambda
  D)^{-1} e` or in joint space :math:`\\Delta q = (J^T J + \\lambda D)^{-1} J^T e`
  (:meth:`WeightedPseudoInverse.damped_step`, on reusable :class:`DampedWork` arrays).

**Inequality constraints enter as an active set of rows.** A constraint that is active is
an equality row :math:`C \\dot q = 0` held exactly beside the task. The motion that does
the task and holds the rows, nearest in the metric :math:`W`, is

.. math::

    \\dot q = J_C^+ y, \\qquad J_C^+ = W_C^{-1} J^T (J W_C^{-1} J^T)^{-1}, \\qquad
    W_C^{-1} = W^{-1} - W^{-1} C^T (C W^{-1} C^T)^{-1} C W^{-1}

(:class:`ActiveSet`, :meth:`ActiveSet.metric`): (13) with the metric restricted to the
motions that keep :math:`C \\dot q = 0` (:math:`C W_C^{-1} = 0`). A joint held at a limit
of its range is the unit row :math:`e_i^T`; then :math:`W_C^{-1}` is the inverse of the
free joints' block of :math:`W`, zero on the held row and column (for :math:`W = I`: the
identity with a zero on the held joint's diagonal, no inversion at all). The null-space
vector is put on the rows first, in the same metric (:meth:`ActiveSet.project`: for a
held joint and :math:`W = I`, its entry set to zero). Joint velocity and acceleration
limits and collision distances arrive the same way: more rows of :math:`C`.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from .. import _fast
from .._fast import SPDFactor, factor_spd

#: Default threshold on the smallest singular value of J [m/rad for position rows].
SINGULAR_THRESHOLD = 1e-3
#: Default damping :math:`\lambda` of the damped-least-squares fallback.
DAMPING = 1e-2


class ActiveSet(NamedTuple):
    """The active constraint rows :math:`C \\dot q = 0`, held exactly beside the task.

    Attributes:
        held: Joints held at rest (at a limit of their range): the unit rows
            :math:`e_i^T` of :math:`C`.
        rows: Further rows of :math:`C`, shape (k, n) (in the units of :math:`\\dot q`),
            or ``None``.
    """

    held: tuple[int, ...] = ()
    rows: np.ndarray | None = None

    def matrix(self, n: int) -> np.ndarray:
        """:math:`C`, shape (len(held) + k, n)."""
        C = np.zeros((len(self.held), n))
        C[range(len(self.held)), list(self.held)] = 1.0
        return C if self.rows is None else np.vstack((C, self.rows))

    def metric(self, W_inv: np.ndarray | None, n: int) -> np.ndarray:
        """:math:`W_C^{-1} = W^{-1} - W^{-1} C^T (C W^{-1} C^T)^{-1} C W^{-1}`, (n, n):
        the inverse metric of the motions that keep the rows (module docstring).

        Args:
            W_inv: :math:`W^{-1}`, (n, n); ``None`` for W = I.
            n: Number of joints.
        """
        held = list(self.held)
        if self.rows is None:  # held joints only: the free joints' block, one small solve
            if W_inv is None:
                metric = np.eye(n)
                metric[held, held] = 0.0
                return metric
            B = W_inv[:, held]
            metric = W_inv - B.dot(np.linalg.solve(W_inv[np.ix_(held, held)], B.T))
        else:
            C = self.matrix(n)
            WC = C.T if W_inv is None else W_inv.dot(C.T)
            metric = (np.eye(n) if W_inv is None else W_inv) - WC.dot(
                np.linalg.solve(C.dot(WC), WC.T))
        metric[held, :] = 0.0  # exactly: a held joint does not move
        metric[:, held] = 0.0
        return metric

    def project(self, z: np.ndarray, W_inv: np.ndarray | None) -> np.ndarray:
        """The point of :math:`C \\dot q = 0` nearest to ``z`` in the metric :math:`W`:
        :math:`z - W^{-1} C^T (C W^{-1} C^T)^{-1} C z` (a new array)."""
        if self.rows is None and W_inv is None:
            z = z.copy()
            z[list(self.held)] = 0.0
            return z
        C = self.matrix(len(z))
        WC = C.T if W_inv is None else W_inv.dot(C.T)
        z = z - WC.dot(np.linalg.solve(C.dot(WC), C.dot(z)))
        z[list(self.held)] = 0.0
        return z


#: No constraint row active.
FREE = ActiveSet()


class WeightedPseudoInverse:
    """The weighted pseudo-inverse (13) of a full-row-rank Jacobian, and its null space.

    .. math::

        J_W^+ = W^{-1} J^T (J W^{-1} J^T)^{-1}

    ``W = I`` gives the minimum-norm solution, ``W = M(q)`` the kinetic-energy-optimal one.
    :math:`A = J W^{-1} J^T` is factorized once. :math:`(J_W^+)^T = A^{-1} J W^{-1}`
    (attribute :attr:`Pt`) is formed from it the first time it pays: when the
    pseudo-inverse is applied more than once (a law, a velocity projection, the
    manipulability gradient); a single :meth:`apply` does without it. Products are
    written row-vector first (``y.dot(Pt)``), so that no transposed copy is ever made.

    Args:
        J: Task Jacobian, shape (m, n).
        W_inv: :math:`W^{-1}`, shape (n, n), symmetric positive definite; ``None`` for W = I.
        singular_threshold: Below this smallest singular value of :math:`J W^{-1/2}` use
            damped least squares. A free lower bound on :math:`\\lambda_{min}(A)` is tested
            first (:math:`1/\\mathrm{tr}(A^{-1})` for 3 rows, :math:`\\det A\\,((m-1)/
            \\mathrm{tr} A)^{m-1}` otherwise); the eigenvalues are computed only when it fails.
        damping: :math:`\\lambda` of the damped fallback.
        active: Constraint rows held exactly (:class:`ActiveSet`; by default none): the
            metric becomes :math:`W_C^{-1}` and :meth:`nullspace` and :meth:`solve` put
            ``z`` on the rows first.

    Attributes:
        JW: :math:`J W^{-1}` (or :math:`J W_C^{-1}`), (m, n) (``J`` itself for W = I).
        A: :math:`J W^{-1} J^T`, (m, m).
        det: :math:`\\det A` of the factorized (damped, when singular) matrix.
        singular: Whether the damped fallback is in use.
        sigma_min: Smallest singular value of :math:`J W^{-1/2}`, when it had to be computed.
        active: The constraint rows (:data:`FREE` when none).
    """

    __slots__ = ("J", "W_inv", "JW", "A", "factor", "_Pt", "singular", "sigma_min",
                 "active", "_W_free", "det")

    def __init__(self, J: np.ndarray, W_inv: np.ndarray | None = None,
                 singular_threshold: float = SINGULAR_THRESHOLD, damping: float = DAMPING,
                 active: ActiveSet = FREE):
        self.active = active
        self._W_free = W_inv  # the metric before the rows: what z is projected in
        if active is not FREE:
            W_inv = active.metric(W_inv, J.shape[1])
        self.J = J
        self.W_inv = W_inv
        self.JW = JW = J if W_inv is None else J.dot(W_inv)
        self.A = A = JW.dot(J.T)
        self.singular = False
        self.sigma_min = None  # only computed when the free bound cannot rule it out
        self._Pt = None
        factor = factor_spd(A)
        if factor is None or not factor.lambda_min_bound >= singular_threshold**2:
            factor = self._check_singular(factor, singular_threshold, damping)
        self.factor = factor
        self.det = factor.det

    def _check_singular(self, factor: SPDFactor | None, threshold: float,
                        damping: float) -> SPDFactor:
        """The exact test when the free bound failed, and the damped factor if needed."""
        A = self.A
        eig = np.linalg.eigvalsh(A) if np.all(np.isfinite(A)) else np.zeros(1)
        self.sigma_min = float(np.sqrt(max(eig[0], 0.0)))
        if factor is not None and self.sigma_min >= threshold:
            return factor
        self.singular = True
        factor = factor_spd(A + (damping**2 + 1e-300) * np.eye(A.shape[0]))
        if factor is None:  # not even damping helps (NaN input): stay finite,
            # with J_W^+ = 0 (no task motion) and the null space everything
            factor = SPDFactor(0.0, 0.0, inv=np.zeros_like(A))
            self.J = self.JW = np.zeros_like(self.JW)
        return factor

    @property
    def Pt(self) -> np.ndarray:
        """:math:`(J_W^+)^T = A^{-1} J W^{-1}`, (m, n), formed once from the factorization."""
        if self._Pt is None:
            factor = self.factor  # factor.solve written out: one call less
            self._Pt = (factor.ldlt.solve(self.JW) if factor.ldlt is not None
                        else factor.inverse().dot(self.JW))
        return self._Pt

    @property
    def P(self) -> np.ndarray:
        """:math:`J_W^+`, (n, m) (a transposed view of :attr:`Pt`)."""
        return self.Pt.T

    def apply(self, y: np.ndarray) -> np.ndarray:
        """:math:`J_W^+ y`."""
        if self._Pt is None:
            return self.factor.solve(y).dot(self.JW)
        return y.dot(self._Pt)

    def nullspace(self, z: np.ndarray) -> np.ndarray:
        """:math:`(I - J_W^+ J) z`: the part of ``z`` that moves no task coordinate (and,
        with active rows, ``z`` put on them first)."""
        if self.active is not FREE:
            z = self.active.project(z, self._W_free)
        return z - self.J.dot(z).dot(self.Pt)

    def solve(self, y: np.ndarray, z: np.ndarray | None = None) -> np.ndarray:
        """:math:`J_W^+ y + (I - J_W^+ J) z = z + J_W^+ (y - J z)`: the laws (6), (8) and
        the velocity projection (16)."""
        Pt = self._Pt
        if Pt is None:
            Pt = self.Pt
        if z is None:
            return y.dot(Pt)
        if self.active is not FREE:
            z = self.active.project(z, self._W_free)
        # two matrix-vector products, y - J z and z + Pt^T (y - J z), by _fast's BLAS
        w = _fast.dgemv(-1.0, self.J.T, z, 1.0, y, 0, 1, 0, 1, 1, 0)
        return _fast.dgemv(1.0, Pt.T, w, 1.0, z, 0, 1, 0, 1, 0, 0)

    def matrix(self) -> np.ndarray:
        """:math:`J_W^+` as an (n, m) array."""
        return self.P.copy()

    def nullspace_projector(self) -> np.ndarray:
        """:math:`N = I - J_W^+ J` as an (n, n) array (``J N = 0``, ``N N = N``; without
        active rows)."""
        return np.eye(self.J.shape[1]) - self.P @ self.J

    @staticmethod
    def apply_once(J: np.ndarray, W_inv: np.ndarray | None, y: list[float],
                   singular_threshold: float = SINGULAR_THRESHOLD,
                   damping: float = DAMPING) -> np.ndarray:
        """:math:`J_W^+ y` (13) for one task vector ``y`` (Python floats), without keeping
        the object: the Newton step of the coordinate projection (14).

        A factor that passes the free singularity test is solved once (for 3 rows from
        its cofactors, without an :class:`~projik._fast.SPDFactor`: one solve does not
        pay for the object); one that fails it goes through the object (exact test,
        damped fallback): rare, near singularities only. ``W_inv`` may be a constrained
        metric :math:`W_C^{-1}` (:meth:`ActiveSet.metric`).
        """
        JW = J if W_inv is None else J.dot(W_inv)
        A = JW.dot(J.T)
        if len(A) == 3:
            cofactors = _fast.cofactors3(A)
            if cofactors is not None:
                det, adj = cofactors
                trace = adj[0] + adj[3] + adj[5]  # zero when A has rank 1 or less
                if trace > 0.0 and det / trace >= singular_threshold**2:  # free bound
                    return np.array(_fast.solve3(adj, 1.0 / det, y)).dot(JW)
        else:
            factor = factor_spd(A)
            if factor is not None and factor.lambda_min_bound >= singular_threshold**2:
                return factor.solve(np.array(y)).dot(JW)
        return WeightedPseudoInverse(J, W_inv, singular_threshold, damping).apply(np.array(y))

    @staticmethod
    def damped_step(J: np.ndarray, e, lam: float, diagonal: np.ndarray | None = None,
                    space: str = "task", work: DampedWork | None = None,
                    held=()) -> np.ndarray | None:
        """The damped (Levenberg-Marquardt) solve of the normal equations, :math:`\\Delta q`
        [rad] for the task error ``e`` ((m,): [m] and [rad]).

        - ``space="task"``: :math:`\\Delta q = J^T (J J^T + \\lambda D)^{-1} e`, ``D``
          (m,) the diagonal (for a task weight :math:`W_e`: :math:`D = W_e^{-1}`, which
          makes it the minimizer of :math:`\\lVert J \\Delta q - e\\rVert_{W_e}^2 +
          \\lambda \\lVert\\Delta q\\rVert^2`);
        - ``space="joint"``: :math:`\\Delta q = (J^T J + \\lambda D)^{-1} J^T e`, ``D``
          (n,); the same step when :math:`D = I`.

        ``held``: joints held at rest (the active rows of :class:`ActiveSet`): their
        columns of ``J`` count as zero, so they do not move. ``work``: reusable arrays of
        the right size (:class:`DampedWork`), made when not given. Returns ``None`` when
        the damped matrix is not positive definite in floating point (damp more).
        """
        m, n = J.shape
        size = m if space == "task" else n
        if work is None:
            work = DampedWork(size, np.ones(size) if diagonal is None else diagonal)
        if space == "task":
            y, J = WeightedPseudoInverse.damped_multiplier(J, e, lam, work, held)
            return None if y is None else y.dot(J)
        J = _without_columns(J, held)
        return _fast.damped_solve(work, J.T, J.T.dot(e) if isinstance(e, np.ndarray)
                                  else np.dot(e, J), lam, 0)

    @staticmethod
    def damped_multiplier(J: np.ndarray, e, lam: float, work: DampedWork,
                          held=()) -> tuple[np.ndarray | None, np.ndarray]:
        """The task-space half of :meth:`damped_step`: ``(y, J_f)`` with
        :math:`y = (J_f J_f^T + \\lambda D)^{-1} e` and :math:`J_f` the Jacobian with the
        held joints' columns zero (``J`` itself when none are held), so that the step is
        :math:`\\Delta q = J_f^T y`; ``y`` is ``None`` when the damped matrix is not positive
        definite in floating point. For a caller that adds :math:`J_f^T y` to ``q`` in one
        BLAS call (the single-pose solver's step at the joint limits)."""
        J = _without_columns(J, held)
        return _fast.damped_solve(work, J.T, e, lam, 1), J


class DampedWork:
    """Reusable work arrays of :meth:`WeightedPseudoInverse.damped_step` for one size.

    Args:
        size: Rows of the damped matrix (m in task space, n in joint space).
        diagonal: :math:`D`, (size,).

    Attributes:
        A: The (size, size) matrix, Fortran-ordered (LAPACK factors it in place; it is
            symmetric, and only its upper triangle is written and read).
        flat: The same memory as a flat view (its diagonal has stride ``size + 1``).
        diagonal: :math:`D`, (size,).
        size: ``size``. stride: ``size + 1``.
    """

    __slots__ = ("A", "flat", "diagonal", "size", "stride")

    def __init__(self, size: int, diagonal):
        self.A = np.zeros((size, size), order="F")
        self.flat = self.A.reshape(-1, order="F")  # a view: A is Fortran-ordered
        self.diagonal = np.asarray(diagonal, dtype=float)
        self.size, self.stride = size, size + 1


def _without_columns(J: np.ndarray, held) -> np.ndarray:
    """``J`` with the columns of the held joints zero (a copy), or ``J`` itself."""
    if not held:
        return J
    J = J.copy()
    for i in held:  # basic indexing: several times cheaper than J[:, held] for a few joints
        J[:, i] = 0.0
    return J


def weighted_pseudoinverse(J: np.ndarray, W: np.ndarray | None = None) -> np.ndarray:
    """:math:`J_W^+ = W^{-1} J^T (J W^{-1} J^T)^{-1}` (13) as an explicit (n, m) matrix.

    Args:
        J: Jacobian (m, n). W: weight (n, n), symmetric positive definite; ``None`` for I.
    """
    W_inv = None if W is None else np.linalg.inv(W)
    return WeightedPseudoInverse(J, W_inv, singular_threshold=0.0).matrix()


__all__ = ["DAMPING", "FREE", "SINGULAR_THRESHOLD", "ActiveSet", "DampedWork",
           "WeightedPseudoInverse", "weighted_pseudoinverse"]
