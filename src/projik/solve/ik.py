"""Position-level inverse kinematics: one configuration for one pose, from any seed.

:func:`solve_ik` answers "which joint angles put the tool here?". It is a damped
Gauss-Newton (Levenberg-Marquardt) iteration on the task error, the same Newton iteration
onto :math:`f(q) = x` as the coordinate projection (14), made global:

- **Error**: position :math:`p_d - p(q)` [m] and, for a pose, the world-frame rotation
  vector :math:`\\log(R_d R(q)^T)` [rad] (written out on Python floats, see
  :func:`projik._fast.rotation_log_floats`), against the world-aligned frame Jacobian (one
  ``pinocchio.computeFrameJacobian`` pass gives the Jacobian and the placement).
- **Step**: :math:`\\Delta q = J^T (J J^T + \\lambda W^{-1})^{-1} e`, the minimizer of
  :math:`\\lVert J \\Delta q - e \\rVert_W^2 + \\lambda \\lVert \\Delta q \\rVert^2` with
  :math:`W = \\mathrm{diag}(1, 1, 1, w^2, w^2, w^2)`, :math:`w` = 0.3 m/rad, and
  :math:`\\lambda = \\mu E + \\lambda_0`, :math:`E = \\tfrac12 e^T W e`. A step that lowers
  :math:`E` is taken and :math:`\\mu` halves; one that does not is refused and :math:`\\mu`
  quadruples, so the iteration damps itself near singular postures and becomes an undamped
  Newton iteration (quadratic convergence down to ~1e-15) near a solution. On a robot
  with unbounded joints the step's norm is capped at 1 rad (the limits bound the others).
- **Joint limits**: a step that would leave the limits puts the offending joints on their
  limits and solves again for the others (an active set), so a returned ``q`` is always
  inside the limits. Joints whose limits are infinite (or beyond :data:`UNBOUNDED`) are
  unbounded.
- **Starts and restarts**: each solver keeps a table of 40000 configurations drawn within
  the limits and their poses, grouped into clusters of nearby poses (k-means) so that the
  nearest stored poses to a target are found in two small products (see :class:`_Index`).
  For a pose target the nearness gets a bonus of up to 0.05 m^2 for the more manipulable
  stored configurations and up to 0.02 m^2 for those farther inside the joint ranges
  (their attempts fail less often, and stop fewer joints on a limit). The first attempt
  starts from the seed, or from the best stored configuration when it is nearer the
  target than the seed (``warm_start=True``, the default; the seed counts with the largest
  bonus, so a seed at least as near as every stored pose is always tried first). An
  attempt that stops making progress (from its third iteration on, an iteration that
  leaves its error :math:`E` above 0.6 times the previous one, or after 40 iterations)
  gives way to the next: from the following best stored configurations (100 of them),
  then from configurations drawn uniformly within the limits (``[-pi, pi]`` for an
  unbounded joint) from ``random_state``, until the time or iteration budget is spent. A
  solve is therefore deterministic for a given random state (bit for bit when no timeout
  cuts it short).
- **Null-space objective** (optional, redundant arms): once a solution is found, steps of
  :math:`(I - J^+ J) z` along the gradient of an objective (eq. 9-12, or "stay close to the
  seed"), each projected back onto :math:`f(q) = x` by the same Newton iteration, improve it
  while the budget lasts; the returned solution always satisfies the tolerances.

A solver is not thread-safe: it writes the robot's Pinocchio data.
"""

from __future__ import annotations

import math
import operator
import struct
import time
import weakref
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

# LAPACK's Cholesky solve: several times cheaper per call than numpy.linalg.solve
from scipy.linalg.blas import daxpy as _daxpy
from scipy.linalg.blas import dgemv as _dgemv
from scipy.linalg.blas import dsyrk as _dsyrk
from scipy.linalg.lapack import dposv as _dposv

from .._fast import rotation_log_floats
from ..errors import DimensionError, InvalidParameter
from ..model.robot import Robot
from ..paths.targets import Target
from .laws import WeightedPseudoInverse

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED

#: A joint limit at or beyond this magnitude [rad or m] counts as no limit.
UNBOUNDED = 1e10
#: Default position tolerance [m] and orientation tolerance [rad].
POSITION_TOLERANCE = 1e-12
ORIENTATION_TOLERANCE = 1e-12
#: Default time budget of one solve [s].
TIMEOUT = 0.02
#: Names accepted for ``objective`` besides a :class:`~projik.solve.objectives.Objective`.
OBJECTIVE_NAMES = ("seed",)

# Tuning of the iteration, chosen on random reachable poses of the Panda, the UR5 and cobot7
# (1000 configurations uniform within the limits, random seed 12345; the benchmark uses 0).
_MU0 = 0.1             # initial damping factor (lambda = mu E + lambda_0)
_MU_DOWN = 0.5         # after a step that lowered E
_MU_UP = 4.0           # after a refused step
_LAMBDA0 = 1e-12       # floor of the damping, keeps J J^T + lambda I positive definite
_MAX_STEP = 1.0        # largest norm of the joint step of one iteration [rad]
_PATIENCE = 2          # iterations before the progress test applies
_WINDOW = 1            # E must fall over this many iterations, or restart
_RATIO = 0.6           # ... at least to this fraction
_ATTEMPT_ITERATIONS = 40  # iterations of one attempt before a restart
_ROTATION_WEIGHT = 0.3  # w [m/rad] of the rotation error in E (see _attempt)
_TABLE_SIZE = 40000    # stored configurations and poses to start from (see _Starts)
_TABLE_MANIPULABILITY = 0.05  # [m^2] bonus of the most manipulable stored start (_start_bias)
_TABLE_MARGIN = 0.02  # [m^2] bonus of the stored start farthest inside the ranges
_TABLE_KMEANS_ROUNDS = 8  # rounds of k-means that group them (see _Index)
_TABLE_CLUSTER_SIZE = 800  # ... into clusters of about this many
_TABLE_SEED = 20261215  # random seed of that table
_TABLE_ROTATION_WEIGHT = 0.2  # [m/rad] in the nearness of two poses
_TABLE_RESTARTS = 100  # restarts from the table before random ones
_OBJECTIVE_STEP = 0.2     # largest joint step of one null-space step [rad]
_OBJECTIVE_ITERATIONS = 20  # null-space steps after the first solution


