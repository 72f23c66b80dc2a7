"""Command-line front end of ``scripts/solve_ik.py``: one pose from flags, or a CSV batch.

One target::

    solve_ik.py --robot panda --position 0.4,-0.1,0.5 --rpy 3.1416,0,0
    solve_ik.py --position -0.1,0.3,0.4                  # cobot7, the 3-row position task

A batch (``--targets FILE.csv``): one target per row, columns ``x,y,z`` [m] and optionally
``qw,qx,qy,qz`` or ``roll,pitch,yaw`` [rad] (a row without them is a position target). The
output CSV (``--out``, default ``<FILE>_solved.csv``) has, per row, the target, ``success``,
``position_error_m``, ``orientation_error_rad``, ``iterations``, ``restarts``, ``time_s`` and
one column per joint [rad]. The header is written first and the rows chunk by chunk as
they are solved, each chunk as whole lines, so an interrupted batch keeps a header and the
whole rows it has; ``--resume`` solves the targets that an earlier, interrupted run of the
same batch left out and appends them (:class:`BatchOutput`). An existing output file is
refused unless ``--resume`` or ``--force`` (overwrite) is given; a file that another
running batch writes is refused (it holds a lock, :class:`~projik.cli.interrupts.OutputLock`).

Exit codes: 0 every target solved; 1 some target not solved (its best residual is printed
or written; the batch writes every row); 2 bad input, as one ``error:`` line on stderr;
130 (SIGINT, Ctrl-C) or 143 (SIGTERM) interrupted, with the rows solved so far written.
"""

from __future__ import annotations

import argparse
import contextlib
import csv
import io
import math
import os
import sys
import time
import warnings
from pathlib import Path
from typing import NamedTuple

import numpy as np
import pinocchio as pin

from ..errors import InvalidParameter, ProjikError
from ..model.collision import CollisionSpec
from ..model.scene import load_scene
from ..paths.targetfiles import read_target_arrays
from ..paths.targets import Target
from ..solve.batch import (
    BACKENDS,
    STATUSES,
    ChunkResult,
    SolutionBlock,
    process_robot,
    solve_chunks,
    start_workers,
)
from ..solve.ik import CLEARANCE, IKSolution, IKSolver
from .interrupts import SIGNALS, OutputLock, quiet_numerics, signals_kept_from_children
from .parsing import (
    Parser,
    finite_number,
    integer_at_least,
    number_vector,
    positive_number,
    vector_type,
)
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


def add_collision_flags(p: argparse.ArgumentParser) -> None:
    """``--scene``, ``--srdf``, ``--no-self-collision`` and ``--clearance`` (read by
    :func:`collision_options`)."""
    p.add_argument("--scene", type=Path, default=None, metavar="FILE",
                   help="world scene (TOML or YAML, see docs/scene.md): a solution counts only "
                        "when it keeps --clearance from every object and, unless "
                        "--no-self-collision, between the robot's own links")
    p.add_argument("--srdf", type=Path, default=None, metavar="FILE",
                   help="SRDF whose disable_collisions leave self-collision pairs out; "
                        "turns the self-collision check on (with --scene it is on anyway, "
                        "with the SRDF beside the URDF)")
    p.add_argument("--no-self-collision", action="store_true",
                   help="with --scene, check only the pairs with the scene")
    p.add_argument("--clearance", type=finite_number, default=CLEARANCE, metavar="M",
                   help="smallest distance [m] every checked pair keeps (default: 0.01)")


