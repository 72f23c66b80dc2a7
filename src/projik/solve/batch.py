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

import math
import pickle
from collections.abc import Callable, Sequence

import numpy as np

from ..errors import InvalidParameter
from ..model.loading import load_robot
from ..model.robot import Robot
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


def _plain_targets(targets) -> list[tuple[np.ndarray, np.ndarray | None]]:
    """Targets as picklable (position, rotation or None) pairs, validated."""
    return [pose_arrays(t) for t in targets]


def _seeds(seeds, count: int, n: int | None) -> list:
    if seeds is None:
        return [None] * count
    arr = np.asarray(seeds, dtype=float)
    if arr.ndim == 1:
        return [arr] * count
    if arr.ndim != 2 or arr.shape[0] != count:
        raise InvalidParameter(f"seeds must be one configuration or one per target ({count}), "
                               f"got shape {arr.shape}")
    return list(arr)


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
        InvalidParameter: for a bad worker count, backend or seeds, or a Robot instance with
            several workers.
    """
    if isinstance(workers, bool) or not isinstance(workers, (int, np.integer)) or workers < 1:
        raise InvalidParameter(f"workers must be a positive integer, got {workers!r}")
    if backend not in BACKENDS:
        raise InvalidParameter(f"unknown backend {backend!r}; choose one of "
                               f"{', '.join(BACKENDS)}")
    plain = _plain_targets(targets)
    total = len(plain)
    items = list(zip(plain, _seeds(seeds, total, None), strict=True))
    if total == 0:
        return []
    if workers == 1:
        robot_obj = load_robot(robot)
        IKSolver(robot_obj, **solver_options)  # validate the options before the first solve
        size = chunk_size or max(1, min(total, 256))
        chunks = (_solve_chunk(robot_obj, items[s:s + size], solver_options, first_index + s,
                               random_state) for s in range(0, total, size))
        return _gather(chunks, total, progress)
    _check_spec(robot)
    IKSolver(load_robot(robot), **solver_options)  # fail here, not in a worker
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
