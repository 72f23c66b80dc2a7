"""Many IK solves at once, on one process, several (loky) or a Ray cluster.

:func:`solve_many` solves a list of targets and returns the :class:`~projik.solve.ik.IKSolution`
of each, in the order of the targets, whatever the number of workers; :func:`solve_chunks`
hands them back chunk by chunk, in order, as they are solved (to write them as they come).
Pinocchio objects do not travel well between processes, so the robot is given as a *spec*
that each worker loads itself: a bundled robot name (``"cobot7"``, ``"panda"``, ``"ur5"``), a
robot file (``.toml``), a ``(urdf_path, ee)`` pair, a dict of
:func:`~projik.model.loading.load_robot` arguments, or any picklable zero-argument callable that
returns a :class:`~projik.model.robot.Robot` (e.g. a ``functools.partial`` or a module-level
function): whatever :func:`~projik.model.loading.load_robot` resolves.

Each process loads the robot and builds its solver (and the solver's table of stored starts)
once, on its first chunk, and keeps them for the chunks that follow, of this batch and of the
next ones with the same spec and options (:func:`process_robot`); the pool of worker
processes is kept between batches as well.

Backends: ``"processes"`` (the default: worker processes forked from this one on Linux, where
they start in a few milliseconds with what this process has loaded, the robot, its solver
and its table of stored starts, instead of each starting an interpreter and loading them;
elsewhere, or when this process runs Ray, loky's), ``"loky"`` (joblib's process pool, each
worker a fresh interpreter) and ``"ray"`` (Ray tasks, the optional ``ray``
extra: ``pip install "projik[ray]"``; it uses the cluster that ``ray.init`` connected to, or
starts one as ``ray.init()`` does, which reads ``RAY_ADDRESS``; from a thread other than the
main one, Ray must have been started first). Forked workers inherit this process's open
files as well: :func:`start_workers` starts them early, before a file is opened that
they should not hold.

A chunk whose worker is lost (the process killed or crashed) or that raises is solved again
once, alone on a fresh worker, and the chunks already solved are kept; a chunk that fails a
second time is given up, the others are solved, and :func:`solve_many` raises a
:class:`~projik.errors.BatchError` with the indices of its targets and every other result.

The targets and seeds travel to the workers as arrays, and each chunk comes back as one
:class:`SolutionBlock` (arrays, the solution objects made from them by the caller, on
first access): the calling process spends a few microseconds per solve.

Each target gets its own random state for the restarts, derived from ``random_state`` and
its index, so a batch gives the same results on 1, 2 or 20 workers, and after a retry (as
long as no solve is cut short by its time budget).
"""

from __future__ import annotations

import atexit
import hashlib
import inspect
import math
import os
import pickle
import signal
import sys
import threading
import weakref
from collections import deque
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, wait
from pathlib import Path
from typing import NamedTuple

import numpy as np
import pinocchio as pin

from ..errors import BatchError, DimensionError, InvalidParameter, ProjikError, WorkerLost
from ..model.collision import CollisionPairs
from ..model.loading import CACHE_VARIABLE, cache_folder, load_robot
from ..model.robot import Robot
from ..paths.targets import POSITION_BOUND, ROTATION_TOLERANCE, bounded_vector, real_array
from . import starts
from .ik import IKSolution, IKSolver, pose_arrays

#: The backends :func:`solve_many` runs on besides one process (the first is the default).
BACKENDS = ("processes", "loky", "ray")
#: Largest default chunk [targets]: a chunk costs a few milliseconds of transport, a
#: thousand solves a few hundred.
CHUNK_MAX = 1024
#: Solvers kept per process (by robot spec and options).
_SOLVERS_KEPT = 4
#: How often [s] a wait for the workers wakes up (so that a signal is handled at once).
_POLL = 0.2
#: Longest wait [s] for the other chunks of a pool that broke to be failed with it.
_BROKEN_WAIT = 30.0


_PROCESS_ROBOTS: dict[bytes, Robot] = {}
_TABLES_READY: weakref.WeakSet = weakref.WeakSet()
_PROCESS_SOLVERS: dict[bytes, IKSolver] = {}


def process_robot(spec, *, geometry: bool = True) -> Robot:
    """The robot of ``spec`` in this process, loaded on first use and kept (the one that
    the batches of this process solve with, in it: loading it here first saves a load);
    loaded again when a file it names has changed.

    Args:
        spec: A robot spec (see the module docstring), or a Robot (returned as it is).
        geometry: ``False``: the robot without its meshes, enough to solve without
            collision pairs, and loaded in a few hundredths of a second instead of about
            a second (:func:`~projik.model.loading.load_robot`'s ``geometry``; a spec that
            is a factory loads as it does). The robot of ``geometry=True``, when this
            process has it already, serves both.

    Raises:
        UnknownRobot, RobotFileError, InvalidParameter: as
            :func:`~projik.model.loading.load_robot`.
    """
    if isinstance(spec, Robot):
        return spec
    try:
        stamps = _file_stamps(spec)
        full = pickle.dumps((spec, stamps, True))
        key = full if geometry else pickle.dumps((spec, stamps, False))
    except Exception:  # noqa: BLE001 - an unpicklable spec is loaded each time
        return load_robot(spec if geometry else _without_meshes(spec))
    robot = _PROCESS_ROBOTS.get(full) or _PROCESS_ROBOTS.get(key)
    if robot is None:
        robot = _PROCESS_ROBOTS[key] = load_robot(spec if geometry else _without_meshes(spec))
    return robot


