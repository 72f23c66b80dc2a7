"""What the tests of the arm sweep's stops share: one catalogue arm tracked as
``scripts/arm_sweep.py --limits hard`` runs it, and the single-pose solver's independent
check of a point of its path."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import NamedTuple

import numpy as np

from projik import Manipulability, Target, TrackingConfig, solve_ik, track
from projik.paths.trajectories import relative_trajectory

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "scripts"))
import arm_sweep  # noqa: E402

EXACT = 1e-12  # [m]


class SweepRun(NamedTuple):
    """One arm of the sweep on one relative path: the robot, the path, the config and the
    tracker's result."""

    robot: object
    path: object
    config: TrackingConfig
    result: object


def sweep_run(arm: str, path_name: str, level: str, limits: str = "hard") -> SweepRun:
    """Track ``path_name`` on the catalogue arm ``arm`` from its URDF at mid-range, at
    ``level`` with the sweep's weight, the manipulability objective and ``limits``."""
    robot = arm_sweep.load_arm(arm)
    config = TrackingConfig(level=level, weight=arm_sweep.LEVELS[level], limits=limits)
    path = relative_trajectory(path_name, robot.ee_pose(robot.nominal).translation)
    with np.errstate(all="ignore"):
        result = track(robot, path, config, Manipulability())
    return SweepRun(robot, path, config, result)


def solve_point(run: SweepRun, tau: float, q, max_iterations: int = arm_sweep.SOLVER_ITERATIONS):
    """The single-pose solver on the path's point at path time ``tau`` [s] from ``q``, to
    ``EXACT``, with another random state than the tracker's."""
    return solve_ik(run.robot, Target(run.path.sample(tau)[0]), q, position_tolerance=EXACT,
                    timeout=None, max_iterations=max_iterations, objective="seed",
                    random_state=1)
