"""The full-path runner: the loop of the paper's Fig. 2 over a whole path, and its typed
history and summary.

:class:`Tracker` (and :func:`track`) samples the path at every step of ``config.dt`` (the
last step shortened so that the run ends at the path's duration), starts with
:meth:`ProjectedIK.reset` (the coordinate projection of the start posture onto the first
target) and then calls :meth:`ProjectedIK.step` once per target, as a control loop would.
The history is assembled from the typed :class:`~projik.solve.step.StepResult` of every step.
A step that cannot be taken ends the run with its status (``unreachable``, ``diverged``)
and the history so far.

**The path slows, the tool stays on it.** With the speed and acceleration limits held
(``limits="hard"``), a step may do only a part :math:`s < 1` of the target's velocity
(:attr:`StepResult.scale`). The path then has its own time :math:`\tau`, which the next
step advances by :math:`s\\, \\Delta t` instead of :math:`\\Delta t`: the targets are
taken at :math:`\tau`, so the tool stays on the geometric path at the projection's
precision and only the timing stretches. The history records both times; the summary
gives the achieved duration against the nominal one and the smallest scale.

For the 6-row pose task, a path whose targets carry no rotation holds the orientation of
the start posture; a path with an ``anchored(R)`` method (the line and the circle, which
may turn the tool relative to its start orientation) is anchored at it.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from ..errors import (
    CollisionError,
    JointLimitError,
    ProjectionError,
    SingularityError,
    StalledError,
    StepError,
)
from ..model.robot import Robot
from ..paths.targets import Path, Target, sample_targets
from .correctors import project_coordinates
from .objectives import Objective, Sphere
from .step import LEVELS, LIMITS, PROJECTIONS, WEIGHTS, ProjectedIK, StepResult, TrackingConfig

STATUSES = ("ok", "unreachable", "joint_limit", "diverged", "singular", "stalled",
            "interrupted", "collision")
#: A run stops when its path advances by less than :data:`STALL_SHARE` of its nominal
#: advance over this many steps in a row.
STALL_STEPS = 500
#: See :data:`STALL_STEPS`.
STALL_SHARE = 0.01
#: A run stops (``stalled``) when it takes more than this many times the nominal steps.
MAX_SLOWDOWN = 100
#: A step whose tool is farther from the path than this [m] / [rad] stops a run with the
#: speed limits held (a target the limits did not let the step reach).
OFF_PATH = 1e-12
#: A joint this close to an end of its range [rad] is at it, for the reason of a stop.
RANGE_END = 1e-3
#: A held collision pair this close to its margin [m] at a stall holds the path back (the
#: velocity damper lets it close at no more than its rate times this).
HELD_PAIR_BAND = 1e-3
#: A path that stalls within reach is followed ahead, by coordinate projections within the
#: joint ranges, over this share of its duration: where it leaves the workspace there (the
#: single-pose solver does not reach that point either), the stop is ``unreachable``.
EXIT_SHARE = 0.05
#: The step of that look-ahead, as a share of the path's duration.
EXIT_STEP_SHARE = 0.002
#: A slowed step whose target the limits do not let it reach advances the path time by
#: half as much, up to this many times, before the run stops (``stalled``).
SPLITS = 30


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
        path_time: The path's own time :math:`\tau` [s] of each target, (N,) (``t``
            itself unless the limits slowed the path).
        scale: The task scale :math:`s` the limits allowed at each step, (N,).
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
    path_time: np.ndarray
    scale: np.ndarray

    @classmethod
    def from_steps(cls, steps: list[StepResult], dof: int, rows: int,
                   path_time=None) -> TrackingHistory:
        """The history of a run from its step results (vectorized where it can be);
        ``path_time`` [s] the path time of each step's target (default: its ``t``)."""
        c = len(steps)
        if not c:
            def empty(*shape, dtype=float):
                return np.empty((0, *shape), dtype=dtype)
            return cls(t=empty(), q=empty(dof), qdot=empty(dof), qddot=empty(dof),
                       x=empty(3), x_desired=empty(3), error=empty(3),
                       orientation_error=empty(), velocity_residual=empty(), phi=empty(),
                       manipulability=empty(), clearance=empty(),
                       singular=empty(dtype=bool), projection_iterations=empty(dtype=int),
                       path_time=empty(), scale=empty())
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
            projection_iterations=np.array([s.iterations for s in steps], dtype=int),
            path_time=t.copy() if path_time is None else np.array(path_time[:c], float),
            scale=np.array([s.scale for s in steps], dtype=float))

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
            stopped at a singularity, :class:`~projik.errors.SingularityError`),
            ``collision`` (a step would have brought a collision pair below the margin,
            :class:`~projik.errors.CollisionError`: the run stopped).
        message: Why the run stopped early, or ``""``.
        config: The tracking configuration.
        steps: Integration steps completed.
        wall_time_s: Time of the whole run [s].
        objective: Name of the null-space objective.
        lower, upper: Joint limits [rad], for the margins.
        loop_time_s: Time spent in the stepping loop alone [s].
        nominal_duration_s: The path's own duration [s] (the run's, unless the limits
            slowed it).
        stop_path_time_s: For a run that stopped on a step's failure, the path time [s]
            of the target its reason is about: the target of the step that failed, or,
            for a path that no longer advances with the speed limits held, the point
            ahead found out of reach (``unreachable``) or the path time it stopped at;
            ``nan`` otherwise.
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
    nominal_duration_s: float = float("nan")
    stop_path_time_s: float = float("nan")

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
            **self._timing(),
            "wall_time_s": self.wall_time_s,
            "us_per_step": self.us_per_step,
        }


    def _timing(self) -> dict:
        """The path's timing: nominal and achieved duration [s], whether the limits slowed
        it, the smallest task scale and when [s]."""
        h = self.history
        slowed = bool(len(h) and (h.scale < 1.0).any())
        k = int(np.argmin(h.scale)) if len(h) else 0
        return {
            "nominal_duration_s": self.nominal_duration_s,
            "duration_s": float(h.t[-1]) if len(h) else None,
            "path_time_reached_s": float(h.path_time[-1]) if len(h) else None,
            "slowed": slowed,
            "slowdown": (float(h.t[-1] / h.path_time[-1])
                         if len(h) and h.path_time[-1] > 0.0 else None),
            "min_scale": float(h.scale[k]) if len(h) else None,
            "min_scale_time_s": float(h.t[k]) if slowed else None,
            "scaled_steps": int((h.scale < 1.0).sum()),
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
        pairs: Collision pairs held in every step (see
            :class:`~projik.solve.step.ProjectedIK`); a run that would go below the
            margin stops with status ``collision``.
    """

    def __init__(self, robot: Robot, trajectory: Path, config: TrackingConfig,
                 objective: Objective | None = None, obstacles: list[Sphere] | None = None,
                 pairs=None):
        self.robot = robot
        self.trajectory = trajectory
        self.config = config
        self.ik = ProjectedIK(robot, config, objective, obstacles, pairs)
        self.objective = self.ik.objective
        self.rows = config.rows

    def run(self, q_start: np.ndarray | None = None) -> TrackingResult:
        """Track the whole path from ``q_start`` (default: the robot's nominal posture);
        stops early when a step cannot be taken or the loop is interrupted (status
        ``interrupted``), keeping the history so far."""
        robot, cfg = self.robot, self.config
        dt = cfg.dt  # [s], the nominal step
        duration = self.trajectory.duration
        # the last step is shortened so that the run ends exactly at t_f
        steps = max(1, math.ceil(duration / dt - 1e-9))
        times = np.arange(steps + 1) * dt
        times[-1] = duration
        q0 = robot.nominal if q_start is None else np.asarray(q_start, float)
        rotation = robot.kinematics(q0).rotation.copy() if self.rows == 6 else None
        targets = _path_targets(self.trajectory, times, self.rows, rotation)
        steps_done: list[StepResult] = []
        taus: list[float] = []  # the path time of each step, once the limits slowed it
        status, message, stop_tau = "ok", "", math.nan
        self._stop_tau, self._trying = None, math.nan  # set by _stalled, _advance
        t0 = time.perf_counter()
        try:
            steps_done.append(self.ik.reset(q0, targets[0]))
            self._on_grid(steps_done, targets, np.diff(times).tolist())
            if len(steps_done) < steps + 1 or steps_done[-1].scale != 1.0:
                self._slowed(steps_done, times, rotation, taus)
        except StepError as exc:
            status, message = exc.status, str(exc)
            stop_tau = (self._stop_tau if self._stop_tau is not None else self._trying
                        if taus else float(times[min(len(steps_done), steps)]))
        except KeyboardInterrupt:  # Ctrl-C (or a signal made into it): keep the steps taken
            status, message = "interrupted", "interrupted"
        loop_time = time.perf_counter() - t0
        path_time = np.array(taus[:len(steps_done)]) if taus else times[:len(steps_done)]
        history = TrackingHistory.from_steps(steps_done, robot.dof, self.rows, path_time)
        if status == "ok" and history.singular.any():
            status = "singular"
            message = f"the damped fallback was used at {int(history.singular.sum())} steps"
        return TrackingResult(history, status, message, cfg, max(len(steps_done) - 1, 0),
                              time.perf_counter() - t0, self.objective.name, robot.lower,
                              robot.upper, loop_time, duration, stop_tau)

    def _on_grid(self, done: list[StepResult], targets: list[Target],
                 step_sizes: list[float]) -> None:
        """The steps on the nominal time grid, until the path ends or a step is slowed."""
        step, append = self.ik.step, done.append
        if not self.ik.holds_speeds:  # every step does all of its target's velocity
            for k, h in enumerate(step_sizes):
                append(step(targets[k + 1], h))
            return
        if done[0].scale != 1.0:
            return
        ik, hypot = self.ik, math.hypot  # |e| within OFF_PATH: on the path (one C call)
        exact = self.config.coordinate  # without the coordinate projection, the law's drift
        for k, h in enumerate(step_sizes):
            mark = ik.checkpoint()
            result = step(targets[k + 1], h)
            if (exact and not hypot(*result.error_floats) <= OFF_PATH
                    and not _is_on_path(result)):
                ik.restore(mark)  # a target too far for one step: taken back, and the
                return  # path time advanced by less (see _slowed)
            append(result)
            if result.scale != 1.0:
                return

    def _slowed(self, done: list[StepResult], times: np.ndarray, rotation,
                taus: list[float]) -> None:
        """The steps after the limits first slowed the path: each advances the path time
        by the last step's scale times the step (the last one shortened so that the path
        ends at its duration), the targets taken at that time. ``taus`` gets the path time
        [s] of every step, those on the grid included."""
        dt, duration = self.config.dt, float(times[-1])
        tau = float(times[len(done) - 1])
        taus.extend(times[:len(done)].tolist())
        source = _target_source(self.trajectory, self.rows, rotation)
        budget = MAX_SLOWDOWN * len(times) + STALL_STEPS
        window, since = tau, len(done)
        while duration - tau > 1e-12 * max(1.0, duration):
            s = done[-1].scale
            h, advance = dt, s * dt
            if advance >= duration - tau:
                h, advance = (duration - tau) / s, duration - tau
            if len(done) - since >= STALL_STEPS:  # the advance over the last window
                if tau - window < STALL_SHARE * STALL_STEPS * dt or len(done) > budget:
                    raise self._stalled(done[-1], tau, duration, source, (
                        f"the path advances by less than {STALL_SHARE:g} of its speed "
                        f"over {STALL_STEPS} steps" if len(done) <= budget else
                        f"the run takes more than {MAX_SLOWDOWN} times its nominal steps"))
                window, since = tau, len(done)
            tau, result = self._advance(tau, advance, h, duration, source)
            taus.append(tau)  # before the record: an interrupt between leaves one more
            done.append(result)  # path time, never one less

    def _advance(self, tau: float, advance: float, h: float, duration: float, source
                 ) -> tuple[float, StepResult]:
        """One step of ``h`` [s] that advances the path time ``tau`` [s] by ``advance``
        [s], or by half as much, a quarter ... (up to :data:`SPLITS` times) while the
        limits do not let the step reach the target: a path that moves far in a short
        time (two waypoints closer in time than one step) is then followed on its way,
        not skipped. Returns the new path time and the step; when no advance lets it
        reach its target, the run stops with the reason :meth:`_stalled` finds (the path
        leaving the workspace ahead is ``unreachable``)."""
        ik = self.ik
        mark = ik.checkpoint()
        for _ in range(SPLITS):
            to = duration if advance == duration - tau else tau + advance
            self._trying = to
            result = ik.step(source(to), h)
            if _is_on_path(result) or not self.config.coordinate:  # (the drift: _on_grid)
                return to, result
            ik.restore(mark)
            advance *= 0.5
        raise self._stalled(ik.last, tau, duration, source,
                            f"no advance of the path time down to {2.0 * advance:.1e} s "
                            f"lets the step stay on the path (position error "
                            f"{result.position_error:.2e} m)")

    def _stalled(self, last: StepResult, tau: float, duration: float, source,
                 cause: str) -> StepError:
        """Why the path no longer advances (``cause``: what the tracker saw): it leaves
        the workspace ahead (the projection onto the path's point
        :data:`STALL_SHARE` of its duration ahead fails from the last posture, and the
        single-pose solver does not reach that point either, or a point a little further
        on, :meth:`_exit_ahead`: :class:`~projik.errors.ProjectionError`), joints are at
        an end of their range (:class:`~projik.errors.JointLimitError`), the projection fails near a
        singularity although the solver reaches that point
        (:class:`~projik.errors.SingularityError`, with the smallest singular value), a
        collision pair holds it back (its projection onto that point brings a held pair
        below the margin: :class:`~projik.errors.CollisionError`, naming the pair), or
        the speed limits hold the path back (:class:`~projik.errors.StalledError`, with
        the smallest singular value, the task scale and the saturated joints)."""
        robot, names, ik = self.robot, self.robot.joint_names, self.ik
        where = f"at t = {last.t:.4f} s (path time {tau:.4f} of {duration:.4f} s)"
        ahead = min(duration, tau + STALL_SHARE * duration)
        target = source(ahead)
        proj = project_coordinates(robot, last.q, target, None, self.config.tol, 100,
                                   rows=self.rows)
        self._stop_tau = tau
        sigma, w = ik.singular_values(last.q)
        singular = f"smallest singular value of J {sigma:.2e}, manipulability {w:.3g}"
        if not proj.converged:
            solution = ik.solve_single(last.q, target)
            if not solution.success:
                self._stop_tau = ahead
                return ProjectionError(
                    f"{where} the path slows to a stop where it leaves the workspace: the "
                    f"point at path time {ahead:.4f} s is out of reach (projection residual "
                    f"{proj.residual:.2e}; the single-pose solver does not reach it either, "
                    f"residual {solution.position_error:.2e})", last.t, proj)
        q = last.q
        ends = [i for i in range(len(q)) if min(q[i] - robot.lower[i], robot.upper[i] - q[i])
                <= RANGE_END]
        if ends:
            joints = ", ".join(f"'{names[i]}'" for i in ends)
            return JointLimitError(f"{where} the path does not advance: joint"
                                   f"{'s' if len(ends) > 1 else ''} {joints} at the end of "
                                   f"{'their ranges' if len(ends) > 1 else 'its range'}, and "
                                   "the others cannot do the task", last.t, last, names[ends[0]])
        if not proj.converged:
            distance = float(np.max(np.abs(solution.q - q)))
            return SingularityError(
                f"{where} {cause}: the point at path time {ahead:.4f} s is within reach "
                f"(the single-pose solver reaches it {distance:.3g} rad away) but the "
                f"coordinate projection does not converge there (residual "
                f"{proj.residual:.2e}) near a singularity: {singular}", last.t, proj, sigma, w)
        return self._held_back(last, where, cause, (tau, ahead, source), proj.q, singular)

    def _held_back(self, last: StepResult, where: str, cause: str, times: tuple,
                   q_ahead: np.ndarray, singular: str) -> StepError:
        """The reason of a stall on a point within reach (see :meth:`_stalled`): a held
        pair that ``q_ahead`` (the nearest posture on the point at path time ``ahead``
        [s]) brings below the margin, or that the last posture holds within
        :data:`HELD_PAIR_BAND` of it, else the path leaving the workspace soon after
        (:meth:`_exit_ahead`), else the speed limits. ``times``: the path time of the
        stall and ``ahead`` [s], and the path's targets."""
        ik, (tau, ahead, source) = self.ik, times
        ahead_pair = ik.pair_below_margin(q_ahead)
        blocked = ahead_pair or ik.pair_below_margin(last.q, HELD_PAIR_BAND)
        if blocked is not None:
            (first, second), d, margin = blocked
            where_pair = (f"which the point at path time {ahead:.4f} s brings to {d:.5f} m "
                          "at its nearest posture" if ahead_pair else
                          f"which the last posture holds at {d:.5f} m")
            return CollisionError(
                f"{where} {cause}: the path is held back by '{first}' and '{second}', "
                f"{where_pair}, against the margin of {margin:g} m", last.t, last, first,
                second, d, margin)
        exit_ = self._exit_ahead(last, where, (tau, ahead), q_ahead, source)
        if exit_ is not None:
            return exit_
        names = self.robot.joint_names
        joints = ", ".join(f"'{names[i]}'" for i in last.saturated) or "none"
        return StalledError(f"{where} {cause} within the joint speed and acceleration limits "
                            f"({singular}; task scale {last.scale:.3g}; joints saturated: "
                            f"{joints}); the point at path time {ahead:.4f} s is within "
                            f"reach", last.t, last)

    def _exit_ahead(self, last: StepResult, where: str, times: tuple[float, float],
                    q_ahead: np.ndarray, source) -> ProjectionError | None:
        """Where a stalled path leaves the workspace soon after the point at path time
        ``ahead`` [s] (``times``: the stall's path time and ``ahead``; reached at
        ``q_ahead``; ``source``: the path's targets): the path is followed on, by coordinate
        projections within the joint ranges each from the last one, in steps of
        :data:`EXIT_STEP_SHARE` of its duration up to :data:`EXIT_SHARE` of it; the first
        point they do not reach, when the single-pose solver does not reach it either
        from there, is the stop (``unreachable``). ``None`` when the path stays within
        reach over that span (the speed limits then hold it back)."""
        robot, duration, (stall, ahead) = self.robot, self.trajectory.duration, times
        step, end = EXIT_STEP_SHARE * duration, min(duration, ahead + EXIT_SHARE * duration)
        q, tau = q_ahead, ahead
        while tau < end - 1e-12 * duration:
            tau = min(end, tau + step)
            target = source(tau)
            proj = project_coordinates(robot, q, target, None, self.config.tol, 100,
                                       rows=self.rows, bounds=(robot.lower, robot.upper))
            if proj.converged:
                q = proj.q
                continue
            solution = self.ik.solve_single(q, target)
            if solution.success:
                q = solution.q
                continue
            self._stop_tau = tau
            return ProjectionError(
                f"{where} the path slows to a stop {tau - stall:.4f} s of path time before "
                f"it leaves the workspace: the point at path time {tau:.4f} s is out of "
                f"reach (projection residual {proj.residual:.2e}; the single-pose solver "
                f"does not reach it either, residual {solution.position_error:.2e})",
                last.t, proj)
        return None


def _is_on_path(result: StepResult) -> bool:
    """Whether the step reached its target within :data:`OFF_PATH`."""
    return result.position_error <= OFF_PATH and result.orientation_error <= OFF_PATH


def _target_source(path, rows: int, rotation):
    """``tau -> Target`` of ``path`` at the path time ``tau`` [s], as
    :func:`_path_targets` makes them (anchored, or holding the start orientation)."""
    anchored = getattr(path, "anchored", None)
    if rows == 6 and anchored is not None:
        path = anchored(rotation)

    def at(tau: float) -> Target:
        return _path_targets(path, np.array([tau]), rows, rotation)[0]
    return at


def track(robot: Robot, trajectory: Path, config: TrackingConfig | None = None,
          objective: Objective | None = None, obstacles: list[Sphere] | None = None,
          q_start=None) -> TrackingResult:
    """Track a whole path with the loop of Fig. 2 (see :class:`Tracker`)."""
    return Tracker(robot, trajectory, config or TrackingConfig(), objective, obstacles).run(
        q_start)


__all__ = ["LEVELS", "LIMITS", "PROJECTIONS", "STATUSES", "WEIGHTS", "Tracker", "TrackingConfig",
           "TrackingHistory", "TrackingResult", "track"]