def _without_meshes(spec):
    """``spec`` as :func:`~projik.model.loading.load_robot` arguments that skip the meshes,
    when it is a name, a file, a (file, ee) pair or a dict without ``geometry``; a factory
    as it is."""
    if isinstance(spec, dict):
        return spec if "geometry" in spec else {**spec, "geometry": False}
    if isinstance(spec, (str, os.PathLike)):
        return {"spec": spec, "geometry": False}
    if isinstance(spec, (tuple, list)) and len(spec) == 2:
        return {"spec": spec[0], "ee": spec[1], "geometry": False}
    return spec


def _file_stamps(spec) -> list:
    """(path, modification time [ns], size [bytes]) of each existing file ``spec`` names."""
    names = list(spec.values()) if isinstance(spec, dict) else \
        list(spec) if isinstance(spec, (tuple, list)) else [spec]
    stamps = []
    for name in names:
        if isinstance(name, (str, os.PathLike)) and os.path.isfile(name):
            st = os.stat(name)
            stamps.append((os.fspath(name), st.st_mtime_ns, st.st_size))
    return stamps


def _process_solver(spec, options: dict) -> IKSolver:
    """The solver of ``spec`` with ``options`` in this process, made on first use and kept
    (its table of stored starts with it, read from :func:`table_folder` when saved there)."""
    if isinstance(spec, Robot):
        _ready_table(spec, options)
        return IKSolver(spec, **options)
    try:
        scene = getattr(options.get("collisions"), "scene", None)
        key = pickle.dumps((spec, _file_stamps(spec), sorted(options.items()),
                            _file_stamps(scene) if isinstance(scene, (str, Path)) else None))
    except Exception:  # noqa: BLE001 - an unpicklable option: a solver for this chunk
        return IKSolver(process_robot(spec, geometry=_needs_meshes(options)), **options)
    solver = _PROCESS_SOLVERS.get(key)
    if solver is None:
        if len(_PROCESS_SOLVERS) >= _SOLVERS_KEPT:
            del _PROCESS_SOLVERS[next(iter(_PROCESS_SOLVERS))]
        robot = process_robot(spec, geometry=_needs_meshes(options))
        _ready_table(robot, options)
        solver = _PROCESS_SOLVERS[key] = IKSolver(robot, **options)
    return solver


def _needs_meshes(options: dict) -> bool:
    """Whether a solver with ``options`` needs the robot's meshes (to check collisions)."""
    return options.get("collisions") is not None


def table_folder() -> Path | None:
    """The folder where batches save the tables of stored starts they build, and read them
    back (a read takes a few hundredths of a second, a build 0.5-1 s per process): the
    variable ``PROJIK_CACHE``, else ``$XDG_CACHE_HOME/projik``, else ``~/.cache/projik``;
    ``None`` (build every time) when ``PROJIK_CACHE`` is ``off``. A table's file is named
    by a digest of the robot's model and of the code that builds it, so another robot or
    another version builds its own."""
    return cache_folder()


def _ready_table(robot: Robot, options: dict) -> None:
    """Give ``robot`` its saved table of stored starts, or build it and save it (once per
    robot in this process; nothing when the solver has no warm start)."""
    if not options.get("warm_start", True) or robot in _TABLES_READY:
        return
    _TABLES_READY.add(robot)
    folder = table_folder()
    if folder is None:
        return
    chain = starts.chain_of(robot)
    digest = hashlib.sha256(pickle.dumps((robot.model, robot.ee_frame_id, starts.TABLE_SIZE)))
    digest.update(Path(starts.__file__).read_bytes())
    path = folder / f"starts-{digest.hexdigest()[:24]}.pickle"
    try:
        table = pickle.loads(path.read_bytes())
        if isinstance(table, starts.StartTable):
            chain.use_starts(table)
            return
    except Exception:  # noqa: BLE001 - missing or unreadable: built below
        pass
    data = pickle.dumps(chain.starts(), protocol=pickle.HIGHEST_PROTOCOL)
    try:
        folder.mkdir(parents=True, exist_ok=True)
        part = path.with_name(f"{path.name}.{os.getpid()}.part")
        part.write_bytes(data)
        os.replace(part, path)
    except OSError:  # a folder that cannot be written: the table is not saved
        pass


#: The values of :attr:`~projik.solve.ik.IKSolution.status`, by their code in a
#: :class:`SolutionBlock`.
STATUSES = ("solved", "not solved", "in collision")
_STATUS_CODES = {name: code for code, name in enumerate(STATUSES)}


