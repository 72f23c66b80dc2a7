"""Checks made before a run starts, so that a run that cannot succeed is refused with one
clear message instead of failing (or filling the memory) part way.

:func:`preflight` runs them all and returns the warnings to print; it raises
:class:`~projik.errors.PreflightError` for a run it refuses:

- **tolerance** (:func:`tolerance_floor`): the coordinate projection compares
  :math:`x_d` with :math:`f(q)` in float64. Both are floats of magnitude up to
  :math:`X = \\max_t \\lVert x_d(t)\\rVert`, and :math:`f(q)` is the end of a chain of
  products, rounded at every step: its computed value carries an error of the order of
  :math:`\\varepsilon X` in each component (:math:`\\varepsilon = 2.2\\cdot 10^{-16}`), which no
  change of :math:`q` can remove reliably. Measured on cobot7 and the Panda (line and
  circle, 5 s at 1 ms, both levels, position and pose): every run finished at
  ``tol = 5e-16 m`` (:math:`3.0\\,\\varepsilon X`); at ``3e-16`` (:math:`1.8\\,\\varepsilon X`)
  three runs of twelve stopped, at ``2e-16`` all twelve (after 0 to 1.3 s). projik refuses
  a tolerance below :math:`2\\,\\varepsilon X` (:data:`TOLERANCE_FACTOR`), and below
  :math:`2\\varepsilon` [rad] for the orientation rows of the pose task. The default 1e-13 m
  is 300 times above the floor of cobot7's and the Panda's paths (3.3e-16 m).
- **steps and memory**: the run records one row per step; a run that would need more than
  :func:`memory_limit_bytes` (:data:`MEMORY_LIMIT_BYTES`, 2 GiB, or the machine's
  available memory if less) is refused with its step count and the memory it would need.
  The bytes per step are measured on a short probe run of the same configuration
  (:func:`measure_row_bytes`, :data:`PROBE_STEPS` steps, tracemalloc) when a probe is
  given, so they follow whatever the loop keeps per step; else they are estimated from the
  history's fields and the loop's per-step record (:func:`run_memory_bytes`).
- **output folder** (:func:`prepare_output`): created before the run; a folder that cannot
  be created or written to is refused.
- **obstacles on the path** (:func:`path_obstacle_warnings`): a desired path that itself
  enters an obstacle sphere is said before the run (a warning: the run is still made).
"""

from __future__ import annotations

import gc
import math
import tempfile
import tracemalloc
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .._fast import load_blas
from ..errors import PreflightError
from ..paths.targets import sample_targets

EPS = float(np.finfo(float).eps)  # 2.2e-16
#: The tolerance floor is this many eps times the path's largest distance from the origin.
TOLERANCE_FACTOR = 2.0
#: Runs whose record would need more than this [bytes] are refused (2 GiB).
MEMORY_LIMIT_BYTES = 2 * 1024**3
#: Steps of the probe run whose memory is measured (see :func:`measure_row_bytes`).
PROBE_STEPS = 100
#: Samples of the desired path for the tolerance and obstacle checks.
PATH_SAMPLES = 2001
#: Bytes of one numpy array object without its data (CPython 3.10-3.12, numpy 1.x-2.x).
_ARRAY_OBJECT = 112
#: Bytes of one Python float object.
_FLOAT_OBJECT = 24


@dataclass(frozen=True)
class PreflightReport:
    """What :func:`preflight` found.

    Attributes:
        steps: Integration steps of the run. rows: Recorded rows (``steps + 1``).
        memory_bytes: Estimated memory of the run [bytes]. memory_limit_bytes: The limit.
        tolerance_floor: The smallest tolerance the path allows [m].
        warnings: ``warning: ...`` lines to print before the run.
        row_bytes: Measured bytes per row of one run (``None`` without a probe).
    """

    steps: int
    rows: int
    memory_bytes: int
    memory_limit_bytes: int
    tolerance_floor: float
    warnings: tuple[str, ...]
    row_bytes: float | None = None


