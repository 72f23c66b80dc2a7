"""Position-level inverse kinematics: one configuration for one pose, from any seed.

:func:`solve_ik` answers "which joint angles put the tool here?". It is a damped
Gauss-Newton (Levenberg-Marquardt) iteration on the task error, the same Newton iteration
onto :math:`f(q) = x` as the coordinate projection (14), made global:

- **Error**: position :math:`p_d - p(q)` [m] and, for a pose, the world-frame rotation
  vector :math:`\\log(R_d R(q)^T)` [rad] (written out on Python floats, see
  :func:`projik._fast.rotation_log_floats`), against the world-aligned frame Jacobian (one
  ``pinocchio.computeFrameJacobian`` pass gives the Jacobian and the placement).
- **Step**: :math:`\\Delta q = J^T (J J^T + \\lambda W^{-1})^{-1} e`, the minimizer of
  :math:`\\lVert J \\Delta q - e \\rVert_W^2 + \\lambda \\lVert \\Delta q \\rVert^2` with
  :math:`W = \\mathrm{diag}(1, 1, 1, w^2, w^2, w^2)`, :math:`w` = 0.3 m/rad, and
  :math:`\\lambda = \\mu E + \\lambda_0`, :math:`E = \\tfrac12 e^T W e`. A step that lowers
  :math:`E` is taken and :math:`\\mu` halves; one that does not is refused and :math:`\\mu`
  quadruples, so the iteration damps itself near singular postures and becomes an undamped
  Newton iteration (quadratic convergence down to ~1e-15) near a solution. On a robot
  with unbounded joints the step's norm is capped at 1 rad (the limits bound the others).
- **Joint limits**: a step that would leave the limits puts the offending joints on their
  limits and solves again for the others (an active set), so a returned ``q`` is always
  inside the limits. Joints whose limits are infinite (or beyond :data:`UNBOUNDED`) are
  unbounded.
- **Starts and restarts**: each solver keeps a table of 40000 configurations drawn within
  the limits and their poses, grouped into clusters of nearby poses (k-means) so that the
  nearest stored poses to a target are found in two small products (see :class:`_Index`).
  For a pose target the nearness gets a bonus of up to 0.05 m^2 for the more manipulable
  stored configurations and up to 0.02 m^2 for those farther inside the joint ranges
  (their attempts fail less often, and stop fewer joints on a limit). The first attempt
  starts from the seed, or from the best stored configuration when it is nearer the
  target than the seed (``warm_start=True``, the default; the seed counts with the largest
  bonus, so a seed at least as near as every stored pose is always tried first). An
  attempt that stops making progress (from its third iteration on, an iteration that
  leaves its error :math:`E` above 0.6 times the previous one, or after 40 iterations)
  gives way to the next: from the following best stored configurations (100 of them),
  then from configurations drawn uniformly within the limits (``[-pi, pi]`` for an
  unbounded joint) from ``random_state``, until the time or iteration budget is spent. A
  solve is therefore deterministic for a given random state (bit for bit when no timeout
  cuts it short).
- **Collisions** (optional, ``collisions=``): with self-collision and scene pairs, a
  converged attempt counts only when every pair is at least ``clearance`` apart
  (:meth:`~projik.model.collision.CollisionPairs.clear`); otherwise the search goes on from
  the next start, and a solve whose every solution collided ends ``"in collision"``.
- **Closed form** (5- and 6-joint arms that have one, with the optional ``analytic``
  extra; :mod:`projik.solve.closedform`): for a pose target with ``warm_start``, the first
  attempts start from the closed-form solutions, the one nearest the seed first, before
  the stored configurations; the iteration checks and polishes them.
- **Null-space objective** (optional, redundant arms): once a solution is found, steps of
  :math:`(I - J^+ J) z` along the gradient of an objective (eq. 9-12, or "stay close to the
  seed"), each projected back onto :math:`f(q) = x` by the same Newton iteration, improve it
  while the budget lasts; the returned solution always satisfies the tolerances.

The solver is in three modules: this one (:class:`IKSolver`, :func:`solve_ik`: the loop over
starts and the result), :mod:`projik.solve.starts` (what a solve reads of a robot, and the
table of stored starts) and :mod:`projik.solve.attempt` (one attempt from one start, and the
null-space improvement).

A solver is not thread-safe: it writes the robot's Pinocchio data.
"""

