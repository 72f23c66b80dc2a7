"""Command-line front end of ``scripts/run_trajectory.py``: parsing, the run, the outputs.

Bad input never ends in a traceback: argument errors exit with code 2 and one message;
a :class:`~projik.errors.ProjikError` prints one ``error: ...`` line on stderr (exit 2, or 1
when the run itself stopped, e.g. an unreachable target, after writing what it computed).
SIGINT and SIGTERM (:mod:`~projik.cli.interrupts`) end the run with its history so far,
``"status": "interrupted"`` and exit 130 or 143. The output folder is locked for the run
(``.projik.lock``) and cleared of an earlier run's files first.

Vector values may start with a minus sign (``--end -0.1,0,0.9``):
:func:`split_negative_values` joins them to their flag before argparse sees them (the
parser of :func:`build_parser` does it itself in ``parse_args``). When a
part of the run takes longer than :data:`~projik.cli.progress.PROGRESS_AFTER_S` and stderr
is a terminal, one line says what it is doing (``projik: writing figures ...``,
:mod:`~projik.cli.progress`); fast parts stay silent. With two CPUs the four figures are
drawn by a second process, forked before the tracking
(:func:`~projik.cli.figures.start_figure_worker`), while this one writes the other outputs,
and a run of :data:`PARALLEL_BASELINE_STEPS` steps or more has the same run without
projection (the error figure's baseline) tracked by another while this one tracks it.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys
import warnings
from pathlib import Path

from ..errors import ProjikError, ProjikWarning
from ..model.collision import DEFAULT_CLEARANCE, scene_pairs, self_collision_pairs
from ..model.limits import SPEED_ROUNDING
from ..model.loading import list_robots, load_robot
from ..model.scene import Scene, load_scene
from ..paths.trajectories import TRAJECTORIES, Trajectory, make_trajectory, relative_trajectory
from ..paths.waypoints import load_waypoints
from ..report.limits import limit_warnings
from ..report.results import (
    OUTPUT_FILES,
    remove_previous_outputs,
    write_results,
    write_summary,
)
from ..solve.objectives import OBJECTIVES, Sphere, make_objective
from ..solve.saturation import MotionLimits
from ..solve.tracking import (
    LEVELS,
    LIMITS,
    PROJECTIONS,
    Tracker,
    TrackingConfig,
    TrackingHistory,
    TrackingResult,
)
from . import figures, progress
from .figures import Visuals, live_view, start_figure_worker
from .interrupts import LOCK_NAME, SIGNALS, OutputLock, quiet_numerics
from .parsing import (
    Parser,
    finite_number,
    number_vector,
    positive_number,
    vector_type,
)
from .preflight import check_steps, preflight
from .progress import PROGRESS

#: Default obstacle scene of ``--objective obstacle`` on the linear path (documented in the
#: README): a sphere of radius 5 cm beside the elbow's sweep along the straight line A->B.
#: Under the manipulability objective the arm passes within 1 mm of it (measured: 0.0005 m
#: at dt = 2 ms); with ``--objective obstacle`` (alpha = 1) the clearance stays above 7 cm.
DEFAULT_OBSTACLES = {"linear": [Sphere((0.25, 0.25, 0.20), 0.05)]}

#: From this many steps on, the run without projection is tracked by a second process
#: while this one tracks the run (a shorter run costs less than the fork).
PARALLEL_BASELINE_STEPS = 1000


_point = vector_type(3, "a point x,y,z [m]")
_rotation_vector = vector_type(3, "a rotation vector rx,ry,rz [rad]")


def _is_waypoint_file(traj: str) -> bool:
    return traj.lower().endswith(".csv")


def _traj(text):
    if text in TRAJECTORIES or _is_waypoint_file(text):
        return text
    raise argparse.ArgumentTypeError(f"invalid choice: {text!r} (choose "
                                     f"{', '.join(TRAJECTORIES)} or a waypoint file FILE.csv)")


def _sphere(text):
    x, y, z, r = number_vector(text, 4, "an obstacle x,y,z,r [m]")
    if r <= 0:
        raise argparse.ArgumentTypeError(f"obstacle radius must be positive, got {r}")
    return Sphere((x, y, z), r)


def _numbers(text):
    """``q1,...,qN``: any number of finite comma-separated values."""
    try:
        values = tuple(float(p) for p in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated numbers, got {text!r}") \
            from None
    if not all(math.isfinite(v) for v in values):
        raise argparse.ArgumentTypeError(f"expected finite numbers, got {text!r}")
    return values


def _lock(text):
    """``NAME=VALUE``: a joint and the value it is locked at [rad or m]."""
    name, sep, value = text.partition("=")
    try:
        number = float(value)
    except ValueError:
        number = math.nan
    if not sep or not name or not math.isfinite(number):
        raise argparse.ArgumentTypeError(f"--lock expects NAME=VALUE (a joint name and a "
                                         f"finite number), got {text!r}")
    return name, number


def _non_negative(text):
    value = finite_number(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"expected a non-negative number, got {text!r}")
    return value


def _add_path_options(p: argparse.ArgumentParser) -> None:
    """The desired path: its kind, its turning, a waypoint file's timing."""
    p.add_argument("--traj", type=_traj, default="linear",
                   metavar="{" + ",".join(TRAJECTORIES) + ",FILE.csv}",
                   help="desired path: the paper's straight line A->B, the circle, or a "
                        "waypoint file (CSV with a header x,y,z and optionally qw,qx,qy,qz "
                        "and t; see examples/README.md) (default: linear)")
    p.add_argument("--rotate", type=_rotation_vector, default=None, metavar="RX,RY,RZ",
                   help="turn the tool along the line or the circle by this rotation vector "
                        "[rad], world axes, with the same motion law as the position "
                        "(the rotation is for the pose task; the position task follows "
                        "the positions)")
    p.add_argument("--speed-limit", type=positive_number, default=None, metavar="M_PER_S",
                   help="peak speed [m/s] of a waypoint file without a t column: sets the "
                        "segment durations")
    p.add_argument("--angular-speed-limit", type=positive_number, default=None,
                   metavar="RAD_PER_S",
                   help="peak angular speed [rad/s] of a waypoint file without a t column "
                        "(default: 0.5)")
    p.add_argument("--blend", action="store_true",
                   help="join the waypoints with one twice-differentiable curve instead of "
                        "stopping at each")


