"""Command-line front end of ``scripts/run_trajectory.py``: parsing, the run, the outputs.

Bad input never ends in a traceback: argument errors exit with code 2 and one message;
a :class:`~projik.errors.ProjikError` prints one ``error: ...`` line on stderr (exit 2, or 1
when the run itself stopped, e.g. an unreachable target, after writing what it computed).
"""

from __future__ import annotations

import argparse
import math
import sys
import warnings
from pathlib import Path

import numpy as np

from .errors import ProjikError
from .limits import limit_warnings
from .objectives import OBJECTIVES, Sphere, make_objective
from .preflight import check_steps, preflight
from .results import write_results
from .robot import load_robot
from .tracking import LEVELS, PROJECTIONS, Tracker, TrackingConfig, TrackingResult
from .trajectories import TRAJECTORIES, Trajectory, make_trajectory

#: Default obstacle scene of ``--objective obstacle`` on the linear path (documented in the
#: README): a sphere of radius 5 cm beside the elbow's sweep along the straight line A->B.
#: Under the manipulability objective the arm passes within 1 mm of it (measured: 0.0005 m
#: at dt = 2 ms); with ``--objective obstacle`` (alpha = 1) the clearance stays above 7 cm.
DEFAULT_OBSTACLES = {"linear": [Sphere((0.25, 0.25, 0.20), 0.05)]}


class _Parser(argparse.ArgumentParser):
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
                   help="desired path: the paper's straight line A->B, or the circle of "
                        "NOTES.md (default: linear)")
    p.add_argument("--robot", default="cobot7",
                   help="cobot7, panda, or a robot file (.toml) or URDF (.urdf) "
                        "(default: cobot7)")
    p.add_argument("--ee", default=None, help="end-effector frame of a .urdf robot")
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
    p.add_argument("--retime", action="store_true",
                   help="track the path once, give it the fastest timing that keeps every "
                        "joint within its velocity limits (toppra), and track that")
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


def run(args: argparse.Namespace) -> int:
    """Run one tracking job from parsed arguments; returns the exit code."""
    robot = load_robot(args.robot, args.ee)
    if args.traj == "curve" and (args.start or args.end):
        raise ProjikError("--start/--end apply to --traj linear; use --centre/--radius")
    trajectory: Trajectory = make_trajectory(args.traj, args.start, args.end, args.duration,
                                             args.centre, args.radius)
    obstacles = list(args.obstacle or [])
    if args.objective == "obstacle" and not obstacles:
        if args.traj not in DEFAULT_OBSTACLES:
            raise ProjikError("--objective obstacle on this path needs --obstacle X,Y,Z,R")
        obstacles = list(DEFAULT_OBSTACLES[args.traj])
    config = TrackingConfig(task=args.task, level=args.level, weight=args.weight,
                            projection=args.projection, alpha=args.alpha, kd=args.kd,
                            dt=args.dt, tol=args.tol)
    objective = make_objective(args.objective, robot, args.task, obstacles)
    out = args.out if args.out is not None else Path("results") / args.traj
    with_baseline = config.projection != "none" and not args.no_plots
    if args.retime:
        from .retiming import require_velocity_limits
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

    meta = {"robot": robot.name, "traj": trajectory.name}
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
    summary = write_results(out, result, meta, robot.joint_names, baseline, robot=robot,
                            obstacles=obstacles, duration=trajectory.duration)
    print(f"projik: {robot.name}, {trajectory.name} path, {len(result.history)} samples "
          f"-> {out}/")
    print(_table(summary))
    for line in limit_warnings(summary):
        sys.stderr.write(line + "\n")
    _write_visuals(args, robot, trajectory, result, baseline, obstacles, out, summary)
    if summary.get("stop_reason") is not None:
        sys.stderr.write(f"error: {result.message} (history so far in {out}/trajectory.csv)\n")
        return 1
    return 0


def _retimed(args, robot, trajectory, config, obstacles, with_baseline, row_bytes=None):
    """``--retime``: the geometric pass, toppra's timing, and the tracked retimed run.

    Returns ``(path, result, retimed)``; when the geometric pass stopped early, that pass
    and ``retimed = False`` (there is no path the arm can follow to retime)."""
    from .retiming import retime_and_track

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
    except OSError as exc:  # e.g. the disk filled up while writing the results
        sys.stderr.write(f"error: cannot write the results: {exc}\n")
        return 2
    except KeyboardInterrupt:
        sys.stderr.write("error: interrupted\n")
        return 130