from __future__ import annotations

import math
import os
import time
import weakref
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from .. import _fast
from ..errors import DimensionError, InvalidParameter
from ..model.collision import CollisionPairs, CollisionSpec
from ..model.robot import Robot
from ..paths.targets import POSITION_BOUND, Target, check_rotation_floats, real_array
from .attempt import attempt, improve, objective_function
from .starts import UNBOUNDED, chain_of

#: Default position tolerance [m] and orientation tolerance [rad].
POSITION_TOLERANCE = 1e-12
ORIENTATION_TOLERANCE = 1e-12
#: Default time budget of one solve [s].
TIMEOUT = 0.02
#: Default clearance [m] every collision pair keeps in a solution.
CLEARANCE = 0.01
#: Names accepted for ``objective`` besides a :class:`~projik.solve.objectives.Objective`.
OBJECTIVE_NAMES = ("seed",)

_TABLE_RESTARTS = 100  # restarts from the table before random ones
_OBJECTIVE_ITERATIONS = 20  # null-space steps after the first solution


# Not frozen: a frozen dataclass sets each field through object.__setattr__, a noticeable
# share of a typical solve.
@dataclass(slots=True, eq=False)
class IKSolution:
    """The outcome of :func:`solve_ik`, a plain record.

    Attributes:
        q: The configuration [rad] (the best one found when ``success`` is false), always
            within the joint limits.
        success: Whether ``q`` meets both tolerances.
        position_error: :math:`\\lVert p_d - p(q) \\rVert` [m].
        orientation_error: Rotation angle of :math:`R_d R(q)^T` [rad]; ``None`` for a
            position target.
        iterations: Gauss-Newton iterations, all attempts and the objective phase included.
        restarts: Attempts started from a random configuration.
        time_s: Wall time of the solve [s].
        message: What happened, in words.
        status: ``"solved"``; ``"not solved"`` (a budget ran out before any solution);
            ``"in collision"`` (with collision pairs: every solution found came closer than
            the clearance; ``q`` is the one whose closest pair is farthest apart).
        distance: With collision pairs, the smallest signed distance [m] over the pairs at
            ``q`` (negative: a penetration depth); ``None`` without pairs.
        pair: The two names of that closest pair (robot link, then the other link or the
            scene object); ``None`` without pairs.
    """

    q: np.ndarray
    success: bool
    position_error: float
    orientation_error: float | None
    iterations: int
    restarts: int
    time_s: float
    message: str
    status: str = "solved"
    distance: float | None = None
    pair: tuple[str, str] | None = None


def _se3_matrix(target: pin.SE3) -> np.ndarray:
    """The homogeneous matrix of a placement (one copy), checked (see
    :func:`check_homogeneous`)."""
    H = target.homogeneous
    check_homogeneous(H, "target placement")
    return H


def check_homogeneous(H: np.ndarray, name: str = "target") -> None:
    """Check a (4, 4) float matrix to be a placement as a :class:`Target` is: finite, last
    row exactly ``[0, 0, 0, 1]``, translation components within
    :data:`~projik.paths.targets.POSITION_BOUND` [m], and a proper rotation (see
    :func:`~projik.paths.targets.as_rotation`); :class:`InvalidParameter` otherwise."""
    h = H.ravel().tolist()
    if not all(map(math.isfinite, h)):
        raise InvalidParameter(f"{name} must be finite, got {np.round(H, 6).tolist()}")
    if h[12:] != [0.0, 0.0, 0.0, 1.0]:
        raise InvalidParameter(f"{name} is not a homogeneous matrix: its last row must be "
                               f"[0, 0, 0, 1], got {h[12:]}")
    if max(abs(h[3]), abs(h[7]), abs(h[11])) > POSITION_BOUND:
        raise InvalidParameter(f"{name}'s position must be at most {POSITION_BOUND:g} [m] "
                               f"in magnitude, got {[h[3], h[7], h[11]]}")
    check_rotation_floats(h[0:3] + h[4:7] + h[8:11], f"{name}'s rotation")


