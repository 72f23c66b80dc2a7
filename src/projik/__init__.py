"""projik: exact inverse kinematics of redundant arms, on Pinocchio.

Velocity (6) and acceleration (8) laws with null-space objectives (10-12) and the weighted
pseudo-inverse (13), pulled back onto the task manifold by coordinate (14) and velocity
(15-16) projection, after *Inverse Kinematics Analysis of 7 DOF Collaborative Robot by
Using Coordinate and Velocity Projection Methods* (the project's reading of it is in
``docs/paper-notes.md``).

What a user needs::

    import projik

    robot = projik.load_robot("cobot7")
    path = projik.LinearTrajectory(start=(0.52, -0.26, 0.28), end=(0.52, 0.26, 0.478))
    result = projik.track(robot, path, projik.TrackingConfig(), projik.Manipulability())
    ik = projik.ProjectedIK(robot, projik.TrackingConfig())   # one step per control cycle
"""

from .errors import (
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
    StateError,
    StepError,
    UnknownRobot,
)
from .model.description import DHJoint, RobotDescription, load_description
from .model.loading import list_robots, load_robot
from .model.robot import KinematicState, Robot
from .paths.targets import Path, Target
from .paths.trajectories import CircleTrajectory, LinearTrajectory, MotionLaw, make_trajectory
from .paths.waypoints import WaypointPath, load_waypoints
from .solve.laws import WeightedPseudoInverse, acceleration_law, velocity_law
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
from .solve.tracking import Tracker, TrackingHistory, TrackingResult, track

__version__ = "0.2.0"

__all__ = [
    "CircleTrajectory",
    "DHJoint",
    "DimensionError",
    "DivergenceError",
    "FrameNotFound",
    "InvalidParameter",
    "JointLimitDistance",
    "JointLimitError",
    "KinematicState",
    "LinearTrajectory",
    "Manipulability",
    "MotionLaw",
    "NoObjective",
    "Objective",
    "ObstacleDistance",
    "Path",
    "PathFileError",
    "PreflightError",
    "ProjectedIK",
    "ProjectionError",
    "ProjikError",
    "RetimingError",
    "Robot",
    "RobotDescription",
    "RobotFileError",
    "Sphere",
    "StateError",
    "StepError",
    "StepResult",
    "Target",
    "Tracker",
    "TrackingConfig",
    "TrackingHistory",
    "TrackingResult",
    "UnknownRobot",
    "WaypointPath",
    "WeightedPseudoInverse",
    "acceleration_law",
    "list_robots",
    "load_description",
    "load_robot",
    "load_waypoints",
    "make_objective",
    "make_trajectory",
    "track",
    "velocity_law",
]
