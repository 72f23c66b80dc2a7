#!/usr/bin/env python3
"""Benchmark projik's tracking loop against two reference loops and pink.

Usage::

    python scripts/benchmark.py                 # 5000 steps (the paper's 5 s at 1 ms), 7 runs
    python scripts/benchmark.py --quick         # 300 steps, 2 runs (what the test runs)
    python scripts/benchmark.py --steps 2000 --repeats 3 --out results/bench/

Prints a table and writes ``bench.json`` (machine facts and one record per row) to ``--out``
(default ``results/bench/``). Exit codes: 0 done, 1 a robot or path could not be set up,
2 bad arguments; both errors as one ``error:`` line on stderr.

Rows, all measured by one run on one machine, dt = 1 ms:

- ``projik``: velocity law (6) / acceleration law (8) x W = I / M(q) x projection both /
  none, manipulability objective (10), through :class:`projik.solve.tracking.Tracker`. cobot7 on
  the paper's line A->B (task ``position``); the Panda on a line from its end-effector
  position at the nominal posture, +0.25 m along y and z, orientation held (task ``pose``).
- ``numpy-reference``: the paper's velocity law written the straightforward way: each step
  ``J = robot.kinematics(q).task_jacobian(task)``, ``np.linalg.pinv(J)`` (SVD), the
  manipulability gradient
  by forward differences (one extra Jacobian per joint, step 1e-6 rad),
  :math:`\\dot q = J^+\\dot x_d + (I - J^+J)\\,\\alpha\\nabla\\phi`, Euler, no projection.
- ``dls-reference``: closed-loop damped least squares, the common practice,
  :math:`\\dot q = J^T(JJ^T + \\lambda^2 I)^{-1}(\\dot x_d + K e)`, Euler, with
  ``e = x_d - x`` (and the rotation error ``log(R_d R^T)`` for the pose task). K = 1/dt =
  1000 1/s, lambda = 1e-3. The error of this loop falls as 1/K (a sweep over the full
  paths: cobot7 7e-7 m at K = 100, 7e-8 m at 1000, 5e-8 m at 1500; the Panda 0.6 times
  that); K dt = 1 is the deadbeat gain, above it the discrete loop overshoots every step and
  K dt >= 2 is unstable. lambda below 1e-3 changes nothing measurable, 1e-2 doubles the error.
- ``pink``: on the Panda pose task, a ``FrameTask`` (position and orientation cost 1) whose
  target moves along the same line, plus a ``PostureTask`` towards the nominal posture,
  ``pink.solve_ik(configuration, tasks, dt, solver="daqp")`` with pink's default limits
  (configuration and velocity), then ``configuration.integrate_inplace(velocity, dt)``. Two
  posture costs: 1e-3 (the value of pink's README) and 1e-6 (the posture task then barely
  pulls against the frame task). "not installed" rows without ``pin-pink`` and ``daqp``.
- scaling: projik (velocity law, W = I, both projections, manipulability) on chains of 7, 14
  and 28 DH rows made from cobot7's (:func:`chain_description`), each on a line from its
  end-effector position at the nominal posture, +0.10 m along y and +0.05 m along z; and on
  cobot7 with the manipulability objective while the clearance to 0, 1, 4 or 16 obstacle
  spheres (behind the robot, :func:`obstacle_spheres`) is computed every step (coal distances).
- ``projik step API cobot7``: the configuration of the first target row (cobot7, the
  paper's line, velocity law, W = I, both projections, manipulability) run the way a
  user's control loop runs it: ``ik = ProjectedIK(robot, config, objective)``,
  ``ik.reset(q0, targets[0])``, then ``result = ik.step(targets[k], dt)`` in a Python loop,
  the targets made ahead (``path.targets(times)``) and handed over one at a time
  (:func:`time_step_api`).
- ``projik Panda pose, turning target``: the Panda pose task on the Panda's line while the
  tool turns by ``rotate`` = :data:`PANDA_ROTATE` [rad] (world axes, law (17), anchored at
  the start orientation by ``Tracker``); velocity law, W = I, both projections. Its record
  has the orientation error too.
- collision pairs held in the step (:mod:`projik.solve.clearance`): the Panda position task
  on the Panda's line (velocity law, W = I, both projections) without pairs, with its 44
  SRDF self-collision pairs, and with scenes of 1, 10, 100 and 1000 boxes (10 cm, on a
  grid behind the robot, :func:`scene_boxes`; the robot's links against every box). The
  ratios self pairs / none (:data:`SELF_PAIRS_RATIO_TARGET`) and 1000 boxes / 1 box
  (:data:`BOXES_RATIO_TARGET`) are targets.
- ``collision_pink`` (its own section of ``bench.json``, :func:`collision_pink`): the Panda
  line from its nominal posture to :data:`FOLD_END`, which unguarded puts a finger into
  link 1, with its SRDF self pairs: projik with its defaults, the pairs held, against pink
  (``FrameTask`` on the position, ``PostureTask`` cost 1e-3, ``SelfCollisionBarrier`` on the
  same pairs with ``d_min`` the margin, daqp), pink given the pairs' geometry model as
  loaded (meshes) and its convex hulls (what projik holds). Each row has its per-step
  median, its largest tracking error against the path, the closest pair over the run
  computed again by coal on the meshes at every recorded posture, its end time and how
  far the hand ends from the end of the path; pink / projik is taken in back-to-back
  pairs, over at most :data:`FOLD_REPEATS` rounds. A pink or QP error ends pink's run
  with status ``failed`` and its message.
- ``..., limits soft``: the two target rows with ``TrackingConfig(limits="soft")`` (the
  paper's law literally: the joint ranges are not held), next to the default ``"ranges"``
  rows, so that the cost of holding the ranges shows.

Timing. Every row runs once untimed (warm-up), then ``--repeats`` times timed. Each step is
timed on its own with :func:`time.perf_counter_ns`:

- the reference loops and pink: the two stamps wrap one step (sample the path, solve,
  integrate); the check of the position error after it is outside them;
- the step-API row: the two stamps wrap the ``ik.step`` call; keeping its result and the
  loop itself are outside them;
- projik: the loop is ``Tracker.run`` itself, unchanged. The objective handed to it is a
  subclass of :class:`~projik.solve.objectives.Manipulability` that stamps the clock each time the
  loop evaluates it. The law needs one gradient per step, so the gap between two stamps is
  one full step: objective, law, integration, both projections, what the loop records.
  Work done once per run before or after the loop (sampling the path ahead, assembling the
  history) is in no gap. The stamp costs well under 1 us a step, counted in. Should the
  loop stop evaluating the objective once per step, the stamps no longer match the steps:
  the median then falls back to the loop's mean and the p95 is null, with a note.

``us_per_step_median`` is the median over the timed runs of each run's per-step median (a
burst of load on a shared machine spoils one run, not the row); ``us_per_step_p95`` is over
the per-step samples of all timed runs together; ``us_per_step_mean`` is the mean cost of
the loop (for projik ``TrackingResult.us_per_step``, median over the runs). The garbage
collector stays on (it is part of what a step costs) and BLAS runs on one thread (set below,
before numpy loads).
``max_position_error_m`` is :math:`\\max_k \\lVert x_d(t_k) - x(q_k)\\rVert` over the run;
``max_orientation_error_rad`` (projik's pose rows, else null) the largest angle between the
desired and the reached orientation.

Targets. The rows with a target in µs (:data:`TARGETS` and the step-API row) are measured
once more at the end, interleaved: ``--repeats`` rounds of one run of each
(:func:`interleaved_target_timings`), and the targets read the median of those runs.
Within a row the runs come one after the other, so one burst of load on a shared machine
can spoil all of them; interleaved, it spoils one run of each row, which the median drops.
The table keeps its own number, and ``bench.json`` has both. The step-API row runs in the
same rounds, right after the full-path run of its configuration; the ratio step API / full
path is taken within each round, and its median is what the ratio's target
(:data:`STEP_API_RATIO_TARGET`) reads. pink / projik reads the back-to-back pairs for the
same reason.

``--steps N`` runs every path in N steps of 1 ms. Below 5000 the line is shortened to
N/5000 of its length (same start and direction), and the turning target's rotation to
N/5000 of its angle, so the mean end-effector speeds stay those of the full run; above it
the full line is run more slowly.
"""