class SolutionBlock(Sequence):
    """The solutions of one chunk, packed: one array per figure, the sequence of their
    :class:`~projik.solve.ik.IKSolution` made on first access (all at once). What a worker
    sends back and the caller writes out without making a solution object per target.

    Attributes:
        q: Configurations [rad], (k, n).
        success: (k,) bool. status: (k,) codes into :data:`STATUSES`.
        position_error: [m], (k,). orientation_error: [rad], (k,), NaN for a position
            target (``None`` in its solution).
        iterations, restarts: (k,) integers. time_s: Wall time of each solve [s], (k,).
        distance: Smallest distance [m] over the collision pairs, (k,), NaN without pairs.
        messages: What happened in each solve, in words (k strings).
        pairs: The closest pair of each solve (``None`` each without pairs), or ``None``
            when no solve of the chunk has one.
        text: What the batch's ``chunk_text`` made of the chunk where it was solved
            (:func:`solve_chunks`), else ``None``.
    """

    __slots__ = ("q", "success", "status", "position_error", "orientation_error",
                 "iterations", "restarts", "time_s", "distance", "messages", "pairs",
                 "text", "_solutions")

    def __init__(self, q, success, status, position_error, orientation_error, iterations,
                 restarts, time_s, distance, messages, pairs=None, text=None):
        self.q, self.success, self.status = q, success, status
        self.position_error, self.orientation_error = position_error, orientation_error
        self.iterations, self.restarts, self.time_s = iterations, restarts, time_s
        self.distance, self.messages, self.pairs = distance, list(messages), pairs
        self.text, self._solutions = text, None

    @classmethod
    def of(cls, solutions: list[IKSolution]) -> SolutionBlock:
        """The block of ``solutions`` (at least one), which it keeps as its sequence."""
        nan = math.nan
        rows = [(s.success, _STATUS_CODES[s.status], s.position_error,
                 nan if s.orientation_error is None else s.orientation_error, s.iterations,
                 s.restarts, s.time_s, nan if s.distance is None else s.distance)
                for s in solutions]
        success, status, pe, oe, iterations, restarts, time_s, distance = zip(*rows,
                                                                              strict=True)
        pairs = [s.pair for s in solutions]
        block = cls(np.array([s.q for s in solutions]), np.array(success, dtype=bool),
                    np.array(status, dtype=np.int8), np.array(pe), np.array(oe),
                    np.array(iterations, dtype=np.int64), np.array(restarts, dtype=np.int64),
                    np.array(time_s), np.array(distance), [s.message for s in solutions],
                    pairs if any(pair is not None for pair in pairs) else None)
        block._solutions = list(solutions)
        return block

    def __reduce__(self):  # the arrays travel, not the solution objects
        return (SolutionBlock, (self.q, self.success, self.status, self.position_error,
                                self.orientation_error, self.iterations, self.restarts,
                                self.time_s, self.distance, self.messages, self.pairs,
                                self.text))

    def __len__(self) -> int:
        return len(self.messages)

    def __getitem__(self, index):
        return self.to_list()[index]

    def __iter__(self):
        return iter(self.to_list())

    def to_list(self) -> list[IKSolution]:
        """The solutions, in order (made once, then the same objects)."""
        if self._solutions is None:
            self._solutions = self._made()
        return self._solutions

    def _made(self) -> list[IKSolution]:
        oe = self.orientation_error.tolist()
        if np.isnan(self.orientation_error).any():
            oe = [None if v != v else v for v in oe]
        distance = [None if v != v else v for v in self.distance.tolist()]
        pairs = self.pairs if self.pairs is not None else [None] * len(self)
        status = [STATUSES[c] for c in self.status.tolist()]
        return [IKSolution(*row) for row in zip(
            self.q, self.success.tolist(), self.position_error.tolist(), oe,
            self.iterations.tolist(), self.restarts.tolist(), self.time_s.tolist(),
            self.messages, status, distance, pairs, strict=True)]


class ChunkResult(NamedTuple):
    """One chunk of a batch, as :func:`solve_chunks` hands it back.

    Attributes:
        first: Index of its first target (counted from ``first_index``).
        count: Number of its targets.
        solutions: Their solutions, in order (a :class:`SolutionBlock`: a sequence of
            :class:`~projik.solve.ik.IKSolution`, and its figures as arrays); ``None``
            when the chunk failed twice.
        error: What ended it the second time (``None`` when solved).
        retried_after: What ended its first attempt when it was solved again (a lost
            worker or node, ``None`` when the first attempt succeeded).
    """

    first: int
    count: int
    solutions: SolutionBlock | None
    error: str | None
    retried_after: str | None = None


_LAST_ROW = np.array([0.0, 0.0, 0.0, 1.0])


def _packed_targets(targets, first_index: int) -> tuple[np.ndarray, np.ndarray]:
    """The targets as ``(H, posed)``: their homogeneous matrices (N, 4, 4) (the identity
    rotation for a position target) and which have a rotation (N,), validated as
    :func:`~projik.solve.ik.pose_arrays` validates one; the error of a bad one names its
    index (``first_index`` for the first). An array of matrices (N, 4, 4) or of
    positions (N, 3), and a list of ``pinocchio.SE3``, are checked all at once."""
    arr = targets if isinstance(targets, np.ndarray) and targets.dtype.kind in "iuf" \
        else None
    if arr is None and len(targets) and all(isinstance(t, pin.SE3) for t in targets):
        arr = np.array([t.homogeneous for t in targets])
    if arr is not None and arr.ndim == 3 and arr.shape[1:] == (4, 4) \
            and _placements(arr.astype(float, copy=False)):
        return np.array(arr, dtype=float), np.ones(len(arr), dtype=bool)
    if arr is not None and arr.ndim == 2 and arr.shape[1] == 3 and np.isfinite(arr).all() \
            and not (np.abs(arr) > POSITION_BOUND).any():
        H = np.tile(np.eye(4), (len(arr), 1, 1))
        H[:, :3, 3] = arr
        return H, np.zeros(len(arr), dtype=bool)
    H = np.tile(np.eye(4), (len(targets), 1, 1))
    posed = np.zeros(len(targets), dtype=bool)
    for i, target in enumerate(targets):  # one by one: the first bad one's own message
        try:
            position, rotation = pose_arrays(target)
        except ProjikError as exc:
            raise InvalidParameter(f"target {first_index + i}: {exc}") from None
        H[i, :3, 3] = position
        if rotation is not None:
            H[i, :3, :3], posed[i] = rotation, True
    return H, posed