# --------------------------------------------------------------------------- sampling
def sample_path(path, count: int = PATH_SAMPLES) -> tuple[np.ndarray, np.ndarray]:
    """``count`` times [s] from 0 to the path's duration and the desired positions [m]
    there, (count,) and (count, 3), read through the path protocol
    (:func:`~projik.paths.targets.sample_targets`)."""
    times = np.linspace(0.0, float(path.duration), int(count))
    x = np.array([t.position for t in sample_targets(path, times)], float).reshape(-1, 3)
    return times, x


# -------------------------------------------------------------------------- tolerance
def tolerance_floor(points, task: str = "position") -> float:
    """The smallest coordinate-projection tolerance float64 can reach on these desired
    positions: :math:`2\\varepsilon \\max \\lVert x_d\\rVert` [m] (see the module's note),
    and at least :math:`2\\varepsilon` [rad] for the pose task's orientation rows."""
    p = np.asarray(points, float).reshape(-1, 3)
    p = p[np.all(np.isfinite(p), axis=1)]
    scale = float(np.linalg.norm(p, axis=1).max()) if len(p) else 0.0
    floor = TOLERANCE_FACTOR * EPS * scale
    if task == "pose":
        floor = max(floor, TOLERANCE_FACTOR * EPS)
    return floor


def check_tolerance(tol: float, points, task: str = "position") -> float:
    """Raise :class:`~projik.errors.PreflightError` when ``tol`` is below
    :func:`tolerance_floor`; return the floor."""
    floor = tolerance_floor(points, task)
    if tol < floor:
        scale = float(np.linalg.norm(np.asarray(points, float).reshape(-1, 3), axis=1).max())
        raise PreflightError(
            f"--tol {tol:g} m cannot be reached in float64 on this path (|x_d| up to "
            f"{scale:.3g} m): the smallest reachable tolerance is {floor:.2g} m "
            f"({TOLERANCE_FACTOR:g} eps |x_d|, eps = {EPS:.3g}); the default is 1e-13 m")
    return floor


# ----------------------------------------------------------------------------- memory
#: More steps than this is no run (the memory check would overflow first).
MAX_STEPS = 1e15


def step_count(duration: float, dt: float) -> int:
    """Integration steps of a run of ``duration`` [s] at ``dt`` [s] (the last one
    shortened to end at ``duration``), as the tracking loop counts them."""
    return max(1, math.ceil(duration / dt - 1e-9))


def history_row_bytes(dof: int) -> int:
    """Bytes of one row of :class:`~projik.solve.tracking.TrackingHistory`: float64 ``t``,
    ``q``, ``qdot``, ``qddot`` (n each), ``x``, ``x_desired``, ``error`` (3 each),
    ``orientation_error``, ``velocity_residual``, ``phi``, ``manipulability``,
    ``clearance``, ``path_time``, ``scale``; bool ``singular``; int64
    ``projection_iterations``."""
    floats = 1 + 3 * dof + 3 * 3 + 7
    return 8 * floats + 1 + 8


def loop_row_bytes(dof: int, rows: int = 3) -> int:
    """Bytes the tracking loop holds per step until the history is assembled: its record
    (``q``, ``qdot``, ``qddot`` (n), position (3), the 6 x n Jacobian, the 4 x 4
    placement: six arrays, with a tuple and three scalars) and the targets made ahead (a
    target object with its position and its floats, the velocity and acceleration rows,
    the time, step size and gain)."""
    record_data = 8 * (3 * dof + 3 + 6 * dof + 16)
    record = record_data + 6 * _ARRAY_OBJECT + (56 + 9 * 8) + 3 * _FLOAT_OBJECT
    floats = 3 + (9 if rows == 6 else 0)
    target = 120 + (56 + 8 * floats + floats * _FLOAT_OBJECT) + _ARRAY_OBJECT + 8 * 3
    ahead = target + 2 * _ARRAY_OBJECT + 8 * (3 * 3 + 3) + 3 * _FLOAT_OBJECT
    return record + ahead


def run_memory_bytes(steps: int, dof: int, rows: int = 3, runs: int = 1) -> int:
    """Estimated peak memory of ``runs`` runs of ``steps`` steps kept together [bytes]:
    one run's loop (:func:`loop_row_bytes` and :func:`history_row_bytes` per row) and
    the histories of the others."""
    r = steps + 1
    one = r * (loop_row_bytes(dof, rows) + history_row_bytes(dof))
    return int(one + (max(runs, 1) - 1) * r * history_row_bytes(dof))


