"""One step of the paper's Fig. 2, callable once per control cycle: :class:`ProjectedIK`.

A :class:`ProjectedIK` is built once from the robot, a :class:`TrackingConfig` and a
null-space objective. :meth:`ProjectedIK.reset` puts the arm at a posture (and, given the
first target, projects it onto that target); then every :meth:`ProjectedIK.step` takes the
next target and the time step and returns a :class:`StepResult`:

1. integrate the joint motion of the last law over :math:`\\Delta t` to
   :math:`q^*, \\dot q^*` (velocity level: :math:`q^* = q + \\Delta t\\, \\dot q`;
   acceleration level: :math:`\\dot q^* = \\dot q + \\Delta t\\, \\ddot q`,
   :math:`q^* = q + \\Delta t (\\dot q + \\dot q^*) / 2`);
2. coordinate projection (14) of :math:`q^*` onto the target pose, metric :math:`P = W`
   (at the start of the step);
3. velocity projection (16) of :math:`\\dot q^*` onto :math:`J \\dot q = [v; \\omega]`
   (acceleration level), metric :math:`Q = W`;
4. the law at the new posture: velocity (6) or acceleration (8), weighted by :math:`W = I`
   or :math:`M(q)` (13), with :math:`z_0` from the objective (9-12). Its output is the
   motion commanded until the next step, and what the next step integrates.

At the velocity level, law (6) with its null-space term *is* the :math:`W`-metric velocity
projection (16) of :math:`z_0` onto :math:`J \\dot q = [v; \\omega]`, so the velocity
constraint holds by construction.

The kinematics left by the projection (placement, Jacobian, and the Hessian when the
objective needs it) serve the law and the next step's projection: one evaluation per
iteration, no more.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from .. import _fast
from .._fast import clip
from ..errors import (
    CollisionError,
    DimensionError,
    DivergenceError,
    InvalidParameter,
    JointLimitError,
    ProjectionError,
    SingularityError,
)
from ..model.collision import DEFAULT_CLEARANCE
from ..model.robot import TASKS, KinematicState, Robot
from ..paths.targets import POSITION_BOUND, RATE_BOUND, Target, bounded_vector, real_array
from .clearance import DEFAULT_INFLUENCE, HOLD_ABOVE, Clearance
from .correctors import (
    DAMPED_ITERATIONS,
    MAX_ITERATIONS,
    ROUNDING_MARGIN,
    TOLERANCE,
    CoordinateProjection,
    project_coordinates,
    projected_velocity,
)
from .ik import solve_ik
from .laws import acceleration_law, velocity_law
from .objectives import NoObjective, Objective, ObstacleDistance, ObstacleScene, Sphere
from .pinv import DAMPING, FREE, SINGULAR_THRESHOLD, ActiveSet, WeightedPseudoInverse
from .saturation import Guard, MotionLimits, saturate

LEVELS = ("velocity", "acceleration")
WEIGHTS = ("identity", "mass")
PROJECTIONS = ("both", "coordinate", "velocity", "none")
LIMITS = ("hard", "ranges", "soft")
#: Iterations the start projection may take (it may start far from the path).
START_ITERATIONS = 100
#: Iteration budget of the single-pose solver when the start projection finds no posture,
#: and of its check of a step's target before it is called out of reach.
START_SOLVER_ITERATIONS = 5000
#: Of the braking speed towards a target that the limits did not let the step reach.
APPROACH_MARGIN = 0.8
#: The part of the change of speed over a step that the acceleration level's plan of the
#: next velocity may use: the rest is left to the next velocity projection's correction.
PLAN_SHARE = 0.8
#: A singular start posture is moved off the singularity in steps of this size [rad] ...
LEAVE_STEP = 0.1
#: ... at most this many times ...
LEAVE_ROUNDS = 8
#: ... until the smallest singular value of J is this many times ``singular_threshold``.
LEAVE_FACTOR = 10.0
#: Rounds at most of holding the collision pairs below the margin and projecting again.
HOLD_ROUNDS = 8
#: The time steps :meth:`ProjectedIK.step` accepts [s]: ``MIN_DT <= dt <= MAX_DT``.
MIN_DT, MAX_DT = 1e-9, 1e6


@dataclass(frozen=True)
class TrackingConfig:
    """How to track.

    Attributes:
        task: ``position`` (3 rows) or ``pose`` (6 rows: position and orientation).
        level: ``velocity`` (law 6) or ``acceleration`` (law 8).
        weight: ``identity`` (W = I) or ``mass`` (W = M(q)); also the projection metrics P, Q.
        projection: ``both``, ``coordinate``, ``velocity`` or ``none``.
        alpha: Gain of the objective gradient in :math:`z_0` (9) [rad/s or rad/s^2 per unit].
        kd: Damping of the self-motion at the acceleration level, :math:`z_0 = \\alpha
            \\nabla\\phi - k_d \\dot q` [1/s]; 0 is the paper's law literally.
        dt: Time step of a full-path run [s].
        tol: Coordinate-projection tolerance [m] / [rad].
        max_iterations: Coordinate-projection iterations per step at most.
        singular_threshold: Smallest singular value of J below which the laws damp.
        damping: Damping of the damped-least-squares fallback.
        limits: ``hard`` (the default: the joint ranges and the joint speed and
            acceleration limits held inside the law: a joint saturated at its speed bound
            and the others do the task, the task slowed when it cannot be done in full;
            see :mod:`projik.solve.saturation`), ``ranges`` (the joint ranges held, a
            joint stopped at its limit and the others do the task; the speeds only
            reported) or ``soft`` (the paper's law literally; crossings are only
            reported).
        acceleration_limit: Joint acceleration limit [rad/s^2] for every joint, replacing
            the robot file's; ``None``: the robot file's, and where it gives none the
            speed limit reached in :data:`~projik.solve.saturation.DEFAULT_RAMP_TIME`;
            ``inf``: none (only with ``limits="hard"``).
        clearance: The margin :math:`d_s` [m] every collision pair keeps when the step
            has pairs and ``limits`` is not ``soft`` (:mod:`projik.solve.clearance`).
        influence: How far beyond the margin [m] the velocity damper starts slowing a
            pair down (:math:`d_i - d_s`).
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
    limits: str = "hard"
    acceleration_limit: float | None = None
    clearance: float = DEFAULT_CLEARANCE
    influence: float = DEFAULT_INFLUENCE

    def __post_init__(self):
        for name, choices in (("task", TASKS), ("level", LEVELS), ("weight", WEIGHTS),
                              ("projection", PROJECTIONS), ("limits", LIMITS)):
            value = getattr(self, name)
            if value not in choices:
                raise InvalidParameter(f"unknown {name} {value!r}; choose one of "
                                       f"{', '.join(choices)}")
        for name in ("alpha", "kd", "dt", "tol", "singular_threshold", "damping",
                     "clearance", "influence"):
            value = getattr(self, name)
            if (isinstance(value, bool) or not isinstance(value, (int, float))
                    or not math.isfinite(value)):
                raise InvalidParameter(f"{name} must be a finite number, got {value!r}")
        if self.dt <= 0:
            raise InvalidParameter(f"dt must be positive [s], got {self.dt}")
        if self.tol <= 0:
            raise InvalidParameter(f"tol must be positive, got {self.tol}")
        if self.clearance <= 0 or self.influence <= 0:
            raise InvalidParameter(f"clearance and influence must be positive [m], got "
                                   f"{self.clearance} and {self.influence}")
        if self.kd < 0:
            raise InvalidParameter(f"kd must be non-negative [1/s], got {self.kd}")
        a = self.acceleration_limit
        if a is not None and (isinstance(a, bool) or not isinstance(a, (int, float))
                              or not a > 0):
            raise InvalidParameter(f"acceleration_limit must be a positive number "
                                   f"[rad/s^2] or None, got {a!r}")
        if (isinstance(self.max_iterations, bool) or not isinstance(self.max_iterations, int)
                or self.max_iterations < 0):
            raise InvalidParameter(f"max_iterations must be a non-negative integer, got "
                                   f"{self.max_iterations!r}")

    @property
    def rows(self) -> int:
        """Rows of the task: 3 (position) or 6 (pose)."""
        return 3 if self.task == "position" else 6

    @property
    def coordinate(self) -> bool:
        return self.projection in ("both", "coordinate")

    @property
    def velocity(self) -> bool:
        return self.projection in ("both", "velocity")