def _placements(H: np.ndarray) -> bool:
    """Whether every matrix of ``H`` (N, 4, 4) passes
    :func:`~projik.solve.ik.check_homogeneous` (the same tests, on whole columns)."""
    if not (np.isfinite(H).all() and (H[:, 3, :] == _LAST_ROW).all()
            and not (np.abs(H[:, :3, 3]) > POSITION_BOUND).any()):
        return False
    (a, b, c), (d, e, f), (g, h, i) = (H[:, r, :3].T for r in range(3))
    gram = np.stack((a * a + d * d + g * g - 1.0, b * b + e * e + h * h - 1.0,
                     c * c + f * f + i * i - 1.0, a * b + d * e + g * h,
                     a * c + d * f + g * i, b * c + e * f + h * i))
    det = a * (e * i - f * h) - b * (d * i - f * g) + c * (d * h - e * g)
    return bool((np.abs(gram).max(axis=0) <= ROTATION_TOLERANCE).all() and (det > 0.0).all())


def _packed_seeds(seeds, count: int, n: int, first_index: int) -> np.ndarray | None:
    """``seeds`` checked: ``None`` (the nominal posture), one configuration (n,) [rad] for
    every target, or one per target (count, n); the error of a bad row names its index."""
    if seeds is None:
        return None
    try:
        arr = real_array(seeds, "seeds", f"one configuration or one per target ({count})")
    except InvalidParameter:
        if not isinstance(seeds, (list, tuple)):  # a ragged list: each row checked below
            raise
        arr = None
    if arr is not None and arr.ndim == 1:
        return _seed(arr, "seeds", n)
    if arr is not None and arr.ndim != 2:
        raise DimensionError(f"seeds must be one configuration or one per target ({count}), "
                             f"got shape {arr.shape}")
    if len(seeds if arr is None else arr) != count:
        raise DimensionError(f"seeds must be one configuration or one per target ({count}), "
                             f"got {len(seeds if arr is None else arr)} rows")
    if arr is not None and arr.shape[1] == n and np.isfinite(arr).all() \
            and not (np.abs(arr) > POSITION_BOUND).any():
        return arr
    rows = list(seeds) if arr is None else list(arr)
    return np.array([_seed(row, f"seed {first_index + i}", n) for i, row in enumerate(rows)])


def _seed(row, name: str, n: int) -> np.ndarray:
    """One seed [rad], (n,), finite, within the bound."""
    v = real_array(row, name, f"{n} joint positions [rad]").reshape(-1)
    if v.shape != (n,):
        raise DimensionError(f"{name} has {v.size} values, the robot has {n} joints")
    return bounded_vector(v, n, name, "[rad]", POSITION_BOUND)


def _check_batch(random_state, chunk_size, first_index, progress, options: dict) -> None:
    """Refuse, before any solve, the arguments of :func:`solve_many` that would only fail
    in a worker."""
    for name, value, least in (("random_state", random_state, 0),
                               ("chunk_size", chunk_size, 1), ("first_index", first_index, 0)):
        if value is None and name != "first_index":
            continue
        if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)) \
                or value < least:
            what = "a non-negative" if least == 0 else "a positive"
            none = " or None" if name != "first_index" else ""
            raise InvalidParameter(f"{name} must be {what} integer{none}, got {value!r}")
    if progress is not None and not callable(progress):
        raise InvalidParameter(f"progress must be callable or None, got {progress!r}")
    known = set(inspect.signature(IKSolver).parameters) - {"robot"}
    unknown = sorted(set(options) - known)
    if unknown:
        raise InvalidParameter(f"unknown solver option{'s' if len(unknown) > 1 else ''} "
                               f"{', '.join(unknown)}; choose from {', '.join(sorted(known))}")


def _solve_chunk(spec, H: np.ndarray, posed: np.ndarray, seeds: np.ndarray | None,
                 options: dict, start: int, random_state, text=None) -> SolutionBlock:
    """Solve the targets ``H`` (k, 4, 4) (``posed``: with their rotation) from ``seeds``
    (``None``, one (n,) or one per target (k, n)) in this process; target ``start + i``
    uses the random state ``(random_state, start + i)``; the block's ``text`` is
    ``text(start, H, posed, block)`` (when given)."""
    solve = _process_solver(spec, options).solve_arrays
    one = seeds is None or seeds.ndim == 1
    out = []
    for i, (h, with_rotation) in enumerate(zip(H, posed.tolist(), strict=True)):
        seed = seeds if one else seeds[i]
        state = _child_state(random_state, start + i)
        if with_rotation:
            out.append(solve(h[:3, 3], h[:3, :3], seed, state, homogeneous=h))
        else:
            out.append(solve(h[:3, 3], None, seed, state))
    block = SolutionBlock.of(out)
    if text is not None:
        block.text = text(start, H, posed, block)
    return block


def _child_state(random_state, index: int):
    if random_state is None:
        return None
    return (int(random_state), int(index))


