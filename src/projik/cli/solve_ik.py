"""Command-line front end of ``scripts/solve_ik.py``: one pose from flags, or a CSV batch.

One target::

    solve_ik.py --robot panda --position 0.4,-0.1,0.5 --rpy 3.1416,0,0
    solve_ik.py --position -0.1,0.3,0.4                  # cobot7, the 3-row position task

A batch (``--targets FILE.csv``): one target per row, columns ``x,y,z`` [m] and optionally
``qw,qx,qy,qz`` or ``roll,pitch,yaw`` [rad] (a row without them is a position target). The
output CSV (``--out``, default ``<FILE>_solved.csv``) has, per row, the target, ``success``,
``position_error_m``, ``orientation_error_rad``, ``iterations``, ``restarts``, ``time_s`` and
one column per joint [rad]. Rows are written as they are solved, so an interrupted batch
keeps the rows it has.

Exit codes: 0 every target solved; 1 some target not solved (its best residual is printed
or written; the batch writes every row); 2 bad input, as one ``error:`` line on stderr.
"""

from __future__ import annotations

import argparse
import csv
import math
import sys
import time
import warnings
from pathlib import Path

import numpy as np
import pinocchio as pin

from ..errors import InvalidParameter, ProjikError
from ..model.loading import load_robot
from ..paths.targetfiles import read_targets
from ..paths.targets import Target
from ..solve.batch import BACKENDS, solve_many
from ..solve.ik import IKSolution, IKSolver
from .parsing import Parser, integer_at_least, number_vector, positive_number, vector_type
from .progress import PROGRESS

#: A batch at least this long shows a progress bar on stderr.
PROGRESS_MIN = 50

_position = vector_type(3, "--position x,y,z [m]")
_rpy = vector_type(3, "--rpy roll,pitch,yaw [rad]")


def _quat(text):
    values = number_vector(text, 4, "--quat qw,qx,qy,qz")
    if math.sqrt(sum(v * v for v in values)) < 1e-12:
        raise argparse.ArgumentTypeError("--quat has zero norm")
    return values


def _seed_q(text):
    return np.array(number_vector(text, None, "--seed-q q1,...,qn [rad]"))


