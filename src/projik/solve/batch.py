"""Many IK solves at once, on one process, several (joblib) or a Ray cluster.

:func:`solve_many` solves a list of targets and returns the :class:`~projik.solve.ik.IKSolution`
of each, in the order of the targets, whatever the number of workers. Pinocchio objects do
not travel well between processes, so the robot is given as a *spec* that each worker loads
itself (once per process): a bundled robot name (``"cobot7"``, ``"panda"``, ``"ur5"``), a
robot file (``.toml``), a ``(urdf_path, ee_frame)`` pair, a dict of
:func:`~projik.model.loading.load_robot` arguments, or any picklable zero-argument callable that
returns a :class:`~projik.model.robot.Robot` (e.g. a ``functools.partial`` or a module-level
function).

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
from pathlib import Path

import numpy as np

from ..errors import InvalidParameter, UnknownRobot
from ..model.loading import load_robot
from ..model.robot import Robot
from .ik import IKSolution, IKSolver, pose_arrays

BACKENDS = ("loky", "ray")
#: Robot names :func:`make_robot` knows besides :func:`~projik.model.loading.load_robot`'s.
EXTRA_ROBOTS = ("ur5",)


def load_ur5() -> Robot:
    """Universal Robots UR5 from example-robot-data, end effector ``tool0``: the same as
    ``load_robot("ur5")``."""
    return load_robot("ur5")


def make_robot(spec, ee_frame: str | None = None) -> Robot:
    """A :class:`~projik.model.robot.Robot` from a spec (see the module docstring).

    Raises:
        UnknownRobot: for a spec that names no robot.
    """
    if isinstance(spec, Robot):
        return spec
    if callable(spec):
        robot = spec()
        if not isinstance(robot, Robot):
            raise UnknownRobot(f"robot factory {spec!r} returned {type(robot).__name__}, "
                               "not a projik Robot")
        return robot
    if isinstance(spec, dict):
        return make_robot(spec.get("spec", spec.get("name")), spec.get("ee_frame"))
    if isinstance(spec, (tuple, list)) and len(spec) == 2:
        return make_robot(spec[0], spec[1])
    if isinstance(spec, (str, Path)):
        if str(spec) == "ur5":
            return load_ur5()
        try:
            return load_robot(str(spec), ee_frame)
        except UnknownRobot as exc:
            if Path(str(spec)).suffix:
                raise
            raise UnknownRobot(f"unknown robot {str(spec)!r}; choose one of cobot7, panda, "
                               f"{', '.join(EXTRA_ROBOTS)}, or give a .toml or .urdf "
                               "file") from exc
    raise UnknownRobot(f"cannot make a robot from {spec!r}; give a name (cobot7, panda, ur5), "
                       "a .toml file, a (urdf, ee_frame) pair or a factory")


_PROCESS_ROBOTS: dict[bytes, Robot] = {}


def _process_robot(spec) -> Robot:
    """The robot of ``spec`` in this process, loaded on first use."""
    key = pickle.dumps(spec)
    robot = _PROCESS_ROBOTS.get(key)
    if robot is None:
        robot = _PROCESS_ROBOTS[key] = make_robot(spec)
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
        out.append(solver._solve(position, rotation, seed,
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
        robot_obj = make_robot(robot)
        IKSolver(robot_obj, **solver_options)  # validate the options before the first solve
        size = chunk_size or max(1, min(total, 256))
        results: list[IKSolution] = []
        for start in range(0, total, size):
            results += _solve_chunk(robot_obj, items[start:start + size], solver_options,
                                    first_index + start, random_state)
            if progress is not None:
                progress(len(results), total)
        return results
    if isinstance(robot, Robot):
        raise InvalidParameter("with several workers, give the robot as a spec (a name, a "
                               "file, a (urdf, ee_frame) pair or a picklable factory) so that "
                               "each worker loads its own")
    try:
        pickle.dumps(robot)
    except Exception as exc:  # noqa: BLE001 - any pickling failure means the same thing
        raise InvalidParameter(f"the robot spec {robot!r} cannot be sent to worker processes "
                               f"({exc}); use a name, a file or a module-level factory") from None
    IKSolver(make_robot(robot), **solver_options)  # fail here, not in a worker
    size = chunk_size or max(1, math.ceil(total / (4 * workers)))
    starts = list(range(0, total, size))
    import joblib

    calls = (joblib.delayed(_solve_chunk)(robot, items[s:s + size], solver_options,
                                          first_index + s, random_state) for s in starts)
    results = []
    if backend == "ray":
        try:
            from ray.util.joblib import register_ray
        except ImportError:
            raise InvalidParameter("backend 'ray' needs Ray: pip install \"projik[ray]\"") \
                from None
        register_ray()
    # loky hands the chunks back one by one, in order (progress after each); Ray's backend
    # only returns the whole list
    return_as = "list" if backend == "ray" else "generator"
    with joblib.parallel_config(backend=backend, n_jobs=workers):
        for chunk in joblib.Parallel(return_as=return_as)(calls):
            results += chunk
            if progress is not None:
                progress(len(results), total)
    return results


__all__ = ["BACKENDS", "load_ur5", "make_robot", "solve_many"]
