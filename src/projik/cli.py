"""Command-line front end of ``scripts/run_trajectory.py``: parsing, the run, the outputs.

Bad input never ends in a traceback: argument errors exit with code 2 and one message;
a :class:`~projik.errors.ProjikError` prints one ``error: ...`` line on stderr (exit 2, or 1
when the run itself stopped, e.g. an unreachable target, after writing what it computed).
"""

from __future__ import annotations

import argparse
import math
import re
import sys
import warnings
from pathlib import Path

import numpy as np

from .errors import ProjikError, ProjikWarning
from .loading import list_robots, load_robot
from .objectives import OBJECTIVES, Sphere, make_objective
from .results import write_results
from .tracking import LEVELS, PROJECTIONS, Tracker, TrackingConfig, TrackingResult
from .trajectories import TRAJECTORIES, Trajectory, make_trajectory, relative_trajectory

#: Default obstacle scene of ``--objective obstacle`` on the linear path (documented in the
#: README): a sphere of radius 5 cm beside the elbow's sweep along the straight line A->B.
#: Under the manipulability objective the arm passes within 1 mm of it (measured: 0.0005 m
#: at dt = 2 ms); with ``--objective obstacle`` (alpha = 1) the clearance stays above 7 cm.
DEFAULT_OBSTACLES = {"linear": [Sphere((0.25, 0.25, 0.20), 0.05)]}


#: A comma-separated list of numbers that starts with a minus sign (``--q0 -0.5,1,0``) is a
#: value, not an option.
_NEGATIVE_NUMBERS = re.compile(r"^-\d*\.?\d+(e[-+]?\d+)?(,\s*[-+]?\d*\.?\d+(e[-+]?\d+)?)*$",
                               re.IGNORECASE)


class _Parser(argparse.ArgumentParser):
    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        # argparse reads "-0.5,1,0" as an unknown option; only a lone number is a value
        self._negative_number_matcher = _NEGATIVE_NUMBERS

    def error(self, message):  # one line, exit 2, no usage dump
        sys.stderr.write(f"error: {message}\n")
        raise SystemExit(2)


def _vector(text: str, size: int, name: str) -> tuple[float, ...]:
    parts = text.split(",")
    try:
        values = tuple(float(p) for p in parts)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{name} must be {size} comma-separated numbers, "
                                         f"got {text!r}") from None
    if len(values) != size or not all(math.isfinite(v) for v in values):
        raise argparse.ArgumentTypeError(f"{name} must be {size} finite comma-separated "
                                         f"numbers, got {text!r}")
    return values


def _point(text):
    return _vector(text, 3, "a point x,y,z [m]")


def _sphere(text):
    x, y, z, r = _vector(text, 4, "an obstacle x,y,z,r [m]")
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


def _positive(text):
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive number, got {text!r}") from None
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"expected a positive number, got {text!r}")
    return value


def _finite(text):
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"expected a finite number, got {text!r}")
    return value