def memory_limit_bytes() -> int:
    """:data:`MEMORY_LIMIT_BYTES`, or the machine's available memory if less
    (``MemAvailable`` of ``/proc/meminfo``, where there is one)."""
    limit = MEMORY_LIMIT_BYTES
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    limit = min(limit, int(line.split()[1]) * 1024)
                    break
    except (OSError, ValueError, IndexError):
        pass
    return limit


def _bytes(n: float) -> str:
    for unit, size in (("PiB", 1024**5), ("TiB", 1024**4), ("GiB", 1024**3),
                       ("MiB", 1024**2), ("KiB", 1024)):
        if n >= size:
            return f"{n / size:.3g} {unit}"
    return f"{int(n)} bytes"


class PathHead:
    """The first ``duration`` [s] of a path (the same targets, a shorter duration), for a
    short probe run; an ``anchored`` path keeps the shorter duration."""

    def __init__(self, path, duration: float):
        self.path = path
        self.duration = float(min(duration, path.duration))
        self.name = getattr(path, "name", "path")

    def __getattr__(self, name):  # target, targets, and the path's other members
        return getattr(self.path, name)

    def anchored(self, rotation):
        anchored = getattr(self.path, "anchored", None)
        return PathHead(anchored(rotation), self.duration) if anchored is not None else self


def measure_row_bytes(run_steps, steps: int = PROBE_STEPS) -> float:
    """Peak memory of a short run per recorded row [bytes], measured with tracemalloc.

    Args:
        run_steps: ``run_steps(steps)`` makes (and drops) a run of about ``steps`` steps of
            the real configuration, e.g. a :class:`~projik.solve.tracking.Tracker` on a
            :class:`PathHead` of the path.
        steps: Steps of the probe.
    """
    # an import inside the probe would count its memory, and run 5 times slower traced
    load_blas()
    gc.collect()
    tracing = tracemalloc.is_tracing()
    if tracing:
        tracemalloc.reset_peak()
        base = tracemalloc.get_traced_memory()[0]
    else:
        tracemalloc.start()
        base = 0
    try:
        run_steps(int(steps))
        peak = tracemalloc.get_traced_memory()[1] - base
    finally:
        if not tracing:
            tracemalloc.stop()
    return max(float(peak), 0.0) / (int(steps) + 1)


def check_steps(duration: float, dt: float, dof: int, rows: int = 3, runs: int = 1,
                limit: int | None = None, row_bytes: float | None = None) -> tuple[int, int]:
    """Refuse a run whose record would not fit in memory; return ``(steps, bytes)``.

    Args:
        duration: [s]. dt: [s]. dof: Joints. rows: Task rows (3 or 6).
        runs: Runs whose histories are kept together.
        limit: Memory limit [bytes] (default :func:`memory_limit_bytes`).
        row_bytes: Measured bytes per row of one run (:func:`measure_row_bytes`); default
            the estimate from the fields (:func:`loop_row_bytes`, :func:`history_row_bytes`),
            which also bounds a measurement from below.

    Raises:
        PreflightError: with the step count and the memory it would need.
    """
    if not math.isfinite(duration / dt) or duration / dt > MAX_STEPS:
        raise PreflightError(f"{duration:g} s at dt = {dt:g} s is {duration / dt:.3g} steps, "
                             f"more than any run can take ({MAX_STEPS:.0e}); shorten the path "
                             "or lengthen --dt")
    steps = step_count(duration, dt)
    need = run_memory_bytes(steps, dof, rows, runs)
    if row_bytes is not None:  # measured; never below the fields' estimate
        r = steps + 1
        need = max(need, int(r * row_bytes + (max(runs, 1) - 1) * r * history_row_bytes(dof)))
    limit = memory_limit_bytes() if limit is None else int(limit)
    if need > limit:
        per = need / (steps + 1)
        over = f" over {runs} runs" if runs > 1 else ""
        raise PreflightError(
            f"{duration:g} s at dt = {dt:g} s is {steps:,} steps; recording them would need "
            f"about {_bytes(need)} ({per:,.0f} bytes a step{over}), above the limit of "
            f"{_bytes(limit)}: use a larger --dt or a shorter --duration")
    return steps, need