def build_parser() -> argparse.ArgumentParser:
    p = Parser(
        prog="solve_ik.py",
        description="Joint angles that put the end effector on a pose (or a position): "
                    "damped Gauss-Newton with joint limits and restarts (projik.solve.ik). One "
                    "target from the flags, or a batch from a CSV file.",
        epilog="Vectors may start with a minus sign: --position -0.1,0,0.5. Exit codes: 0 "
               "solved, 1 not solved (best residual reported), 2 bad input.")
    p.add_argument("--robot", default="cobot7",
                   help="cobot7, panda, ur5, a robot file (.toml) or a URDF (.urdf, with "
                        "--ee) (default: cobot7)")
    p.add_argument("--ee", default=None, help="end-effector frame of a .urdf robot")
    p.add_argument("--position", type=_position, metavar="X,Y,Z",
                   help="target position of the end effector, world [m]")
    rot = p.add_mutually_exclusive_group()
    rot.add_argument("--quat", type=_quat, metavar="QW,QX,QY,QZ",
                     help="target orientation as a unit quaternion (normalized here)")
    rot.add_argument("--rpy", type=_rpy, metavar="R,P,Y",
                     help="target orientation as roll, pitch, yaw [rad] (R = Rz(y) Ry(p) "
                          "Rx(r)); without --quat or --rpy the target is a position (3 rows)")
    p.add_argument("--seed-q", type=_seed_q, metavar="Q1,...,QN", default=None,
                   help="first configuration tried [rad] (default: the robot's nominal "
                        "posture)")
    p.add_argument("--tol", type=positive_number, default=1e-12,
                   help="tolerance on the position [m] and the orientation [rad] "
                        "(default: 1e-12)")
    p.add_argument("--timeout", type=positive_number, default=0.05,
                   help="time budget of one solve [s] (default: 0.05)")
    p.add_argument("--objective", choices=("none", "seed"), default="none",
                   help="'seed': among the solutions, the one nearest the seed (redundant "
                        "arms) (default: none)")
    p.add_argument("--random-seed", type=int, default=0,
                   help="seed of the random restarts (default: 0)")
    p.add_argument("--targets", type=Path, default=None, metavar="FILE.csv",
                   help="batch: one target per row (columns x,y,z and optionally "
                        "qw,qx,qy,qz or roll,pitch,yaw)")
    p.add_argument("--out", type=Path, default=None, help="output CSV (batch default: "
                   "<FILE>_solved.csv; one target: none)")
    p.add_argument("--workers", type=integer_at_least(1), default=1, help="processes for a "
                   "batch (default: 1)")
    p.add_argument("--backend", choices=BACKENDS, default="loky",
                   help="joblib backend of --workers: loky (processes) or ray (needs the "
                        "'ray' extra) (default: loky)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    return p


def rpy_matrix(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """``Rz(yaw) Ry(pitch) Rx(roll)`` [rad]."""
    return pin.rpy.rpyToMatrix(roll, pitch, yaw)


def make_target(position, quat=None, rpy=None) -> Target:
    if quat is not None:
        return Target.from_quaternion(position, quat)
    if rpy is not None:
        return Target(position, rpy_matrix(*rpy))
    return Target(position)


def solution_row(index: int, target: Target, sol: IKSolution) -> dict:
    row = {"index": index, "x": target.position[0], "y": target.position[1],
           "z": target.position[2]}
    if target.rotation is not None:
        w, x, y, z = _quaternion_wxyz(target.rotation)
        row.update(qw=w, qx=x, qy=y, qz=z)
    row.update(success=int(sol.success), position_error_m=sol.position_error,
               orientation_error_rad="" if sol.orientation_error is None
               else sol.orientation_error,
               iterations=sol.iterations, restarts=sol.restarts, time_s=sol.time_s)
    return row


def _quaternion_wxyz(R) -> tuple[float, float, float, float]:
    x, y, z, w = pin.Quaternion(np.asarray(R)).coeffs().tolist()
    return w, x, y, z


def _batch_columns(robot, targets) -> list[str]:
    """The columns of a batch's output CSV: the target, the solve's figures, the joints."""
    head = ["index", "x", "y", "z"]
    if any(t.rotation is not None for t in targets):
        head += ["qw", "qx", "qy", "qz"]
    return head + ["success", "position_error_m", "orientation_error_rad", "iterations",
                   "restarts", "time_s", *(f"q_{name}" for name in robot.joint_names)]


def _solve_rows(args, robot, spec, options, targets, seed, writer, flush) -> tuple:
    """Solve ``targets`` chunk by chunk, writing each row as it comes and the bar after
    each chunk. Returns ``(solved, times, worst_failed)``: the count solved, the solve
    times [s], and ``(row, (position residual [m], orientation residual [rad]))`` of the
    worst unsolved target (``None`` when all are solved)."""
    total = len(targets)
    chunk = max(16, 64 * args.workers)
    progress = PROGRESS.bar(total, total >= PROGRESS_MIN and not args.no_progress, "targets")
    joint_columns = [f"q_{name}" for name in robot.joint_names]
    solved, times, worst_failed = 0, [], None
    try:
        for start in range(0, total, chunk):
            part = targets[start:start + chunk]
            sols = solve_many(robot if args.workers == 1 else spec, part, seed,
                              workers=args.workers, backend=args.backend,
                              random_state=args.random_seed, first_index=start, **options)
            for i, (target, sol) in enumerate(zip(part, sols, strict=True)):
                row = solution_row(start + i, target, sol)
                row.update(zip(joint_columns, sol.q.tolist(), strict=True))
                writer.writerow(row)
                times.append(sol.time_s)
                if sol.success:
                    solved += 1
                    continue
                residual = (sol.position_error, sol.orientation_error or 0.0)
                if worst_failed is None or residual > worst_failed[1]:
                    worst_failed = (start + i, residual)
            flush()
            progress.update(len(part), solved=solved)
    finally:
        progress.close()
    return solved, times, worst_failed


def run_batch(args, robot, spec, options) -> int:
    """``--targets FILE.csv``: solve every row, write the output CSV, print a summary."""
    targets, _ = read_targets(args.targets)
    out = args.out or args.targets.with_name(args.targets.stem + "_solved.csv")
    seed = args.seed_q
    if seed is not None and seed.shape != (robot.dof,):
        raise InvalidParameter(f"--seed-q has {seed.size} values, robot '{robot.name}' has "
                               f"{robot.dof} joints")
    IKSolver(robot, **options)  # the options are checked before any row is written
    total = len(targets)
    started = time.perf_counter()
    out.parent.mkdir(parents=True, exist_ok=True)
    with out.open("w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=_batch_columns(robot, targets),
                                extrasaction="ignore")
        writer.writeheader()
        solved, times, worst_failed = _solve_rows(args, robot, spec, options, targets, seed,
                                                  writer, fh.flush)
    wall = time.perf_counter() - started
    t = np.array(times) * 1e3
    print(f"projik: {robot.name}, {total} targets from {args.targets} -> {out}")
    print(f"  solved          {solved}/{total} ({100.0 * solved / total:.2f} %)")
    print(f"  tolerance       {args.tol:g} m, {args.tol:g} rad")
    print(f"  time per solve  mean {t.mean():.3f} ms, median {np.median(t):.3f} ms, "
          f"max {t.max():.3f} ms")
    print(f"  wall time       {wall:.2f} s on {args.workers} worker(s) "
          f"({total / max(wall, 1e-9):.0f} solves/s)")
    if solved < total:
        index, (dp, dr) = worst_failed
        sys.stderr.write(f"error: {total - solved} of {total} targets not solved (success=0 "
                         f"in {out}); largest best residual {dp:.3e} m, {dr:.3e} rad on row "
                         f"{index}\n")
        return 1
    return 0


def run_single(args, robot, options) -> int:
    if args.position is None:
        raise InvalidParameter("give --position x,y,z (and optionally --quat or --rpy), or "
                               "--targets FILE.csv")
    target = make_target(args.position, args.quat, args.rpy)
    seed = args.seed_q
    if seed is not None and seed.shape != (robot.dof,):
        raise InvalidParameter(f"--seed-q has {seed.size} values, robot '{robot.name}' has "
                               f"{robot.dof} joints")
    sol = IKSolver(robot, **options).solve(target, seed, args.random_seed)
    task = "pose" if target.rotation is not None else "position"
    print(f"projik: {robot.name}, {task} target {', '.join(f'{v:g}' for v in target.position)}"
          f" m: {'solved' if sol.success else 'NOT solved'}")
    width = max(len(n) for n in robot.joint_names)
    for name, value in zip(robot.joint_names, sol.q.tolist(), strict=True):
        print(f"  {name:<{width}}  {value: .12f} rad")
    print(f"  position error     {sol.position_error:.3e} m")
    if sol.orientation_error is not None:
        print(f"  orientation error  {sol.orientation_error:.3e} rad")
    print(f"  iterations {sol.iterations}, restarts {sol.restarts}, "
          f"{sol.time_s * 1e3:.3f} ms")
    print(f"  q = {','.join(repr(v) for v in sol.q.tolist())}")
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        row = solution_row(0, target, sol)
        joint_columns = [f"q_{n}" for n in robot.joint_names]
        row.update(zip(joint_columns, sol.q.tolist(), strict=True))
        with args.out.open("w", newline="") as fh:
            writer = csv.DictWriter(fh, fieldnames=list(row))
            writer.writeheader()
            writer.writerow(row)
    if not sol.success:
        sys.stderr.write(f"error: {sol.message}\n")
        return 1
    return 0


def run(args) -> int:
    if args.targets is not None and (args.position is not None or args.quat or args.rpy):
        raise InvalidParameter("give either --targets FILE.csv or --position (with --quat or "
                               "--rpy), not both")
    if args.targets is None and (args.quat or args.rpy) and args.position is None:
        raise InvalidParameter("--quat/--rpy need --position x,y,z")
    if args.targets is not None and not args.targets.is_file():
        raise InvalidParameter(f"targets file not found: {args.targets}")
    spec = args.robot if args.ee is None else (args.robot, args.ee)
    robot = load_robot(spec)
    options = dict(position_tolerance=args.tol, orientation_tolerance=args.tol,
                   timeout=args.timeout, objective=None if args.objective == "none"
                   else args.objective)
    if args.targets is not None:
        return run_batch(args, robot, spec, options)
    return run_single(args, robot, options)


def main(argv=None) -> int:
    """Entry point of ``scripts/solve_ik.py``."""
    warnings.filterwarnings("ignore", category=UserWarning, module="pinocchio")
    args = build_parser().parse_args(argv)  # the parser joins negative vectors to their flags
    try:
        return run(args)
    except (ProjikError, OSError) as exc:  # bad input, or a file that cannot be read/written
        sys.stderr.write(f"error: {exc}\n")
        return 2
    except KeyboardInterrupt:
        sys.stderr.write("error: interrupted (the rows solved so far are written)\n")
        return 130