# Not frozen: a frozen dataclass sets each field through object.__setattr__, which costs
# about 10,000 instructions per solution here, 3 % of a typical solve.
@dataclass(slots=True, eq=False)
class IKSolution:
    """The outcome of :func:`solve_ik`, a plain record.

    Attributes:
        q: The configuration [rad] (the best one found when ``success`` is false), always
            within the joint limits.
        success: Whether ``q`` meets both tolerances.
        position_error: :math:`\\lVert p_d - p(q) \\rVert` [m].
        orientation_error: Rotation angle of :math:`R_d R(q)^T` [rad]; ``None`` for a
            position target.
        iterations: Gauss-Newton iterations, all attempts and the objective phase included.
        restarts: Attempts started from a random configuration.
        time_s: Wall time of the solve [s].
        message: What happened, in words.
    """

    q: np.ndarray
    success: bool
    position_error: float
    orientation_error: float | None
    iterations: int
    restarts: int
    time_s: float
    message: str


class _Chain:
    """What a solve needs of a robot, computed once per robot."""

    __slots__ = ("model", "data", "frame_id", "translation", "rotation", "rotation_columns",
                 "lower", "upper", "lower_list", "upper_list", "bounded",
                 "fully_bounded", "sample_low", "sample_span", "middle", "n", "_starts", "_work",
                 "__weakref__")

    def __init__(self, robot: Robot):
        model = robot.model
        self.model, self.data, self.frame_id = model, robot.data, robot.ee_frame_id
        # the robot's live views of the end-effector placement, updated by each pass (R
        # column by column too, Eigen's storage order: no copy per read)
        self.translation, self.rotation = robot.live_translation, robot.live_rotation
        self.rotation_columns = robot.live_rotation_columns
        lower = np.array(model.lowerPositionLimit, dtype=float)
        upper = np.array(model.upperPositionLimit, dtype=float)
        free_low = ~(np.abs(lower) < UNBOUNDED)
        free_up = ~(np.abs(upper) < UNBOUNDED)
        lower[free_low], upper[free_up] = -np.inf, np.inf
        self.lower, self.upper = lower, upper
        self.lower_list, self.upper_list = lower.tolist(), upper.tolist()
        self.bounded = bool(np.any(np.isfinite(lower) | np.isfinite(upper)))
        self.fully_bounded = bool(np.all(np.isfinite(lower) & np.isfinite(upper)))
        low = np.where(free_low, -math.pi, lower)
        high = np.where(free_up, math.pi, upper)
        low = np.minimum(low, high)  # one-sided joint: sample within pi of its limit
        high = np.where(free_up & ~free_low, lower + 2 * math.pi, high)
        low = np.where(free_low & ~free_up, upper - 2 * math.pi, low)
        self.sample_low, self.sample_span = low, high - low
        self.middle = low + 0.5 * self.sample_span
        self.n = model.nv
        self._starts = None
        self._work = {}

    def work(self, pose: bool, w2: float):
        """``(A, A.T, A flat, damping)``: the arrays of one attempt's step, made once per
        task and rotation weight ``w2`` [m^2/rad^2] (attempts do not nest). ``A.T`` is ``A``
        in Fortran order, which BLAS and LAPACK write in place (``A`` is symmetric; they
        write and read its upper triangle only); ``A flat`` addresses its diagonal with a
        stride ``m + 1``; ``damping`` is the diagonal of :math:`W^{-1}`."""
        key = (pose, w2)
        arrays = self._work.get(key)
        if arrays is None:
            m = 6 if pose else 3
            A = np.empty((m, m))
            damping = np.array((1.0, 1.0, 1.0, 1.0 / w2, 1.0 / w2, 1.0 / w2)[:m])
            arrays = self._work[key] = (A, A.T, A.ravel(), damping)
        return arrays

    def starts(self) -> _Starts:
        """The table of stored configurations, made on first use."""
        if self._starts is None:
            self._starts = _Starts(self, _TABLE_SIZE)
        return self._starts


