"""What a solve needs of a robot, and the table of stored starts near a target.

:class:`Chain` holds what the single-pose solver (:mod:`projik.solve.ik`) reads of a robot,
computed once per robot (:func:`chain_of`): its model and data, the live views of the
end-effector placement, the joint limits as arrays and floats, the sampling ranges of the
random restarts and the work arrays of one attempt's step (:mod:`projik.solve.attempt`).

:class:`StartTable` is the table of :data:`TABLE_SIZE` configurations drawn within the limits
and their poses, grouped into clusters of nearby poses (k-means) so that the nearest stored
poses to a target are found in two small products: the first attempt starts from the best
stored configuration when it is nearer the target than the seed, the restarts from the
following ones.
"""

from __future__ import annotations

import math
import operator
import struct
import weakref

import numpy as np
import pinocchio as pin

from ..model.robot import Robot
from .closedform import ClosedForm
from .pinv import DampedWork

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED

#: A joint limit at or beyond this magnitude [rad or m] counts as no limit.
UNBOUNDED = 1e10
#: Stored configurations and poses to start from (see :class:`StartTable`).
TABLE_SIZE = 40000
#: Weight :math:`w` [m/rad] of the rotation in the nearness of two poses, features ``(p, w R)``.
TABLE_ROTATION_WEIGHT = 0.2
# Tuning of the table, chosen on random reachable poses of the Panda, the UR5 and cobot7.
_TABLE_MANIPULABILITY = 0.05  # [m^2] bonus of the most manipulable stored start (_start_bias)
_TABLE_MARGIN = 0.02  # [m^2] bonus of the stored start farthest inside the ranges
_TABLE_KMEANS_ROUNDS = 8  # rounds of k-means that group them (see _Index)
_TABLE_CLUSTER_SIZE = 800  # ... into clusters of about this many
_TABLE_SEED = 20261215  # random seed of that table


_UNSET = object()  # a closed form not looked for yet


class Chain:
    """What a solve needs of a robot, computed once per robot (see :func:`chain_of`).

    It is the one place that reads the robot's Pinocchio data for a solve (the live views of
    the end-effector placement below); the solver reads them through it.

    Attributes:
        model, data, frame_id: The robot's Pinocchio model and data, and the end-effector
            frame id (each pass of ``pinocchio.computeFrameJacobian`` on ``data`` updates the
            placement read through the views below).
        translation: Live view of the end-effector position [m] in ``data``, (3,).
        rotation: Live view of its rotation matrix, (3, 3).
        rotation_columns: Live view of the rotation column by column (Eigen's storage
            order), (9,).
        lower, upper: Joint limits [rad or m]; :math:`\\mp\\infty` for an unbounded side
            (at or beyond :data:`UNBOUNDED`). lower_list, upper_list: The same as floats.
        bounded: Whether some joint has a finite limit. fully_bounded: Whether all have.
        sample_low, sample_span: The ranges of the random restarts [rad or m] (``[-pi, pi]``
            for an unbounded joint, within :math:`2\\pi` of a one-sided limit).
        middle: The middle of those ranges [rad or m]. n: Number of joints.
    """

    __slots__ = ("model", "data", "frame_id", "translation", "rotation", "rotation_columns",
                 "lower", "upper", "lower_list", "upper_list", "bounded",
                 "fully_bounded", "sample_low", "sample_span", "middle", "n", "_starts", "_work",
                 "_closed", "__weakref__")

    def __init__(self, robot: Robot):
        model = robot.model
        self.model, self.data, self.frame_id = model, robot.data, robot.ee_frame_id
        # live views of the end-effector placement in the data, updated by each pass (R
        # column by column too, Eigen's storage order: no copy per read)
        placement = robot.data.oMf[robot.ee_frame_id]
        self.translation, self.rotation = placement.translation, placement.rotation
        self.rotation_columns = placement.rotation.T.reshape(9)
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
        self._closed = _UNSET

    def work(self, pose: bool, w2: float) -> DampedWork:
        """The work arrays of one attempt's damped step (:class:`DampedWork`), made once per
        task and rotation weight ``w2`` [m^2/rad^2] (attempts do not nest): m = 6 (pose) or
        3 (position) rows, the diagonal :math:`D = W_e^{-1}` = (1, 1, 1, 1/w2, 1/w2, 1/w2)
        of the task weight."""
        key = (pose, w2)
        work = self._work.get(key)
        if work is None:
            m = 6 if pose else 3
            work = self._work[key] = DampedWork(
                m, (1.0, 1.0, 1.0, 1.0 / w2, 1.0 / w2, 1.0 / w2)[:m])
        return work

    def starts(self) -> StartTable:
        """The table of stored configurations, made on first use."""
        if self._starts is None:
            self._starts = StartTable(self, TABLE_SIZE)
        return self._starts

    def closed_form(self) -> ClosedForm | None:
        """The arm's closed-form solutions (:class:`~projik.solve.closedform.ClosedForm`),
        looked for on first use (a few milliseconds), or ``None`` when it has none."""
        if self._closed is _UNSET:
            self._closed = ClosedForm.of(self.model, self.frame_id, self.lower, self.upper,
                                         self.sample_low, self.sample_span)
        return self._closed

    def use_closed_form(self, closed: ClosedForm | None) -> None:
        """Take ``closed`` as the arm's closed form from now on (``None``: search without
        one, as on an arm that has none)."""
        self._closed = closed

    def use_starts(self, table: StartTable) -> None:
        """Take ``table``, a :class:`StartTable` made for this same model (e.g. saved in a
        file and read back), as the table of stored configurations from now on."""
        self._starts = table