class StepResult(NamedTuple):
    """What one step (or the start) computed: the posture reached, the motion the law
    commands from there, and how well the task holds. A read-only record, cheap to make.

    A run keeps one record a step, so a record holds arrays, numbers and tuples of numbers
    only (no target, no kinematic state, no pseudo-inverse): the cycle collector then
    stops visiting it.

    Attributes:
        t: Time [s] of the target the step reached.
        q: Joint positions [rad] (prismatic joints: [m]), (n,).
        qdot: Joint velocities [rad/s] the law commands from ``q``, (n,).
        law_qddot: The acceleration law's joint accelerations [rad/s^2], or ``None`` at
            the velocity level (see :attr:`qddot`).
        position_desired: The target's position [m], (3,).
        velocity_desired: The target's task velocity [m/s] (and [rad/s]), (3,) or (6,).
        placement: The end-effector placement at ``q``, a (4, 4) homogeneous matrix.
        jacobian: The world-aligned frame Jacobian at ``q``, (6, n).
        iterations: Coordinate-projection iterations this step took.
        damped: Whether the laws had to damp (a near-singular Jacobian).
        phi: Value of the objective at ``q``.
        clearance: Distance to the nearest obstacle [m], or ``nan`` without obstacles.
        held: Indices of the joints held at a limit of their range during this step.
        error_floats: :math:`x_d - f(q)` as a tuple of floats (see :attr:`error`).
        previous_qdot: The previous step's ``qdot`` [rad/s] (``None`` at the start).
        h: The step [s] (0 at the start).
        scale: The task scale :math:`s \\in [0, 1]` the limits allowed: the motion does
            :math:`s` times the target's velocity (1: all of it).
        saturated: Indices of the joints saturated at a speed or acceleration bound.
    """

    t: float
    q: np.ndarray
    qdot: np.ndarray
    law_qddot: np.ndarray | None
    position_desired: np.ndarray
    velocity_desired: np.ndarray
    placement: np.ndarray
    jacobian: np.ndarray
    iterations: int
    damped: bool
    phi: float
    clearance: float
    held: tuple
    error_floats: tuple
    previous_qdot: np.ndarray | None
    h: float
    scale: float = 1.0
    saturated: tuple = ()

    @property
    def position(self) -> np.ndarray:
        """The end-effector position at ``q`` [m], (3,)."""
        return self.placement[:3, 3]

    @property
    def qddot(self) -> np.ndarray:
        """Joint accelerations [rad/s^2]: the law's at the acceleration level; at the
        velocity level the change of ``qdot`` since the previous step divided by the step
        (zero at the start)."""
        law = self.law_qddot
        if law is not None:
            return law
        previous, h = self.previous_qdot, self.h
        if previous is None or not h > 0.0:
            return np.zeros_like(self.qdot)
        return (self.qdot - previous) / h

    @property
    def error(self) -> np.ndarray:
        """:math:`x_d - f(q)` as an array: position [m] and, for the pose task, the world
        rotation vector :math:`\\log(R_d R^T)` [rad]."""
        return np.array(self.error_floats)

    @property
    def position_error(self) -> float:
        """:math:`\\lVert x_d - x\\rVert` [m]."""
        x, y, z = self.error_floats[:3]
        return math.sqrt(x * x + y * y + z * z)

    @property
    def orientation_error(self) -> float:
        """Rotation angle between the desired and the reached orientation [rad] (0 for
        the position task)."""
        e = self.error_floats
        if len(e) == 3:
            return 0.0
        x, y, z = e[3:]
        return math.sqrt(x * x + y * y + z * z)

    @property
    def velocity_residual(self) -> float:
        """:math:`\\lVert J \\dot q - \\dot x_d\\rVert` [m/s] (and [rad/s])."""
        r = self.jacobian[:len(self.velocity_desired)].dot(self.qdot) - self.velocity_desired
        return float(np.sqrt(r.dot(r)))

    def __repr__(self) -> str:
        return (f"StepResult(t={self.t:.6g}, position_error={self.position_error:.3g}, "
                f"orientation_error={self.orientation_error:.3g}, "
                f"iterations={self.iterations}, damped={self.damped}, "
                f"held={list(self.held)})")


