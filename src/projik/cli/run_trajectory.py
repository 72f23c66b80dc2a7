"""Command-line front end of ``scripts/run_trajectory.py``: parsing, the run, the outputs.

Bad input never ends in a traceback: argument errors exit with code 2 and one message;
a :class:`~projik.errors.ProjikError` prints one ``error: ...`` line on stderr (exit 2, or 1
when the run itself stopped, e.g. an unreachable target, after writing what it computed).

Vector values may start with a minus sign (``--end -0.1,0,0.9``):
:func:`split_negative_values` joins them to their flag before argparse sees them (the
parser of :func:`build_parser` does it itself in ``parse_args``). When a
part of the run takes longer than :data:`PROGRESS_AFTER_S` and stderr is a terminal, one
line says what it is doing (``projik: writing figures ...``); fast parts stay silent.
With two CPUs the four figures are drawn by a second process, forked before the tracking
(:func:`_start_figure_worker`), while this one writes the other outputs.
"""

from __future__ import annotations

import argparse
import contextlib
import math
import os
import pickle
import signal
import sys
import tempfile
import threading
import traceback
import warnings
from pathlib import Path

import numpy as np

from ..errors import ProjikError, ProjikWarning
from ..model.loading import list_robots, load_robot
from ..paths.trajectories import TRAJECTORIES, Trajectory, make_trajectory, relative_trajectory
from ..paths.waypoints import load_waypoints
from ..report.limits import limit_warnings
from ..report.results import write_results
from ..solve.objectives import OBJECTIVES, Sphere, make_objective
from ..solve.tracking import LEVELS, LIMITS, PROJECTIONS, Tracker, TrackingConfig, TrackingResult
from .parsing import (
    Parser,
    finite_number,
    number_vector,
    positive_number,
    vector_type,
)
from .preflight import check_steps, preflight

#: Default obstacle scene of ``--objective obstacle`` on the linear path (documented in the
#: README): a sphere of radius 5 cm beside the elbow's sweep along the straight line A->B.
#: Under the manipulability objective the arm passes within 1 mm of it (measured: 0.0005 m
#: at dt = 2 ms); with ``--objective obstacle`` (alpha = 1) the clearance stays above 7 cm.
DEFAULT_OBSTACLES = {"linear": [Sphere((0.25, 0.25, 0.20), 0.05)]}


#: A part of the run that lasts longer than this [s] is announced on a terminal's stderr.
PROGRESS_AFTER_S = 1.0


def _stderr_is_terminal() -> bool:
    try:
        return sys.stderr.isatty()
    except (AttributeError, ValueError):
        return False


class Progress:
    """Announces a part of the run once it has lasted longer than ``after`` seconds.

    :meth:`stage` names the part that starts now (and ends the previous one); when it is
    still running ``after`` seconds later, one line ``projik: <what> ...`` goes to stderr.
    Parts that finish sooner print nothing. A disabled reporter never prints.

    Args:
        enabled: Whether to print at all (the command line enables it on a terminal).
        after: Delay before a part is announced [s] (default :data:`PROGRESS_AFTER_S`).
    """

    def __init__(self, enabled: bool = False, after: float | None = None):
        self.enabled = enabled
        self.after = PROGRESS_AFTER_S if after is None else after
        self._timer: threading.Timer | None = None
        self._lock = threading.Lock()

    def stage(self, what: str) -> None:
        """Start the part ``what`` (ends the one before)."""
        self.done()
        if not self.enabled:
            return
        timer = threading.Timer(self.after, self._announce, args=(what,))
        timer.daemon = True
        with self._lock:
            self._timer = timer
        timer.start()

    def _announce(self, what: str) -> None:
        with self._lock:
            if self._timer is None or threading.current_thread() is not self._timer:
                return  # that part ended meanwhile
            self._timer = None
        sys.stderr.write(f"projik: {what} ...\n")
        sys.stderr.flush()

    def done(self) -> None:
        """End the current part, if any."""
        with self._lock:
            timer, self._timer = self._timer, None
        if timer is not None:
            timer.cancel()


#: The command line's reporter (disabled until :func:`main` enables it on a terminal).
PROGRESS = Progress()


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