import os
import sys

# Before numpy is imported: one BLAS thread for the whole run (the arrays are tiny, threads
# only add noise). OPENBLAS_CORETYPE, when the machine sets it, is left alone.
for _variable in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_variable] = "1"

import argparse  # noqa: E402
import importlib.metadata  # noqa: E402
import json  # noqa: E402
import math  # noqa: E402
import platform  # noqa: E402
import subprocess  # noqa: E402
import time  # noqa: E402
import warnings  # noqa: E402
from dataclasses import dataclass, replace  # noqa: E402
from datetime import datetime, timezone  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import NamedTuple  # noqa: E402

import numpy as np  # noqa: E402
import pinocchio as pin  # noqa: E402

import projik  # noqa: E402
from projik.errors import ProjikError, StepError  # noqa: E402
from projik.model.collision import scene_pairs, self_collision_pairs  # noqa: E402
from projik.model.description import RobotDescription, load_description  # noqa: E402
from projik.model.loading import bundled_robot_file, load_robot  # noqa: E402
from projik.model.robot import Robot  # noqa: E402
from projik.model.scene import Scene, SceneObject  # noqa: E402
from projik.paths.trajectories import POINT_A, POINT_B, Trajectory, make_trajectory  # noqa: E402
from projik.solve.objectives import Manipulability, Sphere  # noqa: E402
from projik.solve.step import ProjectedIK  # noqa: E402
from projik.solve.tracking import Tracker, TrackingConfig  # noqa: E402

DT = 1e-3                       # s, every row
FULL_STEPS = 5000               # the paper's 5 s path at 1 ms
QUICK_STEPS = 300
FULL_REPEATS = 7
QUICK_REPEATS = 2
#: Timed rounds of the fold table at most: pink's barrier takes some ten milliseconds a step.
FOLD_REPEATS = 3
ALPHA = 1.0                     # gain of the objective gradient, projik's default
PANDA_OFFSET = (0.0, 0.25, 0.25)    # m, end minus start of the Panda's line
CHAIN_OFFSET = (0.0, 0.10, 0.05)    # m, end minus start of the chains' lines
DLS_GAIN = 1.0 / DT             # 1/s, K of the damped-least-squares reference
DLS_DAMPING = 1e-3              # lambda of the damped-least-squares reference
FD_STEP = 1e-6                  # rad, forward-difference step of the numpy reference
PINK_POSTURE_COSTS = {"1e-3": 1e-3, "1e-6": 1e-6}   # label: cost
CHAIN_DOFS = (7, 14, 28)
SPHERE_COUNTS = (0, 1, 4, 16)
SPHERE_RADIUS = 0.05            # m
TARGETS = (  # (row, us per step at most): the project's goals, reported, not enforced
    ("projik cobot7 position velocity/identity/both", 20.0),
    ("projik cobot7 position acceleration/mass/both", 35.0),
)
PINK_SPEEDUP_TARGET = 3.0
PANDA_REFERENCE_ROW = "projik panda pose velocity/identity/both"
PANDA_ROTATE = (0.0, 0.0, 1.0)      # rad, world axes: the turning target's rotation vector
PANDA_TURNING_ROW = "projik Panda pose, turning target"
STEP_API_ROW = "projik step API cobot7"
STEP_API_FULL_PATH_ROW = TARGETS[0][0]  # same configuration, run by Tracker.run
STEP_API_TARGET = 25.0          # us per step at most
STEP_API_RATIO_TARGET = 1.25    # step API / full path, at most
BOX_COUNTS = (1, 10, 100, 1000)
BOX_SIZE = 0.1                  # m, edge of the scene's boxes
COLLISION_ROW = "projik collision panda position"
SELF_PAIRS_RATIO_TARGET = 2.0   # self pairs / none, at most
BOXES_RATIO_TARGET = 3.0        # 1000 boxes / 1 box, at most
SOFT_SUFFIX = ", limits soft"   # the target rows with TrackingConfig(limits="soft")


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, exit 2, no usage dump
        sys.stderr.write(f"error: {message}\n")
        raise SystemExit(2)


def _count(minimum: int):
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
        if value < minimum:
            raise argparse.ArgumentTypeError(f"expected an integer >= {minimum}, got {value}")
        return value
    return parse


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="benchmark.py",
                description="Time projik's tracking loop (us per step, median and p95) and "
                            "its error against a numpy reference, a damped-least-squares "
                            "reference and pink; write bench.json.")
    p.add_argument("--quick", action="store_true",
                   help=f"short run for the tests: {QUICK_STEPS} steps, {QUICK_REPEATS} runs")
    p.add_argument("--steps", type=_count(10), default=None,
                   help=f"steps of 1 ms per path (default {FULL_STEPS}, {QUICK_STEPS} with "
                        "--quick)")
    p.add_argument("--repeats", type=_count(1), default=None,
                   help=f"timed runs per row (default {FULL_REPEATS}, {QUICK_REPEATS} with "
                        "--quick)")
    p.add_argument("--out", type=Path, default=Path("results") / "bench",
                   help="output folder (default: results/bench/)")
    return p


# --------------------------------------------------------------------------- paths
@dataclass
class Case:
    """One robot on one path."""

    label: str
    robot: Robot
    task: str
    trajectory: Trajectory
    steps: int


def _line(start, end, steps: int, rotate=None) -> Trajectory:
    """The line start->end run in ``steps`` steps of DT, shortened below FULL_STEPS (and
    ``rotate`` [rad], the tool's turn, by the same fraction)."""
    start = np.asarray(start, float)
    fraction = min(1.0, steps / FULL_STEPS)
    end = start + fraction * (np.asarray(end, float) - start)
    if rotate is not None:
        rotate = fraction * np.asarray(rotate, float)
    return make_trajectory("linear", start, end, steps * DT, rotate=rotate)


def chain_description(dof: int) -> RobotDescription:
    """A chain of ``dof`` DH rows: cobot7's seven rows repeated ``dof / 7`` times.

    Lengths (``d``, ``a``, the radii) and masses scale by 7 / dof, so the chain is as long
    and as heavy as cobot7; the nominal posture is cobot7's, repeated and scaled by 7 / dof,
    so the chain bends as much in all. Where a block follows another, its last row's twist is
    pi/2 instead of 0, so two consecutive joint axes never coincide.
    """
    if dof % 7 or dof < 7:
        raise ProjikError(f"a chain has a multiple of 7 rows, got {dof}")
    base = load_description(bundled_robot_file("cobot7"))
    blocks, scale = dof // 7, 7.0 / dof
    joints = []
    for block in range(blocks):
        for index, row in enumerate(base.joints):
            alpha = row.alpha
            if index == len(base.joints) - 1 and block < blocks - 1:
                alpha = math.pi / 2
            joints.append(replace(row, name=f"joint{len(joints) + 1}", d=row.d * scale,
                                  a=row.a * scale, alpha=alpha, mass=row.mass * scale,
                                  radius=row.radius * scale))
    nominal = tuple(scale * value for value in base.nominal * blocks)
    return RobotDescription(name=f"chain{dof}", convention=base.convention,
                            ee_frame=base.ee_frame, nominal=nominal, joints=tuple(joints),
                            source=f"<cobot7 x {blocks}>")