def solve_many(robot, targets: Sequence, seeds=None, *, workers: int = 1,
               backend: str = "processes", chunk_size: int | None = None, random_state: int = 0,
               first_index: int = 0, progress: Callable[[int, int], None] | None = None,
               **solver_options) -> list[IKSolution]:
    """Solve every target; the solutions come back in the order of ``targets``.

    Args:
        robot: A robot spec (see the module docstring); a :class:`~projik.model.robot.Robot`
            instance only with ``workers=1``.
        targets: Targets as :func:`~projik.solve.ik.solve_ik` takes them; an array of (N, 4, 4)
            matrices or (N, 3) positions [m], or a list of ``pinocchio.SE3``, is checked at once.
        seeds: ``None`` (each robot's nominal posture), one configuration [rad] for all,
            or one per target, shape (len(targets), n).
        workers: Number of processes (1: in this process, no pool).
        backend: ``"processes"`` (forked on Linux: :func:`forks`), ``"loky"`` or ``"ray"``.
        chunk_size: Targets per task (default: about four tasks per worker, at most
            :data:`CHUNK_MAX`; 256 on one process).
        random_state: Base of the per-target random states (``None``: fresh entropy):
            target ``i`` restarts from ``numpy.random.default_rng((random_state,
            first_index + i))``.
        first_index: Index of the first target in a longer batch solved piece by piece.
        progress: Called as ``progress(done, total)`` after each finished chunk.
        **solver_options: Options of :class:`~projik.solve.ik.IKSolver` (tolerances, timeout,
            budgets, objective, ``collisions`` and ``clearance``: with several workers,
            the collisions as a :class:`~projik.model.collision.CollisionSpec`, whose pairs
            each process builds once).

    Raises:
        InvalidParameter: for a bad worker count, backend, chunk size, random state (an
            integer is needed to derive the per-target states), solver option or robot
            spec, a Robot instance (or collision pairs that are not a CollisionSpec) with
            several workers, or a bad target or seed (its
            index in the message: ``target 17: ...``, ``seed 3 ...``); for Ray not
            installed, or not started and called from a thread other than the main one.
        DimensionError: for seeds of the wrong shape.
        BatchError: some chunk failed twice (its worker lost, or it raised); its
            ``failed`` are the indices of its targets, its ``results`` every solution
            (``None`` for those).

    Everything is checked before the first solve, and before any worker starts.
    """
    if progress is not None and not callable(progress):
        raise InvalidParameter(f"progress must be callable or None, got {progress!r}")
    chunks = solve_chunks(robot, targets, seeds, workers=workers, backend=backend,
                          chunk_size=chunk_size, random_state=random_state,
                          first_index=first_index, **solver_options)
    results: list[IKSolution | None] = []
    failed, causes = [], []
    for chunk in chunks:
        if chunk.solutions is None:
            failed += range(chunk.first, chunk.first + chunk.count)
            causes.append(chunk.error)
            results += [None] * chunk.count
        else:
            results += chunk.solutions.to_list()
        if progress is not None:
            progress(len(results), len(targets))
    if failed:
        raise BatchError(failed, results, causes)
    return results


def solve_chunks(robot, targets: Sequence, seeds=None, *, workers: int = 1,
                 backend: str = "processes", chunk_size: int | None = None,
                 random_state: int = 0, first_index: int = 0, chunk_text=None,
                 **solver_options) -> Iterator[ChunkResult]:
    """The targets solved chunk by chunk: an iterator of :class:`ChunkResult`, in the order
    of the targets, each as soon as it and those before it are solved (a chunk that failed
    twice comes in its place with ``solutions=None``). The arguments are those of
    :func:`solve_many`, and are all checked by this call, before any worker starts; the
    solving starts with the iteration. ``chunk_text``: a picklable function (at module
    level) called as ``chunk_text(first, H, posed, block)`` on each solved chunk, where it
    is solved (the first target's index, the targets' (k, 4, 4) matrices, which have a
    rotation (k,), its :class:`SolutionBlock`): the block's ``text`` (to write a chunk's
    lines on the workers). Ending the iteration early cancels the chunks not
    started; an exception in it (a ``KeyboardInterrupt``) also stops the workers."""
    if isinstance(workers, bool) or not isinstance(workers, (int, np.integer)) or workers < 1:
        raise InvalidParameter(f"workers must be a positive integer, got {workers!r}")
    if backend not in BACKENDS:
        raise InvalidParameter(f"unknown backend {backend!r}; choose one of "
                               f"{', '.join(BACKENDS)}")
    _check_batch(random_state, chunk_size, first_index, None, solver_options)
    if workers > 1:
        _check_spec(robot)
        if isinstance(solver_options.get("collisions"), CollisionPairs):
            raise InvalidParameter("with several workers, give the collision pairs as a "
                                   "CollisionSpec (projik.model.collision) so that each "
                                   "worker builds its own")
    robot_obj = process_robot(robot, geometry=_needs_meshes(solver_options))
    H, posed = _packed_targets(targets, first_index)
    total = len(H)
    seeds = _packed_seeds(seeds, total, robot_obj.dof, first_index)
    # the options checked without the table of stored starts, which the workers build
    IKSolver(robot_obj, **{**solver_options, "warm_start": False})
    if workers == 1:
        size = chunk_size or max(1, min(total, 256))
    else:
        size = chunk_size or max(1, min(CHUNK_MAX, math.ceil(total / (4 * workers))))
    tasks = [(first_index + s, (H[s:s + size], posed[s:s + size],
                                seeds if seeds is None or seeds.ndim == 1 else seeds[s:s + size]))
             for s in range(0, total, size)]
    if workers == 1:
        return (ChunkResult(first, len(part[0]), _solve_chunk(
            robot_obj, *part, solver_options, first, random_state, chunk_text), None)
                for first, part in tasks)
    return _scheduled(_pool(backend, workers, robot, solver_options), robot, tasks,
                      (solver_options, random_state, chunk_text), 2 * workers)