def pose_arrays(target) -> tuple[np.ndarray, np.ndarray | None]:
    """(position (3,), rotation (3, 3) or None) of a Target, an SE3, a (4, 4) homogeneous
    matrix or a 3-vector, checked as a :class:`Target` is (a placement also by
    :func:`check_homogeneous`); :class:`InvalidParameter` otherwise."""
    if isinstance(target, Target):
        return target.position, target.rotation
    if isinstance(target, pin.SE3):
        H = _se3_matrix(target)  # position and rotation are views of it
        return H[:3, 3], H[:3, :3]
    expected = ("a projik Target, a pinocchio.SE3, a (4, 4) homogeneous matrix or a "
                "position (3,) [m]")
    arr = real_array(target, "target", expected)
    if arr.shape == (4, 4):
        check_homogeneous(arr)
        return arr[:3, 3].copy(), arr[:3, :3].copy()
    if arr.shape == (3,):
        return Target(arr).position, None
    raise InvalidParameter(f"target must be {expected}; got shape {arr.shape}")


def check_random_state(value, name: str = "random_state"):
    """``value`` if numpy can seed restarts with it: ``None``, a non-negative integer, a
    non-empty sequence of them, or a ``numpy.random`` Generator, BitGenerator or
    SeedSequence; :class:`InvalidParameter` otherwise (a negative or a float seed, a
    string, a boolean)."""
    if value is None or isinstance(value, (np.random.Generator, np.random.BitGenerator,
                                           np.random.SeedSequence)):
        return value
    ints = value if isinstance(value, (tuple, list)) and value else (value,)
    for v in ints:
        if isinstance(v, (bool, np.bool_)) or not isinstance(v, (int, np.integer)) or v < 0:
            raise InvalidParameter(f"{name} must be None, a non-negative integer or a "
                                   f"numpy.random.Generator, got {value!r}")
    return value


_PAIRS_BUILT: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def collision_pairs_of(robot: Robot, collisions) -> CollisionPairs | None:
    """The pairs a solver of ``robot`` checks: ``collisions`` itself (a
    :class:`~projik.model.collision.CollisionPairs`, or ``None``; pairs without any pair
    count as ``None``), or the pairs of a :class:`~projik.model.collision.CollisionSpec`,
    built once per robot and spec (and again when its scene file changes).

    Raises:
        InvalidParameter: ``collisions`` of another type.
        ProjikError: a scene or SRDF that cannot be read.
    """
    if collisions is None or isinstance(collisions, CollisionPairs):
        return collisions if collisions is not None and len(collisions) else None
    if not isinstance(collisions, CollisionSpec):
        raise InvalidParameter("collisions must be None, CollisionPairs or a CollisionSpec "
                               f"(projik.model.collision), got {collisions!r}")
    scene = collisions.scene
    stamp = None
    if isinstance(scene, (str, os.PathLike)) and os.path.isfile(scene):
        st = os.stat(scene)
        stamp = (st.st_mtime_ns, st.st_size)
    built = _PAIRS_BUILT.setdefault(robot, {})
    key = (collisions, stamp)
    if key not in built:
        pairs = collisions.pairs(robot)
        built[key] = pairs if pairs is not None and len(pairs) else None
    return built[key]


def _clearance(value) -> float:
    if isinstance(value, (bool, np.bool_)):
        raise InvalidParameter(f"clearance must be a distance [m], got {value!r}")
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise InvalidParameter(f"clearance must be a distance [m], got {value!r}") from None
    if not (v >= 0.0 and math.isfinite(v)):
        raise InvalidParameter(f"clearance must be a finite distance >= 0 [m], got {value!r}")
    return v


def _positive(value, name: str, unit: str, allow_none: bool = False):
    if value is None and allow_none:
        return None
    if isinstance(value, (bool, np.bool_)):
        raise InvalidParameter(f"{name} must be a positive number {unit}, got {value!r}")
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise InvalidParameter(f"{name} must be a positive number {unit}, got "
                               f"{value!r}") from None
    if not (v > 0.0 and math.isfinite(v)):
        raise InvalidParameter(f"{name} must be a positive finite number {unit}, got {value!r}")
    return v


