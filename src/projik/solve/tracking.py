"""The full-path runner: the loop of the paper's Fig. 2 over a whole path, and its typed
history and summary.

:class:`Tracker` (and :func:`track`) samples the path at every step of ``config.dt`` (the
last step shortened so that the run ends at the path's duration), starts with
:meth:`ProjectedIK.reset` (the coordinate projection of the start posture onto the first
target) and then calls :meth:`ProjectedIK.step` once per target, as a control loop would.
The history is assembled from the typed :class:`~projik.solve.step.StepResult` of every step.
A step that cannot be taken ends the run with its status (``unreachable``, ``diverged``)
and the history so far.

For the 6-row pose task, a path whose targets carry no rotation holds the orientation of
the start posture; a path with an ``anchored(R)`` method (the line and the circle, which
may turn the tool relative to its start orientation) is anchored at it.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from ..errors import StepError
from ..model.robot import Robot
from ..paths.targets import Path, Target, sample_targets
from .objectives import Objective, Sphere
from .step import LEVELS, LIMITS, PROJECTIONS, WEIGHTS, ProjectedIK, StepResult, TrackingConfig

STATUSES = ("ok", "unreachable", "joint_limit", "diverged", "singular")


@dataclass
class TrackingHistory:
    """Time history of a run, one row per recorded instant (``N`` rows, ``n`` joints).

    Attributes:
        t: Time [s], (N,).
        q: Joint positions [rad], (N, n).
        qdot: Joint velocities [rad/s], (N, n).
        qddot: Joint accelerations [rad/s^2], (N, n): the law's at the acceleration level,
            the backward difference of ``qdot`` at the velocity level.
        x: End-effector position [m], (N, 3).
        x_desired: Desired position [m], (N, 3).
        error: ``x_desired - x`` [m], (N, 3): the paper's e1, e2, e3.
        orientation_error: Angle between desired and actual orientation [rad], (N,)
            (zero for the position task).
        velocity_residual: :math:`\\lVert J\\dot q - \\dot x_d\\rVert` [m/s], (N,).
        phi: Objective value, (N,).
        manipulability: :math:`\\sqrt{\\det JJ^T}` of the task Jacobian, (N,).
        clearance: Distance to the nearest obstacle [m], (N,) (NaN without obstacles).
        singular: Whether the damped fallback was used at that step, (N,).
        projection_iterations: Coordinate-projection iterations at that step, (N,).
    """

    t: np.ndarray
    q: np.ndarray
    qdot: np.ndarray
    qddot: np.ndarray
    x: np.ndarray
    x_desired: np.ndarray
    error: np.ndarray
    orientation_error: np.ndarray
    velocity_residual: np.ndarray
    phi: np.ndarray
    manipulability: np.ndarray
    clearance: np.ndarray
    singular: np.ndarray
    projection_iterations: np.ndarray

    @classmethod
    def from_steps(cls, steps: list[StepResult], dof: int, rows: int) -> TrackingHistory:
        """The history of a run from its step results (vectorized where it can be)."""
        c = len(steps)
        if not c:
            def empty(*shape, dtype=float):
                return np.empty((0, *shape), dtype=dtype)
            return cls(t=empty(), q=empty(dof), qdot=empty(dof), qddot=empty(dof),
                       x=empty(3), x_desired=empty(3), error=empty(3),
                       orientation_error=empty(), velocity_residual=empty(), phi=empty(),
                       manipulability=empty(), clearance=empty(),
                       singular=empty(dtype=bool), projection_iterations=empty(dtype=int))
        t = np.array([s.t for s in steps])
        q = np.array([s.q for s in steps])
        qdot = np.array([s.qdot for s in steps])
        qddot = np.array([s.qddot for s in steps])
        x = np.array([s.placement[:3, 3] for s in steps])
        x_desired = np.array([s.position_desired for s in steps])
        J = np.array([s.jacobian[:rows] for s in steps])
        xdot_desired = np.array([s.velocity_desired for s in steps])
        residual = np.einsum("kij,kj->ki", J, qdot) - xdot_desired
        gram = np.einsum("kij,klj->kil", J, J)
        return cls(
            t=t, q=q, qdot=qdot, qddot=qddot, x=x, x_desired=x_desired, error=x_desired - x,
            orientation_error=np.array([s.orientation_error for s in steps]),
            velocity_residual=np.linalg.norm(residual, axis=1),
            phi=np.array([s.phi for s in steps], dtype=float),
            manipulability=np.sqrt(np.clip(np.linalg.det(gram), 0.0, None)),
            clearance=np.array([s.clearance for s in steps], dtype=float),
            singular=np.array([s.damped for s in steps], dtype=bool),
            projection_iterations=np.array([s.iterations for s in steps], dtype=int))

    def truncate(self, rows: int) -> TrackingHistory:
        """The first ``rows`` rows."""
        return TrackingHistory(**{k: v[:rows] for k, v in self.__dict__.items()})

    def __len__(self) -> int:
        return len(self.t)

    @property
    def position_error_norm(self) -> np.ndarray:
        """:math:`\\lVert e\\rVert` [m], (N,)."""
        return np.linalg.norm(self.error, axis=1)


@dataclass
class TrackingResult:
    """A run: its history, how it ended, and what it cost.

    Attributes:
        history: The recorded steps (all of them up to where the run stopped).
        status: ``ok``, ``unreachable`` (a projection did not converge: the run stopped),
            ``joint_limit`` (the joints left free by the ranges could not reach the
            target: the run stopped), ``diverged`` (without coordinate projection, the
            integration blew up) or
            ``singular`` (it finished, but the damped fallback was needed; or a step
            stopped at a singularity, :class:`~projik.errors.SingularityError`).
        message: Why the run stopped early, or ``""``.
        config: The tracking configuration.
        steps: Integration steps completed.
        wall_time_s: Time of the whole run [s].
        objective: Name of the null-space objective.
        lower, upper: Joint limits [rad], for the margins.
        loop_time_s: Time spent in the stepping loop alone [s].
    """

    history: TrackingHistory
    status: str
    message: str
    config: TrackingConfig
    steps: int
    wall_time_s: float
    objective: str
    lower: np.ndarray = field(repr=False)
    upper: np.ndarray = field(repr=False)
    loop_time_s: float = float("nan")

    @property
    def us_per_step(self) -> float:
        """Cost of one step of the loop [us] (the history's assembly afterwards excluded)."""
        return 1e6 * self.loop_time_s / self.steps if self.steps else float("nan")

    def summary(self) -> dict:
        """Scalar results (JSON-ready): errors, residuals, margins, iterations, timing."""
        h, c = self.history, self.config
        e = h.position_error_norm
        margin = np.minimum(h.q - self.lower, self.upper - h.q) if len(h) else np.empty((0,))
        finite_margin = margin[np.isfinite(margin)] if margin.size else margin

        def stat(values, fn):
            values = values[np.isfinite(values)] if values.size else values
            return float(fn(values)) if values.size else None

        return {
            "level": c.level,
            "weight": c.weight,
            "task": c.task,
            "objective": self.objective,
            "projection": c.projection,
            "alpha": c.alpha,
            "kd": c.kd,
            "dt": c.dt,
            "steps": self.steps,
            "status": self.status,
            "message": self.message,
            "final_time_s": float(h.t[-1]) if len(h) else None,
            "max_position_error_m": stat(e, np.max),
            "rms_position_error_m": (float(np.sqrt(np.mean(e**2))) if len(h) else None),
            "max_orientation_error_rad": (stat(h.orientation_error, np.max)
                                          if c.task == "pose" else None),
            "max_velocity_residual": stat(h.velocity_residual, np.max),
            "min_manipulability": stat(h.manipulability, np.min),
            "min_joint_limit_margin_rad": (float(finite_margin.min())
                                           if finite_margin.size else None),
            "min_obstacle_clearance_m": stat(h.clearance, np.min),
            "max_projection_iterations": (int(h.projection_iterations.max())
                                          if len(h) else 0),
            "singular_steps": int(h.singular.sum()),
            "wall_time_s": self.wall_time_s,
            "us_per_step": self.us_per_step,
        }


def _path_targets(path, times: np.ndarray, rows: int, rotation: np.ndarray | None
                  ) -> list[Target]:
    """The targets of ``path`` at ``times``; for the pose task (``rows`` 6) anchored at the
    start orientation ``rotation`` (see the module docstring)."""
    anchored = getattr(path, "anchored", None)
    if rows == 6 and anchored is not None:
        path = anchored(rotation)
    targets = sample_targets(path, times)
    if rows == 6 and targets and targets[0].rotation is None:
        R = np.array(rotation, dtype=float)
        R.flags.writeable = False
        held = []
        for tg in targets:
            v = np.concatenate((tg.linear_velocity, np.zeros(3)))
            a = np.concatenate((tg.linear_acceleration, np.zeros(3)))
            held.append(Target.from_arrays(tg.position, R, v, a))
        targets = held
    return targets


class Tracker:
    """Runs the loop of Fig. 2 over a whole path, one :meth:`ProjectedIK.step` per target.

    Args:
        robot: The robot.
        trajectory: Desired end-effector path (any :class:`~projik.paths.targets.Path`, or a
            position trajectory of :mod:`projik.paths.trajectories`).
        config: Tracking options.
        objective: Null-space objective (default: none).
        obstacles: Obstacle spheres; their clearance is recorded whatever the objective.
    """

    def __init__(self, robot: Robot, trajectory: Path, config: TrackingConfig,
                 objective: Objective | None = None, obstacles: list[Sphere] | None = None):
        self.robot = robot
        self.trajectory = trajectory
        self.config = config
        self.ik = ProjectedIK(robot, config, objective, obstacles)
        self.objective = self.ik.objective
        self.rows = config.rows

    def run(self, q_start: np.ndarray | None = None) -> TrackingResult:
        """Track the whole path from ``q_start`` (default: the robot's nominal posture);
        stops early when a step cannot be taken, keeping the history so far."""
        robot, cfg, ik = self.robot, self.config, self.ik
        dt = cfg.dt  # [s], the nominal step
        duration = self.trajectory.duration
        # the last step is shortened so that the run ends exactly at t_f
        steps = max(1, math.ceil(duration / dt - 1e-9))
        times = np.arange(steps + 1) * dt
        times[-1] = duration
        step_sizes = np.diff(times).tolist()  # [s]
        q0 = robot.nominal if q_start is None else np.asarray(q_start, float)
        rotation = robot.kinematics(q0).rotation.copy() if self.rows == 6 else None
        targets = _path_targets(self.trajectory, times, self.rows, rotation)
        steps_done: list[StepResult] = []
        status, message = "ok", ""
        t0 = time.perf_counter()
        try:
            steps_done.append(ik.reset(q0, targets[0]))
            step = ik.step
            for k in range(steps):
                steps_done.append(step(targets[k + 1], step_sizes[k]))
        except StepError as exc:
            status, message = exc.status, str(exc)
        loop_time = time.perf_counter() - t0
        history = TrackingHistory.from_steps(steps_done, robot.dof, self.rows)
        if status == "ok" and history.singular.any():
            status = "singular"
            message = f"the damped fallback was used at {int(history.singular.sum())} steps"
        return TrackingResult(history, status, message, cfg, max(len(steps_done) - 1, 0),
                              time.perf_counter() - t0, self.objective.name, robot.lower,
                              robot.upper, loop_time)


def track(robot: Robot, trajectory: Path, config: TrackingConfig | None = None,
          objective: Objective | None = None, obstacles: list[Sphere] | None = None,
          q_start=None) -> TrackingResult:
    """Track a whole path with the loop of Fig. 2 (see :class:`Tracker`)."""
    return Tracker(robot, trajectory, config or TrackingConfig(), objective, obstacles).run(
        q_start)


__all__ = ["LEVELS", "LIMITS", "PROJECTIONS", "STATUSES", "WEIGHTS", "Tracker", "TrackingConfig",
           "TrackingHistory", "TrackingResult", "track"]
