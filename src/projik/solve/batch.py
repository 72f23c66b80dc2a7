"""Many IK solves at once, on one process, several (joblib) or a Ray cluster.

:func:`solve_many` solves a list of targets and returns the :class:`~projik.solve.ik.IKSolution`
of each, in the order of the targets, whatever the number of workers. Pinocchio objects do
not travel well between processes, so the robot is given as a *spec* that each worker loads
itself (once per process): a bundled robot name (``"cobot7"``, ``"panda"``, ``"ur5"``), a
robot file (``.toml``), a ``(urdf_path, ee)`` pair, a dict of
:func:`~projik.model.loading.load_robot` arguments, or any picklable zero-argument callable that
returns a :class:`~projik.model.robot.Robot` (e.g. a ``functools.partial`` or a module-level
function): whatever :func:`~projik.model.loading.load_robot` resolves.

Backends: ``"loky"`` (joblib's default process pool) and ``"ray"`` (joblib's Ray backend,
the optional ``ray`` extra: ``pip install "projik[ray]"``; it connects to the cluster that
``ray.init`` or ``RAY_ADDRESS`` names, or starts a local one).

Each target gets its own random state for the restarts, derived from ``random_state`` and
its index, so a batch gives the same results on 1, 2 or 20 workers (as long as no solve is
cut short by its time budget).
"""

from __future__ import annotations

import inspect
import math
import pickle
from collections.abc import Callable, Sequence

import numpy as np

from ..errors import DimensionError, InvalidParameter, ProjikError
from ..model.loading import load_robot
from ..model.robot import Robot
from ..paths.targets import POSITION_BOUND, bounded_vector, real_array
from .ik import IKSolution, IKSolver, pose_arrays

#: The joblib backends :func:`solve_many` runs on besides one process.
BACKENDS = ("loky", "ray")

_PROCESS_ROBOTS: dict[bytes, Robot] = {}


def _process_robot(spec) -> Robot:
    """The robot of ``spec`` in this process, loaded on first use."""
    key = pickle.dumps(spec)
    robot = _PROCESS_ROBOTS.get(key)
    if robot is None:
        robot = _PROCESS_ROBOTS[key] = load_robot(spec)
    return robot


def _plain_targets(targets, first_index: int) -> list[tuple[np.ndarray, np.ndarray | None]]:
    """Targets as picklable (position, rotation or None) pairs, validated; the error of a
    bad one names its index (``first_index`` for the first)."""
    plain = []
    for i, target in enumerate(targets):
        try:
            plain.append(pose_arrays(target))
        except ProjikError as exc:
            raise InvalidParameter(f"target {first_index + i}: {exc}") from None
    return plain


def _seeds(seeds, count: int, n: int, first_index: int) -> list:
    """``seeds`` as one checked configuration per target (``None``: the nominal posture);
    the error of a bad row names its index."""
    if seeds is None:
        return [None] * count
    try:
        arr = real_array(seeds, "seeds", f"one configuration or one per target ({count})")
    except InvalidParameter:
        if not isinstance(seeds, (list, tuple)):  # a ragged list: each row checked below
            raise
        arr = None
    if arr is not None and arr.ndim == 1:
        return [_seed(arr, "seeds", n)] * count
    if arr is not None and arr.ndim != 2:
        raise DimensionError(f"seeds must be one configuration or one per target ({count}), "
                             f"got shape {arr.shape}")
    rows = list(seeds) if arr is None else list(arr)
    if len(rows) != count:
        raise DimensionError(f"seeds must be one configuration or one per target ({count}), "
                             f"got {len(rows)} rows")
    return [_seed(row, f"seed {first_index + i}", n) for i, row in enumerate(rows)]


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


def _solve_chunk(spec, items, options: dict, start: int, random_state) -> list[IKSolution]:
    """Solve ``items`` (target, seed) in this process; target ``start + i`` uses the random
    state ``(random_state, start + i)``."""
    robot = _process_robot(spec) if not isinstance(spec, Robot) else spec
    solver = IKSolver(robot, **options)
    out = []
    for i, ((position, rotation), seed) in enumerate(items):
        out.append(solver.solve_arrays(position, rotation, seed,
                                 _child_state(random_state, start + i)))
    return out


def _child_state(random_state, index: int):
    if random_state is None:
        return None
    return (int(random_state), int(index))