def obstacle_spheres(count: int) -> list[Sphere]:
    """``count`` spheres on a square grid in the plane x = -0.5 m, behind cobot7."""
    side = max(1, math.ceil(math.sqrt(count)))
    ys = np.linspace(-0.45, 0.45, side) if side > 1 else [0.0]
    zs = np.linspace(0.2, 0.8, side) if side > 1 else [0.5]
    centres = [(-0.5, float(y), float(z)) for z in zs for y in ys][:count]
    return [Sphere(c, SPHERE_RADIUS) for c in centres]


def scene_boxes(count: int) -> Scene:
    """``count`` boxes of :data:`BOX_SIZE` on a grid 0.3 m apart behind the Panda (x from
    -1 m back, 10 by 10 in y and z, then further back)."""
    objects = []
    for i in range(count):
        layer, row, column = divmod(i, 100)[0], divmod(i % 100, 10)[0], i % 10
        objects.append(SceneObject(name=f"box{i}", shape="box", size=(BOX_SIZE,) * 3,
                                   position=(-1.0 - 0.3 * layer, -1.35 + 0.3 * column,
                                             0.05 + 0.3 * row)))
    return Scene(objects)


def _from_nominal(label: str, robot: Robot, task: str, offset, steps: int,
                  rotate=None) -> Case:
    start = robot.ee_pose(robot.nominal).translation
    return Case(label, robot, task, _line(start, start + np.asarray(offset), steps, rotate),
                steps)


# --------------------------------------------------------------------------- timing
@dataclass
class Timing:
    """Per-step cost of a row [us]."""

    median: float | None
    p95: float | None
    mean: float | None
    samples: int
    note: str = ""


def _timing(samples_ns: list[np.ndarray], means_us: list[float]) -> Timing:
    pooled = np.concatenate(samples_ns) / 1e3 if samples_ns else np.empty(0)
    mean = float(np.median(means_us)) if means_us else None
    if not pooled.size:
        return Timing(mean, None, mean, 0)
    # median of the runs' medians: a burst of load on a shared machine spoils a run, not
    # the row; the p95 is over all the steps
    median = float(np.median([np.median(s) for s in samples_ns])) / 1e3
    return Timing(median, float(np.percentile(pooled, 95)), mean, int(pooled.size))


class _StampedManipulability(Manipulability):
    """The manipulability objective (10), stamping the clock at every evaluation."""

    def __init__(self, task: str):
        super().__init__(task)
        self.stamps: list[int] = []

    def evaluate(self, robot, state, gain=1.0, pinv=None):
        self.stamps.append(time.perf_counter_ns())
        return Manipulability.evaluate(self, robot, state, gain, pinv)


def time_projik(case: Case, config: TrackingConfig, repeats: int,
                obstacles: list[Sphere] | None = None, pairs=None):
    """Warm-up plus ``repeats`` timed runs of ``Tracker.run``: (timing, summary, q_start)."""
    samples, means = [], []
    hooked = True
    summary = q_start = None
    for run in range(repeats + 1):
        objective = _StampedManipulability(case.task)
        result = Tracker(case.robot, case.trajectory, config, objective, obstacles,
                         pairs).run()
        if run == 0:
            summary = result.summary()
            q_start = result.history.q[0].copy() if len(result.history) else None
            if result.status == "unreachable":
                break
            continue
        means.append(result.us_per_step)
        stamps = np.asarray(objective.stamps, dtype=np.int64)
        if hooked and stamps.size == result.steps + 1 and stamps.size > 1:
            samples.append(np.diff(stamps))
        else:
            hooked = False
    if not hooked:
        timing = _timing([], means)
        timing.note = ("the loop no longer evaluates the objective once per step: median "
                       "is the loop's mean, no p95")
        return timing, summary, q_start
    return _timing(samples, means), summary, q_start


def step_api_targets(case: Case, q0: np.ndarray) -> list:
    """The targets of ``case`` at every DT, made ahead as a user would: ``path.targets``
    (for the pose task, of the path anchored at the orientation of ``q0``)."""
    trajectory = case.trajectory
    times = np.arange(case.steps + 1) * DT
    times[-1] = trajectory.duration
    if case.task == "pose":
        trajectory = trajectory.anchored(case.robot.kinematics(q0).rotation.copy())
    return trajectory.targets(times)


def time_step_api(case: Case, config: TrackingConfig, repeats: int):
    """Warm-up plus ``repeats`` timed runs of a user's control loop over the step API:
    ``ik = ProjectedIK(robot, config, Manipulability)``, ``ik.reset(q0, targets[0])``, then
    ``result = ik.step(targets[k], DT)`` for every k, each call between two
    :func:`time.perf_counter_ns` stamps. Returns (timing, run facts of the warm-up run:
    ``max_position_error_m``, ``max_orientation_error_rad``, ``status``, ``message``,
    ``max_projection_iterations``)."""
    robot = case.robot
    q0 = robot.nominal
    targets = step_api_targets(case, q0)
    clock = time.perf_counter_ns
    samples, means, facts = [], [], None
    for run in range(repeats + 1):
        ik = ProjectedIK(robot, config, Manipulability(case.task))
        status, message = "ok", ""
        durations: list[int] = []
        results = []
        try:
            results.append(ik.reset(q0, targets[0]))
            for k in range(1, len(targets)):
                start = clock()
                result = ik.step(targets[k], DT)
                durations.append(clock() - start)
                results.append(result)
        except StepError as exc:
            status, message = exc.status, str(exc)
        if run == 0:
            position = [r.position_error for r in results]
            orientation = [r.orientation_error for r in results]
            facts = {"max_position_error_m": max(position) if position else None,
                     "max_orientation_error_rad": (max(orientation) if orientation and
                                                   case.task == "pose" else None),
                     "status": status if status != "ok" or not any(r.damped for r in results)
                     else "singular",
                     "message": message,
                     "max_projection_iterations": max((r.iterations for r in results),
                                                      default=None)}
            if status != "ok":
                break
            continue
        if durations:
            stamps = np.asarray(durations, dtype=np.int64)
            samples.append(stamps)
            means.append(float(stamps.mean()) / 1e3)
    return _timing(samples, means), facts


class NumpyReference:
    """The paper's velocity law (6), W = I, as a plain numpy loop: SVD pseudo-inverse,
    manipulability gradient by forward differences, Euler, no projection."""

    def __init__(self, case: Case):
        self.robot, self.task, self.trajectory = case.robot, case.task, case.trajectory
        self.rows = 3 if case.task == "position" else 6
        self.eye = np.eye(case.robot.dof)
        self.q = None

    def reset(self, q0: np.ndarray) -> None:
        self.q = np.array(q0, dtype=float)

    def _manipulability(self, J: np.ndarray) -> float:
        return math.sqrt(max(np.linalg.det(J @ J.T), 0.0))

    def step(self, t: float) -> None:
        _, xdot, _ = self.trajectory.sample(t)
        if self.rows == 6:
            xdot = np.concatenate((xdot, np.zeros(3)))
        q = self.q
        J = self.robot.kinematics(q).task_jacobian(self.task)
        J_pinv = np.linalg.pinv(J)
        phi = self._manipulability(J)
        grad = np.empty(q.size)
        for i in range(q.size):
            q_step = q.copy()
            q_step[i] += FD_STEP
            J_step = self.robot.kinematics(q_step).task_jacobian(self.task)
            grad[i] = (self._manipulability(J_step) - phi) / FD_STEP
        qdot = J_pinv @ xdot + (self.eye - J_pinv @ J) @ (ALPHA * grad)
        self.q = q + DT * qdot