def _pool(backend: str, workers: int, spec, options: dict):
    """The pool of ``backend`` for ``workers`` processes solving ``spec`` with ``options``."""
    if backend == "ray":
        return _RayPool(_ray_module())
    if backend == "processes" and forks():
        return _ForkPool.shared(workers, spec, options)
    return _LokyPool(workers)


def forks() -> bool:
    """Whether the ``"processes"`` backend forks its workers from this process: on Linux,
    unless this process runs Ray (whose threads a fork does not carry); else it uses
    loky's workers, each a fresh interpreter."""
    if not sys.platform.startswith("linux") or not hasattr(os, "fork"):
        return False
    ray = sys.modules.get("ray")
    return not (ray is not None and getattr(ray, "is_initialized", bool)())


def start_workers(robot, workers: int, *, backend: str = "processes",
                  **solver_options) -> None:
    """Start the workers of the batches that follow now: with the ``"processes"`` backend
    on Linux (:func:`forks`), this process loads ``robot`` and builds its solver (and the
    table of stored starts) with ``solver_options``, then forks ``workers`` processes that
    start with them. Call it before opening a file the workers should not hold (a
    lock); a batch starts its workers itself otherwise. Nothing for one worker or another
    backend (their workers start with the first batch).

    Raises:
        InvalidParameter: a robot spec that cannot be sent to worker processes.
    """
    if workers > 1 and backend == "processes" and forks():
        _check_spec(robot)
        _ForkPool.shared(workers, robot, solver_options).start()


def _check_spec(robot) -> None:
    """Refuse a robot spec that worker processes cannot receive."""
    if isinstance(robot, Robot):
        raise InvalidParameter("with several workers, give the robot as a spec (a name, a "
                               "file, a (urdf, ee) pair or a picklable factory) so that "
                               "each worker loads its own")
    try:
        pickle.dumps(robot)
    except Exception as exc:  # noqa: BLE001 - any pickling failure means the same thing
        raise InvalidParameter(f"the robot spec {robot!r} cannot be sent to worker processes "
                               f"({exc}); use a name, a file or a module-level factory") from None


class _LokyPool:
    """joblib's loky pool of ``workers`` processes (the one kept between batches), started
    on the first chunk; a lost worker breaks it, and :meth:`renew` starts a fresh one."""

    def __init__(self, workers: int):
        self.workers, self.executor = workers, None

    def submit(self, *args) -> Future:
        if self.executor is None:
            self.renew()
        return self.executor.submit(_solve_chunk, *args)

    def wait(self, futures, timeout: float) -> set:
        """The ``futures`` done, after waiting up to ``timeout`` [s] for one."""
        return wait(futures, timeout=timeout, return_when=FIRST_COMPLETED)[0]

    def renew(self) -> None:
        # imported when workers are asked for: most runs need none
        from joblib.externals.loky import get_reusable_executor

        self.executor = get_reusable_executor(max_workers=self.workers)

    def stop(self, running) -> None:
        """Stop the workers (the pool fails the ``running`` futures itself)."""
        if self.executor is not None:
            self.executor.shutdown(wait=False, kill_workers=True)


class _Worker(NamedTuple):
    process: object  # a multiprocessing.Process, forked
    conn: object  # this process's end of its pipe


_FORK_POOLS: list = []  # the one kept between batches