class _Index:
    """Stored configurations grouped by the nearness of their poses' features, to find the
    nearest ones to a target in a few small products instead of a pass over the table.

    The features (see :class:`_Starts`) are clustered by a few rounds of k-means (Lloyd's
    iteration from a fixed random choice of centres); the table is sorted by cluster. A
    score ``g . (f, 1)`` with ``g = (f_i, -|f_i|^2 / 2)`` is larger for a nearer ``f_i``
    (it is ``(|f|^2 - |f - f_i|^2) / 2``), so the nearest centre is one ``argmax`` over the
    centres and the nearest stored pose of its cluster one ``argmax`` over the cluster.
    ``layout`` (a matrix) rearranges and scales the entries of each ``g`` so that the
    scores are products with a target's own vector as it comes (see :func:`_pose_layout`).
    """

    __slots__ = ("q", "features", "centres", "offsets", "blocks", "layout")

    def __init__(self, q: np.ndarray, f: np.ndarray, clusters: int, rng: np.random.Generator,
                 bias: np.ndarray | None = None, layout: np.ndarray | None = None):
        size = len(f)
        k = max(1, min(clusters, size))
        centres = f[rng.choice(size, k, replace=False)].copy()
        for _ in range(_TABLE_KMEANS_ROUNDS):
            label = _nearest(f, centres)
            count = np.bincount(label, minlength=len(centres))
            keep = count > 0
            sums = np.stack([np.bincount(label, weights=f[:, d], minlength=len(centres))
                             for d in range(f.shape[1])], axis=1)
            centres = sums[keep] / count[keep, None]
        label = _nearest(f, centres)
        count = np.bincount(label, minlength=len(centres))
        keep = count > 0  # no empty cluster: the labels keep their nearest centre
        centres, label = centres[keep], (np.cumsum(keep) - 1)[label]
        count = count[keep]
        order = np.argsort(label, kind="stable")
        self.q = q[order]
        g = _augment(f[order])  # a cluster is a block of rows
        if bias is not None:  # added to every score of that row
            g[:, -1] += bias[order]
        self.features = g.astype(np.float32)  # the g_i, row by row (float32: scores only)
        self.layout = layout
        if layout is not None:
            g = g.dot(layout)
        centres = _augment(centres)
        self.centres = np.asfortranarray(centres if layout is None else centres.dot(layout),
                                         dtype=np.float32)
        self.offsets = np.concatenate(([0], np.cumsum(count))).tolist()
        # each cluster in column-major order of its own: the product with a vector runs
        # about twice as fast on that shape
        self.blocks = [np.asfortranarray(g[a:b], dtype=np.float32)
                       for a, b in zip(self.offsets, self.offsets[1:], strict=False)]

    def block(self, j: int) -> tuple[int, np.ndarray]:
        """(first row, the rows) of cluster ``j``."""
        return self.offsets[j], self.blocks[j]


def _start_bias(jac: np.ndarray, q: np.ndarray, chain: _Chain) -> np.ndarray:
    """What a stored configuration adds to its score [m^2]: :data:`_TABLE_MANIPULABILITY`
    times the rank of its manipulability :math:`\\sqrt{\\det J J^T}` (eq. 10; ``jac``
    the pose Jacobians, (k, 6, n)) among the stored ones, from 0 to 1, plus
    :data:`_TABLE_MARGIN` times the rank of its smallest distance to a joint limit
    relative to the range (unbounded joints do not count). Among stored poses about as
    near the target, an attempt from a more manipulable one fails less often (measured on
    300 random poses: an attempt from the most manipulable of the 8 nearest stored poses
    succeeded on 71 % of them against 63 % from the nearest on the UR5, 82 % against 70 %
    on the Panda), and one from farther inside the ranges stops fewer joints on a limit.
    """
    det = np.linalg.det(np.einsum("kij,klj->kil", jac, jac))
    span = chain.upper - chain.lower
    bounded = np.isfinite(span)
    relative = np.minimum(q - chain.lower, chain.upper - q) / np.where(bounded, span, 1.0)
    margin = np.where(bounded, relative, 0.5).min(1)
    scale = 1.0 / max(1, len(det) - 1)
    return (_TABLE_MANIPULABILITY * _ranks(det) + _TABLE_MARGIN * _ranks(margin)) * scale


def _ranks(x: np.ndarray) -> np.ndarray:
    """The rank of each entry of ``x`` (0 for the smallest)."""
    rank = np.empty(len(x))
    rank[np.argsort(x, kind="stable")] = np.arange(len(x))
    return rank


def _nearest(f: np.ndarray, centres: np.ndarray) -> np.ndarray:
    """Index of the nearest centre of each row of ``f`` (in float32: a grouping only)."""
    c = centres.astype(np.float32)
    scores = f.astype(np.float32).dot(c.T)
    scores -= 0.5 * (c * c).sum(1)
    return scores.argmax(1)


def _augment(f: np.ndarray) -> np.ndarray:
    """``g_i = (f_i, -|f_i|^2 / 2)``, row by row."""
    return np.hstack((f, -0.5 * (f * f).sum(1, keepdims=True)))


def _pose_layout() -> np.ndarray:
    """The (13, 16) matrix that takes ``g_i = (p_i, w R_i, c_i)`` (``R_i`` row by row) to
    the order of a homogeneous matrix's entries row by row, ``(w^2 R_i row 0, p_ix, w^2
    R_i row 1, p_iy, w^2 R_i row 2, p_iz, 0, 0, 0, c_i)``: its product with a target's
    homogeneous matrix read row by row, ``(R row 0, p_x, ..., p_z, 0, 0, 0, 1)``, is the
    score ``g_i . (p, w R, 1)``, so the target's vector is a plain float32 copy of it."""
    layout = np.zeros((13, 16))
    w = _TABLE_ROTATION_WEIGHT
    for r in range(3):
        layout[r, 4 * r + 3] = 1.0
        for c in range(3):
            layout[3 + 3 * r + c, 4 * r + c] = w
    layout[12, 15] = 1.0
    return layout


_PACK_POSE = struct.Struct("16f").pack
_PACK_POSITION = struct.Struct("4f").pack


def _pose_vector(position, rotation) -> np.ndarray:
    """A pose target's vector ``(R row 0, p_x, R row 1, p_y, R row 2, p_z, 0, 0, 0, 1)`` in
    float32 (see :func:`_pose_layout`; packed by struct, several times cheaper than
    ``np.array(..., dtype=np.float32)``)."""
    x, y, z = position.tolist()
    (a, b, c), (d, e, f), (g, h, i) = rotation.tolist()
    return np.frombuffer(_PACK_POSE(a, b, c, x, d, e, f, y, g, h, i, z, 0.0, 0.0, 0.0, 1.0),
                         dtype=np.float32)