class DlsReference:
    """Closed-loop damped least squares:
    :math:`\\dot q = J^T(JJ^T + \\lambda^2 I)^{-1}(\\dot x_d + K e)`, Euler."""

    def __init__(self, case: Case, rotation: np.ndarray | None):
        self.robot, self.trajectory, self.rotation = case.robot, case.trajectory, rotation
        self.rows = 3 if case.task == "position" else 6
        self.damping = DLS_DAMPING**2 * np.eye(self.rows)
        self.q = None

    def reset(self, q0: np.ndarray) -> None:
        self.q = np.array(q0, dtype=float)

    def step(self, t: float) -> None:
        x_d, xdot, _ = self.trajectory.sample(t)
        state = self.robot.kinematics(self.q)
        error = x_d - state.position
        if self.rows == 6:
            error = np.concatenate((error, pin.log3(self.rotation @ state.rotation.T)))
            xdot = np.concatenate((xdot, np.zeros(3)))
        J = state.jacobian[:self.rows]
        qdot = J.T @ np.linalg.solve(J @ J.T + self.damping, xdot + DLS_GAIN * error)
        self.q = self.q + DT * qdot


def pink_available() -> str:
    """``""`` when pink and daqp can be used, else why not."""
    try:
        import daqp  # noqa: F401
        import pink  # noqa: F401
        import qpsolvers
    except ImportError as exc:
        return f"not installed ({exc.name}); pip install -e .[bench]"
    if "daqp" not in qpsolvers.available_solvers:
        return "not installed (qpsolvers does not see daqp)"
    return ""


class PinkTracker:
    """pink's differential IK on a moving frame target, plus a posture task."""

    def __init__(self, case: Case, rotation: np.ndarray, posture_cost: float):
        import pink
        from pink.tasks import FrameTask, PostureTask

        self.pink = pink
        self.robot, self.trajectory, self.rotation = case.robot, case.trajectory, rotation
        self.frame_task = FrameTask(case.robot.ee_frame, position_cost=1.0, orientation_cost=1.0)
        self.posture_task = PostureTask(cost=posture_cost)
        self.posture_task.set_target(case.robot.nominal.copy())
        self.tasks = [self.frame_task, self.posture_task]
        self.configuration = None

    @property
    def q(self) -> np.ndarray:
        return self.configuration.q

    def reset(self, q0: np.ndarray) -> None:
        model = self.robot.model
        self.configuration = self.pink.Configuration(model, model.createData(),
                                                     np.array(q0, dtype=float))

    def step(self, t: float) -> None:
        x_next, _, _ = self.trajectory.sample(t + DT)
        self.frame_task.set_target(pin.SE3(self.rotation, x_next))
        velocity = self.pink.solve_ik(self.configuration, self.tasks, DT, solver="daqp")
        self.configuration.integrate_inplace(velocity, DT)


def time_loop(solver, case: Case, q0: np.ndarray, repeats: int):
    """Warm-up plus ``repeats`` timed runs of a manual loop: (timing, max error [m])."""
    robot, trajectory, steps = case.robot, case.trajectory, case.steps
    samples, means, max_error = [], [], None
    for run in range(repeats + 1):
        solver.reset(q0)
        stamps = np.empty(steps, dtype=np.int64)
        errors = np.empty(steps + 1)
        for k in range(steps + 1):
            t = k * DT
            errors[k] = np.linalg.norm(trajectory.sample(t)[0]
                                       - robot.ee_pose(solver.q).translation)
            if k == steps:
                break
            start = time.perf_counter_ns()
            solver.step(t)
            stamps[k] = time.perf_counter_ns() - start
        if run == 0:
            max_error = float(errors.max()) if np.all(np.isfinite(errors)) else math.inf
            continue
        samples.append(stamps)
        means.append(float(stamps.mean()) / 1e3)
    return _timing(samples, means), max_error


# --------------------------------------------------------------------------- rows
def _finite_or_none(value):
    if value is None:
        return None
    value = float(value)
    return value if math.isfinite(value) else None


def record(name: str, solver: str, case: Case, timing: Timing | None, error, status: str,
           note: str = "", level=None, weight=None, projection=None, objective=None,
           obstacles: int = 0, limits=None, orientation_error=None) -> dict:
    """One row of bench.json (``limits``: projik's joint-range handling, ``ranges`` or
    ``soft``; ``orientation_error`` [rad]: projik's pose rows)."""
    return {
        "name": name, "solver": solver, "robot": case.robot.name, "dof": case.robot.dof,
        "task": case.task, "level": level, "weight": weight, "projection": projection,
        "objective": objective, "obstacles": obstacles, "limits": limits,
        "steps": case.steps,
        "us_per_step_median": _finite_or_none(timing.median) if timing else None,
        "us_per_step_p95": _finite_or_none(timing.p95) if timing else None,
        "us_per_step_mean": _finite_or_none(timing.mean) if timing else None,
        "samples": timing.samples if timing else 0,
        "max_position_error_m": _finite_or_none(error),
        "max_orientation_error_rad": _finite_or_none(orientation_error),
        "status": status,
        "note": "; ".join(n for n in (note, timing.note if timing else "") if n),
    }


def projik_row(name: str, case: Case, config: TrackingConfig, repeats: int,
               obstacles: list[Sphere] | None = None, pairs=None):
    """Time one projik configuration (``pairs``: collision pairs held): (record, q_start)."""
    timing, summary, q_start = time_projik(case, config, repeats, obstacles, pairs)
    note = summary["message"] or ""
    if summary["max_projection_iterations"] is not None and config.projection != "none":
        note = "; ".join(n for n in (note, f"max projection iterations "
                                           f"{summary['max_projection_iterations']}") if n)
    row = record(name, "projik", case, timing, summary["max_position_error_m"],
                 summary["status"], note, config.level, config.weight, config.projection,
                 "manipulability", len(obstacles or []), config.limits,
                 summary["max_orientation_error_rad"])
    return row, q_start


def step_api_row(case: Case, config: TrackingConfig, repeats: int) -> dict:
    """The step-API row (:func:`time_step_api`)."""
    timing, facts = time_step_api(case, config, repeats)
    note = "; ".join(n for n in (
        facts["message"], "user loop: ProjectedIK.reset, then ProjectedIK.step per target, "
        "targets made ahead", f"max projection iterations {facts['max_projection_iterations']}")
        if n)
    return record(STEP_API_ROW, "projik", case, timing, facts["max_position_error_m"],
                  facts["status"], note, config.level, config.weight, config.projection,
                  "manipulability", 0, config.limits, facts["max_orientation_error_rad"])


def reference_rows(case: Case, q0: np.ndarray, repeats: int) -> list[dict]:
    rotation = case.robot.ee_pose(q0).rotation.copy() if case.task == "pose" else None
    rows = []
    timing, error = time_loop(NumpyReference(case), case, q0, repeats)
    rows.append(record(f"numpy-reference {case.label}", "numpy-reference", case, timing, error,
                       "ok" if error is not None and math.isfinite(error) else "diverged",
                       f"np.linalg.pinv, gradient by forward differences ({case.robot.dof} "
                       "extra Jacobians), Euler, no projection", "velocity", "identity", "none",
                       "manipulability"))
    timing, error = time_loop(DlsReference(case, rotation), case, q0, repeats)
    rows.append(record(f"dls-reference {case.label}", "dls-reference", case, timing, error,
                       "ok" if error is not None and math.isfinite(error) else "diverged",
                       f"closed loop, K = {DLS_GAIN:g} 1/s, lambda = {DLS_DAMPING:g}, Euler",
                       "velocity"))
    return rows


