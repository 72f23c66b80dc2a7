"""The tracking loop of the paper's Fig. 2, and its typed history and summary.

Start: the coordinate projection (14) of the robot's nominal posture onto :math:`x_d(0)`.
Each step :math:`t_k \\to t_{k+1} = t_k + \\Delta t`:

1. law at :math:`(q_k, \\dot q_k)`: velocity (6) or acceleration (8), weighted by
   :math:`W = I` or :math:`M(q_k)` (13), null-space term from the objective (9-12);
2. integrate over :math:`\\Delta t` to :math:`q^*, \\dot q^*`;
3. coordinate projection (14) of :math:`q^*` onto :math:`f(q) = x_d(t_{k+1})`, metric
   :math:`P = W`;
4. velocity projection (16) of :math:`\\dot q^*` onto :math:`J\\dot q = \\dot x_d(t_{k+1})`,
   metric :math:`Q = W`;
5. record.

The configuration left by the projections is where the next step starts: its kinematics,
Jacobian and pseudo-inverse serve both the velocity projection and the next law, and are
computed once.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from .correctors import (
    MAX_ITERATIONS,
    TOLERANCE,
    Target,
    project_coordinates,
    projected_velocity,
)
from .errors import InvalidParameter
from .laws import (
    DAMPING,
    SINGULAR_THRESHOLD,
    WeightedPseudoInverse,
    acceleration_law,
    velocity_law,
)
from .objectives import NoObjective, Objective, ObstacleDistance, ObstacleScene, Sphere
from .robot import TASKS, Robot
from .trajectories import Trajectory

LEVELS = ("velocity", "acceleration")
WEIGHTS = ("identity", "mass")
PROJECTIONS = ("both", "coordinate", "velocity", "none")
STATUSES = ("ok", "unreachable", "singular")


@dataclass(frozen=True)
class TrackingConfig:
    """How to track.

    Attributes:
        task: ``position`` (3 rows) or ``pose`` (6 rows, the initial orientation held).
        level: ``velocity`` (law 6) or ``acceleration`` (law 8).
        weight: ``identity`` (W = I) or ``mass`` (W = M(q)); also the projection metrics P, Q.
        projection: ``both``, ``coordinate``, ``velocity`` or ``none``.
        alpha: Gain of the objective gradient in :math:`z_0` (9) [rad/s or rad/s^2 per unit].
        kd: Damping of the self-motion at the acceleration level, :math:`z_0 = \\alpha
            \\nabla\\phi - k_d \\dot q` [1/s]; 0 is the paper's law literally.
        dt: Time step [s].
        tol: Coordinate-projection tolerance [m] / [rad].
        max_iterations: Coordinate-projection iterations per step at most.
        singular_threshold: Smallest singular value of J below which the laws damp.
        damping: Damping of the damped-least-squares fallback.
    """

    task: str = "position"
    level: str = "velocity"
    weight: str = "identity"
    projection: str = "both"
    alpha: float = 1.0
    kd: float = 10.0
    dt: float = 1e-3
    tol: float = TOLERANCE
    max_iterations: int = MAX_ITERATIONS
    singular_threshold: float = SINGULAR_THRESHOLD
    damping: float = DAMPING

    def __post_init__(self):
        for name, choices in (("task", TASKS), ("level", LEVELS), ("weight", WEIGHTS),
                              ("projection", PROJECTIONS)):
            value = getattr(self, name)
            if value not in choices:
                raise InvalidParameter(f"unknown {name} {value!r}; choose one of "
                                       f"{', '.join(choices)}")
        for name in ("alpha", "kd", "dt", "tol", "singular_threshold", "damping"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value)):
                raise InvalidParameter(f"{name} must be a finite number, got {value!r}")
        if self.dt <= 0:
            raise InvalidParameter(f"dt must be positive [s], got {self.dt}")
        if self.tol <= 0:
            raise InvalidParameter(f"tol must be positive, got {self.tol}")
        if self.kd < 0:
            raise InvalidParameter(f"kd must be non-negative [1/s], got {self.kd}")
        if not (isinstance(self.max_iterations, int) and self.max_iterations >= 0):
            raise InvalidParameter(f"max_iterations must be a non-negative integer, got "
                                   f"{self.max_iterations!r}")

    @property
    def coordinate(self) -> bool:
        return self.projection in ("both", "coordinate")

    @property
    def velocity(self) -> bool:
        return self.projection in ("both", "velocity")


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
    def allocate(cls, rows: int, dof: int) -> TrackingHistory:
        def vec(width=None, dtype=float):
            shape = (rows,) if width is None else (rows, width)
            return np.full(shape, np.nan) if dtype is float else np.zeros(shape, dtype)
        return cls(t=vec(), q=vec(dof), qdot=vec(dof), qddot=vec(dof), x=vec(3),
                   x_desired=vec(3), error=vec(3), orientation_error=vec(),
                   velocity_residual=vec(), phi=vec(), manipulability=vec(), clearance=vec(),
                   singular=vec(dtype=bool), projection_iterations=vec(dtype=int))

    def truncate(self, rows: int) -> TrackingHistory:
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
        status: ``ok``, ``unreachable`` (a projection did not converge: the run stopped)
            or ``singular`` (it finished, but the damped fallback was needed).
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


class Tracker:
    """Runs the loop of Fig. 2 for one robot, trajectory, objective and configuration.

    Args:
        robot: The robot.
        trajectory: Desired end-effector path.
        config: Tracking options.
        objective: Null-space objective (default: none).
        obstacles: Obstacle spheres; their clearance is recorded whatever the objective.
    """

    def __init__(self, robot: Robot, trajectory: Trajectory, config: TrackingConfig,
                 objective: Objective | None = None, obstacles: list[Sphere] | None = None):
        self.robot = robot
        self.trajectory = trajectory
        self.config = config
        self.objective = objective or NoObjective()
        self.obstacles = list(obstacles or [])
        scene = getattr(self.objective, "scene", None)
        self.scene = scene if scene is not None else (
            ObstacleScene(robot, self.obstacles) if self.obstacles else None)
        self.rows = 3 if config.task == "position" else 6

    # --------------------------------------------------------------------- run
    def run(self, q_start: np.ndarray | None = None) -> TrackingResult:
        """Track the whole trajectory; stops early (status ``unreachable``) when a
        coordinate projection does not converge, keeping the history so far."""
        robot, cfg, objective = self.robot, self.config, self.objective
        rows, dt = self.rows, cfg.dt  # [s], the nominal step
        n = robot.dof
        duration = self.trajectory.duration
        # the last step is shortened so that the run ends exactly at t_f
        steps = max(1, math.ceil(duration / dt - 1e-9))
        times = np.arange(steps + 1) * dt
        times[-1] = duration
        step_sizes = np.diff(times)  # [s]
        X_d, Xdot_d, Xddot_d = self.trajectory.sample_many(times)
        if rows == 6:  # the orientation is held: zero angular velocity and acceleration
            Xdot_d = np.hstack((Xdot_d, np.zeros((steps + 1, 3))))
            Xddot_d = np.hstack((Xddot_d, np.zeros((steps + 1, 3))))
        q_nominal = robot.nominal if q_start is None else np.asarray(q_start, float)
        start_state = robot.kinematics(q_nominal)
        # the pose task holds the orientation of the start posture
        rotation = start_state.rotation.copy() if rows == 6 else None
        # per-step targets and rows made ahead, so that the loop only indexes lists
        targets = [Target(x, rotation) for x in X_d]
        acceleration = cfg.level == "acceleration"
        # Law (6) is linear in (xdot_d, z0): fed h xdot_d and h z0 it gives the step's
        # displacement h qdot directly (one vector operation fewer per step); qdot = dq / h
        # is derived with the history. The last row, which takes no step, uses the last h.
        h_rows = np.append(step_sizes, step_sizes[-1])  # [s], one per row
        step_sizes = step_sizes.tolist()
        xdot_rows = list(Xdot_d) if acceleration else list(Xdot_d * h_rows[:, None])
        xddot_rows = list(Xddot_d)
        gains = (np.full(steps + 1, cfg.alpha) if acceleration else cfg.alpha * h_rows).tolist()
        mass = cfg.weight == "mass"
        use_hessian = objective.needs_hessian
        scene = None if isinstance(objective, ObstacleDistance) else self.scene
        kd, tol, max_it = cfg.kd, cfg.tol, cfg.max_iterations
        threshold, damping = cfg.singular_threshold, cfg.damping
        project_v = cfg.velocity
        project_q = cfg.coordinate

        # what the loop records (references to arrays it never mutates); the rest of the
        # history is derived from it afterwards, vectorized
        record = []
        clearances = []
        qddot = None

        t0 = time.perf_counter()
        proj = project_coordinates(robot, q_nominal, targets[0], None, tol,
                                   max(100, max_it), start_state, use_hessian)
        status, message, count = "ok", "", 0
        if not proj.converged:
            status = "unreachable"
            message = (f"the start point {np.round(X_d[0], 4).tolist()} m is out of reach "
                       f"from the nominal posture (residual {proj.residual:.2e} after "
                       f"{proj.iterations} iterations)")
        else:
            q, state, iterations = proj.q, proj.state, proj.iterations
            qdot_star = np.zeros(n)
            for k in range(steps + 1):
                # -- at (q_k): the kinematics (and the Hessian the objective needs) come from
                # the projection's last evaluation
                J = state.jacobian[:rows]
                if use_hessian and state.hessian_matrix is None:
                    robot.add_hessian(state)
                # z0 = alpha dphi/dq (9), times h at the velocity level: the objective
                # scales its fresh gradient by that gain
                if mass:  # the objective and clearance read Pinocchio's data before M^-1
                    phi, z0 = objective.evaluate(robot, state, None, gains[k])
                    if scene is not None:
                        clearances.append(scene.closest(robot).distance)
                    W_inv = robot.inverse_mass_matrix_unchecked(q)
                    pinv = WeightedPseudoInverse(J, W_inv, threshold, damping)
                else:
                    W_inv = None
                    pinv = WeightedPseudoInverse(J, None, threshold, damping)
                    phi, z0 = objective.evaluate(robot, state, pinv, gains[k])
                    if scene is not None:
                        clearances.append(scene.closest(robot).distance)
                if acceleration:
                    # velocity projection (16); the start velocity is always projected
                    qdot = (projected_velocity(pinv, qdot_star, xdot_rows[k])
                            if project_v or k == 0 else qdot_star)
                    jdot_qdot = robot.jdot_qdot_unchecked(q, qdot, rows)
                    z0 -= kd * qdot  # z0 = alpha dphi/dq - kd qdot, in place
                    qddot = acceleration_law(pinv, xddot_rows[k], jdot_qdot, z0)
                else:
                    # law (6) fed (h xdot_d, h z0): the step's displacement dq = h qdot [rad]
                    # (recorded as it is; the history divides it by h). Law (6) is itself
                    # the W-metric velocity projection (16) of z0.
                    qdot = dq = velocity_law(pinv, xdot_rows[k], z0)
                record.append((q, qdot, qddot, state.position, J, state.placement, phi,
                               iterations, pinv.singular))
                count = k + 1
                if k == steps:
                    break
                # -- integrate over dt
                if acceleration:  # q + h qdot + h^2/2 qddot, written with qdot*
                    h = step_sizes[k]
                    qdot_star = qdot + h * qddot
                    q_star = q + (0.5 * h) * (qdot + qdot_star)
                else:  # q + h qdot
                    q_star = q + dq
                # -- project onto the manifolds at t_{k+1}
                if project_q:
                    proj = project_coordinates(robot, q_star, targets[k + 1],
                                               W_inv, tol, max_it, None, use_hessian)
                    if not proj.converged:
                        status = "unreachable"
                        message = (f"coordinate projection did not converge at t = "
                                   f"{times[k + 1]:.4f} s (residual {proj.residual:.2e} after "
                                   f"{proj.iterations} iterations): the target "
                                   f"{np.round(X_d[k + 1], 4).tolist()} m is out of reach")
                        break
                    q, state, iterations = proj.q, proj.state, proj.iterations
                else:
                    if not np.isfinite(q_star).all():
                        status = "unreachable"
                        message = f"the integration diverged at t = {times[k + 1]:.4f} s"
                        break
                    q, state, iterations = q_star, robot.kinematics(q_star), 0
        loop_time = time.perf_counter() - t0
        history = self._history(record, times, X_d, Xdot_d, clearances, rotation, scene,
                                None if acceleration else h_rows)
        if status == "ok" and history.singular.any():
            status = "singular"
            message = f"the damped fallback was used at {int(history.singular.sum())} steps"
        return TrackingResult(history, status, message, cfg, max(count - 1, 0),
                              time.perf_counter() - t0, objective.name, robot.lower,
                              robot.upper, loop_time)

    def _history(self, record, times, X_d, Xdot_d, clearances, rotation, scene,
                 h_rows=None) -> TrackingHistory:
        """Assemble the history of the recorded steps, vectorized. ``h_rows``: the step
        sizes [s] when the record holds displacements h qdot (velocity level)."""
        c = len(record)
        n, rows = self.robot.dof, self.rows
        if c:
            q = np.array([r[0] for r in record])
            qdot = np.array([r[1] for r in record])
            if h_rows is not None:
                qdot /= h_rows[:c, None]
            P = np.array([r[3] for r in record])
            J = np.array([r[4] for r in record])
            phis = [r[6] for r in record]
        else:
            q, qdot, P = np.empty((0, n)), np.empty((0, n)), np.empty((0, 3))
            J, phis = np.empty((0, rows, n)), []
        if self.config.level == "acceleration":
            qddot = np.array([r[2] for r in record]).reshape(c, n)
        elif c > 1:  # backward difference of the law's velocities
            qddot = np.vstack((np.zeros((1, n)),
                               np.diff(qdot, axis=0) / np.diff(times[:c])[:, None]))
        else:
            qddot = np.zeros((c, n))
        residual = np.einsum("kij,kj->ki", J, qdot) - Xdot_d[:c]
        gram = np.einsum("kij,klj->kil", J, J)
        manip = np.sqrt(np.clip(np.linalg.det(gram), 0.0, None)) if c else np.empty(0)
        if rows == 6:
            angle = np.array([np.linalg.norm(pin.log3(rotation @ r[5][:3, :3].T))
                              for r in record])
        else:
            angle = np.zeros(c)
        clearance = (np.array(clearances[:c]) if scene is not None
                     else np.full(c, np.nan))
        if isinstance(self.objective, ObstacleDistance):
            clearance = np.array(phis[:c])
        return TrackingHistory(
            t=times[:c].copy(), q=q, qdot=qdot, qddot=qddot,
            x=P, x_desired=X_d[:c].copy(), error=X_d[:c] - P,
            orientation_error=angle, velocity_residual=np.linalg.norm(residual, axis=1),
            phi=np.array(phis[:c], dtype=float), manipulability=manip, clearance=clearance,
            singular=np.array([r[8] for r in record], dtype=bool),
            projection_iterations=np.array([r[7] for r in record], dtype=int))


def track(robot: Robot, trajectory: Trajectory, config: TrackingConfig | None = None,
          objective: Objective | None = None, obstacles: list[Sphere] | None = None,
          q_start=None) -> TrackingResult:
    """Run the loop of Fig. 2 (see :class:`Tracker`)."""
    return Tracker(robot, trajectory, config or TrackingConfig(), objective, obstacles).run(
        q_start)


__all__ = ["TrackingConfig", "TrackingHistory", "TrackingResult", "Tracker", "track"]