def _add_robot_options(p: argparse.ArgumentParser) -> None:
    """The robot: which one, its frames, its locked joints, its start."""
    p.add_argument("--robot", default="cobot7",
                   help="cobot7, a bundled arm (panda, ur5, ...), a robot file (.toml) or "
                        "URDF (.urdf); 'list' prints the bundled names and exits "
                        "(default: cobot7)")
    p.add_argument("--ee", default=None,
                   help="end-effector frame: required for a .urdf robot, replaces a bundled "
                        "arm's tool frame")
    p.add_argument("--base", default=None,
                   help="base frame of the arm: only the joints between --base and --ee "
                        "move, the others are locked; the task's world is this frame "
                        "(default: the URDF's root, or the bundled arm's base)")
    p.add_argument("--lock", type=_lock, action="append", default=None, metavar="NAME=VALUE",
                   help="lock a joint at VALUE [rad, or m for a prismatic joint], "
                        "repeatable; joints off the --base/--ee chain are locked at neutral")
    p.add_argument("--package-dir", action="append", default=None, metavar="DIR",
                   help="folder searched first for package:// meshes, repeatable (then "
                        "ROS_PACKAGE_PATH, the URDF's folders, example-robot-data)")
    p.add_argument("--q0", type=_numbers, default=None, metavar="Q1,...,QN",
                   help="starting posture [rad, m for prismatic joints] (default: the robot "
                        "file's nominal, the bundled arm's posture, or the middle of the "
                        "joint ranges)")


def _add_law_options(p: argparse.ArgumentParser) -> None:
    """The law: task, level, weighting, objective, projections, step."""
    p.add_argument("--task", choices=("position", "pose"), default="position",
                   help="track the position (3 rows) or the pose, holding the initial "
                        "orientation (6 rows) (default: position)")
    p.add_argument("--level", choices=LEVELS, default="velocity",
                   help="velocity law (6) or acceleration law (8) (default: velocity)")
    p.add_argument("--weight", choices=("identity", "mass"), default="identity",
                   help="weight W of the pseudo-inverse (13) and metric of the projections: "
                        "I or M(q) (default: identity)")
    p.add_argument("--objective", choices=OBJECTIVES, default="manipulability",
                   help="null-space objective: manipulability (10), joint-limit distance "
                        "(11), obstacle distance (12: to the --obstacle spheres, or with "
                        "--scene to every collision pair), or none (default: manipulability)")
    p.add_argument("--alpha", type=finite_number, default=1.0,
                   help="gain of the objective gradient in z0 (9) (default: 1)")
    p.add_argument("--kd", type=_non_negative, default=10.0,
                   help="self-motion damping of the acceleration law, z0 = alpha grad phi - "
                        "kd qdot [1/s]; 0 is the paper's law literally (default: 10)")
    p.add_argument("--projection", choices=PROJECTIONS, default="both",
                   help="which projections to apply after each step (default: both)")
    p.add_argument("--limits", choices=LIMITS, default="hard",
                   help="hard: hold every joint inside its range and within its speed and "
                        "acceleration limits inside the law (a joint is saturated at its "
                        "bound and the others do the task; the path is slowed where the "
                        "limits do not let the task be done in full); ranges: hold only the "
                        "ranges (a joint is stopped at its limit; the run ends with "
                        "joint_limit when the others cannot do the task), the speeds "
                        "reported; soft: the paper's law literally, the ranges only in the "
                        "joint-limit objective, crossings reported (default: hard)")
    p.add_argument("--dt", type=positive_number, default=1e-3,
                   help="time step [s] (default: 0.001)")