def pink_rows(case: Case, q0: np.ndarray, repeats: int) -> list[dict]:
    missing = pink_available()
    rows = []
    for label, cost in PINK_POSTURE_COSTS.items():
        name = f"pink {case.label} (posture cost {label})"
        if missing:
            rows.append(record(name, "pink", case, None, None, "not installed", missing,
                               objective="posture"))
            continue
        from pink.exceptions import PinkError
        from qpsolvers import QPError

        rotation = case.robot.ee_pose(q0).rotation.copy()
        version = importlib.metadata.version("pin-pink")
        note = (f"pin-pink {version}, daqp, FrameTask cost 1/1 + PostureTask cost {label}, "
                "default configuration and velocity limits")
        try:
            timing, error = time_loop(PinkTracker(case, rotation, cost), case, q0, repeats)
        except (PinkError, QPError) as exc:
            rows.append(record(name, "pink", case, None, None, "failed",
                               f"{note}; {type(exc).__name__}: {exc}", objective="posture"))
            continue
        rows.append(record(name, "pink", case, timing, error,
                           "ok" if error is not None and math.isfinite(error) else "diverged",
                           note, objective="posture"))
    return rows


def paired_pink_ratios(case: Case, config: TrackingConfig, q0: np.ndarray,
                       repeats: int) -> dict:
    """pink / projik measured in pairs: ``repeats`` times, one projik run then one pink run
    of each posture cost, back to back; the ratio of their per-step medians is taken
    within each pair and the median of those ratios is reported.

    A shared machine drifts between rows that are measured a minute apart; a pair sees
    the same machine, so its ratio does not depend on that drift.
    """
    if pink_available():
        return {}
    from pink.exceptions import PinkError
    from qpsolvers import QPError

    rotation = case.robot.ee_pose(q0).rotation.copy()
    trackers = {label: PinkTracker(case, rotation, cost)
                for label, cost in PINK_POSTURE_COSTS.items()}
    ratios: dict[str, list[float]] = {label: [] for label in trackers}
    for _ in range(repeats):
        projik_timing, _, _ = time_projik(case, config, 1)
        for label, tracker in trackers.items():
            try:
                pink_timing, _ = time_loop(tracker, case, q0, 1)
            except (PinkError, QPError):
                continue
            if projik_timing.median and pink_timing.median:
                ratios[label].append(pink_timing.median / projik_timing.median)
    return {f"pink {case.label} (posture cost {label})":
            {"ratios": values, "median": float(np.median(values)) if values else None}
            for label, values in ratios.items()}


def target_config(name: str, task: str, limits: str = "ranges") -> TrackingConfig:
    """The configuration of a row named ``... level/weight/projection``."""
    level, weight, projection = name.rsplit(" ", 1)[1].split("/")
    return TrackingConfig(task=task, level=level, weight=weight, projection=projection,
                          alpha=ALPHA, dt=DT, limits=limits)


def interleaved_target_timings(case: Case, repeats: int) -> tuple[dict, dict]:
    """The rows with a target in µs (:data:`TARGETS` and the step-API row, cobot7) measured
    again, interleaved: ``repeats`` rounds of one run of each (after its warm-up), so that a
    burst of load on a shared machine lands on one run of every row rather than on all the
    runs of one row. The step-API run comes right after the full-path run of its
    configuration (:data:`STEP_API_FULL_PATH_ROW`), and their ratio is taken in each round.

    Returns (row name -> ``{"medians": [per-run medians, us], "median": their median}``,
    ``{"row", "full_path_row", "ratios": [step API / full path, per round], "median"}``).
    """
    configs = {name: target_config(name, case.task) for name, _ in TARGETS}
    medians: dict[str, list[float]] = {name: [] for name in (*configs, STEP_API_ROW)}
    ratios: list[float] = []
    for _ in range(repeats):
        for name, config in configs.items():
            timing, _, _ = time_projik(case, config, 1)
            if timing.median is not None:
                medians[name].append(timing.median)
            if name == STEP_API_FULL_PATH_ROW:
                step_timing, _ = time_step_api(case, config, 1)
                if step_timing.median is not None:
                    medians[STEP_API_ROW].append(step_timing.median)
                    if timing.median:
                        ratios.append(step_timing.median / timing.median)
    timings = {name: {"medians": values,
                      "median": float(np.median(values)) if values else None}
               for name, values in medians.items()}
    ratio = {"row": STEP_API_ROW, "full_path_row": STEP_API_FULL_PATH_ROW, "ratios": ratios,
             "median": float(np.median(ratios)) if ratios else None}
    return timings, ratio


def run_benchmark(steps: int, repeats: int, progress=print
                  ) -> tuple[list[dict], dict, dict, dict]:
    """Measure every row; ``progress`` gets one line per row. Returns the rows, the
    paired pink / projik ratios (pink row name -> ``{"ratios": [...], "median": ...}``),
    the interleaved timings of the target rows and the step API / full path ratio
    (:func:`interleaved_target_timings`)."""
    paired: dict[str, dict] = {}
    cobot7 = load_robot("cobot7")
    panda = load_robot("panda")
    cases = [Case("cobot7 position", cobot7, "position", _line(POINT_A, POINT_B, steps), steps),
             _from_nominal("panda pose", panda, "pose", PANDA_OFFSET, steps)]
    records: list[dict] = []

    def add(row):
        records.append(row)
        progress(_row_line(row))

    for case in cases:
        q_start = None
        for level in ("velocity", "acceleration"):
            for weight in ("identity", "mass"):
                for projection in ("both", "none"):
                    config = TrackingConfig(task=case.task, level=level, weight=weight,
                                            projection=projection, alpha=ALPHA, dt=DT,
                                            limits="ranges")
                    name = f"projik {case.label} {level}/{weight}/{projection}"
                    row, q0 = projik_row(name, case, config, repeats)
                    q_start = q_start if q_start is not None else q0
                    add(row)
        if case.task == "position":  # cobot7: the ranges not held, and the step API
            for name, _ in TARGETS:
                row, _ = projik_row(name + SOFT_SUFFIX, case,
                                    target_config(name, case.task, "soft"), repeats)
                add(row)
            add(step_api_row(case, target_config(STEP_API_FULL_PATH_ROW, case.task),
                             repeats))
        else:  # the Panda: the same line, the tool turning
            turning = _from_nominal("panda pose, turning", case.robot, "pose", PANDA_OFFSET,
                                    steps, PANDA_ROTATE)
            config = TrackingConfig(task="pose", level="velocity", weight="identity",
                                    projection="both", alpha=ALPHA, dt=DT, limits="ranges")
            row, _ = projik_row(PANDA_TURNING_ROW, turning, config, repeats)
            row["note"] = "; ".join(n for n in (
                f"rotate ({', '.join(format(r, 'g') for r in turning.trajectory.rotate)}) "
                "rad (world axes), anchored at the start orientation", row["note"]) if n)
            add(row)
        if q_start is None:  # every projik run failed to start: nothing to compare with
            continue
        for row in reference_rows(case, q_start, repeats):
            add(row)
        if case.task == "pose":
            for row in pink_rows(case, q_start, repeats):
                add(row)
            config = TrackingConfig(task="pose", level="velocity", weight="identity",
                                    projection="both", alpha=ALPHA, dt=DT, limits="ranges")
            paired.update(paired_pink_ratios(case, config, q_start, repeats))

    scaling = TrackingConfig(task="position", level="velocity", weight="identity",
                             projection="both", alpha=ALPHA, dt=DT, limits="ranges")
    for dof in CHAIN_DOFS:
        robot = Robot.from_description(chain_description(dof))
        case = _from_nominal(f"chain{dof} position", robot, "position", CHAIN_OFFSET, steps)
        row, _ = projik_row(f"projik scaling chain{dof} velocity/identity/both", case,
                            scaling, repeats)
        add(row)
    case = cases[0]
    for count in SPHERE_COUNTS:
        spheres = obstacle_spheres(count)
        row, _ = projik_row(f"projik scaling cobot7 manipulability + clearance to {count} "
                            "spheres", case, scaling, repeats, spheres)
        add(row)
    for row in collision_rows(panda, steps, repeats):
        add(row)
    interleaved, step_api = interleaved_target_timings(cases[0], repeats)
    return records, paired, interleaved, step_api


