"""Joint speed and acceleration limits held inside the law: saturation in the null space.

The laws (6), (8) and the velocity projection (16) all compute a joint motion of the form

.. math:: u(s) = u_N + J_C^+ (s\\, y - J u_N) + (I - J_C^+ J) z

(:meth:`~projik.solve.pinv.WeightedPseudoInverse.solve`): ``y`` the task term (a task
velocity or acceleration), ``z`` the null-space vector, ``C`` the joints fixed at a value
(``u_N`` on them, zero elsewhere). Each joint ``i`` must stay in a box
:math:`u_i \\in [l_i, h_i]` (:class:`MotionLimits`: the speed limit, the change of speed an
acceleration limit allows over one step, and the speed from which the joint can still stop
before the end of its range).

When ``u(1)`` leaves the box, the motion is found by the saturation in the null space
(SNS; Flacco, De Luca and Khatib, 2012 and 2015), in the law's own metric :math:`W`:

1. the largest scale :math:`s \\in [0, 1]` with every free joint inside its box is computed
   (``u(s)`` is affine in ``s``: one ratio per joint), and the joint that bounds it;
2. that joint is fixed at the bound it reaches (one more row of the
   :class:`~projik.solve.pinv.ActiveSet`, with value ``u_N``), and the others do the task
   in the metric restricted to them;
3. until the full task fits (``s = 1``) or the free joints can no longer do the task
   (fewer free joints than task rows, or a singular restricted Jacobian); then the best
   scale met on the way is kept.

The task direction is kept: :math:`J u = s\\, y` holds exactly, only its magnitude is
scaled. For the laws, the null-space vector is optional: when the task does not fit in
full, the saturation is computed again without it and the larger scale wins (the
secondary objective never slows the path).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from .. import _fast
from ..model.limits import velocity_limits
from .pinv import ActiveSet, WeightedPseudoInverse

#: Default acceleration limit where the robot file gives none: the speed limit reached
#: from rest in this time [s] (a joint of limit 2 rad/s then accelerates at 10 rad/s^2).
DEFAULT_RAMP_TIME = 0.2
#: The part of the acceleration limit a joint brakes with before the end of its range: the
#: rest absorbs the coordinate projection's corrections, which move the joint a little
#: more or less than its command.
BRAKING_SHARE = 0.95
#: The largest task scale a motion too fast to slow down to the target's velocity may take
#: (the path's own time then runs faster than the target's, until the arm has slowed).
MAX_SCALE = 4.0
#: A bound beyond this [rad/s or rad/s^2] is no bound.
_NO_BOUND = 1e12


class MotionLimits:
    """The joint speed and acceleration limits the step holds, and the joint ranges.

    Args:
        velocity: Speed limits [rad/s] (m/s for prismatic joints), (n,); ``nan`` or
            ``inf``: none.
        acceleration: Acceleration limits [rad/s^2], (n,); ``nan`` or ``inf``: none.
        lower, upper: Joint ranges [rad], (n,) (``-inf``/``inf``: none).

    Attributes:
        velocity, acceleration, lower, upper: As arrays, with ``inf`` where there is no
            limit.
        braking: Whether some joint has an acceleration limit and a finite range (the
            speed towards a range end is then bounded so that it can stop in time).
    """

    __slots__ = ("velocity", "acceleration", "lower", "upper", "braking", "_floats",
                 "_zones")

    def __init__(self, velocity, acceleration, lower, upper):
        def bound(values):
            a = np.array(values, dtype=float).reshape(-1)
            return np.where(np.isfinite(a) & (a > 0.0) & (a < _NO_BOUND), a, np.inf)

        self.velocity = bound(velocity)
        self.acceleration = bound(acceleration)
        self.lower = np.array(lower, dtype=float).reshape(-1)
        self.upper = np.array(upper, dtype=float).reshape(-1)
        self.braking = bool(np.any(np.isfinite(self.acceleration)
                                   & (np.isfinite(self.lower) | np.isfinite(self.upper))))
        # the limits as Python floats, and the braking zones of each step length met
        self._floats = tuple(a.tolist() for a in (self.velocity, self.acceleration,
                                                   self.lower, self.upper))
        self._zones: dict[float, tuple[list[float], list[float]]] = {}

    @classmethod
    def from_robot(cls, robot, acceleration=None) -> MotionLimits:
        """The limits of ``robot``: its speed limits, its acceleration limits (the robot
        file's ``acceleration``; where it gives none, the speed limit over
        :data:`DEFAULT_RAMP_TIME`), and its ranges.

        Args:
            robot: A :class:`~projik.model.robot.Robot`.
            acceleration: Acceleration limits [rad/s^2] that replace the robot's: a number
                for every joint, or (n,); ``inf``: no acceleration limit.
        """
        v = velocity_limits(robot)
        n = v.size
        if acceleration is None:
            a = np.asarray(robot.acceleration_limit, dtype=float).reshape(-1)
            a = np.where(np.isfinite(a) & (a > 0.0), a, v / DEFAULT_RAMP_TIME)
        else:
            a = np.broadcast_to(np.asarray(acceleration, dtype=float), (n,))
        return cls(v, a, robot.lower, robot.upper)

    def stopping_speed(self, q: np.ndarray, h: float, share: float = 1.0
                       ) -> tuple[np.ndarray, np.ndarray]:
        """The speeds [rad/s] from which each joint can still stop inside its range,
        decelerating at its limit in steps of ``h`` [s]: ``(towards lower, towards upper)``,
        both non-negative, ``inf`` where there is no bound.

        A joint commanded :math:`v`, then one decrement :math:`c = a h` less each step,
        covers :math:`D(v) = h \\sum_j \\max(v - j c, 0)`. For :math:`K c \\le v < (K + 1) c`
        that is :math:`D = h ((K + 1) v - c K (K + 1) / 2)`, so the largest speed within a
        distance :math:`d` has :math:`K = \\lfloor (\\sqrt{1 + 8 d / (h c)} - 1) / 2 \\rfloor`
        and :math:`v = (d / h + c K (K + 1) / 2) / (K + 1)`. A joint that runs at that
        speed is one decrement slower the next step: the braking keeps the acceleration
        limit exactly. ``share``: of the acceleration limit, the part the braking uses.
        """
        a = share * self.acceleration
        c = a * h
        out = []
        for d in (q - self.lower, self.upper - q):
            d = np.maximum(d, 0.0)
            with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
                K = np.floor(0.5 * (np.sqrt(1.0 + 8.0 * d / (h * c)) - 1.0))
                v = (d / h + 0.5 * c * K * (K + 1.0)) / (K + 1.0)
            out.append(np.where(np.isfinite(v), v, np.inf))
        return out[0], out[1]

    def velocity_box(self, q: np.ndarray, previous: np.ndarray | None, h: float,
                     h_next: float, share: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
        """The box :math:`[l, h]` [rad/s] of the joint velocity commanded at ``q`` and
        integrated over the next step: the speed limit, the change from ``previous``
        [rad/s] that the acceleration limit allows over the step ``h`` [s] just taken (none
        at the start, ``previous`` ``None``), and the speed from which the joint can stop
        before the end of its range in steps of ``h_next`` [s] (:meth:`stopping_speed`,
        in float arithmetic, for the joints within their braking zone only,
        :meth:`braking_zone`). Where the acceleration bound and the others do not meet,
        the others win (the range first). ``share``: the part of the change of speed that
        may be used (a plan keeps the rest for the next step's correction)."""
        if not (h_next > 0.0 and share > 0.0):  # no step to brake in: the array formulas
            return self._velocity_box_arrays(q, previous, h, h_next, share)
        v, acc, lower, upper = self._floats
        lo, hi = [-x for x in v], list(v)
        if self.braking:
            zone, c = self._zones.get(h_next) or self.braking_zone(h_next)
            for i, x in enumerate(q.tolist()):
                if not x - lower[i] >= zone[i]:  # near the lower end
                    lo[i] = max(lo[i], -_stop(x - lower[i], c[i], h_next))
                if not upper[i] - x >= zone[i]:
                    hi[i] = min(hi[i], _stop(upper[i] - x, c[i], h_next))
        if previous is not None and h > 0.0:
            sh = share * h
            for i, p in enumerate(previous.tolist()):
                reach = sh * acc[i]
                lo_a, hi_a = max(lo[i], p - reach), min(hi[i], p + reach)
                if lo_a > hi_a:  # cannot keep both: the speed and range bounds win
                    lo[i] = hi[i] = min(max(p, lo[i]), hi[i])
                else:
                    lo[i], hi[i] = lo_a, hi_a
        return np.array(lo), np.array(hi)

    def braking_zone(self, h: float) -> tuple[list[float], list[float]]:
        """``(zone, c)`` for steps of ``h`` [s]: the distance [rad] from a range end
        beyond which the stopping speed (:meth:`stopping_speed`, braking with
        :data:`BRAKING_SHARE`) is above the speed limit, so that it does not bind, and
        each joint's braking decrement :math:`c = a h` [rad/s]. A joint commanded
        :math:`v` covers :math:`D(v) \\le v^2 / 2a + h v / 2 + a h^2 / 2` while it
        brakes (the sum of :meth:`stopping_speed` against its integral); the zone is
        :math:`v^2 / 2a + h v + a h^2` with a relative margin, ``inf`` where a joint has
        no speed limit, ``-inf`` where it has no acceleration limit (no braking)."""
        v, acc = self._floats[0], self._floats[1]
        zone, c = [], []
        for vi, ai in zip(v, acc):  # noqa: B905
            a = BRAKING_SHARE * ai
            c.append(a * h)
            if ai == math.inf:
                zone.append(-math.inf)
            elif vi == math.inf:
                zone.append(math.inf)
            else:
                zone.append((vi * vi / (2.0 * a) + h * vi + a * h * h) * (1.0 + 1e-6))
        if len(self._zones) > 8:  # a caller of many step lengths: keep the last few
            self._zones.clear()
        self._zones[h] = zone, c
        return zone, c

    def _velocity_box_arrays(self, q, previous, h, h_next, share):
        """:meth:`velocity_box` in array arithmetic (every joint's stopping speed), for
        a step of no length or no share of the change of speed."""
        v = self.velocity
        lo, hi = -v, v.copy()
        if self.braking:
            down, up = self.stopping_speed(q, h_next, BRAKING_SHARE)
            lo, hi = np.maximum(lo, -down), np.minimum(hi, up)
        if previous is not None and h > 0.0:
            reach = (share * h) * self.acceleration
            lo_a = np.maximum(lo, previous - reach)
            hi_a = np.minimum(hi, previous + reach)
            apart = lo_a > hi_a  # cannot keep both: the speed and range bounds win
            lo = np.where(apart, np.minimum(np.maximum(previous, lo), hi), lo_a)
            hi = np.where(apart, lo, hi_a)
        return lo, hi

    def motion_box(self, q: np.ndarray, qdot: np.ndarray, h: float
                   ) -> tuple[np.ndarray, np.ndarray]:
        """The box [rad] of the posture reached from ``q`` over a step of ``h`` [s] after
        the command ``qdot`` [rad/s]: a mean speed inside the speed limits, within what
        the acceleration limits allow from ``qdot``, and inside the ranges (in float
        arithmetic: the same operations as the array formula, joint by joint)."""
        low, high = [], []
        for x, w, v, a, lower, upper in zip(q.tolist(), qdot.tolist(),  # noqa: B905
                                            *self._floats):
            reach = a * h
            lo, hi = max(-v, w - reach), min(v, w + reach)
            if lo > hi:
                lo, hi = hi, lo
            low.append(max(x + h * lo, lower))
            high.append(min(x + h * hi, upper))
        return np.array(low), np.array(high)


def _stop(d: float, c: float, h: float) -> float:
    """:meth:`MotionLimits.stopping_speed` of one joint at the distance ``d`` [rad] from
    a range end, braking by ``c`` [rad/s] a step of ``h`` [s], in float arithmetic (the
    same operations, in the same order, as the array formula)."""
    d, hc = max(d, 0.0), h * c
    if not hc > 0.0:  # a decrement below the smallest float: the formula's inf
        return math.inf
    t = 8.0 * d / hc
    if not t < math.inf:  # no range end, or a decrement of nothing: no bound
        return math.inf
    K = float(math.floor(0.5 * (math.sqrt(1.0 + t) - 1.0)))
    v = (d / h + 0.5 * c * K * (K + 1.0)) / (K + 1.0)
    return v if v < math.inf else math.inf


#: A norm test's bound times this is above the norm it bounds, whatever the rounding of
#: the norms and sums that made it (a few units in the last place).
_UP = 1.0 + 2.0**-48


class Guard:
    """The cheap test of every step: whether a motion is clearly inside its box. A motion
    that fails it gets the exact box and, when outside it, :func:`saturate`.

    The test is made on norms: a velocity of norm below the smallest speed limit is inside
    every joint's limit, and a change of norm below the smallest acceleration bound inside
    every joint's. The last command that passed is kept, with its joint values as Python
    floats and a bound of its norm: the next test computes one distance to it
    (:func:`math.dist`, whatever the number of joints), and the new command's norm is
    bounded by the last one's plus that distance (its own norm is computed only when that
    sum reaches the limit). The motion of the posture over a step is tested by the
    distance of the projection's posture from the one the command alone reaches. Only
    when a norm test fails are the joints compared one by one. Whether the posture is
    away from the range ends (where the stopping speed may bind) is known without a
    comparison while the arm moves within its speed limits from a posture found away
    from them: the time the slowest joint needs at full speed to reach that zone, less
    each step.

    Args:
        limits: The :class:`MotionLimits`.
    """

    __slots__ = ("limits", "v", "a", "_h", "_h_low", "_h_high", "_ah", "_low", "_high",
                 "_v_min", "_a_min", "_hv", "_ha", "_hha", "_away", "_away_time", "_command",
                 "_command_list", "_command_norm", "_acc", "_acc_norm", "_slack", "finite")

    def __init__(self, limits: MotionLimits):
        self.limits = limits
        self.v = limits.velocity.tolist()
        self.a = limits.acceleration.tolist()
        self._v_min = min(self.v, default=math.inf)
        self._a_min = min(self.a, default=math.inf)
        self._h = self._h_low = self._h_high = -1.0  # the step the bounds are made for [s]
        self._ah = self._low = self._high = None
        self._hv = self._ha = self._hha = 0.0
        self._away, self._away_time = None, 0.0  # a posture away from the ends, and by
        # how long [s] at full speed
        # the last command that passed (its floats and a bound of its norm [rad/s]), and
        # the last acceleration with its norm [rad/s^2]
        self._command, self._command_list, self._command_norm = None, None, math.inf
        self._acc, self._acc_norm = None, math.inf
        # the rounding of a posture inside the ranges [rad], in norm (inf: a range without end)
        reach = max(np.abs(limits.lower).max(initial=0.0), np.abs(limits.upper).max(initial=0.0))
        self._slack = 2.0**-51 * math.sqrt(len(self.v)) * reach
        #: The last motion that passed a norm test, hence finite (``None`` after a test of
        #: the joints one by one, which a NaN passes: the caller's finiteness test decides)
        self.finite = None

    def _for_step(self, h: float) -> None:
        """The per-step bounds for a step of ``h`` [s] (made again when ``h`` changes):
        the change of speed over the step, and the zone near each range end where the
        stopping speed may bind (a joint at its speed limit stops within
        :math:`v^2 / 2a + 2 h v` [rad])."""
        lim = self.limits
        self._h = h
        self._h_low, self._h_high = h * (1.0 - 1e-12), h * (1.0 + 1e-12)
        self._ah = [a * h for a in self.a]
        self._hv, self._ha = h * self._v_min, h * self._a_min
        self._hha = h * self._ha
        with np.errstate(invalid="ignore", over="ignore"):  # no limit: inf / inf
            zone = np.where(np.isfinite(lim.acceleration),
                            lim.velocity**2 / (2.0 * lim.acceleration)
                            + 2.0 * h * lim.velocity, 0.0)
        zone = np.where(np.isfinite(zone), zone, np.inf)
        self._low = (lim.lower + zone).tolist()
        self._high = (lim.upper - zone).tolist()
        self._away = None

    def _away_from_ends(self, q: np.ndarray) -> bool:
        """Whether ``q`` [rad] is away from every range end's zone (:meth:`_for_step`);
        the posture is then kept, with the time [s] its slowest joint would take to reach
        the zone at full speed."""
        if q is self._away:
            return True
        time = math.inf
        for x, lo, hi, v in zip(q.tolist(), self._low, self._high, self.v):  # noqa: B905
            if not lo < x < hi:
                return False
            if v < math.inf:
                time = min(time, (x - lo) / v, (hi - x) / v)
            elif lo > -math.inf or hi < math.inf:  # a joint of no speed limit: no time
                time = 0.0
        self._away, self._away_time = (q, time) if time > 0.0 else (None, 0.0)
        return True

    def velocity(self, qdot: np.ndarray, previous: np.ndarray | None, h: float,
                 q: np.ndarray) -> bool:
        """Whether ``qdot`` [rad/s] is inside the speed limits, within the acceleration
        limit of ``previous`` over ``h`` [s], and away from the range ends at ``q``
        (``False`` may be a false alarm, ``True`` never is). A ``qdot`` that passes is
        kept as the last command."""
        if not self._h_low <= h <= self._h_high:  # not the rounding of one step
            self._for_step(h)
        if q is not self._away and not self._away_from_ends(q):
            return False
        x = qdot.tolist()
        if previous is None:
            p, norm, change = x, math.hypot(*x) * _UP, 0.0
        else:
            if previous is self._command:
                p, norm = self._command_list, self._command_norm
            else:
                p = previous.tolist()
                norm = math.hypot(*p)
            change = math.dist(x, p) * _UP
            norm = (norm + change) * _UP  # |qdot| <= |previous| + |qdot - previous|
            if not norm <= self._v_min:
                norm = math.hypot(*x) * _UP
        finite = qdot
        if not (norm <= self._v_min and change <= self._ha):
            for xi, pi, vi, ahi in zip(x, p, self.v, self._ah):  # noqa: B905
                if xi > vi or -xi > vi or xi - pi > ahi or pi - xi > ahi:
                    return False
            finite = None
        self._command, self._command_list, self._command_norm, self.finite = (qdot, x, norm,
                                                                              finite)
        return True

    def moves(self, q: np.ndarray, q_before: np.ndarray, qdot: np.ndarray, h: float,
              q_star: np.ndarray, qddot: np.ndarray | None = None,
              step: np.ndarray | None = None) -> bool:
        """Whether the motion from ``q_before`` to ``q`` [rad] over ``h`` [s] stays within
        the speed limits and, at its mean speed, within what the acceleration limits
        allow from the last command ``qdot`` [rad/s] (:meth:`MotionLimits.motion_box`).
        ``q_star``: the posture the command alone reaches, :math:`q_b + h \\dot q` (and
        :math:`+ h^2 \\ddot q / 2` with ``qddot`` [rad/s^2], the acceleration level); the
        motion differs from it by the projection's correction ``step`` [rad] before the
        iterate was clipped into the ranges (``None``: unknown): from a posture away from
        the range ends, :math:`q^*` lies inside the ranges, and the clip only shortens it."""
        if not self._h_low <= h <= self._h_high:  # not the rounding of one step
            self._for_step(h)
        # |q - q_b - h qdot| <= |q - q*| + h^2 |qddot| / 2, and |q - q_b| <= that + h |qdot|
        if step is not None and q_before is self._away:  # |q - q*| <= |step| + rounding
            off = _fast.dnrm2(step) + self._slack
        else:
            off = 0.0 if q is q_star else math.dist(q.tolist(), q_star.tolist())
        if qddot is not None:
            off += 0.5 * h * h * (self._acc_norm if qddot is self._acc
                                  else _fast.dnrm2(qddot))
        speed = self._command_norm if qdot is self._command else _fast.dnrm2(qdot)
        off *= _UP
        if not (off <= self._hha and (off + h * speed) * _UP <= self._hv):
            for x, y, w, vi, ahi in zip(q.tolist(), q_before.tolist(),  # noqa: B905
                                        qdot.tolist(), self.v, self._ah):
                d = (x - y) / h
                if d > vi or -d > vi or d - w > ahi or w - d > ahi:
                    return False
        # within the speed limits: a posture away from the range ends stays so for h less
        if q_before is self._away:
            left = self._away_time - h
            self._away, self._away_time = (q, left) if left > 0.0 else (None, 0.0)
        return True

    def acceleration(self, qddot: np.ndarray, qdot: np.ndarray, h: float,
                     q: np.ndarray) -> bool:
        """Whether ``qddot`` [rad/s^2] is inside the acceleration limits and leads, over
        ``h`` [s], to a velocity inside the speed limits, away from the range ends at
        ``q`` (``False`` may be a false alarm). A ``qddot`` that passes is kept as the
        last acceleration."""
        if not self._h_low <= h <= self._h_high:  # not the rounding of one step
            self._for_step(h)
        if q is not self._away and not self._away_from_ends(q):
            return False
        size = _fast.dnrm2(qddot) * _UP
        speed = self._command_norm if qdot is self._command else _fast.dnrm2(qdot)
        finite = qddot  # and qdot: both norms are finite
        if not (size <= self._a_min and (speed + h * size) * _UP <= self._v_min):
            for ai, vi, wi, amax in zip(qddot.tolist(), qdot.tolist(), self.v,  # noqa: B905
                                        self.a):
                if ai > amax or -ai > amax:
                    return False
                w = vi + h * ai
                if w > wi or -w > wi:
                    return False
            finite = None
        self._acc, self._acc_norm, self.finite = qddot, size, finite
        return True


class Saturation(NamedTuple):
    """The motion found by :func:`saturate`.

    Attributes:
        u: The joint motion [rad/s or rad/s^2], (n,), inside the box.
        scale: The task scale :math:`s`: :math:`J u = s\\, y`; in :math:`[0, 1]`, or up
            to :data:`MAX_SCALE` when the motion cannot slow down to ``y`` in one step.
        saturated: The joints fixed at a bound of the box (beyond the ones held).
    """

    u: np.ndarray
    scale: float
    saturated: tuple[int, ...]


def _scale(a: list[float], c: list[float], lo: list[float], hi: list[float],
           fixed: set[int]) -> tuple[float, int, float]:
    """The largest ``s`` in ``[0, 1]`` with ``lo <= c + s a <= hi`` on the free joints, or,
    when every fitting ``s`` is above 1 (a motion too fast to slow down to the target's
    velocity within the acceleration limits), the smallest one up to :data:`MAX_SCALE`;
    ``-1`` when none fits. Then the joint that bounds it (-1 when none) and the bound it
    reaches; when none fits, the joint to fix: the one that bounds it from above, else
    the one outside its box that only a scale beyond :data:`MAX_SCALE` brings in."""
    s_up, s_lo, joint, bound = MAX_SCALE, 0.0, -1, 0.0
    late, late_bound = -1, 0.0  # the joint that needs the largest scale, and its bound
    for i, (ai, ci, li, hi_i) in enumerate(zip(a, c, lo, hi)):  # noqa: B905
        if i in fixed:
            continue
        if ai > 1e-15 or ai < -1e-15:
            top, bottom = ((hi_i - ci) / ai, (li - ci) / ai) if ai > 0 else (
                (li - ci) / ai, (hi_i - ci) / ai)
            target, near = (hi_i, li) if ai > 0 else (li, hi_i)
        elif li <= ci <= hi_i:
            continue
        else:
            top, bottom, target = -math.inf, -math.inf, (hi_i if ci > hi_i else li)
            near = target
        if top < s_up:
            s_up, joint, bound = top, i, target
        if bottom > s_lo:
            s_lo, late, late_bound = bottom, i, near
    if s_up < s_lo:  # none fits: the joint that bounds it from above is fixed, or, when
        # none does, the one that only a scale beyond MAX_SCALE brings into its box
        return (-1.0, joint, bound) if joint >= 0 else (-1.0, late, late_bound)
    if s_lo > 1.0:  # only faster than the target: as slow as fits
        return s_lo, -1, 0.0
    if s_up >= 1.0:
        return 1.0, -1, 0.0
    return s_up, joint, bound


def saturate(J: np.ndarray, W_inv: np.ndarray | None, y: np.ndarray, z: np.ndarray | None,
             lo: np.ndarray, hi: np.ndarray, held: tuple[int, ...] = (),
             singular_threshold: float = 1e-3, damping: float = 1e-2,
             optional_z: bool = True, previous: np.ndarray | None = None,
             rows: np.ndarray | None = None, values: np.ndarray | None = None) -> Saturation:
    """The SNS motion (module docstring): the largest task scale and the joints fixed at
    their bounds so that the motion stays in ``[lo, hi]``.

    Args:
        J: Task Jacobian, (m, n).
        W_inv: :math:`W^{-1}`, (n, n), or ``None`` for W = I.
        y: Task term, (m,) (a velocity [m/s] or an acceleration [m/s^2]).
        z: Null-space vector, (n,), or ``None``.
        lo, hi: The box, (n,).
        held: Joints held at rest (the joint ranges): fixed at 0 from the start.
        singular_threshold, damping: Of the pseudo-inverse (13).
        optional_z: Whether ``z`` may be replaced when the task does not fit with it: by
            ``previous``, then by nothing.
        previous: The last motion commanded (n,): as the null-space vector, it keeps the
            motion near the last one, which an acceleration bound needs (the box then
            lies around it, not around rest).
        rows, values: Further rows :math:`C` (k, n) held with equality, :math:`C u =`
            ``values``, whatever the scale (the active rows of the collision pairs'
            velocity damper, :mod:`projik.solve.clearance`); ``None``: none.

    The pseudo-inverse of each set of fixed joints is factorized once and shared by the
    null-space vectors tried (:class:`_Restricted`): only the part of the motion that
    depends on the vector is computed again. For W = I, three task rows and no further
    rows (the position task), the loop runs in float arithmetic (:func:`_sns_floats`).
    """
    candidates = [z] if not optional_z else [z, previous, None] if z is not None else [
        None, previous]
    offset = None
    if rows is not None and len(rows):  # the task [J; C], its scaled part [y; 0]
        offset = np.concatenate((np.zeros(len(J)), values))
        J, y = np.vstack((J, rows)), np.concatenate((y, np.zeros(len(rows))))
    task = (J, W_inv, y, offset, singular_threshold, damping, {})
    if W_inv is None and offset is None and len(J) == 3:  # in float arithmetic
        task += (J.T.tolist(), y.tolist())
    best = None
    for candidate in candidates:
        found = (_sns(task, candidate, lo, hi, held) if len(task) == 7 else
                 _sns_floats(task, candidate, lo, hi, held))
        if best is None or _merit(found.scale) > _merit(best.scale):
            best = found
        if best.scale >= 1.0:
            break
    return best


def _merit(s: float) -> float:
    """How good a scale is: the nearer to 1 the better (below 1 the path slows, above it
    the motion runs ahead of the target's velocity); -1: none fits."""
    return s if s <= 1.0 else 1.0 / s


class _Restricted:
    """The pseudo-inverse (13) of the task in the metric restricted to the free joints of
    one set of fixed joints (:meth:`~projik.solve.pinv.ActiveSet.metric`), with its task
    part :math:`a = J_C^+ y`: what one SNS iteration needs that does not depend on the
    null-space vector. For W = I the restricted :math:`J W_C^{-1}` is ``J`` with the
    fixed joints' columns zero (no metric is formed); a factor that fails the free
    singularity bound goes through :class:`~projik.solve.pinv.WeightedPseudoInverse`
    itself (exact test, damped fallback).

    Args:
        task: ``(J, W_inv, y, offset, threshold, damping, cache)`` of :func:`saturate`.
        fixed: The fixed joints, in the order they were fixed.
    """

    __slots__ = ("fixed", "JW", "factor", "_Pt", "a", "singular", "pinv", "W_free")

    def __init__(self, task: tuple, fixed: tuple[int, ...]):
        J, W_inv, y, _, threshold, damping, _ = task
        self.fixed, self.W_free, self.pinv, self._Pt, self.singular = fixed, W_inv, None, \
            None, False
        if W_inv is None:
            JW = J
            if fixed:
                JW = J.copy()
                for i in fixed:  # basic indexing: cheaper than a fancy one for a few
                    JW[:, i] = 0.0
        else:
            JW = J.dot(ActiveSet(fixed).metric(W_inv, J.shape[1]) if fixed else W_inv)
        factor = _fast.factor_spd(JW.dot(J.T))
        if factor is None or not factor.lambda_min_bound >= threshold**2:  # rare
            self.pinv = pinv = WeightedPseudoInverse(J, W_inv, threshold, damping,
                                                     ActiveSet(fixed))
            self.singular, self.a = pinv.singular, pinv.apply(y)
            return
        self.JW, self.factor = JW, factor
        self.a = factor.solve(y).dot(JW)

    def motion(self, J: np.ndarray, rest: np.ndarray, z: np.ndarray | None) -> np.ndarray:
        """:math:`J_C^+ r + (I - J_C^+ J) z_C` for the rest ``rest`` of the task and the
        null-space vector ``z`` put on the fixed joints' rows first (``None``: none)."""
        pinv = self.pinv
        if pinv is not None:
            return pinv.solve(rest, z) if z is not None else pinv.apply(rest)
        if z is None:
            return self.factor.solve(rest).dot(self.JW)
        Pt = self._Pt
        if Pt is None:
            factor = self.factor
            Pt = self._Pt = (factor.ldlt.solve(self.JW) if factor.ldlt is not None
                             else factor.inverse().dot(self.JW))
        if self.fixed:
            if self.W_free is None:
                z = z.copy()
                z[list(self.fixed)] = 0.0
            else:
                z = ActiveSet(self.fixed).project(z, self.W_free)
        w = _fast.dgemv(-1.0, J.T, z, 1.0, rest, 0, 1, 0, 1, 1, 0)  # rest - J z
        return _fast.dgemv(1.0, Pt.T, w, 1.0, z, 0, 1, 0, 1, 0, 0)  # z + J_C^+ w


class _Restricted3:
    """:class:`_Restricted` for W = I and three task rows, in float arithmetic: :math:`A =
    J_C J_C^T` summed over the free joints' columns, its cofactors, and
    :math:`a = J_C^T A^{-1} y` as a list (zero on the fixed joints). ``None`` from
    :meth:`make` when :math:`A` fails the free singularity bound of
    :class:`~projik.solve.pinv.WeightedPseudoInverse` (the caller then uses
    :class:`_Restricted`, with its exact test and damped fallback)."""

    __slots__ = ("adj", "r", "a")
    singular = False

    @classmethod
    def make(cls, cols: list, y: list[float], fixed: dict, threshold: float):
        """From the Jacobian's columns ``cols`` (n lists of 3 floats), the task ``y``
        (3 floats) and the fixed joints (a dict, joint -> value)."""
        a = b = c = d = e = f = 0.0
        for j, (x, u, w) in enumerate(cols):
            if j not in fixed:
                a += x * x
                b += x * u
                c += x * w
                d += u * u
                e += u * w
                f += w * w
        c00, c01, c02, c22 = d * f - e * e, c * e - b * f, b * e - c * d, a * d - b * b
        det = a * c00 + b * c01 + c * c02
        if not (det > 0.0 and c22 > 0.0 and a > 0.0):  # not positive definite
            return None
        adj = (c00, c01, c02, a * f - c * c, b * c - a * e, c22)
        trace = c00 + adj[3] + c22
        if not (trace > 0.0 and det / trace >= threshold * threshold):
            return None
        self = cls()
        self.adj, self.r = adj, 1.0 / det
        w0, w1, w2 = _fast.solve3(adj, self.r, y)
        self.a = [0.0 if j in fixed else x * w0 + u * w1 + w * w2
                  for j, (x, u, w) in enumerate(cols)]
        return self

    def motion(self, cols: list, fixed: dict, z: list[float] | None) -> list[float]:
        """:math:`u_N + J_C^+ (-J u_N) + (I - J_C^+ J) z_C`: the fixed joints at their
        values, the free ones doing the rest of the task (``z`` floats, or ``None``)."""
        r0 = r1 = r2 = 0.0  # -J u_N - J z_C
        for j, (x, u, w) in enumerate(cols):
            v = fixed[j] if j in fixed else (0.0 if z is None else z[j])
            r0 -= x * v
            r1 -= u * v
            r2 -= w * v
        w0, w1, w2 = _fast.solve3(self.adj, self.r, [r0, r1, r2])
        if z is None:
            return [fixed[j] if j in fixed else x * w0 + u * w1 + w * w2
                    for j, (x, u, w) in enumerate(cols)]
        return [fixed[j] if j in fixed else z[j] + (x * w0 + u * w1 + w * w2)
                for j, (x, u, w) in enumerate(cols)]


def _kept(best, damped: bool, candidate: tuple, singular: bool, fixed: dict, held):
    """The SNS loop's best motion so far and whether it is damped: ``candidate`` = ``(s,
    c, a)`` replaces ``best`` when there is none yet, or when it is regular and ``best``
    is damped or scales the task less well (:func:`_merit`). A damped pseudo-inverse (near
    a singularity) is so kept only while no regular one is met."""
    if best is None or (not singular and (damped or _merit(candidate[0]) > _merit(best[0]))):
        return (*candidate, tuple(i for i in fixed if i not in held)), singular
    return best, damped


def _sns_floats(task: tuple, z, lo, hi, held) -> Saturation:
    """:func:`_sns` in float arithmetic for W = I, three task rows and no further rows
    (``task`` ends with the Jacobian's columns and ``y`` as floats): the same iterations,
    :class:`_Restricted3` for each set of fixed joints (:class:`_Restricted` when its
    factor fails the free singularity bound)."""
    cols, y, cache = task[7], task[8], task[6]
    n = len(cols)
    lo_l, hi_l = lo.tolist(), hi.tolist()
    zl = None if z is None else z.tolist()
    fixed, best, damped = dict.fromkeys(held, 0.0), None, False  # fixed: joint -> value
    while True:
        restricted = cache.get(tuple(fixed))
        if restricted is None:
            restricted = cache[tuple(fixed)] = (_Restricted3.make(cols, y, fixed, task[4])
                                                or _Restricted(task[:7], tuple(fixed)))
        if restricted.__class__ is _Restricted3:
            a, c = restricted.a, restricted.motion(cols, fixed, zl)
        else:  # the array path, for this set only
            u_N = np.zeros(n)
            for i, value in fixed.items():
                u_N[i] = value
            a = restricted.a.tolist()
            c = (u_N + restricted.motion(task[0], -task[0].dot(u_N), z)).tolist()
        s, joint, bound = _scale(a, c, lo_l, hi_l, set(fixed))
        best, damped = _kept(best, damped, (s, c, a), restricted.singular, fixed, held)
        if s >= 1.0 or joint < 0 or len(fixed) + 1 > n - 3 or restricted.singular:
            break
        fixed[joint] = bound
    if best is None or best[0] < 0.0:  # nothing fits: stop the task, keep what fits best
        c, saturated = (best[1], best[3]) if best is not None else (c, ())
        return Saturation(np.array([min(max(x, low), high) for x, low, high in
                                    zip(c, lo_l, hi_l)]), 0.0, saturated)  # noqa: B905
    s, c, a, saturated = best  # the bounds exactly, whatever the rounding of c + s a
    return Saturation(np.array([min(max(x + s * d, low), high) for x, d, low, high in
                                zip(c, a, lo_l, hi_l)]), s, saturated)  # noqa: B905


def _sns(task: tuple, z, lo, hi, held) -> Saturation:
    """One SNS loop (module docstring, steps 1-3) for the null-space vector ``z`` in
    the box ``[lo, hi]``; ``task`` = ``(J, W_inv, y, offset, threshold, damping,
    cache)`` of :func:`saturate` (``offset``: the values of the rows held unscaled beside
    the task, ``cache``: the :class:`_Restricted` of each fixed set met so far). A damped
    pseudo-inverse (near a singularity) is kept only while no regular one is met: its
    motion does the task up to the damping, and the coordinate projection keeps the path."""
    J, offset, cache = task[0], task[3], task[6]
    m, n = J.shape
    lo_l, hi_l = lo.tolist(), hi.tolist()
    fixed = dict.fromkeys(held, 0.0)  # joint -> value
    best, damped = None, False
    while True:
        key = tuple(fixed)
        restricted = cache.get(key)
        if restricted is None:
            restricted = cache[key] = _Restricted(task, key)
        u_N = np.zeros(n)
        for i, value in fixed.items():
            u_N[i] = value
        a = restricted.a
        rest = -J.dot(u_N) if offset is None else offset - J.dot(u_N)
        c = u_N + restricted.motion(J, rest, z)
        s, joint, bound = _scale(a.tolist(), c.tolist(), lo_l, hi_l, set(fixed))
        best, damped = _kept(best, damped, (s, c, a), restricted.singular, fixed, held)
        if s >= 1.0 or joint < 0:
            break
        if len(fixed) + 1 > n - m or restricted.singular:
            break
        fixed[joint] = bound
    if best is None or best[0] < 0.0:  # nothing fits: stop the task, keep what fits best
        s, c, a, saturated = (0.0, *best[1:]) if best is not None else (0.0, c, a, ())
        return Saturation(np.clip(c, lo, hi), 0.0, saturated)
    s, c, a, saturated = best  # the bounds exactly, whatever the rounding of c + s a
    return Saturation(np.minimum(np.maximum(c + s * a, lo), hi), s, saturated)


__all__ = ["DEFAULT_RAMP_TIME", "Guard", "MotionLimits", "Saturation", "saturate"]