def _position_vector(position) -> np.ndarray:
    """A position target's vector ``(p, 1)`` in float32."""
    x, y, z = position.tolist()
    return np.frombuffer(_PACK_POSITION(x, y, z, 1.0), dtype=np.float32)


class _Starts:
    """Configurations drawn uniformly within the limits (from a fixed random seed, so every
    process makes the same table) and their end-effector poses, to start attempts near a
    target: the first attempt from the stored configuration whose pose is nearest the target,
    when it is nearer than the seed's; the restarts from the following nearest ones.

    Nearness is the distance between the features ``(p, w R)`` [m] (``w`` =
    :data:`_TABLE_ROTATION_WEIGHT` [m/rad]) for a pose target, with the bonus of
    :func:`_start_bias` for the more manipulable configurations, and between the positions
    ``p`` for a position target, looked up through an :class:`_Index` of each: the nearest
    cluster of stored poses, then the best poses in it, best first; when a cluster is used
    up, the next nearest cluster. A lookup costs two products of a few hundred float32 numbers.
    """

    __slots__ = ("pose_index", "position_index", "model", "data", "frame", "placement",
                 "_target", "_index", "_centre_scores", "_block_start", "_block_scores",
                 "_g", "_seed_key", "_seed_cache")

    def __init__(self, chain: _Chain, size: int):
        rng = np.random.default_rng(_TABLE_SEED)
        q = chain.sample_low + chain.sample_span * rng.random((size, chain.n))
        self.model, self.data, self.frame = chain.model, chain.model.createData(), chain.frame_id
        self.placement = self.data.oMf[self.frame]
        f = np.empty((size, 12))
        jac = np.empty((size, 6, chain.n))
        for i, qi in enumerate(q):
            jac[i] = pin.computeFrameJacobian(self.model, self.data, qi, self.frame, _LWA)
            f[i] = self._placement_features()
        clusters = max(1, round(size / _TABLE_CLUSTER_SIZE))
        self.pose_index = _Index(q, f, clusters, rng, _start_bias(jac, q, chain),
                                 _pose_layout())
        self.position_index = _Index(q, f[:, :3], clusters, rng)
        self._target = None  # the target whose scores are held
        self._index = self._centre_scores = self._block_scores = None
        self._block_start = 0
        self._seed_key, self._seed_cache = None, None

    @property
    def q(self) -> np.ndarray:
        """The stored configurations [rad] (in the pose index's order)."""
        return self.pose_index.q

    def _placement_features(self) -> np.ndarray:
        """The features ``(p, w R)`` of the placement in the table's own data."""
        return np.concatenate((self.placement.translation,
                               _TABLE_ROTATION_WEIGHT * self.placement.rotation.ravel()))

    def _features(self, q) -> np.ndarray:
        pin.framesForwardKinematics(self.model, self.data, q)
        return self._placement_features()

    def _score(self, position, rotation, v=None):
        """Score the centres and the nearest cluster for this target (larger is nearer);
        returns the cluster's scores. ``v``: the target's vector, if the caller has it."""
        if rotation is None:
            index = self.position_index
            if v is None:
                v = _position_vector(position)
        else:
            index = self.pose_index
            if v is None:
                v = _pose_vector(position, rotation)
        centre_scores = index.centres.dot(v)
        j = int(centre_scores.argmax())
        centre_scores[j] = -np.inf
        self._block_start, block = index.block(j)
        self._block_scores = block.dot(v)
        self._index, self._centre_scores, self._target, self._g = (
            index, centre_scores, position, v)
        return self._block_scores

    def _seed_vectors(self, seed) -> tuple[list[float], list[float]]:
        """A seed's ``g`` in the layouts of the pose and the position index, as floats (the
        pose one with the largest bonus); the last one is kept (seeds often repeat)."""
        key = seed.tobytes()
        if key != self._seed_key:
            f = self._features(seed)
            pose = np.append(f, -0.5 * f.dot(f) + _TABLE_MANIPULABILITY + _TABLE_MARGIN)
            p = f[:3]
            self._seed_key = key
            self._seed_cache = (pose.dot(self.pose_index.layout).tolist(),
                                [*p.tolist(), -0.5 * float(p.dot(p))])
        return self._seed_cache

    def first(self, seed, position, rotation, homogeneous=None):
        """Whichever of ``seed`` and the best stored configuration is nearer the target
        (by the score: the seed counts with the largest bonus a stored pose can have, so a
        seed at least as near as the best stored pose is always tried first).
        ``homogeneous``: the pose target's (4, 4) matrix, if the caller has it (its float32
        copy is the target's vector)."""
        v = None if homogeneous is None else homogeneous.astype(np.float32).reshape(16)
        scores = self._score(position, rotation, v)
        j = int(scores.argmax())
        pose, position_only = self._seed_vectors(seed)
        seed_score = sum(map(operator.mul, position_only if rotation is None else pose,
                             self._g.tolist()))
        if float(scores[j]) > seed_score:
            scores[j] = -np.inf  # used: the restarts take the following ones
            return self._index.q[self._block_start + j].copy()
        return seed

    def forget(self) -> None:
        """Drop the scores: the next :meth:`next` starts from the nearest stored pose."""
        self._target = None

    def next(self, position, rotation):
        """The start of the next restart: the nearest stored configuration not used yet
        for this target in the nearest cluster not used up (the used ones masked; the
        nearest itself when the first attempt started from the seed)."""
        if self._target is not position:
            self._score(position, rotation)
        scores = self._block_scores
        j = int(scores.argmax())
        while scores[j] == -np.inf:  # this cluster is used up: the next nearest one
            index, centre_scores = self._index, self._centre_scores
            c = int(centre_scores.argmax())
            if centre_scores[c] == -np.inf:  # every stored start used: begin again
                self._target = None
                return self.next(position, rotation)
            centre_scores[c] = -np.inf
            self._block_start, block = index.block(c)
            scores = self._block_scores = block.dot(self._g)
            j = int(scores.argmax())
        scores[j] = -np.inf
        return self._index.q[self._block_start + j].copy()