def build_parser() -> argparse.ArgumentParser:
    p = Parser(
        prog="solve_ik.py",
        description="Joint angles that put the end effector on a pose (or a position): "
                    "damped Gauss-Newton with joint limits and restarts (projik.solve.ik). One "
                    "target from the flags, or a batch from a CSV file.",
        epilog="Vectors may start with a minus sign: --position -0.1,0,0.5. Exit codes: 0 "
               "solved, 1 not solved (best residual reported), 2 bad input or a busy output "
               "file, 130/143 interrupted by SIGINT/SIGTERM (the rows solved so far are "
               "written; --resume solves the rest).")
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
    p.add_argument("--backend", choices=BACKENDS, default=BACKENDS[0],
                   help="where --workers run: processes (forked from this one on Linux, "
                        "elsewhere loky's), loky (joblib's processes, each a fresh "
                        "interpreter) or ray (needs the 'ray' extra) (default: processes)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    add_collision_flags(p)
    again = p.add_mutually_exclusive_group()
    again.add_argument("--resume", action="store_true",
                       help="batch: keep the rows already in the output file (an interrupted "
                            "run of the same batch) and solve only the targets it lacks")
    again.add_argument("--force", action="store_true",
                       help="overwrite an existing output file (without it, or --resume, an "
                            "existing output file is refused)")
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


def solution_row(index: int, target: Target, sol: IKSolution, collisions: bool = False) -> dict:
    """The output row of one solve (``collisions``: with the columns of the collision
    check, :func:`_batch_columns`)."""
    row = {"index": index, "x": target.position[0], "y": target.position[1],
           "z": target.position[2]}
    if target.rotation is not None:
        w, x, y, z = _quaternion_wxyz(target.rotation)
        row.update(qw=w, qx=x, qy=y, qz=z)
    row.update(success=int(sol.success), position_error_m=sol.position_error,
               orientation_error_rad="" if sol.orientation_error is None
               else sol.orientation_error,
               iterations=sol.iterations, restarts=sol.restarts, time_s=sol.time_s)
    if collisions:
        row.update(status=sol.status, distance_m="" if sol.distance is None else sol.distance,
                   closest_pair="" if sol.pair is None else "|".join(sol.pair))
    return row


def _quaternion_wxyz(R) -> tuple[float, float, float, float]:
    x, y, z, w = pin.Quaternion(np.asarray(R)).coeffs().tolist()
    return w, x, y, z


def _batch_columns(robot, posed: bool, collisions: bool = False) -> list[str]:
    """The columns of a batch's output CSV: the target (``posed``: with its quaternion),
    the solve's figures (with collision checking: the status, the smallest distance [m]
    and its pair), the joints."""
    head = ["index", "x", "y", "z"]
    if posed:
        head += ["qw", "qx", "qy", "qz"]
    head += ["success", "position_error_m", "orientation_error_rad", "iterations",
             "restarts", "time_s"]
    if collisions:
        head += ["status", "distance_m", "closest_pair"]
    return head + [f"q_{name}" for name in robot.joint_names]


class BatchOutput:
    """The output CSV of a batch, locked while the batch runs, written in whole lines.

    :meth:`open` refuses an existing file unless ``resume`` (its rows are kept: see
    :meth:`_read_done`) or ``force`` (it is emptied); the header is on disk before the
    first solve, and :meth:`write` writes a chunk of rows with one ``os.write``, so the file
    has a header and whole rows whenever the batch stops (a kill in the middle of a write,
    SIGKILL, may leave a partial last line, which ``--resume`` drops).

    Attributes:
        path: The file.
        columns: Its header.
        done: The rows already in the file, by target index (``--resume``).
        rows: Rows in the file now.
    """

    def __init__(self, path: Path, columns: list[str]):
        self.path, self.columns = Path(path), list(columns)
        self.done: dict[int, dict] = {}
        self.rows = 0
        self._lock: OutputLock | None = None

    @classmethod
    def open(cls, path: Path, columns: list[str], total: int, *, resume: bool = False,
             force: bool = False) -> BatchOutput:
        """Lock ``path`` and make it ready for the rows of a batch of ``total`` targets.

        Raises:
            InvalidParameter: The file exists (without ``resume`` or ``force``), or its
                header or rows are not this batch's (``resume``).
            OutputBusy: Another running batch writes it.
        """
        output = cls(path, columns)
        path = output.path
        if path.exists() and not (resume or force):
            raise InvalidParameter(f"{path} exists: --resume solves the targets it lacks, "
                                   "--force overwrites it")
        path.parent.mkdir(parents=True, exist_ok=True)
        output._lock = OutputLock(path, f"the output file {path}").acquire(write_pid=False)
        try:
            fd = output._lock.fd
            data = os.pread(fd, os.fstat(fd).st_size, 0) if resume else b""
            whole = data[:data.rfind(b"\n") + 1]  # a partial last line is dropped
            if whole:
                output._read_done(whole.decode(errors="replace"), total)
            os.ftruncate(fd, len(whole))
            os.lseek(fd, 0, os.SEEK_END)
            if not whole:
                output._write_raw(",".join(columns) + "\n")
        except BaseException:
            output.close()
            raise
        return output

    def _read_done(self, text: str, total: int) -> None:
        """The rows of an earlier run of this batch: same header, whole rows, each index
        once and in ``[0, total)``."""
        reader = csv.reader(io.StringIO(text))
        header = next(reader)
        if header != self.columns:
            raise InvalidParameter(f"{self.path}: its columns are not this batch's, cannot "
                                   f"resume (expected {','.join(self.columns)}); --force "
                                   "overwrites it")
        for line, cells in enumerate(reader, start=2):
            index = cells[0] if len(cells) == len(self.columns) else ""
            if not index.isdigit() or int(index) >= total or int(index) in self.done:
                raise InvalidParameter(f"{self.path}: line {line} is not a row of this "
                                       "batch, cannot resume; --force overwrites the file")
            self.done[int(index)] = dict(zip(self.columns, cells, strict=True))
        self.rows = len(self.done)

    def _write_raw(self, text: str) -> None:
        data = memoryview(text.encode())
        while data:
            data = data[os.write(self._lock.fd, data):]

    def write_text(self, text: str, count: int) -> None:
        """Append ``text``, ``count`` whole rows, in one write."""
        self._write_raw(text)
        self.rows += count

    def write(self, rows: list[dict]) -> None:
        """Append ``rows`` (dicts by column) as whole lines, in one write."""
        buffer = io.StringIO()
        csv.DictWriter(buffer, fieldnames=self.columns, extrasaction="ignore",
                       lineterminator="\n").writerows(rows)
        self.write_text(buffer.getvalue(), len(rows))

    def close(self) -> None:
        """Unlock and close the file."""
        if self._lock is not None:
            self._lock.release()
            self._lock = None


def _pieces(indices: list[int], size: int) -> list[list[int]]:
    """``indices`` (increasing) cut into runs of consecutive indices of at most ``size``."""
    pieces: list[list[int]] = []
    for i in indices:
        if pieces and i == pieces[-1][-1] + 1 and len(pieces[-1]) < size:
            pieces[-1].append(i)
        else:
            pieces.append([i])
    return pieces


class _Tally:
    """The count solved, the solve times [s], and the worst unsolved target
    ``(index, (position residual [m], orientation residual [rad]))`` of a batch."""

    def __init__(self):
        self.solved, self.times, self.worst_failed = 0, [], None
        self.in_collision = 0  # not solved: every solution found collided

    def add(self, index: int, success: bool, time_s: float, position: float,
            orientation: float | None, status: str = "") -> None:
        self.times.append(time_s)
        if success:
            self.solved += 1
        else:
            self._failed(index, position, orientation, status)

    def _failed(self, index: int, position: float, orientation: float | None,
                status: str) -> None:
        self.in_collision += status == "in collision"
        residual = (position, orientation or 0.0)
        if self.worst_failed is None or residual > self.worst_failed[1]:
            self.worst_failed = (index, residual)

    def add_block(self, first: int, block: SolutionBlock) -> None:
        """The solutions of a chunk whose first target is ``first``, from its arrays."""
        self.times.extend(block.time_s.tolist())
        self.solved += int(block.success.sum())
        for i in np.flatnonzero(~block.success).tolist():  # few: the unsolved ones
            orientation = float(block.orientation_error[i])
            self._failed(first + i, float(block.position_error[i]),
                         None if math.isnan(orientation) else orientation,
                         STATUSES[block.status[i]])

    def add_row(self, index: int, row: dict) -> None:
        """A row read back from an output file (``--resume``)."""
        orientation = row["orientation_error_rad"]
        self.add(index, row["success"] == "1", float(row["time_s"]),
                 float(row["position_error_m"]), float(orientation) if orientation else None,
                 row.get("status", ""))


class _BatchTargets(NamedTuple):
    """The targets of a batch file: positions [m] (N, 3), rotations (N, 3, 3) or ``None``,
    and what the solver is given (their (N, 4, 4) matrices, or the positions)."""

    positions: np.ndarray
    rotations: np.ndarray | None
    solved: np.ndarray

    @classmethod
    def read(cls, path: Path) -> _BatchTargets:
        positions, rotations, _ = read_target_arrays(path)
        if rotations is None:
            return cls(positions, None, positions)
        H = np.zeros((len(positions), 4, 4))
        H[:, :3, :3], H[:, :3, 3], H[:, 3, 3] = rotations, positions, 1.0
        return cls(positions, rotations, H)

    def target(self, index: int) -> Target:
        """The target of row ``index``."""
        rotation = None if self.rotations is None else self.rotations[index]
        return Target(self.positions[index], rotation)


def _solve_rows(args, robot, spec, options, targets: _BatchTargets, seed,
                output: BatchOutput, tally: _Tally) -> list[ChunkResult]:
    """Solve the targets that ``output`` lacks, each run of consecutive ones in one batch
    whose chunks are written as they come, in order, and the bar after each chunk;
    ``tally`` counts them. Returns the chunks that failed twice (not written)."""
    total = len(targets.positions)
    todo = [i for i in range(total) if i not in output.done]
    progress = PROGRESS.bar(total, total >= PROGRESS_MIN and not args.no_progress, "targets")
    progress.update(total - len(todo), solved=tally.solved)
    collisions = options.get("collisions") is not None
    failed = []
    try:
        with (signals_kept_from_children() if args.workers > 1
              else contextlib.nullcontext()):
            for piece in _pieces(todo, total):
                start = piece[0]
                part = targets.solved[start:start + len(piece)]
                for chunk in solve_chunks(robot if args.workers == 1 else spec, part, seed,
                                          workers=args.workers, backend=args.backend,
                                          random_state=args.random_seed, first_index=start,
                                          chunk_text=None if collisions else chunk_lines,
                                          **options):
                    if chunk.solutions is None:
                        failed.append(chunk)
                    elif collisions:
                        output.write(_chunk_rows(chunk, targets, robot, tally))
                    else:  # its lines made where it was solved
                        output.write_text(chunk.solutions.text, chunk.count)
                        tally.add_block(chunk.first, chunk.solutions)
                    progress.update(chunk.count, solved=tally.solved)
    finally:
        progress.close()
    return failed


def _chunk_rows(chunk: ChunkResult, targets: _BatchTargets, robot, tally: _Tally) -> list[dict]:
    """The output rows of a solved chunk, with the columns of the collision check;
    ``tally`` counts them."""
    joint_columns = [f"q_{name}" for name in robot.joint_names]
    rows = []
    for index, sol in enumerate(chunk.solutions, start=chunk.first):
        row = solution_row(index, targets.target(index), sol, True)
        row.update(zip(joint_columns, sol.q.tolist(), strict=True))
        rows.append(row)
        tally.add(index, sol.success, sol.time_s, sol.position_error, sol.orientation_error,
                  sol.status)
    return rows


def chunk_lines(first: int, H: np.ndarray, posed: np.ndarray, block: SolutionBlock) -> str:
    """The output lines of a solved chunk (no collision check), from its arrays, where it
    is solved (a batch's ``chunk_text``, :func:`~projik.solve.batch.solve_chunks`): what
    :class:`csv.DictWriter` writes for the rows of :func:`solution_row` (floats as
    ``repr`` gives them), made a column at a time.

    Args:
        first: The index of its first target. H: Its targets, (k, 4, 4) [m].
        posed: Whether they have a rotation, (k,) (all or none). block: Its solutions.
    """
    posed = bool(len(posed)) and bool(posed[0])
    columns = [range(first, first + len(H)), *H[:, :3, 3].T.tolist()]
    if posed:
        columns += zip(*(_quaternion_wxyz(h[:3, :3]) for h in H), strict=True)
    columns += [block.success.astype(np.int8).tolist(), block.position_error.tolist()]
    if posed:
        columns.append(block.orientation_error.tolist())
    columns += [block.iterations.tolist(), block.restarts.tolist(), block.time_s.tolist(),
                *block.q.T.tolist()]
    form = ("%d" + ",%r" * (7 if posed else 3) + ",%d,%r" + (",%r" if posed else ",")
            + ",%d,%d,%r" + ",%r" * block.q.shape[1] + "\n")
    return "".join(form % row for row in zip(*columns, strict=True))


def run_batch(args, robot, spec, options) -> int:
    """``--targets FILE.csv``: solve every row (with ``--resume``, those the output file
    lacks), write the output CSV, print a summary."""
    targets = _BatchTargets.read(args.targets)
    out = args.out or args.targets.with_name(args.targets.stem + "_solved.csv")
    seed = args.seed_q
    if seed is not None and seed.shape != (robot.dof,):
        raise InvalidParameter(f"--seed-q has {seed.size} values, robot '{robot.name}' has "
                               f"{robot.dof} joints")
    # the options are checked before any row is written (the table of stored starts is
    # the batch's to read or build, where it solves)
    IKSolver(robot, **options, warm_start=False)
    total = len(targets.positions)
    started = time.perf_counter()
    columns = _batch_columns(robot, targets.rotations is not None,
                             options.get("collisions") is not None)
    if args.workers > 1:  # forked before the output file opens: they do not hold its lock
        with signals_kept_from_children():
            start_workers(spec, args.workers, backend=args.backend, **options)
    output = BatchOutput.open(out, columns, total, resume=args.resume, force=args.force)
    try:
        tally = _kept_rows(output, targets)
    except BaseException:
        output.close()
        raise
    kept = output.rows
    try:
        failed = _solve_rows(args, robot, spec, options, targets, seed, output, tally)
    except KeyboardInterrupt:
        return _interrupted(out, output.rows, total)
    except Exception:
        if SIGNALS.received is None:
            raise
        # a worker that the signal ended first (SIGTERM to the group): the same interrupt
        return _interrupted(out, output.rows, total)
    finally:
        output.close()
    _print_batch(args, robot, out, total, kept, tally, time.perf_counter() - started)
    if failed:
        lost = sum(chunk.count for chunk in failed)
        runs = ", ".join(f"{c.first}-{c.first + c.count - 1}" for c in failed)
        sys.stderr.write(f"error: {lost} of {total} targets not solved: their chunks failed "
                         f"twice (rows {runs}; {failed[0].error}); they are not in {out}, "
                         "--resume solves them\n")
        return 1
    if tally.solved < total:
        index, (dp, dr) = tally.worst_failed
        collided = (f", {tally.in_collision} of them reached only in collision (status in "
                    "collision)") if tally.in_collision else ""
        sys.stderr.write(f"error: {total - tally.solved} of {total} targets not solved "
                         f"(success=0 in {out}{collided}); largest best residual {dp:.3e} m, "
                         f"{dr:.3e} rad on row {index}\n")
        return 1
    return 0


def _kept_rows(output: BatchOutput, targets: _BatchTargets) -> _Tally:
    """The tally of the rows that ``output`` holds already (``--resume``), each checked
    against its target.

    Raises:
        InvalidParameter: A row of another target, or one whose figures are not numbers.
    """
    tally = _Tally()
    for index, row in output.done.items():
        try:
            position = [float(row[c]) for c in ("x", "y", "z")]
            if not np.allclose(position, targets.positions[index], rtol=1e-12, atol=0.0):
                raise ValueError
            tally.add_row(index, row)
        except ValueError:
            raise InvalidParameter(f"{output.path}: the row of index {index} is not the "
                                   "solve of that target of this batch, cannot resume; "
                                   "--force overwrites the file") from None
    return tally


def _interrupted(out: Path, rows: int, total: int) -> int:
    """The one line of an interrupted batch; returns the exit code of the signal."""
    SIGNALS.note()
    sys.stderr.write(f"error: interrupted by {SIGNALS.name}: {rows} of {total} rows are "
                     f"in {out} (--resume solves the rest)\n")
    return SIGNALS.exit_code()


def _print_batch(args, robot, out, total, kept, tally, wall) -> None:
    """The summary of a batch on stdout (``kept``: rows of an earlier run, ``--resume``)."""
    t = np.array(tally.times) * 1e3
    solved = tally.solved
    print(f"projik: {robot.name}, {total} targets from {args.targets} -> {out}")
    if kept:
        print(f"  resumed         {kept} rows were in {out}, {total - kept} solved now")
    print(f"  solved          {solved}/{total} ({100.0 * solved / total:.2f} %)")
    print(f"  tolerance       {args.tol:g} m, {args.tol:g} rad")
    print(f"  time per solve  mean {t.mean():.3f} ms, median {np.median(t):.3f} ms, "
          f"max {t.max():.3f} ms")
    print(f"  wall time       {wall:.2f} s on {args.workers} worker(s) "
          f"({(total - kept) / max(wall, 1e-9):.0f} solves/s)")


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
    if sol.distance is not None:
        print(f"  closest pair       {sol.distance:.4f} m, {sol.pair[0]} - {sol.pair[1]} "
              f"(clearance {args.clearance:g} m)")
    print(f"  iterations {sol.iterations}, restarts {sol.restarts}, "
          f"{sol.time_s * 1e3:.3f} ms")
    print(f"  q = {','.join(repr(v) for v in sol.q.tolist())}")
    if args.out is not None:
        row = solution_row(0, target, sol, options.get("collisions") is not None)
        joint_columns = [f"q_{n}" for n in robot.joint_names]
        row.update(zip(joint_columns, sol.q.tolist(), strict=True))
        _write_one_row(args.out, row)
    if not sol.success:
        sys.stderr.write(f"error: {sol.message}\n")
        return 1
    return 0


def _write_one_row(path: Path, row: dict) -> None:
    """The CSV of one solve, written through a temporary file and renamed."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=list(row), lineterminator="\n")
    writer.writeheader()
    writer.writerow(row)
    try:
        tmp.write_text(buffer.getvalue())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def collision_options(args) -> dict:
    """The solver options of ``--scene``, ``--srdf``, ``--no-self-collision`` and
    ``--clearance``: none without ``--scene`` or ``--srdf``; else ``collisions``, a
    :class:`~projik.model.collision.CollisionSpec` (the scene read here, once) and
    ``clearance`` [m].

    Raises:
        ProjikError: both ``--srdf`` and ``--no-self-collision``, or a scene file that
            cannot be read (:class:`~projik.errors.SceneFileError`).
    """
    if args.srdf is not None and args.no_self_collision:
        raise InvalidParameter("--srdf gives the self-collision pairs; --no-self-collision "
                               "turns them off: use one or the other")
    if args.scene is None and args.srdf is None:
        return {}
    scene = load_scene(args.scene) if args.scene is not None else None
    srdf = None if args.srdf is None else str(args.srdf.resolve())
    return {"collisions": CollisionSpec(scene, srdf, not args.no_self_collision),
            "clearance": args.clearance}


def run(args) -> int:
    if args.targets is not None and (args.position is not None or args.quat or args.rpy):
        raise InvalidParameter("give either --targets FILE.csv or --position (with --quat or "
                               "--rpy), not both")
    if args.targets is None and (args.quat or args.rpy) and args.position is None:
        raise InvalidParameter("--quat/--rpy need --position x,y,z")
    if args.targets is not None and not args.targets.is_file():
        raise InvalidParameter(f"targets file not found: {args.targets}")
    if args.targets is None and args.resume:
        raise InvalidParameter("--resume is for a batch (--targets FILE.csv); one target "
                               "takes --force to overwrite its --out")
    if args.targets is None and args.out is not None and args.out.exists() and not args.force:
        raise InvalidParameter(f"{args.out} exists: --force overwrites it")
    spec = args.robot if args.ee is None else (args.robot, args.ee)
    options = dict(position_tolerance=args.tol, orientation_tolerance=args.tol,
                   timeout=args.timeout, objective=None if args.objective == "none"
                   else args.objective)
    options.update(collision_options(args))
    # the one the batch solves with, in this process (its meshes only to check collisions)
    robot = process_robot(spec, geometry="collisions" in options)
    if args.targets is not None:
        return run_batch(args, robot, spec, options)
    return run_single(args, robot, options)


def main(argv=None) -> int:
    """Entry point of ``scripts/solve_ik.py`` (exit codes: see the module docstring)."""
    warnings.filterwarnings("ignore", category=UserWarning, module="pinocchio")
    args = build_parser().parse_args(argv)  # the parser joins negative vectors to their flags
    with quiet_numerics(), SIGNALS.handling():
        try:
            return run(args)
        except (ProjikError, OSError) as exc:  # bad input, a file that cannot be read/written
            sys.stderr.write(f"error: {exc}\n")
            return 2
        except KeyboardInterrupt:  # before the batch's output was opened: nothing written
            SIGNALS.note()
            sys.stderr.write(f"error: interrupted by {SIGNALS.name}; nothing was written\n")
            return SIGNALS.exit_code()