def build_parser() -> argparse.ArgumentParser:
    p = Parser(
        prog="run_trajectory.py",
        description="Track a desired end-effector path with the paper's IK (velocity or "
                    "acceleration law, null-space objective, coordinate and velocity "
                    "projection) and write trajectory.csv, summary.json, figures and an "
                    "offline Meshcat animation.")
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
    p.add_argument("--alpha", type=finite_number, default=1.0,
                   help="gain of the objective gradient in z0 (9) (default: 1)")
    p.add_argument("--kd", type=_non_negative, default=10.0,
                   help="self-motion damping of the acceleration law, z0 = alpha grad phi - "
                        "kd qdot [1/s]; 0 is the paper's law literally (default: 10)")
    p.add_argument("--projection", choices=PROJECTIONS, default="both",
                   help="which projections to apply after each step (default: both)")
    p.add_argument("--limits", choices=LIMITS, default="hard",
                   help="hard: hold every joint inside its range (a joint is stopped at its "
                        "limit and the others do the task; the run ends with joint_limit "
                        "when they cannot); soft: the paper's law literally, the ranges only "
                        "in the joint-limit objective, crossings reported (default: hard)")
    p.add_argument("--dt", type=positive_number, default=1e-3,
                   help="time step [s] (default: 0.001)")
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
    p.add_argument("--tol", type=positive_number, default=1e-13,
                   help="coordinate-projection tolerance [m] (default: 1e-13)")
    p.add_argument("--retime", action="store_true",
                   help="track the path once, give it the fastest timing that keeps every "
                        "joint within its velocity limits (toppra), and track that")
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


def _velocity_cell(summary: dict) -> str:
    ratio = summary.get("max_joint_velocity_ratio")
    if ratio is None:
        return "- (no velocity limits)" if summary.get("velocity_limits") == "none" else "-"
    where = (f"{ratio:.3f} ({summary['velocity_limit_joint']}, t = "
             f"{summary['velocity_limit_time_s']:.3f} s)")
    return _flag(where, ratio > 1.0, "above the limit")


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
    if args.relative:
        if args.start or args.end or args.centre:
            raise ProjikError("--relative places the path at the tool; --start/--end/--centre "
                              "give absolute points: use one or the other")
        if _is_waypoint_file(args.traj):
            raise ProjikError("--relative places the line or the circle at the tool; a "
                              "waypoint file gives absolute points")
        make_path(args)  # the same checks of the path's options
        trajectory: Trajectory = relative_trajectory(
            args.traj, robot.ee_pose(robot.nominal).translation, args.duration, args.radius,
            rotate=args.rotate)
    else:
        trajectory = make_path(args)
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
                            dt=args.dt, tol=args.tol, limits=args.limits)
    objective = make_objective(args.objective, robot, args.task, obstacles)
    out = args.out if args.out is not None else Path("results") / Path(args.traj).stem
    with_baseline = config.projection != "none" and not args.no_plots
    if args.retime:
        from ..paths.retiming import require_velocity_limits
        require_velocity_limits(robot)
    # refuse what cannot succeed before anything is computed or written
    def probe(path):  # a short run of the same configuration, for its memory per step
        Tracker(robot, path, config, make_objective(args.objective, robot, args.task,
                                                    obstacles), obstacles).run()

    checked = preflight(robot, trajectory, dt=args.dt, tol=args.tol, task=args.task,
                        obstacles=obstacles, out=out, runs=2 if with_baseline else 1,
                        probe=probe)
    for line in checked.warnings:
        sys.stderr.write(line + "\n")

    meta = {"robot": robot.name, "traj": trajectory.name, "ee_frame": robot.ee_frame,
            "base_frame": robot.base_frame, "relative": bool(args.relative),
            "q0": robot.nominal.tolist(), "joint_units": robot.joint_units,
            "locked_joints": robot.locked_joints}
    if args.retime:
        meta["original_duration_s"] = trajectory.duration
        trajectory, result, retimed = _retimed(args, robot, trajectory, config, obstacles,
                                               with_baseline, checked.row_bytes)
        # None when the geometric pass stopped: that run is then the one reported
        meta["retimed_duration_s"] = trajectory.duration if retimed else None
    else:
        result = Tracker(robot, trajectory, config, objective, obstacles).run()
    baseline: TrackingResult | None = None
    if with_baseline:
        # the same run without projection, for the error figure and the summary
        base_cfg = TrackingConfig(**{**config.__dict__, "projection": "none"})
        base_obj = make_objective(args.objective, robot, args.task, obstacles)
        baseline = Tracker(robot, trajectory, base_cfg, base_obj, obstacles).run()
    visuals = _Visuals(args, robot, trajectory, result, baseline, obstacles, out)
    try:
        visuals.start()  # hands the run to the figure process, if there is one
        PROGRESS.stage("writing trajectory.csv and summary.json")
        summary = write_results(out, result, meta, robot.joint_names, baseline,
                                joint_units=robot.joint_units, robot=robot,
                                obstacles=obstacles, duration=trajectory.duration)
        PROGRESS.done()
        print(f"projik: {robot.name}, {trajectory.name} path, {len(result.history)} samples "
              f"-> {out}/", flush=True)
        print(_table(summary), flush=True)
        for line in limit_warnings(summary):
            sys.stderr.write(line + "\n")
        visuals.finish()
    finally:
        visuals.abandon()
    if args.viz and len(result.history):
        _live_view(args, robot, trajectory, result, obstacles)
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

    def track_path(path):
        check_steps(path.duration, args.dt, robot.dof, rows, 3 if with_baseline else 2,
                    row_bytes=row_bytes)
        objective = make_objective(args.objective, robot, args.task, obstacles)
        return Tracker(robot, path, config, objective, obstacles).run()

    geometric = track_path(trajectory)
    h = geometric.history
    if not len(h) or h.t[-1] < trajectory.duration - 1e-9 * max(1.0, trajectory.duration):
        return trajectory, geometric, False  # it stopped: nothing to retime, report where
    run = retime_and_track(robot, trajectory, track_path, geometric=geometric)
    return run.path, run.result, True