def _add_run_options(p: argparse.ArgumentParser) -> None:
    """The path's timing and placement, the obstacles, the tolerance, the retiming."""
    p.add_argument("--duration", type=positive_number, default=None,
                   help="duration of the path [s] (default: 5; a waypoint file without a t "
                        "column: at least what the speed limits allow)")
    p.add_argument("--start", type=_point, default=None,
                   help="start point x,y,z of the line [m] (default: A = 0.52,-0.26,0.28)")
    p.add_argument("--end", type=_point, default=None,
                   help="end point x,y,z of the line [m] (default: B = 0.52,0.26,0.478)")
    p.add_argument("--relative", action="store_true",
                   help="place the path where the tool is at the starting posture: the line "
                        "keeps A->B's displacement, the circle its radius and plane, and "
                        "both start at the end-effector position")
    p.add_argument("--centre", type=_point, default=None,
                   help="centre x,y,z of the circle [m] (default: midpoint of A and B)")
    p.add_argument("--radius", type=positive_number, default=None,
                   help="radius of the circle [m] (default: 0.15)")
    p.add_argument("--obstacle", type=_sphere, action="append", default=None,
                   metavar="X,Y,Z,R",
                   help="obstacle sphere [m], repeatable; --objective obstacle without one "
                        "uses the default scene of the linear path")
    p.add_argument("--scene", type=Path, default=None, metavar="FILE",
                   help="world scene (TOML or YAML: boxes, spheres, cylinders, capsules, "
                        "meshes; see docs/scene.md): drawn, every link kept --clearance "
                        "away from it (unless --limits soft: only reported), its smallest "
                        "distance in summary.json")
    p.add_argument("--clearance", type=positive_number, default=DEFAULT_CLEARANCE,
                   metavar="M",
                   help="margin every collision pair keeps [m]: the run stops with status "
                        "collision where the path would need to go below it (default: "
                        f"{DEFAULT_CLEARANCE:g})")
    p.add_argument("--srdf", type=Path, default=None, metavar="FILE",
                   help="SRDF whose disable_collisions leave self-collision pairs out "
                        "(default: the SRDF beside the URDF, if any)")
    p.add_argument("--no-self-collision", action="store_true",
                   help="do not keep the robot's own links apart nor compute their smallest "
                        "distance (nor load its collision geometry for it); by default they "
                        "keep --clearance, unless --limits soft (only reported)")
    p.add_argument("--tol", type=positive_number, default=1e-13,
                   help="coordinate-projection tolerance [m] (default: 1e-13)")
    p.add_argument("--retime", action="store_true",
                   help="track the path once, give it the fastest timing that keeps every "
                        "joint within its velocity limits (toppra), and track that")


def _add_output_options(p: argparse.ArgumentParser) -> None:
    """What is written or shown."""
    p.add_argument("--out", type=Path, default=None,
                   help="output folder (default: results/<traj>/, for a waypoint file "
                        "results/<file name without .csv>/)")
    p.add_argument("--no-plots", action="store_true", help="do not write the PNG figures")
    p.add_argument("--no-html", action="store_true",
                   help="do not write the offline animation.html")
    p.add_argument("--viz", action="store_true",
                   help="play the run in a live Meshcat viewer (prints its URL)")
    p.add_argument("--speed", type=positive_number, default=1.0,
                   help="playback speed of --viz (default: 1, real time)")

def build_parser() -> argparse.ArgumentParser:
    """The parser of ``run_trajectory.py`` (it joins negative values to their flags)."""
    p = Parser(
        prog="run_trajectory.py",
        description="Track a desired end-effector path with the paper's IK (velocity or "
                    "acceleration law, null-space objective, coordinate and velocity "
                    "projection) and write trajectory.csv, summary.json, figures and an "
                    "offline Meshcat animation.",
        epilog="Exit codes: 0 done; 1 the run stopped (history written); 2 bad input or an "
               "output folder in use by another run; 130/143 interrupted by SIGINT/SIGTERM "
               "(the history so far written, status interrupted).")
    for add in (_add_path_options, _add_robot_options, _add_law_options, _add_run_options,
                _add_output_options):
        add(p)
    return p