class ProjectedIK:
    """The paper's IK as a step: call :meth:`step` once per control cycle.

    Args:
        robot: The robot.
        config: Law, weight, projections, tolerances and joint-range handling (its ``dt``
            is only the default of a full-path run: every :meth:`step` takes its own).
        objective: Null-space objective (default: none); bound to ``config.task``.
        obstacles: Obstacle spheres; their clearance is recorded whatever the objective.
        pairs: Collision pairs (:class:`~projik.model.collision.CollisionPairs`, e.g. the
            robot's own body and a scene) held in the step unless ``config.limits`` is
            ``soft``: no pair goes below ``config.clearance`` and the velocity damper
            slows the pairs that come near (:mod:`projik.solve.clearance`).

    Example::

        ik = ProjectedIK(robot, TrackingConfig(task="position"), Manipulability())
        ik.reset(q0, target0)                  # project q0 onto the first target
        for target in targets:                 # e.g. one per millisecond
            result = ik.step(target, 1e-3)     # StepResult: q, qdot, errors, ...
            send_to_robot(result.qdot)

    Joint ranges (``config.limits`` ``"hard"``, the default, or ``"ranges"``): a joint
    that the step would carry out of its range is held at the limit and the task is solved
    with the others (the joint is an active row of the pseudo-inverse: the projection's
    and the law's metric restricted to the free joints,
    :class:`~projik.solve.pinv.ActiveSet`); a held joint is released as soon as the law
    moves it back inside. With ``"hard"`` the joint speed and acceleration limits are
    held too: no returned ``qdot`` (nor motion of ``q`` over a step) is beyond them, and a
    step that cannot do all of its target's velocity within them reports the part it did
    (:attr:`StepResult.scale`). ``"soft"`` is the paper's law literally: the ranges are
    only the joint-limit objective's business, and a run reports every crossing.

    A step that cannot be taken raises a :class:`~projik.errors.StepError` and leaves the
    tracker where it was, so that the caller can try another target:
    :class:`~projik.errors.ProjectionError` when the target is out of reach,
    :class:`~projik.errors.JointLimitError` when the joints left free by the ranges cannot
    reach it, :class:`~projik.errors.CollisionError` when the projection that holds the
    collision pairs at the margin does not reach it,
    :class:`~projik.errors.DivergenceError` when, without projection, the integration
    blew up, or the law's motion is not finite. Arguments that are not what
    a step takes (see :meth:`step` and :meth:`reset`) raise
    :class:`~projik.errors.InvalidParameter` or :class:`~projik.errors.DimensionError`, and
    leave the tracker as it was too.
    """

    def __init__(self, robot: Robot, config: TrackingConfig | None = None,
                 objective: Objective | None = None, obstacles: list[Sphere] | None = None,
                 pairs=None):
        self.robot = robot
        self.config = config = config or TrackingConfig()
        self.objective = (objective or NoObjective()).for_task(config.task)
        self.obstacles = list(obstacles or [])
        scene = getattr(self.objective, "scene", None)
        scene = scene if scene is not None else (
            ObstacleScene(robot, self.obstacles) if self.obstacles else None)
        self.rows = config.rows
        # the configuration, read once: the step reads plain attributes (at most 30 of
        # them: beyond, CPython 3.11 no longer shares an instance's keys, and every
        # attribute read of the step gets slower)
        self._acceleration = config.level == "acceleration"
        self._mass = config.weight == "mass"
        self._coordinate = config.coordinate
        self._velocity = config.velocity
        self._tol, self._max_iterations = config.tol, config.max_iterations
        self._threshold, self._damping = config.singular_threshold, config.damping
        self._alpha, self._kd = config.alpha, config.kd
        self._hessian = self.objective.needs_hessian
        self._reuse_pinv = getattr(self.objective, "reuses_pinv", False)
        # the clearance of the obstacle spheres: None (no obstacles), "phi" (the obstacle
        # objective's value) or the obstacle scene it is asked of
        self._clearance_from = ("phi" if isinstance(self.objective, ObstacleDistance) else
                                scene)
        # the collision pairs held in the step (None: none, or limits "soft")
        collision = Clearance(robot, pairs, config.clearance, config.influence) \
            if pairs and config.limits != "soft" else None
        self._collision = collision if collision is not None and len(collision) else None
        # the joint ranges: arrays held by the projection (None: not held, "soft") and
        # Python floats for the rare paths
        self._bounds = (robot.lower, robot.upper) if config.limits != "soft" else None
        # the speed and acceleration limits, tested on every law's output (None: not held)
        self._guard = (Guard(MotionLimits.from_robot(robot, config.acceleration_limit))
                       if config.limits == "hard" else None)
        # the velocity level's law: True alone (no speed limit to hold), the guard when
        # its output is tested against the limits, False at the acceleration level
        self._plain = (False if self._acceleration else
                       True if self._guard is None else self._guard)
        self._held: tuple[int, ...] = ()  # joints held at a limit by the last law
        self.last: StepResult | None = None
        self._W_inv = None
        self._qddot = None
        self._n = robot.dof
        self._t, self._q, self._qdot = 0.0, None, None  # of the last record (see step)

    @property
    def _range(self) -> tuple[list[float], list[float]]:
        """The joint ranges [rad] as Python floats, for the rare paths (the joints on a
        limit, the ones pushed further out)."""
        return self._bounds[0].tolist(), self._bounds[1].tolist()

    @property
    def scene(self) -> ObstacleScene | None:
        """The obstacle spheres' scene the clearance is read from (``None`` without
        obstacles)."""
        scene = self._clearance_from
        return getattr(self.objective, "scene", None) if scene == "phi" else scene

    @property
    def collision(self) -> Clearance | None:
        """The collision pairs held in the step (:class:`~projik.solve.clearance.Clearance`),
        or ``None``."""
        return self._collision

    @property
    def holds_speeds(self) -> bool:
        """Whether the step holds the joint speed and acceleration limits
        (``limits="hard"``): only then may a step scale the task (:attr:`StepResult.scale`)."""
        return self._guard is not None

    def checkpoint(self) -> tuple:
        """The tracker's state after the last step (or the start), for :meth:`restore`: a
        step may then be taken back, e.g. to try a nearer target instead."""
        return (self.last, self._held, self._qddot, self._W_inv)

    def restore(self, checkpoint: tuple) -> None:
        """Put the tracker back where it was at ``checkpoint`` (:meth:`checkpoint`): the
        next step starts from there, exactly as if the steps since had not been made."""
        self.last, self._held, self._qddot, self._W_inv = checkpoint
        last = self.last
        self._t, self._q, self._qdot = last.t, last.q, last.qdot

    # ------------------------------------------------------------------ start
    def reset(self, q0, target: Target | None = None, qdot0=None, t: float = 0.0,
              max_iterations: int = START_ITERATIONS) -> StepResult:
        """Put the arm at ``q0`` [rad] (moving at ``qdot0`` [rad/s], default at rest).

        With a ``target``, ``q0`` is first projected onto it (the coordinate projection
        (14), up to ``max_iterations`` Newton iterations; with held joint ranges, onto the
        part of the task manifold inside the ranges) and the law is evaluated there: the
        result is the start of a path. Without one, the arm is taken as it is and the
        first :meth:`step` integrates ``qdot0``.

        Raises:
            DimensionError: for a posture or velocity of the wrong size.
            InvalidParameter: for a posture or velocity that is not real numbers, not
                finite, or beyond :data:`~projik.paths.targets.POSITION_BOUND` [rad] or
                :data:`~projik.paths.targets.RATE_BOUND` [rad/s] in a joint; a ``t`` that
                is not a finite number [s]; a negative ``max_iterations``; a target that is
                not a :class:`~projik.paths.targets.Target` (or has no rotation for the
                pose task).
            ProjectionError: when ``target`` is out of reach from ``q0``.
            JointLimitError: when no start posture inside the joint ranges reaches it.
            DivergenceError: when the law's motion at the start is not finite.

        A reset that raises leaves the tracker as it was.
        """
        robot, n = self.robot, self.robot.dof
        q0, qdot0 = self._check_start(q0, qdot0)
        t, max_iterations = _checked_start_time(t, max_iterations)
        if target is None:
            state = robot.kinematics(q0, self._hessian)
            nan = np.full(3, math.nan)
            self._W_inv = None
            self._held = ()
            self._qddot = np.zeros(n)  # at rest: what the first step integrates
            self.last = StepResult(t, q0, qdot0, self._qddot, nan, np.full(self.rows, math.nan),
                                   state.placement, state.jacobian, 0, False, math.nan,
                                   math.nan, (), (math.nan,) * self.rows, None, 0.0)
            self._t, self._q, self._qdot = t, q0, qdot0
            return self.last
        self._check_target(target)
        iterations = max(max_iterations, self._max_iterations)
        start = robot.kinematics(q0)
        proj = self._project(q0, target, None, iterations, start)
        held = ()
        if not proj.converged:
            proj, held = self._recover(q0, proj, target, None, t, iterations, True)
        proj = proj if held else self._leave_singularity(proj, target, iterations, t)
        if self._collision is not None:
            proj = self._keep_clear(q0, proj, target, None, t, held, iterations)
        self.last = self._evaluate(proj, target, qdot0, t, 0.0, True, held)
        return self.last

    def _check_start(self, q0, qdot0) -> tuple[np.ndarray, np.ndarray]:
        """``q0`` and ``qdot0`` (zeros by default) as new arrays of the robot's size, finite
        and within the bounds (see :meth:`reset`)."""
        n = self._n
        checked = []
        for name, value, unit, bound in (("q0", q0, "[rad]", POSITION_BOUND),
                                         ("qdot0", qdot0, "[rad/s]", RATE_BOUND)):
            if value is None and name == "qdot0":
                checked.append(np.zeros(n))
                continue
            v = real_array(value, name, f"{n} joint values {unit}").reshape(-1)
            if v.shape != (n,):
                raise DimensionError(f"{name} has {v.size} values, robot "
                                     f"'{self.robot.name}' has {n} joints")
            checked.append(bounded_vector(v, n, name, unit, bound))
        return checked[0], checked[1]

    def _check_target(self, target) -> None:
        """Refuse what is not a :class:`Target`, and a position target for the pose task
        (a :class:`Target` checks its own values when it is made)."""
        if not isinstance(target, Target):
            raise InvalidParameter(f"a target must be a projik Target, got "
                                   f"{type(target).__name__}")
        if self.rows == 6 and target.rotation is None:
            raise InvalidParameter("the pose task needs targets with a rotation")

    # ------------------------------------------------------------------- step
    def step(self, target: Target, dt: float) -> StepResult:
        """Advance by ``dt`` [s] onto ``target`` (the target at the end of the step).

        Returns:
            The :class:`StepResult` at the new posture, with the motion the law commands
            from there.

        Raises:
            InvalidParameter: before :meth:`reset`; for a ``dt`` that is not a real number
                (a string, a complex number, a boolean, ``None``) or is outside
                [:data:`MIN_DT`, :data:`MAX_DT`] (zero, negative, ``nan``, ``inf``); for a
                target that is not a :class:`~projik.paths.targets.Target`, or has no
                rotation for the pose task.
            StepError: when the step cannot be taken: the target is out of reach
                (:class:`~projik.errors.ProjectionError`, :class:`~projik.errors.JointLimitError`)
                or the motion is not finite (:class:`~projik.errors.DivergenceError`).

        A step that raises leaves the tracker where it was: the next step starts from the
        last one that succeeded, exactly as if the refused call had not been made.
        """
        last = self.last
        if last is None:
            raise InvalidParameter("call reset(q0) before the first step")
        if dt.__class__ is not float or not MIN_DT <= dt <= MAX_DT:
            dt = _checked_dt(dt)
        if target.__class__ is not Target or (self.rows == 6 and target.rotation is None):
            self._check_target(target)
        # the last record's t, q and qdot, kept as attributes too: a named tuple's field
        # costs a generic attribute lookup, an instance attribute a specialized one
        t, n, held, q, qdot = self._t + dt, self._n, self._held, self._q, self._qdot
        # 1. integrate the last law's motion over dt (axpy kernels on copies)
        if self._acceleration:
            qdot_star = _fast.daxpy(self._qddot, qdot.copy(), n, dt)
            q_star = _fast.daxpy(qdot + qdot_star, q.copy(), n, 0.5 * dt)
        else:
            qdot_star, q_star = None, _fast.daxpy(qdot, q.copy(), n, dt)
        # 2. coordinate projection (14) onto the target, in the metric of the last law
        #    (the held joints at rest)
        if self._coordinate:
            W_inv = self._W_inv
            proj = project_coordinates(
                self.robot, q_star, target,
                ActiveSet(held).metric(W_inv, n) if held else W_inv, self._tol,
                self._max_iterations, None, self._hessian, self.rows, self._threshold,
                self._damping, self._bounds)
            if not proj.converged:
                proj, held = self._recover(q_star, proj, target, W_inv, t,
                                           self._max_iterations, False, held)
            if self._guard is not None and not self._guard.moves(proj.q, q, qdot, dt, q_star, (
                    self._qddot if self._acceleration else None), proj.step):
                proj = self._within_speed(q_star, q, target, W_inv, dt, held)
        else:
            proj, held = self._unprojected(q_star, target, t, held)
        if self._collision is not None:  # no pair below the margin
            proj = self._keep_clear(q_star, proj, target, self._W_inv, t, held, None,
                                    None if self._guard is None else
                                    self._guard.limits.motion_box(q, qdot, dt))
        # 3-4. velocity projection (16) and the law at the new posture
        self.last = self._evaluate(proj, target, qdot_star, t, dt, False, held)
        return self.last

    def _unprojected(self, q_star: np.ndarray, target: Target, t: float,
                     held: tuple[int, ...]) -> tuple[CoordinateProjection, tuple[int, ...]]:
        """Without the coordinate projection: ``q*`` as it is (clipped into the ranges
        when they are held, the joints clipped then held), as a projection of no
        iteration. Raises :class:`DivergenceError` when it is not finite."""
        if not np.isfinite(q_star).all():
            raise DivergenceError(f"the integration diverged at t = {t:.4f} s", t)
        if self._bounds is not None:
            out = self._at_limits(q_star)
            if out:
                q_star = clip(q_star, self._bounds[0], self._bounds[1])
                held = tuple(sorted(set(held) | set(out)))
        state = self.robot.kinematics(q_star, self._hessian)
        error = state.error(target.floats if self.rows == 6 else target.position_floats)[0]
        return CoordinateProjection(q_star, 0, math.nan, True, state, error), held

    def _project(self, q_star, target, metric, iterations, state,
                 box=None) -> CoordinateProjection:
        """The coordinate projection (14) of the step, its iterates kept inside the joint
        ranges when they are held (or inside ``box``, (lower, upper) [rad]: the box of the
        speed limits, without the damped fallback, as the joints that reach the box are
        held on it instead, :meth:`_hold_and_project`, unless the last step damped)."""
        if box is not None:  # near a singularity (the last step damped) with the damped
            # fallback: a Newton iteration on a damped pseudo-inverse stops short of the path
            damped = self.last is not None and self.last.damped
            return project_coordinates(self.robot, q_star, target, metric, self._tol,
                                       iterations, state, self._hessian, self.rows,
                                       self._threshold, self._damping, box,
                                       DAMPED_ITERATIONS if damped else 0)
        return project_coordinates(self.robot, q_star, target, metric, self._tol, iterations,
                                   state, self._hessian, self.rows, self._threshold,
                                   self._damping, self._bounds)

    # ----------------------------------------------------------- joint ranges
    def _at_limits(self, q: np.ndarray, box=None) -> list[int]:
        """The joints of ``q`` on or beyond a limit of their range, or of ``box`` (lower,
        upper [rad]) (Python floats: the rare path, after a projection that did not
        converge)."""
        lower, upper = self._range if box is None else (box[0].tolist(), box[1].tolist())
        return [i for i, (lo, x, hi) in enumerate(zip(lower, q.tolist(), upper,
                                                      strict=True))
                if not lo < x < hi]

    def _recover(self, q_star: np.ndarray, proj: CoordinateProjection, target: Target,
                 W_inv: np.ndarray | None, t: float, iterations: int, start: bool,
                 held: tuple[int, ...] = ()) -> tuple[CoordinateProjection, tuple[int, ...]]:
        """After a projection that did not converge: hold the joints that its iterates
        pushed onto a limit of their range and project again with the others (the
        constrained metric of :class:`~projik.solve.pinv.ActiveSet`), one joint set at a
        time, until it converges.

        Raises:
            ProjectionError: when no joint range is in the way (the target is out of
                reach), or the ranges are not held (``limits="soft"``).
            JointLimitError: when the joints left free cannot reach the target although
                the arm could without its ranges.
        """
        held = list(held)
        if self._bounds is not None:
            proj, found = self._hold_and_project(q_star, proj, target, W_inv, iterations,
                                                 held)
            if found:
                return proj, tuple(held)
        if start:  # the local projection found nothing: search globally, inside the ranges
            found, best = self._start_from_solver(q_star, target, iterations)
            if found is not None:
                return found, tuple(self._at_limits(found.q)) if self._bounds is not None else ()
            self._raise_no_start(target, best, t)
        self._raise_unreachable(q_star, proj, target, W_inv, t, iterations, start, held)

    def _hold_and_project(self, q_star, proj, target, W_inv, iterations,
                          held: list[int], box=None) -> tuple[CoordinateProjection, bool]:
        """Hold (in ``held``, in place) the joints that the iterates pushed onto a limit
        of their range (or of ``box``, (lower, upper) [rad]) and project again, until it
        converges or no new joint reaches a limit: ``(projection, converged)``."""
        n = self._n
        q_fixed = q_star.copy()
        lower, upper = self._range if box is None else (box[0].tolist(), box[1].tolist())
        new = [i for i in self._at_limits(proj.q, box) + self._at_limits(q_star, box)
               if i not in held]
        while new and len(held) + len(set(new)) < n:
            for i in dict.fromkeys(new):  # each once, onto the limit it reached
                held.append(i)
                q_fixed[i] = min(max(proj.q[i], lower[i]), upper[i])
            proj = self._project(q_fixed, target, ActiveSet(tuple(held)).metric(W_inv, n),
                                 iterations, None, box)
            if proj.converged:
                return proj, True
            new = [i for i in self._at_limits(proj.q, box) if i not in held]
        return proj, False

    def _within_speed(self, q_star, q_before, target, W_inv, h, held) -> CoordinateProjection:
        """The coordinate projection again when the first one moved a joint out of the box
        the limits allow from ``q_before`` over ``h`` [s] after the last command
        (:meth:`~projik.solve.saturation.MotionLimits.motion_box`: speed and
        acceleration). The joints that reach the box are held on it and the others do
        the task. When that cannot reach the target, the box of the speed limits alone
        (the path first: the acceleration bound then gives way); when neither can, the
        projection in the first box is kept: a target that jumped is then reached over
        the next steps, the law's command carrying the rest (:meth:`_law`)."""
        limits = self._guard.limits
        box = limits.motion_box(q_before, self._qdot, h)
        proj = self._project_in_box(q_star, target, W_inv, held, box)
        if proj.converged:
            return proj
        reach = h * limits.velocity
        speed = (np.maximum(q_before - reach, limits.lower),
                 np.minimum(q_before + reach, limits.upper))
        exact = self._project_in_box(q_star, target, W_inv, held, speed)
        if exact.converged:
            return exact
        # from the last posture instead of q*: the greedy hold from q* may pin a joint on
        # the box's far side where the others cannot do the task, while the last posture,
        # on the path, lies inside the speed box
        near = self._project_in_box(q_before, target, W_inv, held, speed)
        return near if near.converged else proj

    def _project_in_box(self, q_star, target, W_inv, held, box) -> CoordinateProjection:
        """The coordinate projection (14) with every iterate inside ``box`` (lower, upper
        [rad]), holding on it the joints that reach it (:meth:`_hold_and_project`)."""
        q_star, fixed = clip(q_star, box[0], box[1]), list(held)
        metric = ActiveSet(tuple(fixed)).metric(W_inv, self._n) if fixed else W_inv
        proj = self._project(q_star, target, metric, self._max_iterations, None, box)
        if not proj.converged:
            proj = self._hold_and_project(q_star, proj, target, W_inv, self._max_iterations,
                                          fixed, box)[0]
        return proj

    def _raise_no_start(self, target: Target, best, t: float) -> None:
        """Raise :class:`JointLimitError` when the single-pose solver's best start posture
        is within the reach but not inside the ranges (otherwise return)."""
        origin, reach = _reach_bound(self.robot)
        distance = float(np.linalg.norm(target.position - origin))
        if not (self._bounds is not None and distance <= reach):
            return
        names = self.robot.joint_names
        at = self._at_limits(best.q)
        joints = ", ".join(f"'{names[i]}'" for i in at) or "none"
        raise JointLimitError(
            f"no start posture inside the joint ranges reaches the first target "
            f"{np.round(target.position, 4).tolist()} m: the single-pose solver's "
            f"best residual within the ranges is {best.position_error:.2e} m "
            f"(joints on a limit there: {joints})", t, best, names[at[0]] if at else None)

    def _raise_unreachable(self, q_star, proj, target, W_inv, t, iterations, start,
                           held: list[int]) -> None:
        """Raise why the projection failed: the ranges (:class:`JointLimitError`: the
        projection without them reaches the target, the single-pose solver within them
        does not), a singularity (:class:`SingularityError`: the solver reaches it; the
        message gives the smallest singular value of J and the manipulability at the
        current posture) or the target itself (:class:`ProjectionError`: the solver does
        not reach it from the current posture either; a projection that stops at the
        rounding floor, reaching nothing, says that the tolerance is below it). A projection
        that reaches the target only beyond the ranges is no floor: the solver is asked."""
        free = proj if not (self._bounds is not None or held) else project_coordinates(
            self.robot, q_star, target, W_inv, self._tol, iterations, None, False, self.rows,
            self._threshold, self._damping)
        names = self.robot.joint_names
        if held and free.converged:
            joints = ", ".join(f"'{names[i]}'" for i in held)
            where = ("no start posture inside the joint ranges reaches the first target"
                     if start else f"at t = {t:.4f} s the joints left free cannot reach "
                     "the target")
            raise JointLimitError(
                f"{where}: joint{'s' if len(held) > 1 else ''} {joints} held at "
                f"{'their limits' if len(held) > 1 else 'its limit'} (residual "
                f"{proj.residual:.2e}; without the ranges it would reach it)", t, proj,
                names[held[0]])
        point = np.round(target.position, 4).tolist()
        stuck = proj if free.converged else free  # the projection that did not converge
        failed = f"residual {stuck.residual:.2e} after {stuck.iterations} iterations"
        if not free.converged and free.residual <= ROUNDING_MARGIN * self._tol:
            raise ProjectionError(  # the tolerance below the rounding floor, not the target
                f"coordinate projection did not converge at t = {t:.4f} s ({failed}): the "
                f"tolerance {self._tol:.1e} is below what float64 keeps there", t, free)
        seed = q_star if start or self._q is None else self._q  # the current posture
        solution = self.solve_single(seed, target)
        if solution.success:
            sigma, w = self.singular_values(seed)
            distance = float(np.max(np.abs(solution.q - seed)))
            where = "the start point" if start else f"at t = {t:.4f} s the target"
            raise SingularityError(
                f"{where} {point} m is within reach (the single-pose solver reaches it "
                f"{distance:.3g} rad away) but the coordinate projection did not converge "
                f"({failed}) near a singularity: smallest singular value of J {sigma:.2e}, "
                f"manipulability {w:.2e}", t, stuck, sigma, w)
        solver = (f"the single-pose solver does not reach it either (residual "
                  f"{solution.position_error:.2e})")
        outside = (self._at_limits(free.q) if free.converged and self._bounds is not None
                   else [])
        if outside:  # reached only beyond the ranges
            joints = ", ".join(f"'{names[i]}'" for i in outside)
            raise JointLimitError(
                f"at t = {t:.4f} s the target {point} m is reached only with joint"
                f"{'s' if len(outside) > 1 else ''} {joints} beyond the range ({failed} "
                f"within the ranges; {solver} within them)", t, proj, names[outside[0]])
        if start:
            raise ProjectionError(
                f"the start point {point} m is out of reach from the given posture "
                f"({failed}; {solver})", t, free)
        raise ProjectionError(
            f"coordinate projection did not converge at t = {t:.4f} s ({failed}): the "
            f"target {point} m is out of reach ({solver})", t, free)

    def pair_below_margin(self, q: np.ndarray, slack: float = 0.0):
        """The nearest held collision pair at the posture ``q`` [rad] if it is nearer than
        the margin plus ``slack`` [m]: ``((link, link or object), distance [m], margin
        [m])``, else ``None`` (and ``None`` when the step holds no pairs)."""
        c = self._collision
        if c is None:
            return None
        near = c.near(np.array(q, dtype=float))
        if not len(near.distance):
            return None
        i = int(np.argmin(near.distance))
        if not near.distance[i] < c.margin + slack:
            return None
        return near.labels[i], float(near.distance[i]), c.margin

    def singular_values(self, q: np.ndarray) -> tuple[float, float]:
        """The smallest singular value of the task Jacobian at ``q`` [rad] (in m/rad for
        its position rows) and the manipulability :math:`\\sqrt{\\det J J^T}` there."""
        J = self.robot.kinematics(q).jacobian[:self.rows]
        sigma = np.linalg.svd(J, compute_uv=False)
        return float(sigma[-1]), float(np.prod(sigma))

    def _leave_singularity(self, proj: CoordinateProjection, target: Target,
                           iterations: int, t: float) -> CoordinateProjection:
        """A start posture off the singularity: when the smallest singular value of J at
        the start projection is below ``singular_threshold``, a few deterministic moves
        in the null space (and along J's weakest directions), each projected back onto
        the first target (14), keeping the one with the largest smallest singular value,
        until it is :data:`LEAVE_FACTOR` times the threshold or no move improves it.

        Raises:
            SingularityError: when no such move leaves the singularity (the first target
                is then where every nearby posture that reaches it is singular, e.g. at
                the edge of the workspace, the arm stretched).
        """
        threshold, rows = self._threshold, self.rows
        sigma = np.linalg.svd(proj.state.jacobian[:rows], compute_uv=False)[-1]
        if sigma >= threshold or threshold <= 0.0:
            return proj
        start_sigma, best = sigma, proj
        for _ in range(LEAVE_ROUNDS):
            _, singular, Vt = np.linalg.svd(best.state.jacobian[:rows])
            weak = [k for k in range(len(Vt)) if k >= rows or singular[k] < threshold]
            found = None
            for k in weak:
                for sign in (1.0, -1.0):
                    trial = self._project(best.q + sign * LEAVE_STEP * Vt[k], target, None,
                                          iterations, None)
                    if not trial.converged:
                        continue
                    s = np.linalg.svd(trial.state.jacobian[:rows], compute_uv=False)[-1]
                    if s > sigma:
                        sigma, found = s, trial
            if found is None:
                break
            best = found
            if sigma >= LEAVE_FACTOR * threshold:
                break
        if sigma >= threshold:
            if best.state is not self.robot.current:  # the data holds the kept posture
                self.robot.complete(best.state, self._hessian)
            return best
        w = float(np.prod(np.linalg.svd(proj.state.jacobian[:rows], compute_uv=False)))
        why = (f"the arm has {self._n} joints for a task of {rows} rows: its Jacobian is "
               "singular at every posture" if self._n < rows else
               f"no posture near it that reaches the first target "
               f"{np.round(target.position, 4).tolist()} m is less so (the target is at the "
               "edge of the workspace from there): start from another posture")
        raise SingularityError(
            f"the start posture is singular (smallest singular value of J "
            f"{start_sigma:.2e}, manipulability {w:.2e}) and {why}", t, proj,
            float(start_sigma), w)

    def solve_single(self, seed: np.ndarray, target: Target):
        """The single-pose solver (:func:`projik.solve.ik.solve_ik`) on ``target`` from
        ``seed`` [rad], to the tracker's tolerance, the solution nearest to the seed: the
        check behind every ``unreachable`` stop (the target is out of reach only when
        this fails too). Deterministic: an iteration budget
        (:data:`START_SOLVER_ITERATIONS`), not a time budget, and a fixed random state."""
        goal = target if self.rows == 6 else Target(target.position)
        return solve_ik(self.robot, goal, seed, position_tolerance=self._tol,
                        orientation_tolerance=self._tol, timeout=None,
                        max_iterations=START_SOLVER_ITERATIONS, objective="seed",
                        random_state=0)

    def _start_from_solver(self, q0: np.ndarray, target: Target,
                           iterations: int):
        """A start posture inside the joint ranges when the projection of ``q0`` finds
        none: the single-pose solver (:func:`projik.solve.ik.solve_ik`) from ``q0``, the solution
        nearest to it, then the projection of that solution (to the tracker's tolerance,
        with the state it needs). Deterministic (an iteration budget, not a time budget).
        Returns ``(projection or None, the solver's solution)``."""
        solution = self.solve_single(q0, target)
        if not solution.success:
            return None, solution
        proj = self._project(solution.q, target, None, iterations, None)
        return (proj if proj.converged else None), solution

    # -------------------------------------------------------------------- law
    def _evaluate(self, proj: CoordinateProjection, target: Target,
                  qdot_star: np.ndarray | None, t: float, h: float, start: bool,
                  held: tuple[int, ...], hold: list[int] | None = None) -> StepResult:
        """The law at the projection's state, weighted by :math:`W = I` or :math:`M` (13):
        velocity (6), or the velocity projection (16) of ``qdot*`` (always at the start)
        then the acceleration law (8); the record of the step. ``hold``: joints kept at
        rest (active rows of the pseudo-inverse, :class:`~projik.solve.pinv.ActiveSet`)."""
        robot, objective, rows = self.robot, self.objective, self.rows
        state, q = proj.state, proj.q
        if robot.current is not state:  # a fallback kept an earlier try than the data holds
            robot.complete(state)
        J = state.jacobian if rows == 6 else state.jacobian[:3]
        active = FREE if hold is None else ActiveSet(tuple(hold))
        if self._mass:  # the objective and the clearance read Pinocchio's data before M^-1
            phi, z0 = objective.evaluate(robot, state, self._alpha)
            clearance = self._clearance(state, phi) if self._clearance_from else math.nan
            W_inv = robot.inverse_mass_matrix(state)
            pinv = WeightedPseudoInverse(J, W_inv, self._threshold, self._damping, active)
        else:
            W_inv = None
            pinv = WeightedPseudoInverse(J, None, self._threshold, self._damping, active)
            phi, z0 = (objective.evaluate(robot, state, self._alpha, pinv)
                       if self._reuse_pinv and hold is None
                       else objective.evaluate(robot, state, self._alpha))
            clearance = self._clearance(state, phi) if self._clearance_from else math.nan
        xdot = target._v3 if rows == 3 else target.velocity
        plain = self._plain
        if plain is True or (plain is not False and proj.converged):  # no call more
            qdot, qddot, scale, saturated = velocity_law(pinv, xdot, z0), None, 1.0, ()
            if plain is not True and not plain.velocity(
                    qdot, None if start else self._qdot, h, q):  # the guard of the limits
                qdot, scale, saturated = self._held_speed(J, W_inv, xdot, z0, q, h, start,
                                                          hold, qdot)
        else:
            qdot, qddot, scale, saturated = self._law(
                pinv, J, W_inv, state, q, target, xdot if proj.converged else None, z0,
                qdot_star, h, start, hold, proj)
        if held and hold is None:  # keep at rest the held joints the law moves further out
            pushing = self._pushing(q, qdot, qddot, held)
            if pushing:
                return self._evaluate(proj, target, qdot_star, t, h, start, held, pushing)
        if self._collision is not None:  # the velocity damper, inside the limits held
            qdot, qddot, scale, saturated = self._damp(
                q, J, W_inv, hold, qdot, qddot, (scale, saturated, start, h))
        # an inf or a NaN in the motion: refused (the guard's norm tests passed: finite)
        if self._guard is None or self._guard.finite is not (qdot if qddot is None else qddot):
            if not math.isfinite(_fast.dnrm2(qdot) + (qddot is not None and _fast.dnrm2(qddot))):
                raise DivergenceError(f"the law's joint motion is not finite at t = {t:.4f} s", t)
        self._held = () if hold is None else tuple(hold)
        self._qddot = qddot
        self._W_inv = W_inv  # the metric of the next step's projection: W at its start
        previous = None if start else self._qdot
        self._t, self._q, self._qdot = t, q, qdot
        return tuple.__new__(StepResult, (
            t, q, qdot, qddot, target.position, xdot if scale == 1.0 else scale * xdot,
            state.placement, state.jacobian, proj.iterations, pinv.singular, phi,
            clearance, held, proj.error, previous, h, scale, saturated))

    def _law(self, pinv, J, W_inv, state, q, target, xdot, z0, qdot_star, h, start, hold,
             proj):
        """The law's motion ``(qdot, qddot, scale, saturated)`` (velocity (6), or the
        velocity projection (16) and the acceleration law (8)), inside the speed and
        acceleration limits when they are held (:mod:`projik.solve.saturation`).
        ``xdot`` ``None``: the projection did not reach the target (the speed limits
        stopped it, :meth:`_within_speed`); the task velocity then also carries the rest
        of the error over the next step."""
        guard, rows = self._guard, self.rows
        previous = None if start else self._qdot
        h_next = h if h > 0.0 else self.config.dt
        if xdot is None:
            xdot = target._v3 if rows == 3 else target.velocity
            xdot = xdot + self._approach(pinv, np.array(proj.error), h_next)
        scale, saturated = 1.0, ()
        if not self._acceleration:
            qdot = velocity_law(pinv, xdot, z0)
            if guard is not None and not guard.velocity(qdot, previous, h, q):
                qdot, scale, saturated = self._held_speed(J, W_inv, xdot, z0, q, h, start,
                                                          hold, qdot)
            return qdot, None, scale, saturated
        if self._velocity or start:
            qdot = projected_velocity(pinv, qdot_star, xdot)
            if guard is not None and not guard.velocity(qdot, previous, h, q):
                qdot, scale, saturated = self._saturate(
                    J, W_inv, xdot, qdot_star,
                    guard.limits.velocity_box(q, previous, h, h_next), hold, qdot, True,
                    previous)
        else:
            qdot = qdot_star
        jdot_qdot = self.robot.jdot_qdot(state, qdot, rows)
        z0 = _fast.daxpy(qdot, z0, self._n, -self._kd)  # z0 = alpha dphi/dq - kd qdot
        xddot = target._a3 if rows == 3 else target.acceleration
        if scale != 1.0:
            xddot = (scale * scale) * xddot
        qddot = acceleration_law(pinv, xddot, jdot_qdot, z0)
        if guard is not None and not guard.acceleration(qddot, qdot, h_next, q):
            # the velocity the law leads to over the next step, saturated as at the
            # velocity level (speed, change of speed, braking), its task the target's
            # velocity then; the acceleration is the change to it
            wanted = _fast.daxpy(qddot, qdot.copy(), self._n, h_next)
            nominal = (target._v3 if rows == 3 else target.velocity) + h_next * xddot
            reached, _, more = self._saturate(
                J, W_inv, nominal, wanted,
                guard.limits.velocity_box(q, qdot, h_next, h_next, PLAN_SHARE), hold,
                wanted, True, qdot)
            qddot = (reached - qdot) / h_next
            saturated = tuple(sorted(set(saturated) | set(more)))
        return qdot, qddot, scale, saturated

    def _held_speed(self, J, W_inv, xdot, z0, q, h, start, hold, qdot):
        """``(qdot, scale, saturated)``: the velocity law's ``qdot`` [rad/s] at ``q``,
        or, when it leaves the box of the limits, the saturation in the null space of its
        task ``xdot`` (the objective's ``z0`` optional) inside that box."""
        previous = None if start else self._qdot
        box = self._guard.limits.velocity_box(q, previous, h, h if h > 0.0 else self.config.dt)
        return self._saturate(J, W_inv, xdot,
                              None if isinstance(self.objective, NoObjective) else z0, box,
                              hold, qdot, True, previous)

    def _approach(self, pinv, error: np.ndarray, h: float) -> np.ndarray:
        r"""The task velocity that closes ``error`` (a target not reached, [m] and [rad])
        as fast as the acceleration limits allow it to stop on the target: along the
        joint motion :math:`d = J_W^+ e`, the path parameter's acceleration is at most
        :math:`\min_i a_i / |d_i|`, so the speed towards the target is that of a braking
        from the remaining distance, :math:`\sqrt{2 \ddot\sigma}` (with a margin for
        the steps), and :math:`e / h` once that reaches it within one step."""
        d = np.abs(pinv.apply(error))
        a = self._guard.limits.acceleration
        with np.errstate(divide="ignore"):
            sigma_ddot = float(np.min(np.where(d > 0.0, a / d, np.inf)))
        rate = min(1.0 / h, APPROACH_MARGIN * math.sqrt(2.0 * sigma_ddot))
        return rate * error

    def _saturate(self, J, W_inv, y, z, box, hold, u, optional_z, previous=None):
        """``(u, scale, saturated)``: ``u`` itself when it is inside ``box`` (the guard's
        false alarm), else the saturation in the null space
        (:func:`~projik.solve.saturation.saturate`)."""
        lo, hi = box
        if bool(np.all(u >= lo)) and bool(np.all(u <= hi)):
            return u, 1.0, ()
        sat = saturate(J, W_inv, y, z, lo, hi, tuple(hold or ()), self._threshold,
                       self._damping, optional_z, previous)
        return sat.u, sat.scale, sat.saturated

    def _clearance(self, state: KinematicState, phi: float) -> float:
        """The distance to the nearest obstacle [m] at ``state`` (``phi`` itself for the
        obstacle objective), when there are obstacles."""
        if self._clearance_from == "phi":
            return phi
        return self._clearance_from.closest(self.robot, state).distance

    # ------------------------------------------------------------ collisions
    def _keep_clear(self, q_star, proj, target, W_inv, t, held,
                    iterations: int | None = None, box=None) -> CoordinateProjection:
        """The projection itself when it keeps every collision pair at the margin; else
        the pairs below it held (active distance rows, at the margin) and the projection
        done again from a :math:`q^*` moved onto their margin
        (:meth:`~projik.solve.clearance.Clearance.shift`), with the held joints at rest,
        until no pair is below it. ``box`` (lower, upper) [rad]: with the speed limits
        held, the postures they allow over the step
        (:meth:`~projik.solve.saturation.MotionLimits.motion_box`), which the projection
        then keeps; one that stops on the box short of the target is kept (the law
        carries the rest over the next steps, as :meth:`_within_speed`).

        Raises:
            CollisionError: when no such projection reaches the target (the path itself
                goes below the margin).
        """
        c, n = self._collision, self._n
        near = c.near(proj.q)
        below = c.below(near)
        if not below:
            return proj
        worst = min(below, key=lambda i: near.distance[i])
        reason = (near.labels[worst], float(near.distance[worst]))
        free = ActiveSet(tuple(held)).metric(W_inv, n) if held else W_inv
        goals = {near.keys[i]: c.margin + HOLD_ABOVE for i in below}  # [m]
        for _ in range(HOLD_ROUNDS):
            active = c.select(near, goals)
            try:
                q_fixed = c.shift(q_star, near, active,
                                  [goals[near.keys[i]] for i in active], free)
                metric = ActiveSet(tuple(held), near.rows[active]).metric(W_inv, n)
            except np.linalg.LinAlgError:
                break
            proj = self._project(q_fixed if box is None else clip(q_fixed, *box), target,
                                 metric, iterations or self._max_iterations, None, box)
            if not proj.converged and box is None:
                break
            near = c.near(proj.q)
            below = c.below(near)
            if not below:
                return proj
            for i in below:  # aim higher by twice what the linearisation missed
                key = near.keys[i]
                goals[key] = goals.get(key, c.margin + HOLD_ABOVE) + 2.0 * (
                    c.margin - float(near.distance[i])) * (key in goals)
        (first, second), d = reason
        raise CollisionError(
            f"at t = {t:.4f} s the path brings '{first}' and '{second}' to {d:.5f} m, "
            f"below the margin of {c.margin:g} m, and the coordinate projection that holds "
            f"them at the margin does not reach the target"
            f"{'' if box is None else ' within the joint speed and acceleration limits'}",
            t, proj, first, second, d,
            c.margin)

    def _damp(self, q, J, W_inv, hold, qdot, qddot, law=(1.0, (), True, 0.0)):
        """``(qdot, qddot, scale, saturated)``: the law's motion moved, where it breaks
        the velocity damper (or, at the acceleration level, its second-order form), to the
        nearest motion in the law's metric that keeps its task part
        (:mod:`projik.solve.clearance`). With the speed limits held, a corrected motion
        that leaves their box is saturated again with the damper's rows held
        (:meth:`~projik.solve.clearance.Clearance.within`), the task scaled where both
        cannot hold it in full (where not even a stopped task lets both hold, the limits
        win: the margin is still held by :meth:`_keep_clear`). ``law``: the law's
        ``(scale, saturated, start, h)``."""
        scale, saturated, start, h = law
        c = self._collision
        near = c.near(q)
        if not len(near.keys):
            return qdot, qddot, scale, saturated
        metric = ActiveSet(tuple(hold)).metric(W_inv, self._n) if hold else W_inv
        guard, previous = self._guard, None if start else self._qdot
        if guard is not None:  # the motion corrected here is tested again for finiteness
            guard.finite = None
        h_next = h if h > 0.0 else self.config.dt
        bounds = c.rate_bounds(near)
        qdot, active = c.correct(qdot, J, metric, near.rows, bounds, self._threshold,
                                 self._damping)
        if active and guard is not None and not guard.velocity(qdot, previous, h, q):
            fit = c.within(qdot, J, W_inv, hold, near.rows, bounds, active,
                           guard.limits.velocity_box(q, previous, h, h_next), previous,
                           self._threshold, self._damping)
            qdot, scale = fit.u, scale * fit.scale
            saturated = tuple(sorted(set(saturated) | set(fit.saturated)))
        if qddot is not None:
            bounds = c.acceleration_bounds(near, qdot)
            qddot, active = c.correct(qddot, J, metric, near.rows, bounds,
                                      self._threshold, self._damping)
            if active and guard is not None and not guard.acceleration(qddot, qdot,
                                                                        h_next, q):
                lo, hi = guard.limits.velocity_box(q, qdot, h_next, h_next, PLAN_SHARE)
                fit = c.within(qddot, J, W_inv, hold, near.rows, bounds, active,
                               ((lo - qdot) / h_next, (hi - qdot) / h_next), None,
                               self._threshold, self._damping)
                qddot = fit.u
                saturated = tuple(sorted(set(saturated) | set(fit.saturated)))
        return qdot, qddot, scale, saturated

    def _pushing(self, q: np.ndarray, qdot: np.ndarray, qddot: np.ndarray | None,
                 held: tuple[int, ...]) -> list[int]:
        """The joints of ``held`` on a limit that ``qdot`` (or, at rest, ``qddot``) moves
        further out."""
        q_list, (lower, upper) = q.tolist(), self._range

        def outward(i: int, rate: float) -> bool:
            return ((rate > 0.0 and q_list[i] >= upper[i])
                    or (rate < 0.0 and q_list[i] <= lower[i]))

        v = qdot.tolist()
        a = qddot.tolist() if qddot is not None else [0.0] * len(v)
        return [i for i in held if outward(i, v[i]) or (v[i] == 0.0 and outward(i, a[i]))]