def solve_many(robot, targets: Sequence, seeds=None, *, workers: int = 1,
               backend: str = "loky", chunk_size: int | None = None, random_state: int = 0,
               first_index: int = 0, progress: Callable[[int, int], None] | None = None,
               **solver_options) -> list[IKSolution]:
    """Solve every target; the solutions come back in the order of ``targets``.

    Args:
        robot: A robot spec (see the module docstring); a :class:`~projik.model.robot.Robot`
            instance only with ``workers=1``.
        targets: Targets as :func:`~projik.solve.ik.solve_ik` takes them.
        seeds: ``None`` (each robot's nominal posture), one configuration [rad] for all,
            or one per target, shape (len(targets), n).
        workers: Number of processes (1: in this process, no joblib).
        backend: ``"loky"`` or ``"ray"`` (joblib's Ray backend, needs the ``ray`` extra).
        chunk_size: Targets per task (default: about four tasks per worker).
        random_state: Base of the per-target random states (``None``: fresh entropy):
            target ``i`` restarts from ``numpy.random.default_rng((random_state,
            first_index + i))``.
        first_index: Index of the first target in a longer batch solved piece by piece.
        progress: Called as ``progress(done, total)`` after each finished chunk.
        **solver_options: Options of :class:`~projik.solve.ik.IKSolver` (tolerances, timeout,
            budgets, objective).

    Raises:
        InvalidParameter: for a bad worker count, backend, chunk size, random state (an
            integer is needed to derive the per-target states), solver option or robot
            spec, a Robot instance with several workers, or a bad target or seed (its
            index in the message: ``target 17: ...``, ``seed 3 ...``).
        DimensionError: for seeds of the wrong shape.

    Everything is checked before the first solve, and before any worker starts.
    """
    if isinstance(workers, bool) or not isinstance(workers, (int, np.integer)) or workers < 1:
        raise InvalidParameter(f"workers must be a positive integer, got {workers!r}")
    if backend not in BACKENDS:
        raise InvalidParameter(f"unknown backend {backend!r}; choose one of "
                               f"{', '.join(BACKENDS)}")
    _check_batch(random_state, chunk_size, first_index, progress, solver_options)
    if workers > 1:
        _check_spec(robot)
    robot_obj = load_robot(robot)
    plain = _plain_targets(targets, first_index)
    total = len(plain)
    items = list(zip(plain, _seeds(seeds, total, robot_obj.dof, first_index), strict=True))
    if total == 0:
        return []
    IKSolver(robot_obj, **solver_options)  # validate the options before the first solve
    if workers == 1:
        size = chunk_size or max(1, min(total, 256))
        chunks = (_solve_chunk(robot_obj, items[s:s + size], solver_options, first_index + s,
                               random_state) for s in range(0, total, size))
        return _gather(chunks, total, progress)
    size = chunk_size or max(1, math.ceil(total / (4 * workers)))
    return _gather(_on_workers(robot, items, size, solver_options, first_index, random_state,
                               workers, backend), total, progress)


def _gather(chunks, total: int, progress) -> list[IKSolution]:
    """The solutions of the ``chunks`` in order, ``progress(done, total)`` after each."""
    results: list[IKSolution] = []
    for chunk in chunks:
        results += chunk
        if progress is not None:
            progress(len(results), total)
    return results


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


def _on_workers(robot, items, size, options, first_index, random_state, workers, backend):
    """The chunks of ``size`` items solved by joblib's ``backend`` on ``workers`` processes,
    in order (loky hands them back one by one; Ray's backend only returns the whole list)."""
    import joblib  # imported when workers are asked for: most runs need none

    calls = (joblib.delayed(_solve_chunk)(robot, items[s:s + size], options, first_index + s,
                                          random_state) for s in range(0, len(items), size))
    if backend == "ray":
        try:
            from ray.util.joblib import register_ray  # the optional ray extra
        except ImportError:
            raise InvalidParameter("backend 'ray' needs Ray: pip install \"projik[ray]\"") \
                from None
        register_ray()
    return_as = "list" if backend == "ray" else "generator"
    with joblib.parallel_config(backend=backend, n_jobs=workers):
        yield from joblib.Parallel(return_as=return_as)(calls)


__all__ = ["BACKENDS", "solve_many"]