def _table(summary: dict) -> str:
    def fmt(v, spec):
        return "-" if v is None else format(v, spec)
    rows = [
        ("robot", summary["robot"]), ("trajectory", summary["traj"]),
        ("task / level / weight", f"{summary['task']} / {summary['level']} / "
                                  f"{summary['weight']}"),
        ("objective / projection", f"{summary['objective']} / {summary['projection']}"),
        ("steps (dt)", f"{summary['steps']} ({summary['dt']:g} s)"),
        ("status", summary["status"]),
    ]
    if summary.get("stop_reason"):
        rows.append(("stopped", f"{summary['stop_reason']} at t = "
                                f"{fmt(summary.get('stop_time_s'), '.4f')} s"))
    if summary.get("slowed"):
        rows.append(("duration [s], slowed", f"{summary['duration_s']:.4f} (path: "
                                             f"{summary['nominal_duration_s']:g}; smallest "
                                             f"scale {summary['min_scale']:.3f} at t = "
                                             f"{summary['min_scale_time_s']:.3f} s)"))
    if summary.get("retimed_duration_s") is not None:
        rows.append(("duration [s], retimed", f"{summary['retimed_duration_s']:.4f} (path: "
                                              f"{summary['original_duration_s']:g})"))
    rows += [
        ("max |e| [m]", fmt(summary["max_position_error_m"], ".3e")),
        ("rms |e| [m]", fmt(summary["rms_position_error_m"], ".3e")),
    ]
    if summary.get("max_orientation_error_rad") is not None:
        rows.append(("max orientation error [rad]",
                     fmt(summary["max_orientation_error_rad"], ".3e")))
    rows += [
        ("max |J qdot - xdot_d| [m/s]", fmt(summary["max_velocity_residual"], ".3e")),
        ("min manipulability", fmt(summary["min_manipulability"], ".4f")),
        ("min joint-limit margin [rad]", _flag(fmt(summary["min_joint_limit_margin_rad"], ".4f"),
                                               _below(summary["min_joint_limit_margin_rad"]),
                                               "outside the range")),
        ("max |qdot| / velocity limit", _velocity_cell(summary)),
        ("min obstacle clearance [m]", _flag(fmt(summary["min_obstacle_clearance_m"], ".4f"),
                                             _below(summary["min_obstacle_clearance_m"]),
                                             "inside an obstacle")),
        ("min self distance [m]", _distance_cell(summary, "self", "self-collision")),
        ("min scene distance [m]", _distance_cell(summary, "scene", "inside a scene object")),
        ("max projection iterations", summary["max_projection_iterations"]),
    ]
    if "unprojected_max_position_error_m" in summary:
        rows.append(("same run, no projection: max |e| [m]",
                     fmt(summary["unprojected_max_position_error_m"], ".3e")))
    rows += [("wall time [s]", fmt(summary["wall_time_s"], ".3f")),
             ("cost per step [us]", fmt(summary["us_per_step"], ".1f"))]
    width = max(len(k) for k, _ in rows)
    return "\n".join(f"  {k:<{width}}  {v}" for k, v in rows)


def _below(value, level=0.0) -> bool:
    return value is not None and value < level


def _flag(text: str, flagged: bool, what: str) -> str:
    """A table cell with a trailing ``<-- what`` marker when ``flagged``."""
    return f"{text}  <-- {what}" if flagged else text


def _distance_cell(summary: dict, kind: str, what: str) -> str:
    """The smallest ``kind`` (``self`` or ``scene``) distance [m], its pair and its time."""
    d = summary.get(f"min_{kind}_distance_m")
    if d is None:
        return "-"
    pair, at = summary.get(f"{kind}_pair"), summary.get(f"min_{kind}_distance_time_s")
    where = f" ({' / '.join(pair)}, t = {at:.3f} s)" if pair and at is not None else ""
    return _flag(f"{d:.4f}{where}", d < 0.0, what)


def _velocity_cell(summary: dict) -> str:
    ratio = summary.get("max_joint_velocity_ratio")
    if ratio is None:
        return "- (no velocity limits)" if summary.get("velocity_limits") == "none" else "-"
    where = (f"{ratio:.3f} ({summary['velocity_limit_joint']}, t = "
             f"{summary['velocity_limit_time_s']:.3f} s)")
    return _flag(where, ratio > 1.0 + SPEED_ROUNDING, "above the limit")