class _ForkPool:
    """Worker processes forked from this one, each with its own pipe and one chunk at a
    time; a worker that is lost fails its own chunk only, and a fresh one is forked for
    the next. No thread of its own: :meth:`wait` reads the answers."""

    def __init__(self, workers: int):
        self.workers, self.prepare = workers, None
        self.idle: list[_Worker] = []
        self.busy: dict[_Worker, Future] = {}
        self.pending: deque = deque()
        self.lock = threading.RLock()

    @classmethod
    def shared(cls, workers: int, spec, options: dict) -> _ForkPool:
        """The pool kept between batches, of ``workers`` processes (made again for another
        count); the next fork first readies ``spec``'s solver with ``options`` here."""
        if _FORK_POOLS and _FORK_POOLS[0].workers != workers:
            _FORK_POOLS.pop().close()
        if not _FORK_POOLS:
            _FORK_POOLS.append(cls(workers))
        pool = _FORK_POOLS[0]
        pool.prepare = (spec, options)
        return pool

    def start(self) -> None:
        """Fork the workers that are missing."""
        with self.lock:
            while len(self.idle) + len(self.busy) < self.workers:
                self.idle.append(self._fork())

    def _fork(self) -> _Worker:
        # imported when workers are asked for: most runs need none (connection: with it
        # multiprocessing's exit handler, which ours must follow)
        import multiprocessing.connection

        if self.prepare is not None:
            spec, options = self.prepare
            self.prepare = None
            try:  # inherited by the workers; a failure is their chunk's to report
                _process_solver(spec, options)
            except Exception:  # noqa: BLE001, S110
                pass
        if not _FORKED:  # after multiprocessing's own: at exit, the pipes close first
            _FORKED.append(atexit.register(_close_fork_pools))
        context = multiprocessing.get_context("fork")
        mine, theirs = context.Pipe()
        inherited = [mine, *(w.conn for w in (*self.idle, *self.busy))]
        process = context.Process(target=_serve, args=(theirs, inherited),
                                  name="projik-worker")
        process.start()
        theirs.close()
        return _Worker(process, mine)

    def submit(self, *args) -> Future:
        try:
            data = pickle.dumps(args, protocol=pickle.HIGHEST_PROTOCOL)
        except Exception:  # noqa: BLE001 - a lambda or a local class: by value
            from joblib.externals import cloudpickle  # loky's, for what pickle cannot send

            data = cloudpickle.dumps(args, protocol=pickle.HIGHEST_PROTOCOL)
        future = Future()
        with self.lock:
            self.pending.append((future, data))
            self._dispatch()
        return future

    def _dispatch(self) -> None:
        """Hand the pending chunks to the idle workers (forking those that are missing)."""
        while self.pending and (self.idle or len(self.busy) < self.workers):
            future, data = self.pending.popleft()
            if not future.set_running_or_notify_cancel():
                continue  # cancelled
            worker = self.idle.pop() if self.idle else self._fork()
            try:
                worker.conn.send_bytes(data)
            except OSError:
                self._lost(worker, future)
                continue
            self.busy[worker] = future

    def wait(self, futures, timeout: float) -> set:
        """The ``futures`` done, after waiting up to ``timeout`` [s] for an answer."""
        from multiprocessing.connection import wait as ready_of

        with self.lock:
            self._dispatch()
            done = {f for f in futures if f.done()}
            if done or not self.busy:
                return done
            ready = set(ready_of([w.conn for w in self.busy]
                                 + [w.process.sentinel for w in self.busy], timeout))
            for worker in [w for w in self.busy if w.conn in ready
                           or w.process.sentinel in ready]:
                self._receive(worker, alive=worker.process.sentinel not in ready)
            self._dispatch()
            return {f for f in futures if f.done()}

    def _receive(self, worker: _Worker, alive: bool) -> None:
        future = self.busy.pop(worker)
        try:
            solved, value = pickle.loads(worker.conn.recv_bytes())
        except (EOFError, OSError):  # it ended before its answer
            self._lost(worker, future)
            return
        if solved:
            future.set_result(value)
        else:
            future.set_exception(value)
        if alive:
            self.idle.append(worker)
        else:
            self._lost(worker, None)

    def _lost(self, worker: _Worker, future: Future | None) -> None:
        """Reap a worker that ended; fail its chunk's ``future``."""
        _reap(worker.process)
        worker.conn.close()
        code = worker.process.exitcode
        if future is not None:
            how = f"killed by signal {-code}" if code < 0 else f"exit code {code}"
            future.set_exception(WorkerLost(f"worker process {worker.process.pid} was lost "
                                            f"({how})"))

    def renew(self) -> None:
        pass  # a lost worker is replaced when a chunk needs it

    def stop(self, running) -> None:
        """Kill the workers (an interrupt); the next batch forks new ones."""
        with self.lock:
            for worker in (*self.idle, *self.busy):
                worker.process.kill()
            for worker, future in list(self.busy.items()):
                self.busy.pop(worker)
                self._lost(worker, future)
            for worker in self.idle:
                self._lost(worker, None)
            self.idle.clear()
            for future, _ in self.pending:
                future.cancel()
            self.pending.clear()

    def close(self) -> None:
        """End the workers: their pipes closed, each ends on its own (killed after 1 s)."""
        with self.lock:
            workers = [*self.idle, *self.busy]
            for worker in workers:
                worker.conn.close()
            for worker in workers:
                _reap(worker.process)
            self.idle.clear()
            self.busy.clear()


def _reap(process) -> None:
    """Wait up to 1 s for a worker ``process`` to end, then kill it, and reap it."""
    process.join(1.0)
    if process.exitcode is None:
        process.kill()
        process.join()


def _serve(conn, inherited) -> None:
    """A forked worker: solve each chunk that comes on ``conn``, send its answer back,
    end when the pipe closes (``inherited``: this process's copies of the other pipes'
    ends, closed, so that each worker sees its parent go)."""
    for other in inherited:
        other.close()
    for signum in (signal.SIGINT, signal.SIGTERM):  # the parent stops its workers
        signal.signal(signum, signal.SIG_IGN)
    while True:
        try:
            data = conn.recv_bytes()
        except (EOFError, OSError):  # the parent closed the pipe, or ended
            return
        try:
            answer = (True, _solve_chunk(*pickle.loads(data)))
        except Exception as exc:  # noqa: BLE001 - the chunk's failure, sent back
            answer = (False, exc)
        try:
            reply = pickle.dumps(answer, protocol=pickle.HIGHEST_PROTOCOL)
        except Exception:  # noqa: BLE001 - an exception that cannot travel: its words
            reply = pickle.dumps((False, ProjikError(_cause(answer[1]))))
        try:
            conn.send_bytes(reply)
        except OSError:  # the parent closed the pipe meanwhile (stopped, or ended)
            return


def _close_fork_pools() -> None:
    while _FORK_POOLS:
        _FORK_POOLS.pop().close()


_FORKED: list = []  # whether the pools are closed at exit


