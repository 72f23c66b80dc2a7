"""The single-pose solver on the catalogue's arms: the closed form where an arm has one
(EAIK, the optional ``analytic`` extra), and the search where it has none or is without it."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from projik.model.loading import load_robot
from projik.solve import closedform
from projik.solve.ik import IKSolver
from projik.solve.starts import Chain, chain_of

needs_eaik = pytest.mark.skipif(not closedform.available(),
                                reason='eaik is not installed (pip install "projik[analytic]")')

SIX = ("ur5", "kinova", "z1", "talos_arm")


def _targets(robot, count, seed):
    chain = chain_of(robot)
    rng = np.random.default_rng(seed)
    qs = chain.sample_low + chain.sample_span * rng.random((count, chain.n))
    return qs, [robot.ee_pose(q) for q in qs]


def _error(robot, q, target):
    M = robot.ee_pose(q)
    return (float(np.linalg.norm(M.translation - target.translation)),
            float(np.linalg.norm(pin.log3(target.rotation @ M.rotation.T))))


def _inside(chain: Chain, q) -> bool:
    return bool(np.all(q >= chain.lower) and np.all(q <= chain.upper))


@needs_eaik
@pytest.mark.parametrize("name", SIX)
def test_the_closed_form_gives_every_branch_inside_the_limits(name):
    robot = load_robot(name, geometry=False)
    chain = chain_of(robot)
    closed = chain.closed_form()
    assert closed is not None and closed.deviation <= closedform.AGREEMENT
    _, targets = _targets(robot, 20, 3)
    seed = chain.middle
    for target in targets:
        starts = closed.solutions(target.homogeneous, seed)
        assert starts, name
        for s in starts:
            assert _inside(chain, s)
        exact = [s for s in starts if max(_error(robot, s, target)) < 1e-9]
        assert exact, name  # the target's own configuration is one of the branches
        d = [float(np.sum((s - seed) ** 2)) for s in exact]
        assert d == sorted(d)  # nearest the seed first


@needs_eaik
@pytest.mark.parametrize("name", SIX + ("so101",))
def test_poses_are_solved_at_1e_12_without_iterating_much(name):
    robot = load_robot(name, geometry=False)
    solver = IKSolver(robot, timeout=None, max_iterations=500)
    _, targets = _targets(robot, 30, 5)
    for target in targets:
        sol = solver.solve(target, chain_of(robot).middle)
        assert sol.success and _inside(solver.chain, sol.q)
        dp, dr = _error(robot, sol.q, target)
        assert dp <= 1e-12 and dr <= 1e-12
        assert sol.iterations <= 3  # a closed-form start: at most a Newton polish


@needs_eaik
def test_the_solution_nearest_the_seed_is_the_one_returned():
    robot = load_robot("ur5", geometry=False)
    solver = IKSolver(robot, position_tolerance=1e-10, orientation_tolerance=1e-10,
                      timeout=None, max_iterations=500)
    qs, targets = _targets(robot, 10, 8)
    for q, target in zip(qs, targets, strict=True):
        near = solver.solve(target, q + 0.05)
        assert near.success and np.abs(near.q - q).max() < 1e-6


def test_without_a_closed_form_the_search_solves_the_same_arms():
    robot = load_robot("kinova", geometry=False)
    chain = chain_of(robot)
    kept = chain.closed_form()
    chain.use_closed_form(None)
    try:
        solver = IKSolver(robot, position_tolerance=1e-10, orientation_tolerance=1e-10,
                          timeout=None, max_iterations=2000)
        _, targets = _targets(robot, 20, 9)
        iterations = 0
        for target in targets:
            sol = solver.solve(target, chain.middle)
            assert sol.success and _inside(chain, sol.q)
            iterations += sol.iterations
        assert iterations > 0  # the search ran
    finally:
        chain.use_closed_form(kept)


def test_arms_without_a_closed_form_have_none():
    # a 7-joint arm (redundant), a 3-joint finger, an arm with a prismatic joint
    for name in ("panda", "finger_edu", "tiago"):
        assert chain_of(load_robot(name, geometry=False)).closed_form() is None