def make_path(args: argparse.Namespace) -> Trajectory:
    """The desired path of a run: the line or the circle (turning the tool with
    ``--rotate``), or a waypoint file (``--speed-limit``, ``--angular-speed-limit``,
    ``--blend``, ``--duration``).

    Raises:
        ProjikError: Options that do not apply to the path; a malformed waypoint file
            (:class:`~projik.errors.PathFileError`).
    """
    if _is_waypoint_file(args.traj):
        shape_flags = [flag for flag, value in (
            ("--start", args.start), ("--end", args.end), ("--centre", args.centre),
            ("--radius", args.radius), ("--rotate", args.rotate)) if value is not None]
        if shape_flags:
            raise ProjikError(f"{' and '.join(shape_flags)} "
                              f"{'is' if len(shape_flags) == 1 else 'are'} for --traj linear "
                              "or curve; a waypoint file gives its own positions and "
                              "orientations")
        return load_waypoints(args.traj, speed_limit=args.speed_limit,
                              angular_speed_limit=args.angular_speed_limit, blend=args.blend,
                              duration=args.duration)
    file_flags = [flag for flag, value in (
        ("--speed-limit", args.speed_limit), ("--angular-speed-limit", args.angular_speed_limit),
        ("--blend", args.blend or None)) if value is not None]
    if file_flags:
        raise ProjikError(f"{' and '.join(file_flags)} "
                          f"{'is' if len(file_flags) == 1 else 'are'} for a waypoint file "
                          f"(--traj FILE.csv), not for --traj {args.traj}")
    if args.traj == "curve" and (args.start or args.end):
        raise ProjikError("--start/--end apply to --traj linear; use --centre/--radius")
    return make_trajectory(args.traj, args.start, args.end, args.duration, args.centre,
                           args.radius, rotate=args.rotate)


def print_robot_list(out=None) -> None:
    """The table of ``--robot list``: name, dof, base -> tool frames, source."""
    out = sys.stdout if out is None else out
    infos = list_robots()
    width = max(len(i.name) for i in infos)
    frames = [f"{i.base} -> {i.tool}" for i in infos]
    fw = max(len(f) for f in frames)
    out.write(f"{'robot':<{width}}  dof  {'base -> tool':<{fw}}  source\n")
    for info, f in zip(infos, frames, strict=True):
        out.write(f"{info.name:<{width}}  {info.dof:>3}  {f:<{fw}}  {info.source}\n")


