"""projik: exact inverse kinematics of redundant arms, on Pinocchio.

Velocity (6) and acceleration (8) laws with null-space objectives (10-12) and the weighted
pseudo-inverse (13), pulled back onto the task manifold by coordinate (14) and velocity
(15-16) projection, after the seed paper *Inverse Kinematics Analysis of 7 DOF
Collaborative Robot by Using Coordinate and Velocity Projection Methods*.
"""

from .description import DHJoint, RobotDescription, load_description
from .errors import (
    DimensionError,
    FrameNotFound,
    InvalidParameter,
    PreflightError,
    ProjectionError,
    ProjikError,
    RetimingError,
    RobotFileError,
    UnknownRobot,
)
from .robot import KinematicState, Robot, load_robot

__version__ = "0.1.0"

__all__ = [
    "DHJoint",
    "DimensionError",
    "FrameNotFound",
    "InvalidParameter",
    "KinematicState",
    "PreflightError",
    "ProjectionError",
    "ProjikError",
    "RetimingError",
    "Robot",
    "RobotDescription",
    "RobotFileError",
    "UnknownRobot",
    "load_description",
    "load_robot",
]