def collision_rows(panda: Robot, steps: int, repeats: int) -> list[dict]:
    """The collision table: the Panda's line without pairs, with its self-collision pairs
    and with scenes of :data:`BOX_COUNTS` boxes, the pairs held in the step."""
    case = _from_nominal("panda position", panda, "position", PANDA_OFFSET, steps)
    config = TrackingConfig(task="position", level="velocity", weight="identity",
                            projection="both", alpha=ALPHA, dt=DT, limits="ranges")
    body = self_collision_pairs(panda)
    runs = [("no pairs", None, 0), (f"self pairs ({len(body)})", [body], 0)]
    runs += [(_boxes_label(n), [scene_pairs(panda, scene_boxes(n))], n) for n in BOX_COUNTS]
    rows = []
    for label, pairs, boxes in runs:
        row, _ = projik_row(f"{COLLISION_ROW}, {label}", case, config, repeats, pairs=pairs)
        row["obstacles"] = boxes
        rows.append(row)
    return rows


def _boxes_label(count: int) -> str:
    return f"scene of {count} box{'es' if count > 1 else ''}"


def collision_targets(by_name: dict) -> list[dict]:
    """The collision table's ratios: self pairs / none and 1000 boxes / 1 box."""
    def median(label):  # the self pairs' label ends with their count
        found = [r for name, r in by_name.items() if name == f"{COLLISION_ROW}, {label}"
                 or name.startswith(f"{COLLISION_ROW}, {label} (")]
        return found[0]["us_per_step_median"] if found else None

    out = []
    for (top, bottom), limit in ((("self pairs", "no pairs"), SELF_PAIRS_RATIO_TARGET),
                                 ((_boxes_label(BOX_COUNTS[-1]), _boxes_label(1)),
                                  BOXES_RATIO_TARGET)):
        a, b = median(top), median(bottom)
        ratio = a / b if a and b else None
        out.append({"row": f"{COLLISION_ROW}, {top} / {bottom}", "ratio_at_most": limit,
                    "measured": ratio, "met": ratio is not None and ratio <= limit})
    return out


# --------------------------------------------------------------------------- pink's barrier
class FoldRun(NamedTuple):
    """One run on the fold line: recorded times [s] and postures [rad], the per-step costs
    [ns], how it ended, and the path's own time of each sample [s] (``None``: ``t``; the
    speed limits held in projik's step slow it)."""

    t: np.ndarray
    q: np.ndarray
    samples_ns: np.ndarray
    status: str
    message: str
    path_time: np.ndarray | None = None


class PinkBarrierTracker(PinkTracker):
    """pink on projik's position task with its ``SelfCollisionBarrier``: a ``FrameTask``
    (position cost 1, orientation cost 0), a ``PostureTask`` towards the nominal posture,
    the barrier on every pair of ``geometry_model`` (its ``d_min`` the margin [m]), pink's
    default configuration and velocity limits, daqp."""

    def __init__(self, case: Case, geometry_model: pin.GeometryModel, margin: float,
                 posture_cost: float = PINK_POSTURE_COSTS["1e-3"]):
        super().__init__(case, case.robot.ee_pose(case.robot.nominal).rotation.copy(),
                         posture_cost)
        from pink.tasks import FrameTask

        self.frame_task = FrameTask(case.robot.ee_frame, position_cost=1.0,
                                    orientation_cost=0.0)
        self.tasks = [self.frame_task, self.posture_task]
        self.geometry_model, self.margin = geometry_model, margin
        self.barrier = None

    def reset(self, q0: np.ndarray) -> None:
        from pink.barriers import SelfCollisionBarrier

        model, gm = self.robot.model, self.geometry_model
        self.configuration = self.pink.Configuration(
            model, model.createData(), np.array(q0, dtype=float), collision_model=gm,
            collision_data=gm.createData())
        self.barrier = SelfCollisionBarrier(n_collision_pairs=len(gm.collisionPairs),
                                            d_min=self.margin)

    def step(self, t: float) -> None:
        x_next, _, _ = self.trajectory.sample(t + DT)
        self.frame_task.set_target(pin.SE3(self.rotation, x_next))
        velocity = self.pink.solve_ik(self.configuration, self.tasks, DT, solver="daqp",
                                      barriers=[self.barrier])
        self.configuration.integrate_inplace(velocity, DT)


def pink_fold_run(tracker: PinkBarrierTracker, case: Case, q0: np.ndarray) -> FoldRun:
    """One run of ``tracker`` along ``case``, each step timed (sample, solve, integrate),
    every posture recorded; a pink or QP error ends it with status ``failed``."""
    from pink.exceptions import PinkError
    from qpsolvers import QPError

    tracker.reset(q0)
    q, stamps, status, message = [tracker.q.copy()], [], "ok", ""
    for k in range(case.steps):
        start = time.perf_counter_ns()
        try:
            tracker.step(k * DT)
        except (PinkError, QPError) as exc:
            status, message = "failed", f"at t = {k * DT:.4f} s, {type(exc).__name__}: {exc}"
            break
        stamps.append(time.perf_counter_ns() - start)
        q.append(tracker.q.copy())
    return FoldRun(np.arange(len(q)) * DT, np.array(q), np.array(stamps, dtype=np.int64),
                   status, message)


def projik_fold_run(case: Case, config: TrackingConfig, pairs) -> FoldRun:
    """One ``Tracker.run`` along ``case`` with ``pairs`` held, each step timed by the
    stamped objective (as :func:`time_projik`)."""
    objective = _StampedManipulability(case.task)
    result = Tracker(case.robot, case.trajectory, config, objective, None, pairs).run()
    stamps = np.diff(np.asarray(objective.stamps, dtype=np.int64))
    h = result.history
    return FoldRun(np.asarray(h.t), np.asarray(h.q), stamps, result.status,
                   result.message, np.asarray(h.path_time))


def mesh_clearance(robot: Robot, geometry_model: pin.GeometryModel, labels, t, q):
    """``(distance [m], (link, link), time [s])`` of the closest pair over the recorded
    postures ``q``, every pair of ``geometry_model`` computed at every posture by coal on
    the collision meshes themselves, with a fresh Pinocchio and geometry data (none of the
    run's bookkeeping)."""
    data, gd = robot.model.createData(), geometry_model.createData()
    best, where = math.inf, (0, 0)
    for i, qk in enumerate(q):
        pin.updateGeometryPlacements(robot.model, data, geometry_model, gd, qk)
        pin.computeDistances(geometry_model, gd)
        d = [r.min_distance for r in gd.distanceResults]
        k = int(np.argmin(d))
        if d[k] < best:
            best, where = float(d[k]), (i, k)
    i, k = where
    return best, tuple(labels[k]), float(t[i])


