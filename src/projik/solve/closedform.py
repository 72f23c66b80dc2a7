"""Closed-form inverse kinematics of 5- and 6-joint revolute arms, where the arm has one.

Many 6-joint arms (a spherical wrist, three parallel axes: the UR arms, the Kinova Jaco 2,
the Unitree Z1, the TALOS arm) and some 5-joint ones (the SO-ARM100/101) reduce the pose
equations to a few geometric subproblems with closed-form solutions. EAIK (Ostermeier et
al., the optional ``analytic`` extra: ``pip install "projik[analytic]"``) finds that
decomposition from the joint axes and returns every solution (up to 16, each a branch of
the arm: shoulder, elbow and wrist flipped) in a few microseconds.

:class:`ClosedForm` describes the arm to EAIK in the product-of-exponentials form: at the
zero configuration, the unit axis :math:`h_i` of each joint and a point :math:`o_i` on it
(from the world Jacobian's columns, :math:`\\omega_i` and :math:`v_i = o_i \\times
\\omega_i`, so :math:`o_i = \\omega_i \\times v_i` is the point nearest the origin), the
offsets :math:`p_{01} = o_1`, :math:`p_{i,i+1} = o_{i+1} - o_i`, :math:`p_{nT}` to the tool,
and the tool's rotation :math:`R(0)`. It is made only when that description reproduces
Pinocchio's forward kinematics (checked on random configurations to
:data:`AGREEMENT`) and EAIK knows a decomposition; otherwise there is none and the solver
searches as on any arm. :meth:`ClosedForm.solutions` turns EAIK's angles into starts: each
angle moved by a multiple of :math:`2\\pi` to the value nearest the seed inside the joint's
limits (a solution with no such value for some joint is dropped), exact solutions before
least-squares ones, the nearest to the seed first. The single-pose solver
(:mod:`projik.solve.ik`) starts its attempts from them, so a solution is the Newton
iteration's (within the tolerances, inside the limits) in every case.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin

try:  # the optional extra "analytic"; without it no arm has a closed form
    import eaik.pybindings.EAIK as _eaik
except ImportError:  # pragma: no cover - depends on the installation
    _eaik = None

#: Largest deviation [m, or 1 for a rotation entry] of the product-of-exponentials
#: description from Pinocchio's forward kinematics for the closed form to be used.
AGREEMENT = 1e-9
#: Joint counts a closed form is looked for on.
JOINT_COUNTS = (5, 6)
_EDGE = 1e-9  # [rad] an angle this close outside a limit is put on it
_SAME = 1e-9  # [rad] a solution this near the seed (Euclidean) starts from the seed itself
_TWO_PI = 2.0 * math.pi
_CHECKS = 20  # random configurations of the agreement check


def available() -> bool:
    """Whether EAIK (the ``analytic`` extra) is installed."""
    return _eaik is not None


def _axes(model: pin.Model, frame_id: int):
    """``(H, P, R0, T0)``: the joint axes (n, 3), the offsets (n + 1, 3) [m] and the tool's
    rotation (3, 3) and placement at the zero configuration, or ``None`` when a joint is not
    a revolute joint of one degree of freedom."""
    if model.nq != model.nv:
        return None
    data = model.createData()
    q0 = np.zeros(model.nq)
    pin.computeJointJacobians(model, data, q0)
    pin.updateFramePlacements(model, data)
    J = pin.getFrameJacobian(model, data, frame_id, pin.WORLD)
    H, points = [], []
    for k in range(model.nv):
        v, w = J[:3, k], J[3:, k]
        if abs(float(w @ w) - 1.0) > 1e-9 or abs(float(w @ v)) > 1e-9:  # not a revolute axis
            return None
        H.append(w)
        points.append(np.cross(w, v))
    T0 = data.oMf[frame_id]
    offsets = [points[0]] + [b - a for a, b in zip(points, points[1:], strict=False)]
    offsets.append(T0.translation - points[-1])
    return np.array(H), np.array(offsets), T0.rotation.copy(), T0


class ClosedForm:
    """EAIK's closed-form solutions of one arm, as starts within its limits (see the
    module docstring). Made by :meth:`of`.

    Attributes:
        family: EAIK's name of the arm's kinematic family (e.g. ``6R-THREE_INNER_PARALLEL``).
        deviation: Largest deviation of its forward kinematics from Pinocchio's on the
            checked configurations [m, or 1 for a rotation entry].
    """

    __slots__ = ("_robot", "family", "deviation", "_lower_list", "_upper_list")

    def __init__(self, robot, family: str, deviation: float, lower, upper):
        self._robot, self.family, self.deviation = robot, family, deviation
        self._lower_list = np.asarray(lower, dtype=float).tolist()
        self._upper_list = np.asarray(upper, dtype=float).tolist()

    @classmethod
    def of(cls, model: pin.Model, frame_id: int, lower, upper, sample_low,
           sample_span) -> ClosedForm | None:
        """The closed form of the chain from the model's world to frame ``frame_id``, or
        ``None``: EAIK not installed, not 5 or 6 revolute joints, no known decomposition,
        or a description that does not reproduce Pinocchio's forward kinematics on random
        configurations drawn in ``sample_low + sample_span * [0, 1)`` [rad]. ``lower``,
        ``upper``: the joint limits [rad] (infinite for an unbounded joint)."""
        if _eaik is None or model.nv not in JOINT_COUNTS:
            return None
        axes = _axes(model, frame_id)
        if axes is None:
            return None
        H, P, R0, _ = axes
        try:
            robot = _eaik.Robot(H.T, P.T, R0, [], True)
        except (RuntimeError, ValueError):  # EAIK refuses the arm
            return None
        if not robot.has_known_decomposition():
            return None
        data = model.createData()
        rng = np.random.default_rng(0)
        worst = 0.0
        for q in sample_low + sample_span * rng.random((_CHECKS, model.nv)):
            pin.framesForwardKinematics(model, data, q)
            T = data.oMf[frame_id].homogeneous
            worst = max(worst, float(np.abs(np.asarray(robot.fwdkin(q)) - T).max()))
        if not worst <= AGREEMENT:
            return None
        return cls(robot, robot.get_kinematic_family(), worst, lower, upper)

    def solutions(self, homogeneous: np.ndarray, seed: np.ndarray) -> list[np.ndarray]:
        """The closed-form solutions for the pose ``homogeneous`` (4, 4) as configurations
        [rad] within the limits, exact ones first, each group nearest ``seed`` first (the
        seed itself in place of a solution within 1e-9 rad of it). The few angles are
        handled as Python floats: cheaper than numpy calls on arrays this small."""
        try:
            sol = self._robot.calculate_IK(homogeneous)
        except (RuntimeError, ValueError):  # EAIK gives up on this pose: the search will do
            return []
        rows = sol.Q.tolist()
        if not rows:
            return []
        kept = []
        seed_list, lower, upper = seed.tolist(), self._lower_list, self._upper_list
        two_pi, pi, edge = _TWO_PI, math.pi, _EDGE
        for row, least_squares in zip(rows, sol.is_LS.tolist(), strict=True):
            w, d2 = [], 0.0
            for v, s0, lo, hi in zip(row, seed_list, lower, upper, strict=True):
                x = s0 + (v - s0 + pi) % two_pi - pi  # nearest the seed
                if x > hi:
                    x -= two_pi
                elif x < lo:
                    x += two_pi
                if x < lo:
                    if x < lo - edge:
                        break
                    x = lo
                elif x > hi:
                    if x > hi + edge:
                        break
                    x = hi
                w.append(x)
                d2 += (x - s0) * (x - s0)
            else:
                kept.append((bool(least_squares), d2, w))
        if not kept:
            return []
        kept.sort(key=lambda k: (k[0], k[1]))
        starts = [w for _, _, w in kept]
        if kept[0][1] <= _SAME * _SAME:  # the seed is a solution: it comes back as it is
            starts[0] = seed_list
        return list(np.array(starts))


__all__ = ["AGREEMENT", "JOINT_COUNTS", "ClosedForm", "available"]