_CHAINS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def _chain(robot: Robot) -> _Chain:
    chain = _CHAINS.get(robot)
    if chain is None or chain.model is not robot.model:
        chain = _CHAINS[robot] = _Chain(robot)
    return chain


def _finite(a: np.ndarray) -> bool:
    """Whether every entry of a small array is finite (cheaper than ``np.isfinite().all()``
    at these sizes)."""
    return all(map(math.isfinite, a.ravel().tolist()))


def _se3_matrix(target: pin.SE3) -> np.ndarray:
    """The homogeneous matrix of a placement (one copy), checked finite."""
    H = target.homogeneous
    if not _finite(H):
        raise InvalidParameter("target placement must be finite")
    return H


def pose_arrays(target) -> tuple[np.ndarray, np.ndarray | None]:
    """(position (3,), rotation (3, 3) or None) of a Target, an SE3, a (4, 4) homogeneous
    matrix or a 3-vector."""
    if isinstance(target, Target):
        return target.position, target.rotation
    if isinstance(target, pin.SE3):
        H = _se3_matrix(target)  # position and rotation are views of it
        return H[:3, 3], H[:3, :3]
    arr = np.asarray(target, dtype=float)
    if arr.shape == (4, 4):
        return Target(arr[:3, 3], arr[:3, :3]).position, np.array(arr[:3, :3])
    if arr.shape == (3,):
        return Target(arr).position, None
    raise InvalidParameter("target must be a projik Target, a pinocchio.SE3, a (4, 4) "
                           f"homogeneous matrix or a position (3,) [m]; got shape {arr.shape}")


def _positive(value, name: str, unit: str, allow_none: bool = False):
    if value is None and allow_none:
        return None
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise InvalidParameter(f"{name} must be a positive number {unit}, got "
                               f"{value!r}") from None
    if not (v > 0.0 and math.isfinite(v)):
        raise InvalidParameter(f"{name} must be a positive finite number {unit}, got {value!r}")
    return v