def fold_facts(case: Case, run: FoldRun, body) -> dict:
    """The fold row's own fields: the largest tracking error against the path at each
    sample's path time [m], the closest pair over the run (:func:`mesh_clearance`), the
    end time [s] and how far the hand ends from the end of the path [m]."""
    robot, path = case.robot, case.trajectory
    hand = np.array([robot.ee_pose(qk).translation for qk in run.q])
    tau = run.t if run.path_time is None else run.path_time
    wanted = np.array([path.sample(min(tk, path.duration))[0] for tk in tau])
    distance, pair, at = mesh_clearance(robot, body.geometry_model, body.labels, run.t,
                                        run.q)
    return {"max_position_error_m": float(np.linalg.norm(hand - wanted, axis=1).max()),
            "min_clearance_m": distance, "clearance_pair": list(pair),
            "clearance_time_s": at, "end_time_s": float(run.t[-1]),
            "end_gap_m": float(np.linalg.norm(hand[-1] - path.sample(path.duration)[0]))}


FOLD_END = (0.05, 0.0, 0.25)    # m: from the nominal posture, unguarded a finger into link 1
FOLD_ROW = "collision panda fold"
FOLD_FIELDS = ("min_clearance_m", "clearance_pair", "clearance_time_s", "end_time_s",
               "end_gap_m")  # the fold rows' own fields (fold_facts), null when not run


def fold_case(panda: Robot, steps: int) -> Case:
    """The Panda's line from its nominal posture to :data:`FOLD_END` (shortened below
    FULL_STEPS, as every line of the benchmark)."""
    start = panda.ee_pose(panda.nominal).translation
    return Case("panda fold", panda, "position", _line(start, FOLD_END, steps), steps)


def _fold_row(name: str, solver: str, case: Case, runs: list[FoldRun], facts: dict,
              note: str, config: TrackingConfig) -> dict:
    """One row of the fold table from its first (untimed) run's facts and its timed runs."""
    timed = [r.samples_ns for r in runs[1:] if len(r.samples_ns)]
    timing = _timing(timed, [float(s.mean()) / 1e3 for s in timed])
    first = runs[0]
    note = "; ".join(n for n in (note, first.message) if n)
    if solver == "projik":
        row = record(name, solver, case, timing, None, first.status, note, config.level,
                     config.weight, config.projection, "manipulability", 0, config.limits)
    else:
        row = record(name, solver, case, timing, None, first.status, note,
                     objective="posture")
    row.update(facts)
    return row


def collision_pink(panda: Robot, steps: int, repeats: int, progress=print):
    """projik and pink's ``SelfCollisionBarrier`` on the fold line, the Panda's SRDF self
    pairs (pink's collision model is projik's own pairs: the same geometry model, meshes as
    loaded, and its convex hulls, the geometry projik holds): a first run of each gives
    the tracking error, the clearance (:func:`mesh_clearance`) and the end, then
    ``repeats`` rounds of one timed run of each, back to back, pink / projik taken within
    each round. Returns ``({"rows": [...], "paired": {pink row: {"ratios", "median"}}},
    {row name: its first run})``."""
    case = fold_case(panda, steps)
    config = TrackingConfig(task="position", dt=DT, alpha=ALPHA)
    body = self_collision_pairs(panda)
    label = f"self pairs ({len(body)})"
    projik_name = f"projik {FOLD_ROW}, {label}"
    names = {f"pink {FOLD_ROW}, {label}, {geometry}": model for geometry, model in (
        ("meshes", body.geometry_model), ("hulls", body.hulls(panda).geometry_model))}
    missing = pink_available()
    trackers = {} if missing else {name: PinkBarrierTracker(case, gm.copy(), config.clearance)
                                   for name, gm in names.items()}
    runs: dict[str, list[FoldRun]] = {projik_name: [], **{name: [] for name in trackers}}
    ratios: dict[str, list[float]] = {name: [] for name in trackers}
    q0 = panda.nominal.copy()
    for _ in range(repeats + 1):  # the first round untimed (and its postures checked)
        runs[projik_name].append(projik_fold_run(case, config, [body]))
        mine = runs[projik_name][-1].samples_ns
        for name, tracker in trackers.items():
            runs[name].append(pink_fold_run(tracker, case, q0))
            theirs = runs[name][-1].samples_ns
            if len(runs[name]) > 1 and len(mine) and len(theirs):
                ratios[name].append(float(np.median(theirs) / np.median(mine)))
    rows = [_fold_row(projik_name, "projik", case, runs[projik_name],
                      fold_facts(case, runs[projik_name][0], body),
                      "default configuration, the SRDF self pairs held", config)]
    version = "" if missing else importlib.metadata.version("pin-pink")
    for name in names:
        if missing:
            rows.append(record(name, "pink", case, None, None, "not installed", missing,
                               objective="posture") | dict.fromkeys(FOLD_FIELDS))
            continue
        note = (f"pin-pink {version}, daqp, FrameTask position cost 1, orientation 0 + "
                f"PostureTask cost 1e-3 + SelfCollisionBarrier on the {len(body)} pairs, "
                f"d_min {config.clearance:g} m, default limits")
        rows.append(_fold_row(name, "pink", case, runs[name],
                              fold_facts(case, runs[name][0], body), note, config))
    for row in rows:
        progress(_row_line(row))
        progress(_fold_line(row, ratios.get(row["name"])))
    paired = {name: {"ratios": values, "median": float(np.median(values)) if values else None}
              for name, values in ratios.items()}
    return {"rows": rows, "paired": paired}, {name: r[0] for name, r in runs.items()}


def _fold_line(row: dict, ratios) -> str:
    if row["status"] == "not installed":
        return f"    {row['note']}"
    line = (f"    closest pair {_fmt(row['min_clearance_m'], '.4f')} m "
            f"({' / '.join(row['clearance_pair'])}, t = {row['clearance_time_s']:.3f} s); "
            f"ends at t = {row['end_time_s']:.3f} s, {row['end_gap_m']:.2e} m from the "
            "path's end")
    if ratios:
        line += (f"; / projik in {len(ratios)} back-to-back pairs: median "
                 f"{np.median(ratios):.1f}")
    return line