class IKSolver:
    """Damped Gauss-Newton IK with joint limits, random restarts and an optional
    null-space objective, for one robot (see the module docstring for the method).

    Args:
        robot: The robot; its end-effector frame is the one that is placed.
        position_tolerance: Largest accepted :math:`\\lVert p_d - p(q) \\rVert` [m].
        orientation_tolerance: Largest accepted rotation angle of :math:`R_d R(q)^T` [rad].
        timeout: Time budget of one solve [s]; ``None`` for no time limit (then
            ``max_iterations`` or ``max_restarts`` must bound the solve).
        max_iterations: Budget of Gauss-Newton iterations of one solve, or ``None``.
        max_restarts: Largest number of random restarts, or ``None``.
        objective: ``None``; ``"seed"`` (among the solutions, stay close to the seed: the
            objective :math:`-\\tfrac12 \\lVert q - q_{seed} \\rVert^2`); or a
            :class:`~projik.solve.objectives.Objective` to increase (eq. 10-12) in the null space
            of the task once a solution is found. Only a redundant task has a null space.
        objective_iterations: Null-space steps of the objective phase.
        warm_start: Start from the stored configuration whose pose is nearest the target
            when it is nearer than the seed's, and restart from the next nearest ones before
            random ones (a table of 40000 configurations per robot, made on first use, about
            0.4-0.5 s). ``False``: the seed, then random restarts only. With
            ``objective="seed"`` the first attempt always starts from the seed.
        collisions: ``None`` (no collision check: the cost of a solve is unchanged), a
            :class:`~projik.model.collision.CollisionPairs` (self and scene pairs, e.g.
            merged by :func:`~projik.model.collision.merge_pairs`) or a
            :class:`~projik.model.collision.CollisionSpec` (its pairs built here, once per
            robot and spec). A solution then counts only when every pair is at least
            ``clearance`` apart: a converged attempt closer than that gives way to the next
            start, as a failed one does, until the budget is spent.
        clearance: The margin [m] of every pair (default 0.01).

    Raises:
        InvalidParameter: for a non-positive tolerance or budget, an unknown objective, no
            budget at all, a non-finite or negative clearance, or ``collisions`` of another
            type.
        ProjikError: a :class:`~projik.model.collision.CollisionSpec` whose scene or SRDF
            cannot be read.

    Attributes:
        chain: The robot's :class:`~projik.solve.starts.Chain` (shared by the solvers of one
            robot; its :meth:`~projik.solve.starts.Chain.starts` is the table of stored
            starts).
    """

    def __init__(self, robot: Robot, *, position_tolerance: float = POSITION_TOLERANCE,
                 orientation_tolerance: float = ORIENTATION_TOLERANCE,
                 timeout: float | None = TIMEOUT, max_iterations: int | None = None,
                 max_restarts: int | None = None, objective=None,
                 objective_iterations: int = _OBJECTIVE_ITERATIONS, warm_start: bool = True,
                 collisions: CollisionPairs | CollisionSpec | None = None,
                 clearance: float = CLEARANCE):
        self.robot = robot
        self.collisions = collision_pairs_of(robot, collisions)
        self.clearance = _clearance(clearance)
        self.position_tolerance = _positive(position_tolerance, "position_tolerance", "[m]")
        self.orientation_tolerance = _positive(orientation_tolerance,
                                               "orientation_tolerance", "[rad]")
        self.timeout = _positive(timeout, "timeout", "[s]", allow_none=True)
        for name, value in (("max_iterations", max_iterations),
                            ("max_restarts", max_restarts),
                            ("objective_iterations", objective_iterations)):
            if value is not None and (not isinstance(value, (int, np.integer)) or value < 0
                                      or isinstance(value, bool)):
                raise InvalidParameter(f"{name} must be a non-negative integer, got {value!r}")
        if self.timeout is None and max_iterations is None and max_restarts is None:
            raise InvalidParameter("give a budget: timeout [s], max_iterations or "
                                   "max_restarts (all three are None)")
        self.max_iterations = None if max_iterations is None else int(max_iterations)
        self.max_restarts = None if max_restarts is None else int(max_restarts)
        self.objective_iterations = int(objective_iterations)
        if objective is not None and not (objective in OBJECTIVE_NAMES if isinstance(
                objective, str) else hasattr(objective, "evaluate")):
            raise InvalidParameter(f"unknown objective {objective!r}; choose None, "
                                   f"{', '.join(repr(n) for n in OBJECTIVE_NAMES)} or a "
                                   "projik objective (projik.solve.objectives)")
        self.objective = objective
        self.warm_start = bool(warm_start)
        self._last_seed = (None, None)  # (seed as floats, its clipped copy)
        self.chain = chain_of(robot)
        if self.collisions is not None:  # its convex hulls made here, not in a solve
            self.collisions.clear(robot, robot.nominal, self.clearance)
        if self.warm_start:
            self.chain.starts()  # made here, once per robot, so no solve's time includes it
            self.chain.closed_form()
        _fast.load_blas()  # scipy's import (a quarter second) is no solve's time either

    # ----------------------------------------------------------------- public
    def solve(self, target, seed=None, random_state=0) -> IKSolution:
        """Solve for one target.

        Args:
            target: A :class:`~projik.paths.targets.Target` (a position-only target is the 3-row
                position task), a ``pinocchio.SE3``, a (4, 4) homogeneous matrix, or a
                position (3,) [m].
            seed: First configuration tried [rad]; the robot's nominal posture if omitted.
                A seed outside the limits is clipped into them.
            random_state: Seed of the random restarts (an int, a
                ``numpy.random.Generator`` or ``None`` for fresh entropy).

        Returns:
            The :class:`IKSolution`.

        Raises:
            InvalidParameter: for a target that is not a pose (a placement or a matrix
                whose rotation is not a proper rotation, a (4, 4) matrix whose last row is
                not ``[0, 0, 0, 1]``, a non-finite value or a position beyond
                :data:`~projik.paths.targets.POSITION_BOUND`), a non-finite seed or one
                beyond that bound, or a ``random_state`` numpy cannot seed with (see
                :func:`check_random_state`), all before any iteration.
            DimensionError: for a seed of the wrong length.
        """
        start = time.perf_counter()
        if isinstance(target, pin.SE3):  # pose_arrays' views, and the matrix for the table
            H = _se3_matrix(target)
            return self.solve_arrays(H[:3, 3], H[:3, :3], seed, random_state, start, H)
        position, rotation = pose_arrays(target)
        return self.solve_arrays(position, rotation, seed, random_state, start)


    def solve_arrays(self, position: np.ndarray, rotation: np.ndarray | None, seed=None,
                     random_state=0, start: float | None = None,
                     homogeneous: np.ndarray | None = None) -> IKSolution:
        """:meth:`solve` of a validated target (as :func:`pose_arrays` gives it).

        Args:
            position: Target position (3,) [m].
            rotation: Target rotation (3, 3), or ``None`` for the position task.
            seed, random_state: As for :meth:`solve`.
            start: ``time.perf_counter()`` value [s] the time budget counts from (default:
                now).
            homogeneous: The target's (4, 4) matrix, if the caller has it (the table reads
                it as it is).
        """
        if start is None:
            start = time.perf_counter()
        if random_state.__class__ is not int or random_state < 0:  # checked before a restart
            check_random_state(random_state)
        q0, q, closed = self._first_start(position, rotation, seed, homogeneous)
        deadline = math.inf if self.timeout is None else start + self.timeout
        max_it = math.inf if self.max_iterations is None else self.max_iterations
        tp2 = self.position_tolerance ** 2
        tr2 = self.orientation_tolerance ** 2 if rotation is not None else math.inf
        best, iterations, restarts, reason, near = self._search(
            q, position, rotation, tp2, tr2, deadline, max_it, random_state, closed)
        if best is None:  # only converged attempts, each in collision
            best = near
        _, q, pe2, re2 = best[:4]
        success = near is None and pe2 <= tp2 and re2 <= tr2
        closest = best[4] if len(best) > 4 and success else None
        if success:
            message = "converged" + (f" after {restarts} restarts" if restarts else "")
            if self.objective is not None:
                phi_of = objective_function(self.objective, self.robot, q0)
                found = improve(self.chain, phi_of, q, position, rotation, tp2, tr2,
                                deadline, max_it - iterations, self.objective_iterations)
                iterations += found[3]
                moved = None if closest is None else self.collisions.clear(
                    self.robot, found[0], self.clearance)
                if moved is None or moved.distance >= self.clearance:
                    q, pe2, re2, closest = *found[:3], moved
                    message += f", objective improved over {found[3]} iterations"
        elif near is not None:
            _, q, pe2, re2, closest = near
            message = (f"not solved: {reason}; every solution found came closer than the "
                       f"clearance of {self.clearance:g} m, at best {closest.distance:.4g} m "
                       f"between {closest.first} and {closest.second}")
        else:
            message = (f"not solved: {reason}; best residual {math.sqrt(pe2):.3e} m"
                       + ("" if rotation is None else f", {math.sqrt(re2):.3e} rad"))
        sol = IKSolution(q.copy(), bool(success), math.sqrt(pe2),
                         None if rotation is None else math.sqrt(re2), int(iterations),
                         restarts, time.perf_counter() - start, message)
        if not success:
            sol.status = "not solved" if near is None else "in collision"
        if closest is not None:
            sol.distance, sol.pair = closest.distance, (closest.first, closest.second)
        return sol

    def _first_start(self, position, rotation, seed, homogeneous):
        """``(seed, start, closed)``: the seed as an array [rad] (the robot's nominal
        posture when ``None``), the first attempt's start and the next starts of the closed
        form (last first). The first start is the closed-form solution nearest the seed on
        an arm that has one (a pose target, ``warm_start``), else the seed clipped into the
        limits or the table's best stored configuration when it is nearer the target."""
        chain = self.chain
        q0 = self.robot.nominal if seed is None else seed
        if not isinstance(q0, np.ndarray) or q0.dtype != float:
            q0 = real_array(q0, "seed", f"{chain.n} joint positions [rad]").reshape(-1)
        if q0.shape != (chain.n,):
            raise DimensionError(f"seed has shape {q0.shape}, robot '{self.robot.name}' "
                                 f"expects ({chain.n},)")
        q0_list = q0.tolist()
        if q0_list == self._last_seed[0]:  # the same seed again (a common case): as checked
            q = self._last_seed[1]
        else:
            if not all(-POSITION_BOUND <= v <= POSITION_BOUND for v in q0_list):
                raise InvalidParameter(f"seed must be finite, each joint within "
                                       f"{POSITION_BOUND:g} [rad] in magnitude, got {q0_list}")
            clipped = [lo if v < lo else (hi if v > hi else v) for v, lo, hi in
                       zip(q0_list, chain.lower_list, chain.upper_list, strict=True)]
            q = np.array(clipped)  # a copy: the caller may change its seed later
            self._last_seed = (q0_list, q)
        if self.warm_start and rotation is not None and chain.closed_form() is not None:
            if homogeneous is None:
                homogeneous = np.eye(4)
                homogeneous[:3, :3], homogeneous[:3, 3] = rotation, position
            closed = chain.closed_form().solutions(homogeneous, q)
            if closed:
                chain.starts().forget()
                return q0, closed[0], closed[:0:-1]
        if self.warm_start:
            starts = chain.starts()
            if isinstance(self.objective, str):  # "seed": the first attempt from the seed
                starts.forget()
            else:
                q = starts.first(q, position, rotation, homogeneous)
        return q0, q, []

    def _search(self, q, position, rotation, tp2, tr2, deadline, max_it, random_state,
                closed=()):
        """Attempts from ``q``, then from the closed form's other solutions (``closed``, a
        list taken from its end), the table's next stored starts, then from random
        configurations, until one converges (with collision pairs: one that keeps the
        clearance) or a budget is spent. Returns ``(best, iterations, restarts, reason,
        near)``, ``best`` the ``(E, q, |e_p|^2, |e_r|^2)`` of the best attempt (with pairs
        and a solution: and its closest pair), ``near`` the ``(E, q, |e_p|^2, |e_r|^2,
        closest pair)`` of the converged attempt whose closest pair is farthest apart when
        none kept the clearance, else ``None``."""
        chain = self.chain
        starts = chain.starts() if self.warm_start else None
        rng = random_state if isinstance(random_state, np.random.Generator) else None
        max_restarts = math.inf if self.max_restarts is None else self.max_restarts
        iterations = restarts = 0
        best = near = None
        reason = ""
        while True:
            ok, q, E, pe2, re2, k = attempt(chain, q, position, rotation, tp2, tr2, deadline,
                                            max_it - iterations)
            iterations += k
            if ok and self.collisions is not None:
                found = self.collisions.clear(self.robot, q, self.clearance)
                if found.distance >= self.clearance:
                    best, near = (E, q, pe2, re2, found), None
                    break
                ok = False
                if near is None or found.distance > near[4].distance:
                    near = (E, q.copy(), pe2, re2, found)
            elif best is None or E < best[0] or ok:
                best = (E, q, pe2, re2)
            if ok:
                break
            if time.perf_counter() >= deadline:
                reason = f"time budget of {self.timeout:g} s spent"
                break
            if iterations >= max_it:
                reason = f"iteration budget of {self.max_iterations} spent"
                break
            if restarts >= max_restarts:
                reason = f"{self.max_restarts} restarts spent"
                break
            restarts += 1
            if closed:
                q = closed.pop()
                continue
            if starts is not None and restarts <= _TABLE_RESTARTS:
                q = starts.next(position, rotation)
                continue
            if rng is None:  # made on the first restart: most solves need none
                rng = np.random.default_rng(random_state)
            q = chain.sample_low + chain.sample_span * rng.random(chain.n)
        return best, iterations, restarts, reason, near