def _can_fork() -> bool:
    """Whether a second process can share the work: POSIX fork and two CPUs for us."""
    if not hasattr(os, "fork"):
        return False
    try:
        return len(os.sched_getaffinity(0)) >= 2
    except (AttributeError, OSError):
        return (os.cpu_count() or 1) >= 2


class _Worker:
    """A forked child that runs one task, takes one job from the parent, and reports how
    it ended.

    ``task(receive)`` runs in the child; ``receive()`` blocks until the parent calls
    :meth:`send` (and returns the job) or :meth:`cancel` (and returns ``None``). The job
    travels as a pickle in a temporary file, so :meth:`send` never waits for the child.
    The child never returns into the caller's code: it leaves with ``os._exit`` (no atexit
    handlers, no second flush of inherited buffers). A
    :class:`~projik.errors.ProjikError` comes back as its message, an interrupt as such,
    anything else as its traceback: :meth:`join` raises them in the parent.
    """

    def __init__(self, task):
        sys.stdout.flush()
        sys.stderr.flush()
        job_read, job_write = os.pipe()
        report_read, report_write = os.pipe()
        self.pid = os.fork()
        if self.pid == 0:  # the child
            os.close(job_write)
            os.close(report_read)
            code, report = 0, b""
            try:
                task(lambda: self._receive(job_read))
            except ProjikError as exc:
                code, report = 2, b"P" + str(exc).encode()
            except KeyboardInterrupt:
                code, report = 130, b"I"
            except BaseException:  # a bug: the parent shows its traceback
                code, report = 1, b"T" + traceback.format_exc().encode()
            finally:
                try:
                    os.write(report_write, report)
                    os.close(report_write)
                finally:
                    os._exit(code)
        os.close(job_read)
        os.close(report_write)
        self._job: int | None = job_write
        self._report = report_read
        self._file: str | None = None

    @staticmethod
    def _receive(fd: int):
        name = b""
        while chunk := os.read(fd, 4096):
            name += chunk
        os.close(fd)
        if not name:
            return None
        path = Path(name.decode())
        try:
            return pickle.loads(path.read_bytes())
        finally:
            path.unlink(missing_ok=True)

    def send(self, job) -> None:
        """Hand ``job`` to the child (raises if it cannot be pickled; then :meth:`cancel`)."""
        data = pickle.dumps(job, protocol=pickle.HIGHEST_PROTOCOL)
        fd, name = tempfile.mkstemp(prefix="projik-job-", suffix=".pickle")
        self._file = name
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        os.write(self._job, name.encode())
        os.close(self._job)
        self._job = None

    def cancel(self) -> None:
        """Tell the child there is no job (it ends without doing anything)."""
        if self._job is not None:
            os.close(self._job)
            self._job = None

    def join(self) -> None:
        """Wait for the child; raise what it raised (ProjikError as such)."""
        self.cancel()
        chunks = []
        while chunk := os.read(self._report, 65536):
            chunks.append(chunk)
        os.close(self._report)
        _, status = os.waitpid(self.pid, 0)
        self.pid = 0
        self._cleanup()
        report = b"".join(chunks).decode(errors="replace")
        if report.startswith("P"):
            raise ProjikError(report[1:])
        if report.startswith("I"):
            raise KeyboardInterrupt
        if report.startswith("T"):
            raise RuntimeError("the process writing the figures failed:\n" + report[1:])
        if os.waitstatus_to_exitcode(status) != 0:
            raise ProjikError(f"the process writing the figures ended with status "
                              f"{os.waitstatus_to_exitcode(status)}")

    def wait(self) -> None:
        """Reap the child, ignoring how it ended: the caller is failing already. A child
        that has no job yet is killed (it has written nothing); one with a job finishes
        (it writes whole files only)."""
        if not self.pid:
            return
        if self._job is not None:
            with contextlib.suppress(OSError):
                os.kill(self.pid, signal.SIGKILL)
            self.cancel()
        with contextlib.suppress(OSError):
            os.close(self._report)
        with contextlib.suppress(OSError):
            os.waitpid(self.pid, 0)
        self.pid = 0
        self._cleanup()

    def _cleanup(self) -> None:
        if self._file is not None:
            Path(self._file).unlink(missing_ok=True)
            self._file = None