def _non_negative(text):
    value = _finite(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"expected a non-negative number, got {text!r}")
    return value


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(
        prog="run_trajectory.py",
        description="Track a desired end-effector path with the paper's IK (velocity or "
                    "acceleration law, null-space objective, coordinate and velocity "
                    "projection) and write trajectory.csv, summary.json, figures and an "
                    "offline Meshcat animation.")
    p.add_argument("--traj", choices=TRAJECTORIES, default="linear",
                   help="desired path: the paper's straight line A->B, or a circle of radius "
                        "0.15 m in the plane x = 0.52 m (default: linear)")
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
                        "(11), obstacle distance (12), or none (default: manipulability)")
    p.add_argument("--alpha", type=_finite, default=1.0,
                   help="gain of the objective gradient in z0 (9) (default: 1)")
    p.add_argument("--kd", type=_non_negative, default=10.0,
                   help="self-motion damping of the acceleration law, z0 = alpha grad phi - "
                        "kd qdot [1/s]; 0 is the paper's law literally (default: 10)")
    p.add_argument("--projection", choices=PROJECTIONS, default="both",
                   help="which projections to apply after each step (default: both)")
    p.add_argument("--dt", type=_positive, default=1e-3, help="time step [s] (default: 0.001)")
    p.add_argument("--duration", type=_positive, default=None,
                   help="duration of the path [s] (default: 5)")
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
    p.add_argument("--radius", type=_positive, default=None,
                   help="radius of the circle [m] (default: 0.15)")
    p.add_argument("--obstacle", type=_sphere, action="append", default=None,
                   metavar="X,Y,Z,R",
                   help="obstacle sphere [m], repeatable; --objective obstacle without one "
                        "uses the default scene of the linear path")
    p.add_argument("--tol", type=_positive, default=1e-13,
                   help="coordinate-projection tolerance [m] (default: 1e-13)")
    p.add_argument("--out", type=Path, default=None,
                   help="output folder (default: results/<traj>/)")
    p.add_argument("--no-plots", action="store_true", help="do not write the PNG figures")
    p.add_argument("--no-html", action="store_true",
                   help="do not write the offline animation.html")
    p.add_argument("--viz", action="store_true",
                   help="play the run in a live Meshcat viewer (prints its URL)")
    p.add_argument("--speed", type=_positive, default=1.0,
                   help="playback speed of --viz (default: 1, real time)")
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
        ("max |e| [m]", fmt(summary["max_position_error_m"], ".3e")),
        ("rms |e| [m]", fmt(summary["rms_position_error_m"], ".3e")),
    ]
    if summary.get("max_orientation_error_rad") is not None:
        rows.append(("max orientation error [rad]",
                     fmt(summary["max_orientation_error_rad"], ".3e")))
    rows += [
        ("max |J qdot - xdot_d| [m/s]", fmt(summary["max_velocity_residual"], ".3e")),
        ("min manipulability", fmt(summary["min_manipulability"], ".4f")),
        ("min joint-limit margin [rad]", fmt(summary["min_joint_limit_margin_rad"], ".4f")),
        ("min obstacle clearance [m]", fmt(summary["min_obstacle_clearance_m"], ".4f")),
        ("max projection iterations", summary["max_projection_iterations"]),
    ]
    if "unprojected_max_position_error_m" in summary:
        rows.append(("same run, no projection: max |e| [m]",
                     fmt(summary["unprojected_max_position_error_m"], ".3e")))
    rows += [("wall time [s]", fmt(summary["wall_time_s"], ".3f")),
             ("cost per step [us]", fmt(summary["us_per_step"], ".1f"))]
    width = max(len(k) for k, _ in rows)
    return "\n".join(f"  {k:<{width}}  {v}" for k, v in rows)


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


def _load(args: argparse.Namespace):
    """The robot of ``args``; each projik warning of the loading is one ``warning:`` line."""
    needs_geometry = (not args.no_html or args.viz or args.objective == "obstacle"
                      or bool(args.obstacle))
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