# ----------------------------------------------------------------------------- output
def prepare_output(out) -> Path:
    """Create the output folder and check that a file can be written in it.

    Raises:
        PreflightError: when it cannot be created (a path through a regular file, a
            read-only or virtual file system, no permission) or written to.
    """
    out = Path(out)
    try:
        out.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=out, prefix=".projik-", suffix=".probe"):
            pass
    except OSError as exc:
        reason = exc.strerror or type(exc).__name__
        if isinstance(exc, FileExistsError) or (out.exists() and not out.is_dir()):
            reason = "a file of that name exists"
        elif isinstance(exc, NotADirectoryError):
            reason = "a part of the path is a regular file"
        raise PreflightError(f"cannot create the output folder {out}: {reason}") from None
    return out


# -------------------------------------------------------------------------- obstacles
def path_obstacle_warnings(times, points, obstacles) -> list[str]:
    """One ``warning:`` line for each obstacle sphere the desired path enters (the first
    sample strictly inside it).

    Args:
        times: Sample times [s], (K,). points: Desired positions there [m], (K, 3).
        obstacles: :class:`~projik.solve.objectives.Sphere` list.
    """
    lines = []
    p = np.asarray(points, float).reshape(-1, 3)
    for k, s in enumerate(obstacles or []):
        c = np.asarray(s.centre, float)
        inside = np.linalg.norm(p - c, axis=1) < float(s.radius)
        if inside.any():
            i = int(np.argmax(inside))
            cen = ", ".join(f"{v:.3f}" for v in c)
            lines.append(f"warning: the desired path enters obstacle {k} (centre {cen} m, "
                         f"radius {float(s.radius):.3f} m) at t = {float(times[i]):.3f} s")
    return lines


# -------------------------------------------------------------------------------- all
def preflight(robot, path, *, dt: float, tol: float, task: str = "position",
              obstacles=(), out=None, runs: int = 1, memory_limit: int | None = None,
              probe=None) -> PreflightReport:
    """All the checks before a run, in this order: tolerance, steps and memory, then the
    output folder (created last, so that a refused run writes nothing).

    Args:
        robot: The robot (its ``dof``).
        path: The desired path (a :class:`~projik.paths.targets.Path`).
        dt: Time step [s]. tol: Coordinate-projection tolerance [m].
        task: ``position`` or ``pose``.
        obstacles: Obstacle spheres.
        out: Output folder to create (``None``: none).
        runs: Runs whose histories are kept together (e.g. 2 with the run without
            projection of the error figure).
        memory_limit: Override of :func:`memory_limit_bytes` [bytes].
        probe: ``probe(path)`` tracks a path (a :class:`PathHead` of :data:`PROBE_STEPS`
            steps) as the run will: its memory, measured, replaces the estimate from the
            fields (whatever the loop keeps per step). ``None``: the estimate.

    Returns:
        The :class:`PreflightReport`, with the warnings to print.

    Raises:
        PreflightError: for a run that is refused.
    """
    times, points = sample_path(path)
    floor = check_tolerance(tol, points, task)
    rows = 3 if task == "position" else 6
    limit = memory_limit_bytes() if memory_limit is None else int(memory_limit)
    row_bytes = None
    if probe is not None:
        def run_steps(count):
            probe(PathHead(path, count * dt))
        row_bytes = measure_row_bytes(run_steps)
    steps, need = check_steps(float(path.duration), dt, robot.dof, rows, runs, limit,
                              row_bytes)
    warnings = path_obstacle_warnings(times, points, obstacles)
    if out is not None:
        prepare_output(out)
    return PreflightReport(steps, steps + 1, need, limit, floor, tuple(warnings), row_bytes)


__all__ = ["EPS", "MEMORY_LIMIT_BYTES", "PATH_SAMPLES", "PROBE_STEPS", "TOLERANCE_FACTOR",
           "PathHead", "PreflightReport", "check_steps", "check_tolerance",
           "history_row_bytes", "loop_row_bytes", "measure_row_bytes", "memory_limit_bytes",
           "path_obstacle_warnings", "preflight", "prepare_output", "run_memory_bytes",
           "sample_path", "step_count", "tolerance_floor"]
