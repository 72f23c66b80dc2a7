#!/usr/bin/env python3
"""Every serial arm of example-robot-data on the relative line and circle, at both levels.

Each arm of projik's catalogue (``--robot list``, the arms of example-robot-data) is loaded
from its own URDF with its catalogue frames and locked joints but **no posture**: the
middle of each joint's range, as a new user with the arm's URDF would start
(``run_trajectory.py --urdf FILE --ee LINK --relative``). Each runs the relative line
(``linear``) and circle (``curve``) at the velocity level (``W = I``) and at the
acceleration level (``W = M``), with the default flags (manipulability objective, dt 1 ms,
hard joint ranges).

For a run that stops, the single-pose solver (:func:`projik.solve_ik`, an iteration budget
and a fixed random state) is asked from the last recorded posture whether the target of
the stop (:attr:`~projik.TrackingResult.stop_path_time_s`: that of the step that failed,
or the point ahead found out of reach) is within reach: column ``solver`` (``reach`` /
``no``), the check behind an ``unreachable`` stop.

Prints the table and writes it as Markdown to ``--out`` (default ``arm_sweep.md``).
Usage::

    python scripts/arm_sweep.py                      # every arm, both paths, both levels
    python scripts/arm_sweep.py --arms ur10 xarm7 --paths curve --levels acceleration

Exit codes: 0 the sweep ran (whatever the runs' statuses), 2 bad input.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
import warnings
from pathlib import Path
from typing import NamedTuple

import numpy as np

from projik import Manipulability, ProjikError, TrackingConfig, load_robot, solve_ik, track
from projik.model.loading import ARMS, example_robot_data_dir
from projik.paths.targets import Target
from projik.paths.trajectories import relative_trajectory
from projik.solve.step import LIMITS

PATHS = ("linear", "curve")
LEVELS = {"velocity": "identity", "acceleration": "mass"}
#: Iteration budget of the single-pose solver's check of a stop.
SOLVER_ITERATIONS = 5000


class Row(NamedTuple):
    """One run of the sweep: the arm, the path, the level, how it ended and its errors
    [m], the path time of the stop's target [s] (``nan`` when it finished), whether the single-pose
    solver reaches the failed target (``""`` when it finished) and the run's message."""

    arm: str
    dof: int
    path: str
    level: str
    status: str
    final_error: float
    max_error: float
    stop_time: float
    solver: str
    reason: str


def load_arm(name: str):
    """The catalogue arm ``name`` from its URDF, with no posture (the middle of the
    ranges), without meshes."""
    entry = ARMS[name]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return load_robot(example_robot_data_dir() / entry.urdf, entry.tool, base=entry.base,
                          locked=dict(entry.locked) or None, geometry=False)


def run_one(robot, name: str, path_name: str, level: str, limits: str = "ranges") -> Row:
    """Track one relative path at one level and check a stop with the single-pose solver."""
    config = TrackingConfig(level=level, weight=LEVELS[level], limits=limits)
    path = relative_trajectory(path_name, robot.ee_pose(robot.nominal).translation)
    with np.errstate(all="ignore"):
        result = track(robot, path, config, Manipulability())
    h = result.history
    errors = np.linalg.norm(h.error, axis=1) if len(h) else np.array([math.nan])  # none
    finished = math.isnan(result.stop_path_time_s)  # the path time of the stop's target
    stop_time, solver = math.nan, ""
    if not finished:
        stop_time = result.stop_path_time_s
        seed = h.q[-1] if len(h) else robot.nominal
        goal = Target(path.sample(stop_time)[0])
        solution = solve_ik(robot, goal, seed, position_tolerance=1e-12, timeout=None,
                            max_iterations=SOLVER_ITERATIONS, objective="seed",
                            random_state=0)
        solver = "reach" if solution.success else "no"
    reason = " ".join(result.message.split()) if not finished else ""
    return Row(name, robot.dof, path_name, level, result.status if not finished else
               ("ok" if result.status in ("ok", "singular") else result.status),
               float(errors[-1]), float(np.max(errors)), stop_time, solver, reason)


def markdown(rows: list[Row]) -> str:
    """The table as Markdown."""
    lines = ["| arm | dof | path | level | status | final error [m] | max error [m] | "
             "stopped at [s] | solver | reason |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        stop = "" if math.isnan(r.stop_time) else f"{r.stop_time:.3f}"
        lines.append(f"| {r.arm} | {r.dof} | {r.path} | {r.level} | {r.status} | "
                     f"{r.final_error:.1e} | {r.max_error:.1e} | {stop} | {r.solver} | "
                     f"{r.reason[:160]} |")
    return "\n".join(lines) + "\n"


def parse_args(argv=None) -> argparse.Namespace:
    """The command line."""
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--arms", nargs="+", default=list(ARMS), metavar="NAME",
                   help=f"arms of the catalogue (default: all of {', '.join(ARMS)})")
    p.add_argument("--paths", nargs="+", choices=PATHS, default=list(PATHS))
    p.add_argument("--levels", nargs="+", choices=list(LEVELS), default=list(LEVELS))
    p.add_argument("--limits", choices=LIMITS, default="ranges",
                   help="TrackingConfig.limits of every run (default: ranges)")
    p.add_argument("--out", type=Path, default=Path("arm_sweep.md"),
                   help="Markdown file of the table (default: arm_sweep.md)")
    return p.parse_args(argv)


def main(argv=None) -> int:
    """Run the sweep; 0 when it ran, 2 for bad input."""
    args = parse_args(argv)
    unknown = [a for a in args.arms if a not in ARMS]
    if unknown:
        sys.stderr.write(f"error: unknown arm(s) {', '.join(unknown)}; choose among "
                         f"{', '.join(ARMS)}\n")
        return 2
    rows: list[Row] = []
    try:
        for name in args.arms:
            robot = load_arm(name)
            for path_name in args.paths:
                for level in args.levels:
                    t0 = time.perf_counter()
                    row = run_one(robot, name, path_name, level, args.limits)
                    rows.append(row)
                    print(f"{name:12s} {path_name:7s} {level:12s} {row.status:12s} "
                          f"final {row.final_error:.1e} max {row.max_error:.1e} "
                          f"{'' if math.isnan(row.stop_time) else f'at {row.stop_time:.3f} s '}"
                          f"{row.solver} ({time.perf_counter() - t0:.1f} s) {row.reason[:100]}",
                          flush=True)
    except ProjikError as exc:
        sys.stderr.write(f"error: {exc}\n")
        return 2
    args.out.write_text(markdown(rows))
    return 0


if __name__ == "__main__":
    sys.exit(main())