def _figure_robot(args: argparse.Namespace):
    """The robot of ``args`` without its geometry, for the figure process (silent: this
    process reports the loading's warnings)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return load_robot(args.robot, args.ee, base=args.base, package_dirs=args.package_dir,
                          locked=args.lock, q0=args.q0, geometry=False)


def _load(args: argparse.Namespace):
    """The robot of ``args``; each projik warning of the loading is one ``warning:`` line."""
    needs_geometry = (not args.no_html or args.viz or args.objective == "obstacle"
                      or bool(args.obstacle) or args.scene is not None
                      or not args.no_self_collision)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", ProjikWarning)
        robot = load_robot(args.robot, args.ee, base=args.base, package_dirs=args.package_dir,
                           locked=args.lock, q0=args.q0, geometry=needs_geometry)
    for w in caught:
        if issubclass(w.category, ProjikWarning):
            sys.stderr.write(f"warning: {w.message}\n")
        else:
            warnings.showwarning(w.message, w.category, w.filename, w.lineno)
    return robot


def _desired_path(args: argparse.Namespace, robot) -> Trajectory:
    """The path of ``args``, placed at the tool for ``--relative``."""
    if not args.relative:
        return make_path(args)
    if args.start or args.end or args.centre:
        raise ProjikError("--relative places the path at the tool; --start/--end/--centre "
                          "give absolute points: use one or the other")
    if _is_waypoint_file(args.traj):
        raise ProjikError("--relative places the line or the circle at the tool; a "
                          "waypoint file gives absolute points")
    make_path(args)  # the same checks of the path's options
    return relative_trajectory(args.traj, robot.ee_pose(robot.nominal).translation, args.duration,
                               args.radius, rotate=args.rotate)


def _objective(args: argparse.Namespace, robot, obstacles: list):
    """The null-space objective of ``args``: with ``--scene``, ``--objective obstacle``
    acts on every collision pair of the run (the robot's own body, the scene and the
    ``--obstacle`` spheres), else on the spheres."""
    pairs = (_held_pairs(args) if args.objective == "obstacle" and args.scene is not None
             else None)
    return make_objective(args.objective, robot, args.task, obstacles, pairs=pairs)


def _obstacles(args: argparse.Namespace) -> list:
    """The obstacle spheres of ``args`` (the default scene for ``--objective obstacle``
    without ``--scene``)."""
    obstacles = list(args.obstacle or [])
    if args.objective == "obstacle" and not obstacles and args.scene is None:
        if args.relative:
            raise ProjikError("--objective obstacle with --relative needs --obstacle X,Y,Z,R "
                              "(the default scene is placed for the paper's line)")
        if args.traj not in DEFAULT_OBSTACLES:
            raise ProjikError("--objective obstacle on this path needs --obstacle X,Y,Z,R")
        obstacles = list(DEFAULT_OBSTACLES[args.traj])
    return obstacles


def _collision_pairs(args, robot, obstacles) -> None:
    """Read ``--scene`` and build the pairs whose distances the summary reports, into
    ``args.clearance_pairs`` (``self_pairs``, ``scene_pairs``) and ``args.scene_objects``
    (drawn in animation.html): the robot's own body (unless ``--no-self-collision``, or
    it has no collision geometry), the scene and the ``--obstacle`` spheres."""
    scene = load_scene(args.scene) if args.scene is not None else Scene()
    args.scene_objects = list(scene.objects)
    world = scene.plus_spheres(obstacles)
    if args.srdf is not None and args.no_self_collision:
        raise ProjikError("--srdf gives the self-collision pairs; --no-self-collision "
                          "turns them off: use one or the other")
    checked = robot.collision_model.ngeoms > 0 and not args.no_self_collision
    args.clearance_pairs = {
        "self_pairs": self_collision_pairs(robot, args.srdf) if checked else None,
        "scene_pairs": scene_pairs(robot, world) if len(world) else None}


def _held_pairs(args) -> list:
    """The collision pairs of ``args`` (the robot's own body, the scene) the run holds at
    the margin (the tracker leaves them alone with ``--limits soft``)."""
    return [pairs for pairs in args.clearance_pairs.values() if pairs is not None]


def _track(args, robot, trajectory, config, obstacles, with_baseline, meta, checked):
    """The run (retimed with ``--retime``) and, when drawn, the same run without
    projection (by a second process from :data:`PARALLEL_BASELINE_STEPS` steps of the
    preflight report ``checked`` on). Returns ``(trajectory, result, baseline)``; ``meta``
    gets the durations of a retimed run."""
    def track_baseline(path) -> TrackingResult:
        # the same run without projection, for the error figure and the summary
        base_cfg = TrackingConfig(**{**config.__dict__, "projection": "none"})
        base_obj = _objective(args, robot, obstacles)
        return Tracker(robot, path, base_cfg, base_obj, obstacles).run()

    helper = None
    if (with_baseline and not args.retime and checked.steps >= PARALLEL_BASELINE_STEPS
            and figures.can_fork()):
        # a second process tracks the baseline while this one tracks the run
        helper = figures.Worker(lambda receive: track_baseline(trajectory),
                                "tracking the run without projection")
        helper.cancel()  # it needs no job: the path came with the fork
    try:
        if args.retime:
            meta["original_duration_s"] = trajectory.duration
            trajectory, result, retimed = _retimed(args, robot, trajectory, config, obstacles,
                                                   with_baseline, checked.row_bytes)
            # None when the geometric pass stopped: that run is then the one reported
            meta["retimed_duration_s"] = trajectory.duration if retimed else None
        else:
            objective = _objective(args, robot, obstacles)
            result = Tracker(robot, trajectory, config, objective, obstacles,
                             _held_pairs(args)).run()
    except BaseException:
        if helper is not None:
            helper.stop()  # it writes nothing: its run is of no use now
        raise
    if _interrupted(result):  # the run is reported as it is, without its baseline
        if helper is not None:
            helper.stop()
        return trajectory, result, None
    try:
        if helper is not None:
            return trajectory, result, helper.join()
        return trajectory, result, track_baseline(trajectory) if with_baseline else None
    except KeyboardInterrupt:  # while waiting for the baseline: the run itself is whole
        SIGNALS.note()
        if helper is not None:
            helper.stop()
        return trajectory, result, None


def _interrupted(result: TrackingResult) -> bool:
    """Whether the run was interrupted (its loop, or any part after a signal came)."""
    return SIGNALS.received is not None or result.status == "interrupted"


def _untracked(robot, config: TrackingConfig, args) -> TrackingResult:
    """The result of a run interrupted before its first step: no history."""
    history = TrackingHistory.from_steps([], robot.dof, config.rows)
    return TrackingResult(history, "interrupted", "interrupted before the first step",
                          config, 0, 0.0, args.objective, robot.lower, robot.upper)


def _skipped(args, out: Path) -> list[str]:
    """The outputs of a full run that ``out`` lacks (those ``args`` asked for)."""
    wanted = [name for name in OUTPUT_FILES
              if not (name.endswith(".png") and args.no_plots)
              and not (name == "animation.html" and args.no_html)]
    return [name for name in wanted if not (out / name).is_file()]


def _write_interrupted(args, robot, trajectory, result, obstacles, out, meta) -> int:
    """An interrupted run: its history so far in trajectory.csv and summary.json (status
    ``interrupted``, ``interrupted_by`` the signal, ``skipped`` the outputs not written);
    the figures and the page are not drawn. Returns the exit code of the signal."""
    signal_name = SIGNALS.name if SIGNALS.received is not None else "SIGINT"
    result = dataclasses.replace(result, status="interrupted",
                                 message=f"interrupted by {signal_name}")
    PROGRESS.stage("writing trajectory.csv and summary.json")
    summary = write_results(out, result, meta, robot.joint_names,
                            joint_units=robot.joint_units, robot=robot, obstacles=obstacles,
                            duration=trajectory.duration, **args.clearance_pairs)
    summary["skipped"] = _skipped(args, out)
    summary["interrupted_by"] = signal_name
    write_summary(out / "summary.json", summary)
    PROGRESS.done()
    print(f"projik: {robot.name}, {trajectory.name} path, {len(result.history)} samples "
          f"-> {out}/ (interrupted)", flush=True)
    print(_table(summary), flush=True)
    at = summary.get("stop_time_s")
    when = f" at t = {at:.4f} s" if at is not None else ""
    not_written = f"; not written: {', '.join(summary['skipped'])}" if summary["skipped"] else ""
    sys.stderr.write(f"error: interrupted by {signal_name}{when}: the history so far is in "
                     f"{out}/trajectory.csv and summary.json{not_written}\n")
    return SIGNALS.exit_code()


def _clearance_profile(args, robot, result) -> dict | None:
    """The smallest distance of the self and scene pairs at every recorded step, up to the
    influence distance (the objective figure's clearance panel), when figures are drawn
    and there are pairs."""
    h = result.history
    pairs = {kind: args.clearance_pairs.get(f"{kind}_pairs") for kind in ("self", "scene")}
    if args.no_plots or not len(h) or all(p is None for p in pairs.values()):
        return None
    c = result.config
    cap = c.clearance + c.influence
    profile = {kind: p.profile(robot, h.t, h.q, cap) for kind, p in pairs.items()
               if p is not None}
    return {"margin": c.clearance, "cap": cap, **profile}


def _write(args, robot, trajectory, result, baseline, obstacles, out, meta, worker) -> dict:
    """Every output of the run: the files, the table, the limit warnings, the figures and
    the page (the figures by ``worker`` when there is one). Returns the summary."""
    args.clearance_profile = _clearance_profile(args, robot, result)
    visuals = Visuals(args, robot, trajectory, result, baseline, obstacles, out, worker)
    try:
        visuals.start()  # hands the run to the figure process, if there is one
        PROGRESS.stage("writing trajectory.csv and summary.json")
        summary = write_results(out, result, meta, robot.joint_names, baseline,
                                joint_units=robot.joint_units, robot=robot,
                                obstacles=obstacles, duration=trajectory.duration,
                                **args.clearance_pairs)
        PROGRESS.done()
        print(f"projik: {robot.name}, {trajectory.name} path, {len(result.history)} samples "
              f"-> {out}/", flush=True)
        print(_table(summary), flush=True)
        for line in limit_warnings(summary):
            sys.stderr.write(line + "\n")
        visuals.finish()
    finally:
        visuals.abandon()
    return summary


def run(args: argparse.Namespace, worker: figures.Worker | None = None) -> int:
    """Run one tracking job from parsed arguments; returns the exit code.

    Args:
        args: The parsed command line (:func:`build_parser`).
        worker: The figure process (:func:`~projik.cli.figures.start_figure_worker`), or
            ``None`` to draw the figures in this process.
    """
    if args.robot == "list":
        print_robot_list()
        return 0
    robot = _load(args)
    rows = 3 if args.task == "position" else 6
    if robot.dof < rows:
        raise ProjikError(f"robot '{robot.name}' has {robot.dof} joints; the {args.task} task "
                          f"has {rows} rows and needs at least {rows} joints")
    trajectory = _desired_path(args, robot)
    obstacles = _obstacles(args)
    _collision_pairs(args, robot, obstacles)
    config = TrackingConfig(task=args.task, level=args.level, weight=args.weight,
                            projection=args.projection, alpha=args.alpha, kd=args.kd,
                            dt=args.dt, tol=args.tol, limits=args.limits,
                            clearance=args.clearance)
    out = args.out if args.out is not None else Path("results") / Path(args.traj).stem
    with_baseline = config.projection != "none" and not args.no_plots
    if args.retime:
        from ..paths.retiming import require_velocity_limits  # toppra: only for --retime
        require_velocity_limits(robot)

    def probe(path):  # a short run of the same configuration, for its memory per step
        Tracker(robot, path, config, _objective(args, robot, obstacles), obstacles).run()

    # refuse what cannot succeed before anything is computed or written
    checked = preflight(robot, trajectory, dt=args.dt, tol=args.tol, task=args.task,
                        obstacles=obstacles, out=out, runs=2 if with_baseline else 1,
                        probe=probe)
    for line in checked.warnings:
        sys.stderr.write(line + "\n")
    SIGNALS.check()  # an interrupt during the preflight's probe: nothing is computed yet
    lock = OutputLock(out / LOCK_NAME, f"the output folder {out}", remove=True).acquire()
    try:
        args.locked_out = out  # from here on an interrupt writes what the run has
        remove_previous_outputs(out)  # the folder holds one run's files, never two runs'
        return _run_locked(args, robot, trajectory, config, obstacles, out, with_baseline,
                           checked, worker)
    finally:
        if worker is not None:  # reaped before another run may take the folder
            worker.wait()
        lock.release()


def _run_locked(args, robot, trajectory, config, obstacles, out, with_baseline, checked,
                worker) -> int:
    """The run and its outputs, in the locked and cleared output folder ``out``; an
    interruption writes the history so far (:func:`_write_interrupted`)."""
    meta = {"robot": robot.name, "traj": trajectory.name, "ee_frame": robot.ee_frame,
            "base_frame": robot.base_frame, "relative": bool(args.relative),
            "q0": robot.nominal.tolist(), "joint_units": robot.joint_units,
            "locked_joints": robot.locked_joints}
    try:
        trajectory, result, baseline = _track(args, robot, trajectory, config, obstacles,
                                              with_baseline, meta, checked)
    except KeyboardInterrupt:  # before the tracking loop began
        SIGNALS.note()
        result = _untracked(robot, config, args)
    if _interrupted(result):
        return _write_interrupted(args, robot, trajectory, result, obstacles, out, meta)
    try:
        summary = _write(args, robot, trajectory, result, baseline, obstacles, out, meta,
                         worker)
    except KeyboardInterrupt:  # the run is whole; its outputs are not
        SIGNALS.note()
        return _write_interrupted(args, robot, trajectory, result, obstacles, out, meta)
    if args.viz and len(result.history):
        live_view(args, robot, trajectory, result, obstacles)
    if summary.get("stop_reason") is not None:
        sys.stderr.write(f"error: {result.message} (history so far in {out}/trajectory.csv)\n")
        return 1
    return 0


def _retimed(args, robot, trajectory, config, obstacles, with_baseline, row_bytes=None):
    """``--retime``: the geometric pass, toppra's timing, and the tracked retimed run.

    Returns ``(path, result, retimed)``; when the geometric pass stopped early, that pass
    and ``retimed = False`` (there is no path the arm can follow to retime)."""
    from ..paths.retiming import retime_and_track

    rows = 3 if args.task == "position" else 6

    def track_path(path, limits=config.limits):
        check_steps(path.duration, args.dt, robot.dof, rows, 3 if with_baseline else 2,
                    row_bytes=row_bytes)
        objective = _objective(args, robot, obstacles)
        return Tracker(robot, path, dataclasses.replace(config, limits=limits), objective,
                       obstacles, _held_pairs(args)).run()

    # the joint path at the path's own timing: with limits="hard" the geometric pass does
    # not slow (a slowed pass repeats path times where the joints still move)
    geometric = track_path(trajectory, "ranges" if config.limits == "hard" else config.limits)
    h = geometric.history
    if not len(h) or h.path_time[-1] < trajectory.duration - 1e-9 * max(1.0,
                                                                         trajectory.duration):
        return trajectory, geometric, False  # it stopped: nothing to retime, report where
    # the timing within the acceleration limits the law holds (with limits="hard")
    accel = (MotionLimits.from_robot(robot, config.acceleration_limit).acceleration
             if config.limits == "hard" else None)
    run = retime_and_track(robot, trajectory, track_path, geometric=geometric,
                           acceleration_limit=accel)
    return run.path, run.result, True


def main(argv=None) -> int:
    """Entry point of ``scripts/run_trajectory.py``.

    Exit codes: 0 done; 1 the run stopped (history written); 2 bad input or a busy output
    folder; 130 (SIGINT, Ctrl-C) or 143 (SIGTERM) interrupted (the history so far written
    once the run has started)."""
    warnings.filterwarnings("ignore", category=UserWarning, module="pinocchio")
    parser = build_parser()
    args = parser.parse_args(argv)  # the parser joins negative values to their flags
    # a diverging run is reported by its status, not by numpy's warnings
    with quiet_numerics(), SIGNALS.handling():
        return _main(args)


def _main(args: argparse.Namespace) -> int:
    # before any thread of ours starts
    worker = None
    PROGRESS.enabled = progress.stderr_is_terminal()
    try:
        worker = start_figure_worker(args, lambda: _figure_robot(args))
        PROGRESS.stage("tracking the path")
        return run(args, worker)
    except ProjikError as exc:
        PROGRESS.done()
        sys.stderr.write(f"error: {exc}\n")
        return 2
    except OSError as exc:  # e.g. the disk filled up while writing the results
        sys.stderr.write(f"error: cannot write the results: {exc}\n")
        return 2
    except KeyboardInterrupt:
        PROGRESS.done()
        SIGNALS.note()
        out = getattr(args, "locked_out", None)
        sys.stderr.write(f"error: interrupted by {SIGNALS.name} " + (
            "before the run started; nothing was written\n" if out is None else
            f"while writing the results; what is whole is in {out}/\n"))
        return SIGNALS.exit_code()
    finally:
        PROGRESS.done()
        if worker is not None:  # reaps it if run() failed before handing over the figures
            worker.wait()