# --------------------------------------------------------------------------- report
def machine_facts(repeats: int, steps: int) -> dict:
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    try:
        affinity = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        affinity = None
    try:
        blas = np.show_config(mode="dicts")["Build Dependencies"]["blas"]
        blas = f"{blas.get('name')} {blas.get('version')}"
    except Exception:  # numpy < 1.26 has no mode="dicts"; the fact is optional
        blas = None

    def version(dist):
        try:
            return importlib.metadata.version(dist)
        except importlib.metadata.PackageNotFoundError:
            return None

    source = Path(projik.__file__).resolve().parent

    def git(*command):
        try:
            return subprocess.run(["git", *command], cwd=source, capture_output=True,
                                  text=True, timeout=10).stdout.strip()
        except (OSError, subprocess.SubprocessError):
            return ""

    commit = git("rev-parse", "HEAD")
    changed = git("status", "--porcelain", "--", ".") if commit else ""
    return {
        "cpu": cpu,
        "cores": os.cpu_count(),
        "cores_available": affinity,
        "load_average_start": list(os.getloadavg()) if hasattr(os, "getloadavg") else None,
        "platform": platform.platform(),
        "python": platform.python_version(),
        "numpy": np.__version__,
        "numpy_blas": blas,
        "pinocchio": pin.__version__,
        "projik": version("projik"),
        "projik_source": str(source),
        "projik_commit": commit or None,
        "projik_uncommitted_changes": bool(changed) if commit else None,
        "pin_pink": version("pin-pink"),
        "daqp": version("daqp"),
        "blas_threads": {v: os.environ.get(v) for v in
                         ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")},
        "openblas_coretype": os.environ.get("OPENBLAS_CORETYPE"),
        "date": datetime.now(timezone.utc).isoformat(timespec="seconds"),
        "dt_s": DT,
        "steps": steps,
        "repeats": repeats,
    }


def comparisons(records: list[dict], paired: dict | None = None,
                interleaved: dict | None = None, step_api: dict | None = None) -> dict:
    """pink / projik on the Panda pose task (from the rows, and from the back-to-back pairs
    of :func:`paired_pink_ratios`), the step API / full path ratio (interleaved rounds of
    :func:`interleaved_target_timings`), and the project's targets (µs targets read from
    the interleaved timings when there are some, else from the rows)."""
    by_name = {r["name"]: r for r in records}
    projik_us = (by_name.get(PANDA_REFERENCE_ROW) or {}).get("us_per_step_median")
    ratios = {}
    for r in records:
        if r["solver"] == "pink":
            pink_us = r["us_per_step_median"]
            ratios[r["name"]] = (pink_us / projik_us if pink_us and projik_us else None)
    targets = []
    for name, limit in (*TARGETS, (STEP_API_ROW, STEP_API_TARGET)):
        in_table = (by_name.get(name) or {}).get("us_per_step_median")
        measured = (interleaved or {}).get(name, {}).get("median")
        if measured is None:
            measured = in_table
        targets.append({"row": name, "us_per_step_at_most": limit, "measured": measured,
                        "measured_in_table": in_table,
                        "met": measured is not None and measured <= limit})
    first_name = f"pink panda pose (posture cost {next(iter(PINK_POSTURE_COSTS))})"
    first = (paired or {}).get(first_name, {}).get("median")
    if first is None:
        first = ratios.get(first_name)
    targets.append({"row": f"pink / {PANDA_REFERENCE_ROW}", "ratio_at_least":
                    PINK_SPEEDUP_TARGET, "measured": first,
                    "met": first is not None and first >= PINK_SPEEDUP_TARGET})
    targets.extend(collision_targets(by_name))
    step_ratio = (step_api or {}).get("median")
    targets.append({"row": f"{STEP_API_ROW} / {STEP_API_FULL_PATH_ROW}",
                    "ratio_at_most": STEP_API_RATIO_TARGET, "measured": step_ratio,
                    "met": step_ratio is not None and step_ratio <= STEP_API_RATIO_TARGET})
    return {"pink_over_projik": {"projik_row": PANDA_REFERENCE_ROW, "ratios": ratios,
                                 "paired": paired or {}},
            "interleaved": interleaved or {}, "step_api_over_full_path": step_api or {},
            "targets": targets}


def _fmt(value, spec):
    return "-" if value is None else format(value, spec)


_WIDTH = 62


def _row_line(r: dict) -> str:
    return (f"{r['name']:<{_WIDTH}} {_fmt(r['us_per_step_median'], '9.1f'):>9} "
            f"{_fmt(r['us_per_step_p95'], '9.1f'):>9} "
            f"{_fmt(r['max_position_error_m'], '10.2e'):>10} "
            f"{_fmt(r['max_orientation_error_rad'], '10.2e'):>10}  {r['status']}")


def _header() -> str:
    return (f"{'row':<{_WIDTH}} {'median':>9} {'p95':>9} {'max |e|':>10} {'max |eR|':>10}"
            f"  status\n"
            f"{'':<{_WIDTH}} {'[us]':>9} {'[us]':>9} {'[m]':>10} {'[rad]':>10}")


def report(summary: dict) -> str:
    """The lines under the table: pink / projik, and the targets."""
    lines = []
    ratios = summary["pink_over_projik"]
    for name, ratio in ratios["ratios"].items():
        lines.append(f"{name} / {ratios['projik_row']}: {_fmt(ratio, '.2f')}")
    for name, pair in ratios.get("paired", {}).items():
        lines.append(f"{name} / {ratios['projik_row']}, in {len(pair['ratios'])} back-to-back "
                     f"pairs: median {_fmt(pair['median'], '.2f')} (pairs "
                     f"{', '.join(format(r, '.2f') for r in pair['ratios'])})")
    for name, runs in summary.get("interleaved", {}).items():
        lines.append(f"{name}, {len(runs['medians'])} runs interleaved with the other target "
                     f"rows: median {_fmt(runs['median'], '.2f')} us (runs "
                     f"{', '.join(format(m, '.1f') for m in runs['medians'])})")
    step_api = summary.get("step_api_over_full_path") or {}
    if step_api:
        lines.append(f"{step_api['row']} / {step_api['full_path_row']}, in "
                     f"{len(step_api['ratios'])} interleaved rounds: median "
                     f"{_fmt(step_api['median'], '.3f')} (rounds "
                     f"{', '.join(format(r, '.3f') for r in step_api['ratios'])})")
    for t in summary["targets"]:
        if "us_per_step_at_most" in t:
            bound = f"<= {t['us_per_step_at_most']:g} us"
        elif "ratio_at_most" in t:
            bound = f"<= {t['ratio_at_most']:g}x"
        else:
            bound = f">= {t['ratio_at_least']:g}x"
        where = ""
        if "measured_in_table" in t and t["measured_in_table"] != t["measured"]:
            where = f" interleaved ({_fmt(t['measured_in_table'], '.2f')} in the table)"
        lines.append(f"target {t['row']}: {bound}, measured{where} "
                     f"{_fmt(t['measured'], '.2f')} -> {'met' if t['met'] else 'not met'}")
    return "\n".join(lines)


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    steps = args.steps or (QUICK_STEPS if args.quick else FULL_STEPS)
    repeats = args.repeats or (QUICK_REPEATS if args.quick else FULL_REPEATS)
    out: Path = args.out
    if out.exists() and not out.is_dir():
        sys.stderr.write(f"error: --out {out} exists and is not a folder\n")
        return 2
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        sys.stderr.write(f"error: cannot create --out {out}: {exc.strerror}\n")
        return 2
    warnings.filterwarnings("ignore", category=UserWarning, module="pinocchio")
    np.seterr(all="ignore")  # a diverging reference is reported by its status
    print(f"benchmark: {steps} steps of {DT * 1e3:g} ms, {repeats} timed runs per row "
          f"(+1 warm-up) -> {out}/bench.json")
    print(_header())
    machine = machine_facts(repeats, steps)  # before the run: the commit that was imported
    try:
        records, paired, interleaved, step_api = run_benchmark(steps, repeats)
        print()
        fold, _ = collision_pink(load_robot("panda"), steps, min(repeats, FOLD_REPEATS))
    except ProjikError as exc:
        sys.stderr.write(f"error: {exc}\n")
        return 1
    if hasattr(os, "getloadavg"):  # other work on the machine during the run shows here
        machine["load_average_end"] = list(os.getloadavg())
    summary = comparisons(records, paired, interleaved, step_api)
    bench = {"machine": machine, "records": records, **summary, "collision_pink": fold}
    (out / "bench.json").write_text(json.dumps(bench, indent=2) + "\n")
    print()
    print(report(summary))
    return 0


if __name__ == "__main__":
    sys.exit(main())