def _checked_dt(dt) -> float:
    """``dt`` [s] as a float within [MIN_DT, MAX_DT]; :class:`InvalidParameter` otherwise."""
    if isinstance(dt, (bool, np.bool_)) or not isinstance(dt, numbers.Real):
        raise InvalidParameter(f"dt must be a positive number [s], got {dt!r} "
                               f"({type(dt).__name__})")
    value = float(dt)
    if not MIN_DT <= value <= MAX_DT:
        raise InvalidParameter(f"dt must be positive [s], from {MIN_DT:g} to {MAX_DT:g}, "
                               f"got {dt!r}")
    return value


def _checked_start_time(t, max_iterations) -> tuple[float, int]:
    """:meth:`ProjectedIK.reset`'s ``t`` [s] as a finite float and ``max_iterations`` as a
    non-negative int; :class:`InvalidParameter` otherwise."""
    if isinstance(t, (bool, np.bool_)) or not isinstance(t, numbers.Real) or \
            not math.isfinite(t):
        raise InvalidParameter(f"t must be a finite number [s], got {t!r}")
    if isinstance(max_iterations, (bool, np.bool_)) or not isinstance(
            max_iterations, (int, np.integer)) or max_iterations < 0:
        raise InvalidParameter(f"max_iterations must be a non-negative integer, got "
                               f"{max_iterations!r}")
    return float(t), int(max_iterations)


def _reach_bound(robot: Robot) -> tuple[np.ndarray, float]:
    """The first joint's origin [m] and an upper bound of the distance from it to the
    tool [m] (``inf`` with a prismatic joint)."""
    import pinocchio as pin

    model, data = robot.model, robot.model.createData()
    pin.framesForwardKinematics(model, data, robot.nominal)
    origins = [data.oMi[j].translation.copy() for j in range(1, model.njoints)]
    origins.append(data.oMf[robot.ee_frame_id].translation.copy())
    if any(model.joints[j].shortname().startswith("JointModelP")
           for j in range(1, model.njoints)):
        return origins[0], math.inf
    return origins[0], float(sum(np.linalg.norm(b - a)
                                 for a, b in zip(origins, origins[1:], strict=False)))


__all__ = ["LEVELS", "LIMITS", "MAX_DT", "MIN_DT", "PROJECTIONS", "WEIGHTS", "ProjectedIK",
           "StepResult", "TrackingConfig"]