def run(args: argparse.Namespace) -> int:
    """Run one tracking job from parsed arguments; returns the exit code."""
    if args.robot == "list":
        print_robot_list()
        return 0
    robot = _load(args)
    rows = 3 if args.task == "position" else 6
    if robot.dof < rows:
        raise ProjikError(f"robot '{robot.name}' has {robot.dof} joints; the {args.task} task "
                          f"has {rows} rows and needs at least {rows} joints")
    if args.traj == "curve" and (args.start or args.end):
        raise ProjikError("--start/--end apply to --traj linear; use --centre/--radius")
    if args.relative:
        if args.start or args.end or args.centre:
            raise ProjikError("--relative places the path at the tool; --start/--end/--centre "
                              "give absolute points: use one or the other")
        trajectory: Trajectory = relative_trajectory(
            args.traj, robot.ee_position(robot.nominal), args.duration, args.radius)
    else:
        trajectory = make_trajectory(args.traj, args.start, args.end, args.duration,
                                     args.centre, args.radius)
    obstacles = list(args.obstacle or [])
    if args.objective == "obstacle" and not obstacles:
        if args.relative:
            raise ProjikError("--objective obstacle with --relative needs --obstacle X,Y,Z,R "
                              "(the default scene is placed for the paper's line)")
        if args.traj not in DEFAULT_OBSTACLES:
            raise ProjikError("--objective obstacle on this path needs --obstacle X,Y,Z,R")
        obstacles = list(DEFAULT_OBSTACLES[args.traj])
    config = TrackingConfig(task=args.task, level=args.level, weight=args.weight,
                            projection=args.projection, alpha=args.alpha, kd=args.kd,
                            dt=args.dt, tol=args.tol)
    objective = make_objective(args.objective, robot, args.task, obstacles)
    out = args.out if args.out is not None else Path("results") / args.traj
    out.mkdir(parents=True, exist_ok=True)

    result = Tracker(robot, trajectory, config, objective, obstacles).run()
    meta = {"robot": robot.name, "traj": trajectory.name, "ee_frame": robot.ee_frame,
            "base_frame": robot.base_frame, "relative": bool(args.relative),
            "q0": robot.nominal.tolist(), "joint_units": robot.joint_units,
            "locked_joints": robot.locked_joints}
    baseline: TrackingResult | None = None
    if config.projection != "none" and not args.no_plots:
        # the same run without projection, for the error figure and the summary
        base_cfg = TrackingConfig(**{**config.__dict__, "projection": "none"})
        base_obj = make_objective(args.objective, robot, args.task, obstacles)
        baseline = Tracker(robot, trajectory, base_cfg, base_obj, obstacles).run()
    summary = write_results(out, result, meta, robot.joint_names, baseline,
                            joint_units=robot.joint_units)
    print(f"projik: {robot.name}, {trajectory.name} path, {len(result.history)} samples "
          f"-> {out}/")
    print(_table(summary))
    _write_visuals(args, robot, trajectory, result, baseline, obstacles, out, summary)
    if result.status == "unreachable":
        sys.stderr.write(f"error: {result.message} (history so far in {out}/trajectory.csv)\n")
        return 1
    return 0


def _write_visuals(args, robot, trajectory, result, baseline, obstacles, out, summary):
    """Figures, offline animation and live viewer, when those modules are available."""
    if len(result.history) == 0:
        return
    points = trajectory.points(200)
    title = (f"{summary['robot']}, {summary['traj']} path, {summary['level']} level, "
             f"W = {'M(q)' if summary['weight'] == 'mass' else 'I'}")
    if not args.no_plots:
        from .plots import write_figures
        write_figures(robot, result, out, title=title, trajectory_points=points,
                      baseline=baseline, obstacles=obstacles)
    if not args.no_html:
        from .viewer import write_animation_html
        write_animation_html(robot, result, out / "animation.html", trajectory_points=points,
                             obstacles=obstacles)
    if args.viz:
        from .viewer import LiveViewer
        viewer = LiveViewer(robot)
        print(f"meshcat: {viewer.url}", flush=True)
        interactive = sys.stdin is not None and sys.stdin.isatty()
        try:
            if interactive:  # give the user time to open the page before it plays
                input("open the URL in a browser, then press Enter to play ")
            viewer.play(result, speed=args.speed, trajectory_points=points, obstacles=obstacles)
            if interactive:
                input("press Enter to close the viewer ")
        except EOFError:
            pass
        finally:
            viewer.close()


def main(argv=None) -> int:
    """Entry point of ``scripts/run_trajectory.py``."""
    warnings.filterwarnings("ignore", category=UserWarning, module="pinocchio")
    np.seterr(all="ignore")  # a diverging run is reported by status, not by warnings
    args = build_parser().parse_args(argv)
    try:
        return run(args)
    except ProjikError as exc:
        sys.stderr.write(f"error: {exc}\n")
        return 2
    except KeyboardInterrupt:
        sys.stderr.write("error: interrupted\n")
        return 130