#: The figure process of the current command (see :func:`_start_figure_worker`).
_FIGURE_WORKER: _Worker | None = None


def _start_figure_worker(args) -> _Worker | None:
    """Fork the process that will draw the figures, before the tracking starts.

    It imports matplotlib and loads the robot while this process tracks the path, then
    waits for the run and draws the four figures while this one writes trajectory.csv,
    summary.json and animation.html. ``None`` without figures to draw or a second CPU.
    """
    if args.no_plots or not _can_fork():
        return None

    def task(receive):
        from ..report import plots  # matplotlib: 0.3 to 0.4 s, while the parent tracks

        try:
            robot, failure = load_robot(args.robot, args.ee), None
        except BaseException as exc:  # the parent meets the same error and reports it
            robot, failure = None, exc
        job = receive()
        if job is None:
            return
        if failure is not None:
            raise failure
        plots.write_figures(robot, job["result"], job["out"], **job["figures"])

    return _Worker(task)


class _Visuals:
    """The figures and animation.html of a run.

    The figures are drawn by the process that :func:`_start_figure_worker` forked, when
    there is one (:meth:`start` hands it the run), else here; :meth:`finish` writes the
    page and collects the figure process (raising what it raised); :meth:`abandon`, called
    after a failure here, reaps it.
    """

    def __init__(self, args, robot, trajectory, result, baseline, obstacles, out):
        self.robot, self.result, self.out = robot, result, out
        self.plots = not args.no_plots and len(result.history) > 0
        self.html = not args.no_html and len(result.history) > 0
        self.points = trajectory.points(200)
        self.obstacles = obstacles
        c = result.config
        self.figure_args = dict(
            title=(f"{robot.name}, {trajectory.name} path, {c.level} level, "
                   f"W = {'M(q)' if c.weight == 'mass' else 'I'}"),
            trajectory_points=self.points, baseline=baseline, obstacles=obstacles)
        self.worker: _Worker | None = None

    def start(self) -> None:
        global _FIGURE_WORKER
        self.worker, _FIGURE_WORKER = _FIGURE_WORKER, None
        if self.worker is None:
            return
        if not self.plots:
            self.worker.cancel()
            return
        try:
            self.worker.send({"result": self.result, "out": self.out,
                              "figures": self.figure_args})
        except Exception:  # cannot be pickled: draw them here instead
            self.worker.cancel()
            self.worker.join()
            self.worker = None

    def finish(self) -> None:
        if self.plots and self.worker is None:
            PROGRESS.stage("writing figures")
            from ..report.plots import write_figures
            write_figures(self.robot, self.result, self.out, **self.figure_args)
        if self.html:
            PROGRESS.stage("writing animation.html")
            from ..report.viewer import write_animation_html
            write_animation_html(self.robot, self.result, self.out / "animation.html",
                                 trajectory_points=self.points, obstacles=self.obstacles)
        if self.worker is not None:
            PROGRESS.stage("writing figures")
            worker, self.worker = self.worker, None
            worker.join()
        PROGRESS.done()

    def abandon(self) -> None:
        if self.worker is not None:
            self.worker.wait()
            self.worker = None


def _live_view(args, robot, trajectory, result, obstacles):
    """``--viz``: play the run in a live Meshcat viewer."""
    points = trajectory.points(200)
    PROGRESS.stage("starting the Meshcat server")
    from ..report.viewer import LiveViewer
    viewer = LiveViewer(robot)
    PROGRESS.done()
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
    parser = build_parser()
    args = parser.parse_args(argv)  # the parser joins negative values to their flags
    global _FIGURE_WORKER
    _FIGURE_WORKER = _start_figure_worker(args)  # before any thread of ours starts
    PROGRESS.enabled = _stderr_is_terminal()
    PROGRESS.stage("tracking the path")
    try:
        return run(args)
    except ProjikError as exc:
        PROGRESS.done()
        sys.stderr.write(f"error: {exc}\n")
        return 2
    except OSError as exc:  # e.g. the disk filled up while writing the results
        sys.stderr.write(f"error: cannot write the results: {exc}\n")
        return 2
    except KeyboardInterrupt:
        PROGRESS.done()
        sys.stderr.write("error: interrupted\n")
        return 130
    finally:
        PROGRESS.done()
        if _FIGURE_WORKER is not None:  # run() failed before it handed over the figures
            _FIGURE_WORKER.wait()
            _FIGURE_WORKER = None