class _Index:
    """Stored configurations grouped by the nearness of their poses' features, to find the
    nearest ones to a target in a few small products instead of a pass over the table.

    The features (see :class:`StartTable`) are clustered by a few rounds of k-means (Lloyd's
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


def _start_bias(jac: np.ndarray, q: np.ndarray, chain: Chain) -> np.ndarray:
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
    w = TABLE_ROTATION_WEIGHT
    for r in range(3):
        layout[r, 4 * r + 3] = 1.0
        for c in range(3):
            layout[3 + 3 * r + c, 4 * r + c] = w
    layout[12, 15] = 1.0
    return layout


_PACK_POSE = struct.Struct("16f").pack
_PACK_POSITION = struct.Struct("4f").pack


def pose_vector(position, rotation) -> np.ndarray:
    """A pose target's vector ``(R row 0, p_x, R row 1, p_y, R row 2, p_z, 0, 0, 0, 1)`` in
    float32 (see :func:`_pose_layout`; packed by struct, several times cheaper than
    ``np.array(..., dtype=np.float32)``)."""
    x, y, z = position.tolist()
    (a, b, c), (d, e, f), (g, h, i) = rotation.tolist()
    return np.frombuffer(_PACK_POSE(a, b, c, x, d, e, f, y, g, h, i, z, 0.0, 0.0, 0.0, 1.0),
                         dtype=np.float32)


def position_vector(position) -> np.ndarray:
    """A position target's vector ``(p, 1)`` in float32."""
    x, y, z = position.tolist()
    return np.frombuffer(_PACK_POSITION(x, y, z, 1.0), dtype=np.float32)


class StartTable:
    """Configurations drawn uniformly within the limits (from a fixed random seed, so every
    process makes the same table) and their end-effector poses, to start attempts near a
    target: the first attempt from the stored configuration whose pose is nearest the target,
    when it is nearer than the seed's; the restarts from the following nearest ones.

    Nearness is the distance between the features ``(p, w R)`` [m] (``w`` =
    :data:`TABLE_ROTATION_WEIGHT` [m/rad]) for a pose target, with the bonus of
    :func:`_start_bias` for the more manipulable configurations, and between the positions
    ``p`` for a position target, looked up through an :class:`_Index` of each: the nearest
    cluster of stored poses, then the best poses in it, best first; when a cluster is used
    up, the next nearest cluster. A lookup costs two products of a few hundred float32 numbers.

    Args:
        chain: The robot's :class:`Chain`. size: Number of stored configurations.

    Attributes:
        pose_index, position_index: The clustered tables of the pose and of the position
            features (their ``q``, ``features``, ``centres``, ``offsets`` and ``blocks``).
        model, data, frame, placement: The robot's model, the table's own data, the
            end-effector frame id and its placement in that data.
    """

    __slots__ = ("pose_index", "position_index", "model", "data", "frame", "placement",
                 "_target", "_index", "_centre_scores", "_block_start", "_block_scores",
                 "_g", "_seed_key", "_seed_cache")

    def __init__(self, chain: Chain, size: int):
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
                               TABLE_ROTATION_WEIGHT * self.placement.rotation.ravel()))

    def _features(self, q) -> np.ndarray:
        pin.framesForwardKinematics(self.model, self.data, q)
        return self._placement_features()

    def _score(self, position, rotation, v=None):
        """Score the centres and the nearest cluster for this target (larger is nearer);
        returns the cluster's scores. ``v``: the target's vector, if the caller has it."""
        if rotation is None:
            index = self.position_index
            if v is None:
                v = position_vector(position)
        else:
            index = self.pose_index
            if v is None:
                v = pose_vector(position, rotation)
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


def chain_of(robot: Robot) -> Chain:
    """The :class:`Chain` of ``robot``, made on first use and kept while the robot lives (made
    again when its model was replaced)."""
    chain = _CHAINS.get(robot)
    if chain is None or chain.model is not robot.model:
        chain = _CHAINS[robot] = Chain(robot)
    return chain


__all__ = ["TABLE_ROTATION_WEIGHT", "TABLE_SIZE", "UNBOUNDED", "Chain", "StartTable", "chain_of",
           "pose_vector", "position_vector"]