def _ray_module():
    """Ray, ready to take tasks: refused when it is not installed, or not started and this
    is not the main thread (its start there is not safe)."""
    try:
        import ray  # the optional ray extra, imported only for this backend
    except ImportError:
        raise InvalidParameter("backend 'ray' needs Ray: pip install \"projik[ray]\"") \
            from None
    if not ray.is_initialized() and threading.current_thread() is not threading.main_thread():
        raise InvalidParameter("backend 'ray' from a thread other than the main one needs "
                               "Ray started first: call ray.init() (with the cluster's "
                               "address, or none for a local one) in the main thread")
    return ray


_RAY_TASKS: dict = {}


class _RayPool:
    """Ray tasks (no retry of Ray's own: :func:`_scheduled` retries); each task's failure
    is its own, so :meth:`renew` has nothing to do."""

    def __init__(self, ray):
        self.ray = ray

    def submit(self, *args) -> Future:
        if not self.ray.is_initialized():
            self.ray.init()
        task = _RAY_TASKS.get("chunk")
        if task is None:
            task = _RAY_TASKS["chunk"] = self.ray.remote(num_cpus=1, max_retries=0)(
                _solve_chunk)
        return task.remote(*args).future()

    def wait(self, futures, timeout: float) -> set:
        """The ``futures`` done, after waiting up to ``timeout`` [s] for one."""
        return wait(futures, timeout=timeout, return_when=FIRST_COMPLETED)[0]

    def renew(self) -> None:
        pass

    def stop(self, running) -> None:
        """Cancel the ``running`` tasks."""
        for future in running:
            future.cancel()


def _scheduled(pool, spec, tasks, settings, window) -> Iterator[ChunkResult]:
    """The ``tasks`` (first index, items) solved on ``pool`` with ``settings`` (the
    options, the random state, the chunk text), at most ``window`` at a time,
    handed back in order. A failed chunk (and, when the pool broke, every chunk that was
    in it then) is solved again alone on the renewed pool; one that fails alone as well
    comes back with ``solutions=None``."""
    done: dict[int, ChunkResult] = {}
    queue, alone = deque(range(len(tasks))), deque()
    running: dict[Future, int] = {}
    failures = [0] * len(tasks)
    first_causes: dict[int, str] = {}
    following = 0
    try:
        while following < len(tasks):
            source = alone if alone else queue
            while source and len(running) < (1 if source is alone else window):
                k = source.popleft()
                first, part = tasks[k]
                options, random_state, text = settings
                running[pool.submit(spec, *part, options, first, random_state, text)] = k
            finished = pool.wait(running, _POLL)
            lost = _collect(finished, running, tasks, done, first_causes)
            if lost:
                _retry(lost, failures, tasks, done, alone, pool, first_causes)
            while following in done:
                yield done.pop(following)
                following += 1
    except GeneratorExit:  # the caller stopped early: the chunks not started are dropped
        for future in running:
            future.cancel()
        raise
    except BaseException:  # an interrupt: the workers are stopped too
        if running:
            pool.stop(running)
        raise


def _collect(finished, running: dict, tasks, done: dict,
             first_causes: dict) -> list[tuple[int, str]]:
    """Move the ``finished`` futures out of ``running``: the solved chunks into ``done``
    (with what ended their first attempt, from ``first_causes``); returns the failed ones
    as (chunk, what happened). A broken pool fails all of its chunks: those still running
    are waited for and failed with it."""
    lost = []
    for future in finished:
        k = running.pop(future)
        exc = future.exception()
        if exc is None:
            first, part = tasks[k]
            done[k] = ChunkResult(first, len(part[0]), future.result(), None,
                                  first_causes.get(k))
        else:
            lost.append((k, _cause(exc)))
    if lost and any(_pool_broke(future) for future in finished):
        wait(running, timeout=_BROKEN_WAIT)  # the broken pool fails them at once
        for future in list(running):
            k = running.pop(future)
            if future.done() and future.exception() is None:
                first, part = tasks[k]
                done[k] = ChunkResult(first, len(part[0]), future.result(), None,
                                      first_causes.get(k))
            else:
                future.cancel()
                exc = future.exception() if future.done() else None
                lost.append((k, _cause(exc) if exc is not None else "its pool broke"))
    return lost


def _pool_broke(future: Future) -> bool:
    exc = future.exception()
    return exc is not None and type(exc).__name__ in ("TerminatedWorkerError",
                                                      "BrokenProcessPool", "ShutdownExecutorError")


def _cause(exc: BaseException) -> str:
    """One line on what ended a chunk."""
    text = str(exc).strip().splitlines()
    return f"{type(exc).__name__}: {text[0] if text else ''}".rstrip(": ")


def _retry(lost, failures: list[int], tasks, done: dict, alone: deque, pool,
           first_causes: dict) -> None:
    """Count one failure for each ``lost`` chunk: solve it again alone (its cause kept in
    ``first_causes``), or give it up at the second; renew the pool."""
    for k, cause in sorted(lost):
        failures[k] += 1
        if failures[k] >= 2:
            first, part = tasks[k]
            done[k] = ChunkResult(first, len(part[0]), None, cause, first_causes.get(k))
        else:
            first_causes[k] = cause
            alone.append(k)
    pool.renew()


__all__ = ["BACKENDS", "CACHE_VARIABLE", "CHUNK_MAX", "STATUSES", "ChunkResult",
           "SolutionBlock", "WorkerLost", "forks", "process_robot", "solve_chunks",
           "solve_many", "start_workers", "table_folder"]
