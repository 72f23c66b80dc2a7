"""The float-arithmetic paths of the saturation against the array computations they
replace, on random states: the velocity box (:meth:`MotionLimits.velocity_box`), the
motion box, and the SNS loop for W = I and three task rows (:func:`saturate`)."""

import numpy as np
import pytest

from projik import load_robot
from projik.solve.pinv import ActiveSet, WeightedPseudoInverse
from projik.solve.saturation import MotionLimits, saturate


def _merit(x):
    return x if x <= 1.0 else 1.0 / x


def _reference_sns(J, y, z, lo, hi, threshold=1e-3, damping=1e-2):
    """The SNS loop written the straightforward way: a new pseudo-inverse per fixed set."""
    m, n = J.shape
    fixed, best = {}, None
    while True:
        u_N = np.zeros(n)
        for i, v in fixed.items():
            u_N[i] = v
        pinv = WeightedPseudoInverse(J, None, threshold, damping, ActiveSet(tuple(fixed)))
        a = pinv.apply(y)
        c = u_N + (pinv.solve(-J.dot(u_N), z) if z is not None else pinv.apply(-J.dot(u_N)))
        s_up, s_lo, joint, bound = 4.0, 0.0, -1, 0.0
        for i in range(n):
            if i in fixed:
                continue
            if abs(a[i]) > 1e-15:
                top, bottom = sorted(((hi[i] - c[i]) / a[i], (lo[i] - c[i]) / a[i]),
                                     reverse=True)
                target = hi[i] if a[i] > 0 else lo[i]
            elif lo[i] <= c[i] <= hi[i]:
                continue
            else:
                top = bottom = -np.inf
                target = hi[i] if c[i] > hi[i] else lo[i]
            if top < s_up:
                s_up, joint, bound = top, i, target
            s_lo = max(s_lo, bottom)
        s = -1.0 if s_up < s_lo else s_lo if s_lo > 1.0 else 1.0 if s_up >= 1.0 else s_up
        if s_up >= s_lo and (s_lo > 1.0 or s_up >= 1.0):
            joint = -1
        if not pinv.singular and (best is None or _merit(s) > _merit(best[0])):
            best = (s, c, a)
        if s >= 1.0 or joint < 0 or len(fixed) + 1 > n - m or pinv.singular:
            break
        fixed[joint] = bound
    return best


@pytest.mark.parametrize("robot_name", ["cobot7", "panda"])
def test_the_velocity_box_in_floats_is_the_array_formula(robot_name):
    limits = MotionLimits.from_robot(load_robot(robot_name))
    rng = np.random.default_rng(7)
    n, near = len(limits.velocity), 0
    for k in range(3000):
        h = (1e-3, 2e-3, 0.01)[k % 3]
        zone, _ = limits.braking_zone(h)
        d = np.array(zone) * rng.uniform(0.0, 2.0, n)  # around the braking zones
        q = np.where(rng.random(n) < 0.5, limits.lower + d, limits.upper - d)
        previous = None if k % 4 == 0 else rng.uniform(-1.2, 1.2, n) * limits.velocity
        share = (1.0, 0.8)[k % 2]
        lo, hi = limits.velocity_box(q, previous, h, h, share)
        lo_ref, hi_ref = limits._velocity_box_arrays(q, previous, h, h, share)
        np.testing.assert_array_equal(lo, lo_ref)
        np.testing.assert_array_equal(hi, hi_ref)
        down, up = limits.stopping_speed(q, h, 0.95)
        near += bool(np.any(up < limits.velocity) or np.any(down < limits.velocity))
    assert near > 300  # the braking bound did bind on many of the states


def test_the_motion_box_in_floats_is_the_array_formula():
    limits = MotionLimits.from_robot(load_robot("cobot7"))
    rng = np.random.default_rng(3)
    for _ in range(2000):
        q = rng.uniform(limits.lower - 0.1, limits.upper + 0.1)
        qdot = rng.uniform(-1.5, 1.5, len(q)) * limits.velocity
        h = rng.choice([1e-3, 0.1])
        reach = limits.acceleration * h
        lo = np.maximum(-limits.velocity, qdot - reach)
        hi = np.minimum(limits.velocity, qdot + reach)
        lo, hi = np.minimum(lo, hi), np.maximum(lo, hi)
        low, high = limits.motion_box(q, qdot, h)
        np.testing.assert_array_equal(low, np.maximum(q + h * lo, limits.lower))
        np.testing.assert_array_equal(high, np.minimum(q + h * hi, limits.upper))


def test_the_float_sns_matches_the_reference_loop_on_random_states():
    robot = load_robot("cobot7")
    rng = np.random.default_rng(11)
    scaled = 0
    for _ in range(400):
        q = rng.uniform(robot.lower, robot.upper)
        J = robot.kinematics(q).jacobian[:3].copy()
        y = rng.normal(size=3) * 0.3
        z = rng.normal(size=7) * 0.2 if rng.random() < 0.7 else None
        v = rng.uniform(0.05, 1.0, 7)
        lo, hi = -v, v.copy()
        found = saturate(J, None, y, z, lo, hi, optional_z=False)
        ref = _reference_sns(J, y, z, lo, hi)
        s_ref = max(ref[0], 0.0)
        assert found.scale == pytest.approx(s_ref, rel=1e-6, abs=1e-9)
        if ref[0] >= 0.0:
            u_ref = np.minimum(np.maximum(ref[1] + ref[0] * ref[2], lo), hi)
            np.testing.assert_allclose(found.u, u_ref, rtol=1e-6, atol=1e-9)
            np.testing.assert_allclose(J.dot(found.u), found.scale * y, atol=1e-10)
        assert np.all(found.u >= lo) and np.all(found.u <= hi)
        scaled += found.scale < 1.0
    assert scaled > 50  # the box did bind


def test_the_box_projection_gives_a_whole_record_without_a_newton_step():
    """``project_in_box`` (bounds, no damped fallback) returns every field of
    ``CoordinateProjection``: its ``step`` reads ``None`` (the speed guard's motion test
    then compares the postures themselves), and its posture lies inside the box."""
    from projik.paths.targets import Target
    from projik.solve.correctors import CoordinateProjection, project_coordinates

    robot = load_robot("cobot7")
    q = robot.nominal.copy()
    goal = Target(robot.ee_pose(q).translation + np.array([0.0, 0.02, 0.0]))
    box = (q - 0.01, q + 0.01)  # too small to reach the goal: iterates are clipped
    proj = project_coordinates(robot, q, goal, bounds=box, damped_iterations=0)
    assert len(proj) == len(CoordinateProjection._fields)
    assert proj.step is None
    assert np.all(proj.q >= box[0]) and np.all(proj.q <= box[1])
    free = project_coordinates(robot, q, goal)  # the unbounded one keeps its last step
    assert free.converged and free.step is not None
    np.testing.assert_allclose(free.q, q + free.step, atol=1e-15)
