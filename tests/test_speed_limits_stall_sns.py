"""The saturation in the null space where the path used to stall (``limits="hard"``):
checked against an independent optimiser (scipy's linear programs and bounded least
squares) on small cases built to show each one."""

from __future__ import annotations

import numpy as np
from scipy.optimize import linprog

from projik.solve.pinv import DAMPING, SINGULAR_THRESHOLD
from projik.solve.saturation import saturate


def _largest_scale(J, y, lo, hi) -> float:
    """The largest s in [0, 1] with J u = s y for some u in [lo, hi] (a linear program),
    or -1 when none."""
    m, n = J.shape
    cost = np.zeros(n + 1)
    cost[-1] = -1.0
    found = linprog(cost, A_eq=np.hstack((J, -y[:, None])), b_eq=np.zeros(m),
                    bounds=[*zip(lo, hi, strict=True), (0.0, 1.0)], method="highs")
    return float(found.x[-1]) if found.status == 0 else -1.0


def test_a_joint_outside_its_box_that_the_task_barely_moves_is_fixed_on_it():
    # an arm at rest in its task (the path nearly still: a tiny task velocity) whose joint 0
    # must keep moving at 0.5 to 0.6 rad/s (the change of speed one step allows): the
    # others can hold the tool still against it, so the whole task fits
    rng = np.random.default_rng(3)
    J = rng.normal(size=(3, 8))
    y = 1e-7 * rng.normal(size=3)
    lo, hi = -np.ones(8), np.ones(8)
    lo[0], hi[0] = 0.5, 0.6
    assert _largest_scale(J, y, lo, hi) == 1.0  # the program: s = 1 fits
    sat = saturate(J, None, y, None, lo, hi)
    assert sat.scale == 1.0
    assert np.all(sat.u >= lo) and np.all(sat.u <= hi)
    assert np.allclose(J @ sat.u, y, rtol=0.0, atol=1e-12)
    assert 0 in sat.saturated  # joint 0 held on its box


def test_near_a_singularity_a_task_in_the_jacobians_range_is_scaled_not_stopped():
    # the smallest singular value below the threshold (the damped pseudo-inverse), the task
    # velocity orthogonal to its direction; from rest, one step's change of speed allows
    # +-0.005 rad/s: the task fits at a small scale, which the undamped program confirms
    rng = np.random.default_rng(7)
    U, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    V, _ = np.linalg.qr(rng.normal(size=(5, 5)))
    sigma = np.array([0.3, 0.08, 0.1 * SINGULAR_THRESHOLD])
    J = U @ np.hstack((np.diag(sigma), np.zeros((3, 2)))) @ V.T
    y = U[:, 0] * 0.2 + U[:, 1] * 0.05  # [m/s], no part along the singular direction
    lo, hi = -0.005 * np.ones(5), 0.005 * np.ones(5)
    best = _largest_scale(J, y, lo, hi)
    assert 0.0 < best < 1.0
    sat = saturate(J, None, y, None, lo, hi, (), SINGULAR_THRESHOLD, DAMPING)
    assert 0.2 * best < sat.scale <= best * (1 + 1e-9)
    assert np.all(sat.u >= lo - 1e-15) and np.all(sat.u <= hi + 1e-15)
    # the task done up to the damping: (sigma^2 / (sigma^2 + lambda^2)) on each direction
    done = U.T @ (J @ sat.u)
    assert np.allclose(done[:2] / (sat.scale * (U.T @ y)[:2]), 1.0, atol=0.05)
    assert abs(done[2]) < 1e-9
