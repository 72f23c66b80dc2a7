"""The public face: ``projik.__all__`` is what a user calls, each name with a docstring, and
the names that left it are still importable from their modules."""

from __future__ import annotations

import inspect
import re
import subprocess
import sys
from pathlib import Path

import projik

#: What ``import projik`` offers: robots, paths, objectives, tracking, single-pose IK and
#: batches, errors.
PUBLIC = {
    # robots
    "load_robot", "list_robots",
    # the world and the robot's own body
    "Scene", "SceneObject", "load_scene", "scene_pairs", "self_collision_pairs",
    "merge_pairs", "CollisionSpec",
    # paths and waypoints
    "Target", "Path", "LinearTrajectory", "CircleTrajectory", "MotionLaw", "WaypointPath",
    "load_waypoints", "make_trajectory", "relative_trajectory",
    # objectives (10)-(12)
    "Objective", "NoObjective", "Manipulability", "JointLimitDistance", "ObstacleDistance",
    "Sphere", "make_objective",
    # tracking a path
    "TrackingConfig", "ProjectedIK", "StepResult", "track", "Tracker", "TrackingResult",
    # one pose, many poses
    "solve_ik", "IKSolver", "IKSolution", "solve_many",
    # errors
    "ProjikError", "BatchError", "CollisionError", "DimensionError", "DivergenceError",
    "FrameNotFound",
    "InvalidParameter",
    "JointLimitError", "PathFileError", "PreflightError", "ProjectionError", "RetimingError",
    "RobotFileError", "SceneFileError", "SingularityError", "StalledError", "StateError",
    "StepError",
    "UnknownRobot",
}


def test_all_is_exactly_the_public_face():
    assert len(projik.__all__) == len(set(projik.__all__)), "a name is listed twice"
    assert set(projik.__all__) == PUBLIC


def test_every_public_name_is_there_and_documented():
    for name in projik.__all__:
        obj = getattr(projik, name)
        doc = inspect.getdoc(obj)
        assert doc and doc.strip(), f"projik.{name} has no docstring"
        assert not doc.startswith(("Create and return a new object", "Initialize self")), name


def test_the_api_reference_lists_the_public_face():
    page = (Path(__file__).resolve().parents[1] / "docs" / "api" / "index.rst").read_text("utf-8")
    listed = set(re.findall(r"`projik\.(\w+) <projik\.[\w.]+>`", page))
    assert listed == PUBLIC
    for name in PUBLIC:  # each points to where the name is defined
        module = getattr(projik, name).__module__
        assert f"`projik.{name} <{module}.{name}>`" in page, name


def test_star_import_gives_the_public_face():
    namespace: dict = {}
    exec("from projik import *", namespace)
    assert PUBLIC <= set(namespace)
    assert "velocity_law" not in namespace


def test_the_laws_live_in_their_module():
    from projik.solve.laws import WeightedPseudoInverse, acceleration_law, velocity_law

    assert callable(velocity_law) and callable(acceleration_law)
    assert inspect.isclass(WeightedPseudoInverse)
    for name in ("velocity_law", "acceleration_law", "WeightedPseudoInverse", "Robot"):
        assert name not in projik.__all__


def test_version_is_the_package_version():
    text = (Path(__file__).resolve().parents[1] / "pyproject.toml").read_text("utf-8")
    assert f'\nversion = "{projik.__version__}"\n' in text
    assert projik.__version__ == "0.3.0"


def test_import_projik_does_not_load_scipy_linalg():
    """``import projik`` (the single-pose solver and the batches included) does not import
    scipy.linalg (about 0.2 s): its BLAS and LAPACK wrappers load on the first kernel call,
    or when an ``IKSolver`` is made, so the main command starts faster."""
    code = ("import sys, projik; assert 'scipy.linalg' not in sys.modules, 'scipy.linalg'; "
            "assert 'projik.solve.ik' in sys.modules; projik.IKSolver(projik.load_robot("
            "'cobot7', geometry=False)); assert 'scipy.linalg' in sys.modules")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 0, proc.stderr