class IKSolver:
    """Damped Gauss-Newton IK with joint limits, random restarts and an optional
    null-space objective, for one robot (see the module docstring for the method).

    Args:
        robot: The robot; its end-effector frame is the one that is placed.
        position_tolerance: Largest accepted :math:`\\lVert p_d - p(q) \\rVert` [m].
        orientation_tolerance: Largest accepted rotation angle of :math:`R_d R(q)^T` [rad].
        timeout: Time budget of one solve [s]; ``None`` for no time limit (then
            ``max_iterations`` or ``max_restarts`` must bound the solve).
        max_iterations: Budget of Gauss-Newton iterations of one solve, or ``None``.
        max_restarts: Largest number of random restarts, or ``None``.
        objective: ``None``; ``"seed"`` (among the solutions, stay close to the seed: the
            objective :math:`-\\tfrac12 \\lVert q - q_{seed} \\rVert^2`); or a
            :class:`~projik.solve.objectives.Objective` to increase (eq. 10-12) in the null space
            of the task once a solution is found. Only a redundant task has a null space.
        objective_iterations: Null-space steps of the objective phase.
        warm_start: Start from the stored configuration whose pose is nearest the target
            when it is nearer than the seed's, and restart from the next nearest ones before
            random ones (a table of 40000 configurations per robot, made on first use, about
            0.4-0.5 s). ``False``: the seed, then random restarts only. With
            ``objective="seed"`` the first attempt always starts from the seed.

    Raises:
        InvalidParameter: for a non-positive tolerance or budget, an unknown objective, or
            no budget at all.
    """

    _patience, _window, _ratio, _length = _PATIENCE, _WINDOW, _RATIO, _ATTEMPT_ITERATIONS
    _w = _ROTATION_WEIGHT

    def __init__(self, robot: Robot, *, position_tolerance: float = POSITION_TOLERANCE,
                 orientation_tolerance: float = ORIENTATION_TOLERANCE,
                 timeout: float | None = TIMEOUT, max_iterations: int | None = None,
                 max_restarts: int | None = None, objective=None,
                 objective_iterations: int = _OBJECTIVE_ITERATIONS, warm_start: bool = True):
        self.robot = robot
        self.position_tolerance = _positive(position_tolerance, "position_tolerance", "[m]")
        self.orientation_tolerance = _positive(orientation_tolerance,
                                               "orientation_tolerance", "[rad]")
        self.timeout = _positive(timeout, "timeout", "[s]", allow_none=True)
        for name, value in (("max_iterations", max_iterations),
                            ("max_restarts", max_restarts),
                            ("objective_iterations", objective_iterations)):
            if value is not None and (not isinstance(value, (int, np.integer)) or value < 0
                                      or isinstance(value, bool)):
                raise InvalidParameter(f"{name} must be a non-negative integer, got {value!r}")
        if self.timeout is None and max_iterations is None and max_restarts is None:
            raise InvalidParameter("give a budget: timeout [s], max_iterations or "
                                   "max_restarts (all three are None)")
        self.max_iterations = None if max_iterations is None else int(max_iterations)
        self.max_restarts = None if max_restarts is None else int(max_restarts)
        self.objective_iterations = int(objective_iterations)
        if objective is not None and not (objective in OBJECTIVE_NAMES if isinstance(
                objective, str) else hasattr(objective, "evaluate")):
            raise InvalidParameter(f"unknown objective {objective!r}; choose None, "
                                   f"{', '.join(repr(n) for n in OBJECTIVE_NAMES)} or a "
                                   "projik objective (projik.solve.objectives)")
        self.objective = objective
        self.warm_start = bool(warm_start)
        self._last_seed = (None, None)  # (seed as floats, its clipped copy)
        self._chain = _chain(robot)
        if self.warm_start:
            self._chain.starts()  # made here, once per robot, so no solve's time includes it

    # ----------------------------------------------------------------- public
    def solve(self, target, seed=None, random_state=0) -> IKSolution:
        """Solve for one target.

        Args:
            target: A :class:`~projik.paths.targets.Target` (a position-only target is the 3-row
                position task), a ``pinocchio.SE3``, a (4, 4) homogeneous matrix, or a
                position (3,) [m].
            seed: First configuration tried [rad]; the robot's nominal posture if omitted.
                A seed outside the limits is clipped into them.
            random_state: Seed of the random restarts (an int, a
                ``numpy.random.Generator`` or ``None`` for fresh entropy).

        Returns:
            The :class:`IKSolution`.
        """
        start = time.perf_counter()
        if isinstance(target, pin.SE3):  # pose_arrays' views, and the matrix for the table
            H = _se3_matrix(target)
            return self._solve(H[:3, 3], H[:3, :3], seed, random_state, start, H)
        position, rotation = pose_arrays(target)
        return self._solve(position, rotation, seed, random_state, start)

    def _solve(self, position, rotation, seed, random_state, start=None,
               homogeneous=None) -> IKSolution:
        """:meth:`solve` of a validated target: position (3,) [m], rotation (3, 3) or None
        (and its (4, 4) matrix, if the caller has it)."""
        if start is None:
            start = time.perf_counter()
        chain = self._chain
        q0 = self.robot.nominal if seed is None else seed
        q0 = np.array(q0, dtype=float).reshape(-1) if not isinstance(q0, np.ndarray) or \
            q0.dtype != float else q0
        if q0.shape != (chain.n,):
            raise DimensionError(f"seed has shape {q0.shape}, robot '{self.robot.name}' "
                                 f"expects ({chain.n},)")
        q0_list = q0.tolist()
        if q0_list == self._last_seed[0]:  # the same seed again (a common case): as checked
            q = self._last_seed[1]
        else:
            if not all(map(math.isfinite, q0_list)):
                raise InvalidParameter("seed must be finite")
            clipped = [lo if v < lo else (hi if v > hi else v) for v, lo, hi in
                       zip(q0_list, chain.lower_list, chain.upper_list, strict=True)]
            q = np.array(clipped)  # a copy: the caller may change its seed later
            self._last_seed = (q0_list, q)
        starts = chain.starts() if self.warm_start else None
        if starts is not None:
            if isinstance(self.objective, str):  # "seed": the first attempt from the seed
                starts.forget()
            else:
                q = starts.first(q, position, rotation, homogeneous)
        rng = random_state if isinstance(random_state, np.random.Generator) else None
        deadline = math.inf if self.timeout is None else start + self.timeout
        max_it = math.inf if self.max_iterations is None else self.max_iterations
        max_restarts = math.inf if self.max_restarts is None else self.max_restarts
        tp2 = self.position_tolerance ** 2
        tr2 = self.orientation_tolerance ** 2 if rotation is not None else math.inf

        iterations = 0
        restarts = 0
        best = None  # (E, q, pe2, re2)
        reason = ""
        while True:
            ok, q, E, pe2, re2, k = self._attempt(q, position, rotation, tp2, tr2, deadline,
                                                  max_it - iterations)
            iterations += k
            if best is None or E < best[0] or ok:
                best = (E, q, pe2, re2)
            if ok:
                break
            if time.perf_counter() >= deadline:
                reason = f"time budget of {self.timeout:g} s spent"
                break
            if iterations >= max_it:
                reason = f"iteration budget of {self.max_iterations} spent"
                break
            if restarts >= max_restarts:
                reason = f"{self.max_restarts} restarts spent"
                break
            restarts += 1
            if starts is not None and restarts <= _TABLE_RESTARTS:
                q = starts.next(position, rotation)
                continue
            if rng is None:  # made on the first restart: most solves need none
                rng = np.random.default_rng(random_state)
            q = chain.sample_low + chain.sample_span * rng.random(chain.n)

        E, q, pe2, re2 = best
        success = pe2 <= tp2 and re2 <= tr2
        if success:
            message = "converged" + (f" after {restarts} restarts" if restarts else "")
            if self.objective is not None:
                q, pe2, re2, k = self._improve(q, q0, position, rotation, tp2, tr2, deadline,
                                               max_it - iterations)
                iterations += k
                message += f", objective improved over {k} iterations"
        else:
            message = (f"not solved: {reason}; best residual {math.sqrt(pe2):.3e} m"
                       + ("" if rotation is None else f", {math.sqrt(re2):.3e} rad"))
        return IKSolution(q.copy(), bool(success), math.sqrt(pe2),
                          None if rotation is None else math.sqrt(re2), int(iterations),
                          restarts, time.perf_counter() - start, message)

    # ---------------------------------------------------------------- the core
    def _attempt(self, q, position, rotation, tp2, tr2, deadline, budget, patience=None,
                 length=None):
        """One damped Gauss-Newton attempt from ``q``.

        Returns ``(converged, q, E, |e_p|^2, |e_r|^2, iterations)``, where ``q`` is the
        attempt's best configuration (every taken step lowers E). This is the hot path of
        every solve. Per iteration it makes one Pinocchio pass (the world-aligned frame
        Jacobian, which also updates the placement read through live views), and four
        BLAS/LAPACK calls in place on preallocated arrays: :math:`J J^T` (``dsyrk``), the
        damping on its diagonal (``daxpy``), the Cholesky solve (``dposv``) and
        :math:`q + J^T y` (``dgemv``); the error, the rotation vector, the acceptance test
        and the limit check are Python float arithmetic, cheaper than numpy calls on arrays
        this small.
        """
        c = self._chain
        patience = self._patience if patience is None else patience
        length = self._length if length is None else length
        window, ratio = self._window, self._ratio
        model, data, fid = c.model, c.data, c.frame_id
        t_view, rc_view = c.translation, c.rotation_columns
        lol, hil = c.lower_list, c.upper_list
        bounded = c.bounded
        cfj, dposv, perf = pin.computeFrameJacobian, _dposv, time.perf_counter
        rotation_vector, lwa, lambda0 = rotation_log_floats, _LWA, _LAMBDA0
        lt, gt = operator.lt, operator.gt
        pose = rotation is not None
        px, py, pz = position.tolist()
        if pose:
            (a00, a01, a02), (a10, a11, a12), (a20, a21, a22) = rotation.tolist()
            rd = [a00, a01, a02, a10, a11, a12, a20, a21, a22]
        # E = 1/2 (|e_p|^2 + w^2 |e_r|^2); the weight enters the step through the damping
        # only: (J^T W J + lambda I)^-1 J^T W e = J^T (J J^T + lambda W^-1)^-1 e
        w2 = self._w * self._w if pose else 1.0
        work = c.work(pose, w2)
        _, A_fortran, A_flat, damping = work
        m = len(damping)
        dsyrk, daxpy, dgemv = _dsyrk, _daxpy, _dgemv
        max_step2 = _MAX_STEP * _MAX_STEP
        capped = not c.fully_bounded

        def error(J):  # (e, |e_p|^2, |e_r|^2, J of the task) at the placement of J's pass
            x, y, z = t_view.tolist()
            ex, ey, ez = px - x, py - y, pz - z
            pe2 = ex * ex + ey * ey + ez * ez
            if not pose:
                return [ex, ey, ez], pe2, 0.0, J[:3]
            wx, wy, wz, _ = rotation_vector(rd, rc_view.tolist())
            return [ex, ey, ez, wx, wy, wz], pe2, wx * wx + wy * wy + wz * wz, J

        e, pe2, re2, J = error(cfj(model, data, q, fid, _LWA))
        E = 0.5 * (pe2 + w2 * re2)
        if pe2 <= tp2 and re2 <= tr2:
            return True, q, E, pe2, re2, 0
        mu = _MU0
        history = [E]
        k = 0
        JT = J.T  # Fortran order: BLAS reads it without a copy
        while k < budget:
            k += 1
            # A = J J^T + lambda W^-1, its upper triangle in place, then the Cholesky solve
            # in place: BLAS and LAPACK with positional arguments and no copies cost a
            # fraction of numpy's dot and ufuncs at this size
            dsyrk(1.0, JT, 0.0, A_fortran, 1, 0, 1)
            lam = mu * E + lambda0
            daxpy(damping, A_flat, m, lam, 0, 1, 0, m + 1)
            _, y, info = dposv(A_fortran, e, 0, 1)
            if info != 0:  # not positive definite in floating point: damp more
                mu *= _MU_UP
                history.append(E)
                continue
            if capped:  # with unbounded joints; the limits bound the others' steps
                dq = y.dot(J)
                s = dq.dot(dq)
                if s > max_step2:
                    dq *= math.sqrt(max_step2 / s)
                qn = q + dq
            else:
                qn = dgemv(1.0, JT, y, 1.0, q)  # q + J^T y, a new array
            if bounded:
                qn_list = qn.tolist()
                # any joint out of its limits (comparisons in C, no float made)
                if any(map(lt, qn_list, lol)) or any(map(gt, qn_list, hil)):
                    out = [i for i, (v, lo, hi) in enumerate(zip(qn_list, lol, hil,
                                                                 strict=True))
                           if v < lo or v > hi]
                    qn = self._limited_step(q, qn_list, out, J, JT, e, lam, work, max_step2)
            # error(cfj(...)) written out: the hot path saves a call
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

    def _limited_step(self, q, qn_list, out, J, JT, e, lam, work, max_step2):
        """The step when the joints ``out`` of ``qn_list`` leave the limits: those joints
        stop on their limits and the others solve for the rest of the error, with the same
        damping ``lam`` (one active-set pass: :math:`(J_f J_f^T + \\lambda W^{-1}) y =
        e - J d`, ``J_f`` the Jacobian with the stopped joints' columns zeroed, ``d`` their
        steps onto the limits, and the free joints' step :math:`J_f^T y`); the result is
        clipped into the limits. BLAS and LAPACK in place on the attempt's ``work``
        arrays, the bookkeeping of these few joints on Python floats."""
        c = self._chain
        lol, hil = c.lower_list, c.upper_list
        ql = q.tolist()
        fixed = [lol[i] if qn_list[i] < lol[i] else hil[i] for i in out]
        d = [0.0] * c.n
        for i, v in zip(out, fixed, strict=True):
            d[i] = v - ql[i]
        _, A_fortran, A_flat, damping = work
        m = len(damping)
        J_free = J.copy()
        for i in out:  # basic indexing: several times cheaper than J_free[:, out]
            J_free[:, i] = 0.0
        JfT = J_free.T
        _dsyrk(1.0, JfT, 0.0, A_fortran, 1, 0, 1)
        _daxpy(damping, A_flat, m, lam, 0, 1, 0, m + 1)
        rhs = _dgemv(-1.0, JT, d, 1.0, e, 0, 1, 0, 1, 1)  # e - J d
        _, y, info = _dposv(A_fortran, rhs, 0, 1)
        if info == 0:
            if c.fully_bounded:
                new = _dgemv(1.0, JfT, y, 1.0, q).tolist()  # q + J_f^T y
            else:
                dql = _dgemv(1.0, JfT, y).tolist()
                s = sum(x * x for x in dql)
                if s > max_step2:
                    f = math.sqrt(max_step2 / s)
                    dql = [x * f for x in dql]
                new = [a + b for a, b in zip(ql, dql, strict=True)]
        else:
            new = list(qn_list)
        for i, v in zip(out, fixed, strict=True):
            new[i] = v
        return np.array([lo if v < lo else (hi if v > hi else v)
                         for v, lo, hi in zip(new, lol, hil, strict=True)])

    # ------------------------------------------------------ null-space phase
    def _improve(self, q, seed, position, rotation, tp2, tr2, deadline, budget):
        """Improve the objective over the solution set from the solution ``q``: steps of
        :math:`(I - J^+ J) z`, :math:`z` the objective's gradient (9), each projected back
        onto :math:`f(q) = x` by Newton iterations; a step is kept when the objective
        improves and the tolerances still hold, else the gain halves."""
        c = self._chain
        m = 6 if rotation is not None else 3
        phi_of = self._objective_function(seed)
        phi, grad = phi_of(q)
        pe2, re2 = self._residuals(q, position, rotation)
        gain = 1.0
        k = 0
        for _ in range(self.objective_iterations):
            if time.perf_counter() >= deadline or k >= budget or gain < 1e-3:
                break
            J = pin.computeFrameJacobian(c.model, c.data, q, c.frame_id, _LWA)[:m]
            pinv = WeightedPseudoInverse(J)
            if pinv.singular:  # no reliable null space here: keep the solution found
                break
            dq = gain * pinv.nullspace(grad)
            s = float(np.abs(dq).max()) if dq.size else 0.0
            if s < 1e-12:
                break
            if s > _OBJECTIVE_STEP:
                dq *= _OBJECTIVE_STEP / s
            trial = np.minimum(np.maximum(q + dq, c.lower), c.upper)
            ok, trial, _, pe2t, re2t, it = self._attempt(trial, position, rotation, tp2, tr2,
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

    def _objective_function(self, seed):
        """``phi_of(q) -> (phi, dphi/dq)`` of the objective to increase."""
        if isinstance(self.objective, str):  # "seed"
            def phi_of(q):
                d = seed - q
                return -0.5 * float(d @ d), d
            return phi_of
        objective, robot = self.objective, self.robot

        def phi_of(q):
            state = robot.kinematics(q, hessian=getattr(objective, "needs_hessian", False))
            phi, grad = objective.evaluate(robot, state)
            return float(phi), np.array(grad, dtype=float)
        return phi_of

    def _residuals(self, q, position, rotation) -> tuple[float, float]:
        c = self._chain
        pin.computeFrameJacobian(c.model, c.data, q, c.frame_id, _LWA)
        dp = position - c.translation
        pe2 = float(dp @ dp)
        if rotation is None:
            return pe2, 0.0
        w = pin.log3(rotation.dot(c.rotation.T))
        return pe2, float(w @ w)


def solve_ik(robot: Robot, target, seed=None, *, position_tolerance: float = POSITION_TOLERANCE,
             orientation_tolerance: float = ORIENTATION_TOLERANCE,
             timeout: float | None = TIMEOUT, max_iterations: int | None = None,
             max_restarts: int | None = None, objective=None, warm_start: bool = True,
             random_state=0) -> IKSolution:
    """Joint angles that put the end effector on ``target``.

    Args:
        robot: The robot (its end-effector frame is placed on the target).
        target: A :class:`~projik.paths.targets.Target` (without rotation: the 3-row position
            task), a ``pinocchio.SE3``, a (4, 4) homogeneous matrix or a position (3,) [m].
        seed: First configuration tried [rad] (default: the robot's nominal posture),
            clipped into the limits.
        position_tolerance: [m], default 1e-12.
        orientation_tolerance: [rad], default 1e-12.
        timeout: Time budget [s] (default 0.02); ``None`` for none.
        max_iterations: Iteration budget, or ``None``.
        max_restarts: Largest number of random restarts, or ``None``.
        objective: ``None``, ``"seed"`` (stay close to the seed) or a projik objective to
            increase in the null space (see :class:`IKSolver`).
        warm_start: Start from the nearest of a table of stored poses when it is nearer
            than the seed (see :class:`IKSolver`).
        random_state: Seed of the restarts (int, ``numpy.random.Generator`` or ``None``).

    Returns:
        An :class:`IKSolution`; ``success`` is false when the budget ran out, and then ``q``
        is the configuration with the smallest residual found.

    Example:
        >>> from projik.model.robot import load_robot
        >>> robot = load_robot("panda")
        >>> goal = robot.ee_pose([0.3, -0.5, 0.2, -2.0, 0.1, 1.6, 0.7])
        >>> solve_ik(robot, goal).success
        True
    """
    solver = IKSolver(robot, position_tolerance=position_tolerance,
                      orientation_tolerance=orientation_tolerance, timeout=timeout,
                      max_iterations=max_iterations, max_restarts=max_restarts,
                      objective=objective, warm_start=warm_start)
    return solver.solve(target, seed, random_state)


__all__ = ["IKSolution", "IKSolver", "pose_arrays", "solve_ik"]