def solve_ik(robot: Robot, target, seed=None, *, position_tolerance: float = POSITION_TOLERANCE,
             orientation_tolerance: float = ORIENTATION_TOLERANCE,
             timeout: float | None = TIMEOUT, max_iterations: int | None = None,
             max_restarts: int | None = None, objective=None, warm_start: bool = True,
             collisions: CollisionPairs | CollisionSpec | None = None,
             clearance: float = CLEARANCE, random_state=0) -> IKSolution:
    """Joint angles that put the end effector on ``target``.

    Args:
        robot: The robot (its end-effector frame is placed on the target).
        target: A :class:`~projik.paths.targets.Target` (without rotation: the 3-row position
            task), a ``pinocchio.SE3``, a (4, 4) homogeneous matrix or a position (3,) [m].
        seed: First configuration tried [rad] (default: the robot's nominal posture),
            clipped into the limits.
        position_tolerance: [m], default 1e-12.
        orientation_tolerance: [rad], default 1e-12.
        timeout: Time budget [s] (default 0.02); ``None`` for none.
        max_iterations: Iteration budget, or ``None``.
        max_restarts: Largest number of random restarts, or ``None``.
        objective: ``None``, ``"seed"`` (stay close to the seed) or a projik objective to
            increase in the null space (see :class:`IKSolver`).
        warm_start: Start from the nearest of a table of stored poses when it is nearer
            than the seed (see :class:`IKSolver`).
        collisions: ``None``, collision pairs or a
            :class:`~projik.model.collision.CollisionSpec`: a solution then keeps every pair
            at least ``clearance`` [m] apart (default 0.01; see :class:`IKSolver`).
        random_state: Seed of the restarts (int, ``numpy.random.Generator`` or ``None``).

    Returns:
        An :class:`IKSolution`; ``success`` is false when the budget ran out, and then ``q``
        is the configuration with the smallest residual found (``status`` ``"in
        collision"``: the solution whose closest pair is farthest apart).

    Raises:
        InvalidParameter, DimensionError: for a bad option, target, seed or random state
            (see :meth:`IKSolver.solve`), before any iteration.

    Example:
        >>> from projik.model.loading import load_robot
        >>> robot = load_robot("panda")
        >>> goal = robot.ee_pose([0.3, -0.5, 0.2, -2.0, 0.1, 1.6, 0.7])
        >>> solve_ik(robot, goal).success
        True
    """
    solver = IKSolver(robot, position_tolerance=position_tolerance,
                      orientation_tolerance=orientation_tolerance, timeout=timeout,
                      max_iterations=max_iterations, max_restarts=max_restarts,
                      objective=objective, warm_start=warm_start, collisions=collisions,
                      clearance=clearance)
    return solver.solve(target, seed, random_state)


__all__ = ["CLEARANCE", "UNBOUNDED", "IKSolution", "IKSolver", "check_homogeneous",
           "check_random_state", "collision_pairs_of", "pose_arrays", "solve_ik"]

