"""projik: exact inverse kinematics of redundant arms, on Pinocchio.

Velocity (6) and acceleration (8) laws with null-space objectives (10-12) and the weighted
pseudo-inverse (13), pulled back onto the task manifold by coordinate (14) and velocity
(15-16) projection, after *Inverse Kinematics Analysis of 7 DOF Collaborative Robot by
Using Coordinate and Velocity Projection Methods* (the project's reading of it is in
``docs/paper-notes.md``).

The names here are what a user calls; everything else lives in its subpackage
(:mod:`projik.model`, :mod:`projik.paths`, :mod:`projik.solve`, :mod:`projik.report`,
:mod:`projik.cli`), for example the laws in :mod:`projik.solve.laws`::

    import projik

    robot = projik.load_robot("cobot7")
    path = projik.LinearTrajectory(start=(0.52, -0.26, 0.28), end=(0.52, 0.26, 0.478))
    result = projik.track(robot, path, projik.TrackingConfig(), projik.Manipulability())
    ik = projik.ProjectedIK(robot, projik.TrackingConfig())   # one step per control cycle
    sol = projik.solve_ik(robot, [0.4, 0.0, 0.5])              # one pose from any seed
"""

from __future__ import annotations

from .errors import (
    BatchError,
    CollisionError,
    DimensionError,
    DivergenceError,
    FrameNotFound,
    InvalidParameter,
    JointLimitError,
    PathFileError,
    PreflightError,
    ProjectionError,
    ProjikError,
    RetimingError,
    RobotFileError,
    SceneFileError,
    SingularityError,
    StalledError,
    StateError,
    StepError,
    UnknownRobot,
)
from .model.collision import CollisionSpec, merge_pairs, scene_pairs, self_collision_pairs
from .model.loading import list_robots, load_robot
from .model.scene import Scene, SceneObject, load_scene
from .paths.targets import Path, Target
from .paths.trajectories import (
    CircleTrajectory,
    LinearTrajectory,
    MotionLaw,
    make_trajectory,
    relative_trajectory,
)
from .paths.waypoints import WaypointPath, load_waypoints
from .solve.batch import solve_many
from .solve.ik import IKSolution, IKSolver, solve_ik
from .solve.objectives import (
    JointLimitDistance,
    Manipulability,
    NoObjective,
    Objective,
    ObstacleDistance,
    Sphere,
    make_objective,
)
from .solve.step import ProjectedIK, StepResult, TrackingConfig
from .solve.tracking import Tracker, TrackingResult, track

__version__ = "0.3.0"

__all__ = [
    # robots
    "list_robots",
    "load_robot",
    # the world and the robot's own body
    "Scene",
    "SceneObject",
    "load_scene",
    "scene_pairs",
    "self_collision_pairs",
    "merge_pairs",
    "CollisionSpec",
    # paths
    "CircleTrajectory",
    "LinearTrajectory",
    "MotionLaw",
    "Path",
    "Target",
    "WaypointPath",
    "load_waypoints",
    "make_trajectory",
    "relative_trajectory",
    # objectives
    "JointLimitDistance",
    "Manipulability",
    "NoObjective",
    "Objective",
    "ObstacleDistance",
    "Sphere",
    "make_objective",
    # tracking a path
    "ProjectedIK",
    "StepResult",
    "Tracker",
    "TrackingConfig",
    "TrackingResult",
    "track",
    # one pose, many poses
    "IKSolution",
    "IKSolver",
    "solve_ik",
    "solve_many",
    # errors
    "BatchError",
    "DimensionError",
    "DivergenceError",
    "FrameNotFound",
    "InvalidParameter",
    "JointLimitError",
    "PathFileError",
    "PreflightError",
    "ProjectionError",
    "ProjikError",
    "RetimingError",
    "RobotFileError",
    "SceneFileError",
    "SingularityError",
    "StalledError",
    "CollisionError",
    "StateError",
    "StepError",
    "UnknownRobot",
]
