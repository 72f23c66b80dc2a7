"""Argument checks at the public entry points (Target, ProjectedIK.step and reset,
solve_ik, solve_many): what is not a valid argument raises a ProjikError subclass that
says what was expected, before anything moves; a refused step or reset leaves the tracker
exactly as it was."""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest

import projik
from projik import _fast
from projik.errors import (
    DimensionError,
    DivergenceError,
    InvalidParameter,
    ProjectionError,
    ProjikError,
)
from projik.paths.targets import POSITION_BOUND, RATE_BOUND, Target, as_rotation
from projik.solve.batch import solve_many
from projik.solve.ik import IKSolver, pose_arrays, solve_ik

BUDGET = dict(timeout=None, max_iterations=3000)
HUGE_TWIST = np.array([1e308, 0.0, 0.0, 0.0, 0.0, 0.0])


def _tracker(robot, **config) -> tuple[projik.ProjectedIK, projik.LinearTrajectory]:
    """A tracker reset onto the start of a line, the line's targets anchored."""
    config = projik.TrackingConfig(**config)
    ik = projik.ProjectedIK(robot, config, projik.Manipulability())
    path = projik.LinearTrajectory(duration=1.0)
    if config.task == "pose":
        path = path.anchored(robot.ee_pose(robot.nominal).rotation)
    ik.reset(robot.nominal, path.target(0.0))
    return ik, path


def _unreadable(value, position):
    """A Target.from_arrays target (no checks) at ``position`` [m] with ``value`` as its
    linear velocity."""
    return Target.from_arrays(np.array(position, dtype=float), None,
                              np.array([value, 0.0, 0.0, 0.0, 0.0, 0.0]), np.zeros(6))


# ----------------------------------------------------------- class 4: the step API
@pytest.mark.parametrize("dt", [None, "0.001", 0.001 + 0j, True, np.bool_(True), math.nan,
                                math.inf, -0.001, 0.0, 1e300, [0.001], np.array([0.001])])
def test_step_refuses_a_dt_that_is_not_a_time_step(cobot7, dt):
    ik, path = _tracker(cobot7)
    before = ik.last
    with pytest.raises(InvalidParameter, match="dt must be"):
        ik.step(path.target(0.001), dt)
    assert ik.last is before


@pytest.mark.parametrize("dt", [1, np.float64(0.001), np.float32(0.001), np.int64(1)])
def test_step_takes_any_real_number_as_dt(cobot7, dt):
    ik, path = _tracker(cobot7, projection="none")
    result = ik.step(path.target(float(dt)), dt)
    assert type(result.h) is float and result.h == pytest.approx(float(dt))
    assert np.all(np.isfinite(result.q)) and np.all(np.isfinite(result.qdot))


@pytest.mark.parametrize("position, words", [
    ("0.5,0,0.3", "string"), ([0.5 + 1j, 0.0, 0.3], "complex"), ([True, False, True],
                                                                   "booleans"),
    (None, "None"), ([0.5, 0.0], "3 numbers"), ([[0.5, 0.0], [0.3]], "3 numbers"),
    ([math.nan, 0.0, 0.3], "not finite"), ([0.5, -math.inf, 0.3], "not finite"),
    ([2 * POSITION_BOUND, 0.0, 0.0], "at most"), ([0.5, "a", 0.3], "strings"),
    ([object(), 0.0, 0.3], "3 numbers"),
])
def test_target_refuses_a_position_that_is_not_three_numbers(position, words):
    with pytest.raises(InvalidParameter, match=words):
        Target(position)


@pytest.mark.parametrize("field", ["velocity", "acceleration"])
@pytest.mark.parametrize("value, words", [
    (HUGE_TWIST, "at most"), ([2 * RATE_BOUND, 0.0, 0.0], "at most"),
    ([0.0, math.nan, 0.0], "not finite"), ("1,2,3", "string"), ([1j, 0, 0], "complex"),
    ([0.0] * 4, "3 \\(linear\\) or 6"),
])
def test_target_refuses_a_twist_that_is_not_finite_and_bounded(field, value, words):
    with pytest.raises(InvalidParameter, match=words):
        Target([0.5, 0.0, 0.3], **{field: value})


def test_target_takes_numbers_within_the_bounds():
    target = Target((POSITION_BOUND, -POSITION_BOUND, 0), velocity=[RATE_BOUND] * 6,
                    acceleration=np.array([-RATE_BOUND, 0.0, 0.0], dtype=np.float32))
    assert target.position.tolist() == [POSITION_BOUND, -POSITION_BOUND, 0.0]
    assert target.velocity.dtype == float and target.acceleration.tolist()[0] == -RATE_BOUND


@pytest.mark.filterwarnings("ignore:overflow:RuntimeWarning")
def test_a_huge_twist_is_refused_or_diverges_and_the_tracker_is_kept(cobot7):
    """1e308 m/s is refused by Target; given unchecked (Target.from_arrays), the law's
    motion is not finite: DivergenceError, and the tracker is where it was."""
    with pytest.raises(InvalidParameter, match="velocity"):
        Target([0.5, 0.0, 0.4], velocity=HUGE_TWIST)
    for config in (dict(), dict(level="acceleration", weight="mass")):
        ik, path = _tracker(cobot7, **config)
        before = ik.last
        with pytest.raises(DivergenceError, match="not finite") as info:
            ik.step(_unreadable(1e308, path.target(0.001).position), 0.001)
        assert info.value.status == "diverged" and ik.last is before
        result = ik.step(path.target(0.001), 0.001)
        assert np.all(np.isfinite(result.qdot)) and result.position_error <= 1e-12


@pytest.mark.parametrize("kwargs, error, words", [
    (dict(qdot0=np.full(7, 1e300)), InvalidParameter, "qdot0 must be at most"),
    (dict(qdot0=[0.0] * 6), DimensionError, "qdot0 has 6 values"),
    (dict(qdot0="0,0,0,0,0,0,0"), InvalidParameter, "string"),
    (dict(q0=np.full(7, math.nan)), InvalidParameter, "q0 is not finite"),
    (dict(q0=np.full(7, 1e300)), InvalidParameter, "q0 must be at most"),
    (dict(q0=[0.0] * 8), DimensionError, "q0 has 8 values"),
    (dict(q0=np.zeros(7, dtype=complex)), InvalidParameter, "complex"),
    (dict(q0=None), InvalidParameter, "q0"),
    (dict(t=math.inf), InvalidParameter, "t must be a finite number"),
    (dict(t="0"), InvalidParameter, "t must be a finite number"),
    (dict(max_iterations=-1), InvalidParameter, "max_iterations"),
    (dict(target="the start"), InvalidParameter, "projik Target"),
    (dict(target=Target([3.0, 0.0, 0.0])), ProjectionError, "out of reach"),
])
def test_reset_refuses_bad_arguments_and_keeps_the_tracker(cobot7, kwargs, error, words):
    ik, path = _tracker(cobot7, level="acceleration")
    twin, _ = _tracker(cobot7, level="acceleration")
    before = ik.last
    arguments = dict(q0=cobot7.nominal, target=path.target(0.0)) | kwargs
    with pytest.raises(error, match=words):
        ik.reset(**arguments)
    assert ik.last is before
    _assert_same_steps(ik, twin, path)


def test_reset_without_a_target_takes_the_velocity_it_is_given(cobot7):
    ik, _ = _tracker(cobot7, projection="none")
    qdot0 = np.full(7, RATE_BOUND * 1e-7)
    start = ik.reset(cobot7.nominal, qdot0=qdot0)
    nxt = ik.step(Target(start.position), 0.001)
    np.testing.assert_array_equal(nxt.q, cobot7.nominal + 0.001 * qdot0)


def _bad_calls(ik: projik.ProjectedIK, path, robot) -> list:
    """Calls that must be refused, each a zero-argument function."""
    good = path.target(0.002)
    calls = [lambda dt=dt: ik.step(good, dt)
             for dt in (None, "0.001", 1j, True, math.nan, math.inf, -1.0, 0.0, 1e300)]
    if ik.config.coordinate:  # without the projection nothing is out of reach
        calls.append(lambda: ik.step(Target([3.0, 0.0, 0.0]), 0.001))
    if ik.config.level == "velocity" or ik.config.velocity:  # the law reads the twist
        calls += [lambda: ik.step(_unreadable(1e308, good.position), 0.001),
                  lambda: ik.step(_unreadable(math.nan, good.position), 0.001)]
    calls += [lambda: ik.step("target", 0.001),
              lambda: ik.reset(robot.nominal, good, qdot0=np.full(7, 1e300)),
              lambda: ik.reset(np.full(7, math.nan), good),
              lambda: ik.reset(robot.nominal[:6], good),
              lambda: ik.reset(robot.nominal, Target([3.0, 0.0, 0.0]))]
    return calls


def _assert_same_steps(ik, twin, path, steps: int = 5) -> None:
    """The next steps of ``ik`` and ``twin`` give the same numbers, to the bit."""
    for k in range(steps):
        t = 0.002 + 0.001 * k
        a, b = ik.step(path.target(t), 0.001), twin.step(path.target(t), 0.001)
        assert a.t == b.t and a.held == b.held and a.error_floats == b.error_floats
        for x, y in ((a.q, b.q), (a.qdot, b.qdot), (a.qddot, b.qddot),
                     (a.placement, b.placement)):
            np.testing.assert_array_equal(x, y)


@pytest.mark.filterwarnings("ignore:overflow:RuntimeWarning")
@pytest.mark.parametrize("config", [
    dict(), dict(level="acceleration", weight="mass"), dict(task="pose"),
    dict(level="acceleration", projection="none"),
])
def test_a_refused_call_leaves_the_tracker_exactly_as_it_was(cobot7, config):
    """After every refused call, the next valid steps give bit-identical results to a
    tracker that never saw the bad calls."""
    ik, path = _tracker(cobot7, **config)
    twin, _ = _tracker(cobot7, **config)
    a, b = ik.step(path.target(0.001), 0.001), twin.step(path.target(0.001), 0.001)
    np.testing.assert_array_equal(a.q, b.q)
    refused = 0
    for call in _bad_calls(ik, path, cobot7):
        before = ik.last
        with pytest.raises(ProjikError):
            call()
        assert ik.last is before
        refused += 1
    assert refused == len(_bad_calls(ik, path, cobot7))
    _assert_same_steps(ik, twin, path)


def test_the_pose_task_refuses_a_position_target(cobot7):
    ik, path = _tracker(cobot7, task="pose")
    with pytest.raises(InvalidParameter, match="rotation"):
        ik.step(Target([0.5, 0.0, 0.4]), 0.001)


# ------------------------------------------------- class 5: single-pose and batch edges
NOT_ROTATIONS = {"2I": 2.0 * np.eye(3), "reflection": np.diag([1.0, 1.0, -1.0]),
                 "zeros": np.zeros((3, 3)), "shear": np.array([[1.0, 0.1, 0.0], [0, 1, 0],
                                                               [0, 0, 1]])}


@pytest.mark.parametrize("name", list(NOT_ROTATIONS))
def test_a_placement_whose_rotation_is_not_one_is_refused_as_a_target_is(cobot7, name):
    R = NOT_ROTATIONS[name]
    placement = pin.SE3(R, np.array([0.5, 0.0, 0.4]))
    H = np.eye(4)
    H[:3, :3], H[:3, 3] = R, [0.5, 0.0, 0.4]
    for target in (placement, H):
        with pytest.raises(InvalidParameter, match="proper rotation"):
            solve_ik(cobot7, target, **BUDGET)
        with pytest.raises(InvalidParameter, match="proper rotation"):
            pose_arrays(target)
    with pytest.raises(InvalidParameter, match="proper rotation"):
        Target([0.5, 0.0, 0.4], R)
    with pytest.raises(InvalidParameter, match="proper rotation"):
        as_rotation(R)


def test_a_rotation_is_checked_within_a_tolerance(cobot7):
    R = cobot7.ee_pose(cobot7.nominal).rotation
    rounded = np.round(R, 6)  # as a file would give it
    assert Target([0.5, 0.0, 0.4], rounded).rotation.tolist() == rounded.tolist()
    with pytest.raises(InvalidParameter, match="proper rotation"):
        Target([0.5, 0.0, 0.4], R * (1.0 + 1e-4))


@pytest.mark.parametrize("last_row", [[1.0, 0.0, 0.0, 1.0], [0.0, 0.0, 0.0, 2.0],
                                      [0.0, 0.0, 0.0, 0.0], [0.0, 0.0, 1e-9, 1.0]])
def test_a_4x4_matrix_whose_last_row_is_not_0001_is_refused(cobot7, last_row):
    H = cobot7.ee_pose(cobot7.nominal).homogeneous
    assert solve_ik(cobot7, H, **BUDGET).success
    H[3] = last_row
    with pytest.raises(InvalidParameter, match=r"last row must be \[0, 0, 0, 1\]"):
        solve_ik(cobot7, H, **BUDGET)


@pytest.mark.parametrize("target", [np.full((4, 4), math.nan), "0.5,0,0.3", np.zeros(5),
                                    [0.5 + 1j, 0.0, 0.3], [2 * POSITION_BOUND, 0.0, 0.0]])
def test_solve_ik_refuses_a_target_that_is_not_a_pose(cobot7, target):
    with pytest.raises(InvalidParameter):
        solve_ik(cobot7, target, **BUDGET)


@pytest.mark.parametrize("random_state", [-1, "x", 1.5, True, [1, -2], object()])
def test_solve_ik_refuses_a_bad_random_state_before_solving(cobot7, random_state):
    """Refused up front, even when the solve would need no restart (the state is then
    never used)."""
    goal = cobot7.ee_pose(cobot7.nominal)
    assert solve_ik(cobot7, goal, cobot7.nominal, **BUDGET).restarts == 0
    with pytest.raises(InvalidParameter, match="random_state"):
        solve_ik(cobot7, goal, cobot7.nominal, random_state=random_state, **BUDGET)
    with pytest.raises(InvalidParameter, match="random_state"):
        IKSolver(cobot7, **BUDGET).solve(goal, random_state=random_state)


@pytest.mark.parametrize("random_state", [None, 7, np.int64(7), (7, 3),
                                          np.random.default_rng(7),
                                          np.random.SeedSequence(7)])
def test_solve_ik_takes_what_numpy_seeds_with(cobot7, random_state):
    goal = cobot7.ee_pose(cobot7.nominal)
    assert solve_ik(cobot7, goal, random_state=random_state, **BUDGET).success


@pytest.mark.parametrize("seed, error", [
    ("0,0,0,0,0,0,0", InvalidParameter), (np.full(7, math.nan), InvalidParameter),
    (np.full(7, 1e300), InvalidParameter), (np.zeros(7, dtype=complex), InvalidParameter),
    (np.zeros(6), DimensionError), ([[0.0] * 7] * 2, DimensionError),
])
def test_solve_ik_refuses_a_bad_seed(cobot7, seed, error):
    with pytest.raises(error, match="seed"):
        solve_ik(cobot7, np.array([0.3, 0.1, 0.4]), seed, **BUDGET)


def _batch(n: int = 20) -> list[np.ndarray]:
    return [np.array([0.3, 0.01 * i, 0.4]) for i in range(n)]


@pytest.fixture
def no_workers(monkeypatch):
    """joblib's loky pool, made to fail if a batch reaches it."""
    from joblib.externals import loky

    def refuse(*args, **kwargs):
        raise AssertionError("a worker was started")

    monkeypatch.setattr(loky, "get_reusable_executor", refuse)


@pytest.mark.parametrize("workers", [1, 2])
def test_a_batch_with_a_nan_target_names_its_index(workers, no_workers):
    targets = _batch()
    targets[17] = np.array([0.3, math.nan, 0.4])
    done = []
    with pytest.raises(InvalidParameter, match="target 17: position is not finite"):
        solve_many("cobot7", targets, workers=workers, progress=lambda *a: done.append(a),
                   **BUDGET)
    with pytest.raises(InvalidParameter, match="target 117: "):
        solve_many("cobot7", targets, workers=workers, first_index=100, **BUDGET)
    assert done == []


@pytest.mark.parametrize("workers", [1, 2])
def test_a_batch_with_a_bad_seed_row_names_it_before_any_worker(cobot7, workers, no_workers):
    seeds = np.tile(cobot7.nominal, (20, 1))
    seeds[3, 2] = math.nan
    with pytest.raises(InvalidParameter, match="seed 3 is not finite"):
        solve_many("cobot7", _batch(), seeds, workers=workers, **BUDGET)
    rows = list(np.tile(cobot7.nominal, (20, 1)))
    rows[5] = rows[5][:6]
    with pytest.raises(DimensionError, match="seed 5 has 6 values"):
        solve_many("cobot7", _batch(), rows, workers=workers, **BUDGET)
    with pytest.raises(DimensionError, match="seeds must be one configuration or one per"):
        solve_many("cobot7", _batch(), seeds[:5], workers=workers, **BUDGET)
    with pytest.raises(InvalidParameter, match="seeds"):
        solve_many("cobot7", _batch(), np.full(7, math.inf), workers=workers, **BUDGET)


@pytest.mark.parametrize("kwargs, words", [
    (dict(random_state=-1), "random_state"), (dict(random_state="x"), "random_state"),
    (dict(random_state=1.5), "random_state"), (dict(random_state=True), "random_state"),
    (dict(random_state=np.random.default_rng(0)), "random_state"),
    (dict(chunk_size=-1), "chunk_size"), (dict(chunk_size=0), "chunk_size"),
    (dict(first_index=-1), "first_index"), (dict(progress="yes"), "progress"),
    (dict(tolerance=1e-9), "unknown solver option tolerance"),
])
@pytest.mark.parametrize("workers", [1, 2])
def test_a_batch_refuses_its_other_arguments_up_front(workers, kwargs, words, no_workers):
    with pytest.raises(InvalidParameter, match=words):
        solve_many("cobot7", _batch(), workers=workers, **(BUDGET | kwargs))


def test_a_checked_batch_still_solves_every_row(cobot7):
    seeds = [cobot7.nominal.tolist()] * 4
    sols = solve_many("cobot7", _batch(4), seeds, random_state=np.int64(3), **BUDGET)
    assert [s.success for s in sols] == [True] * 4


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
@pytest.mark.parametrize("n", [3, 6, 7, 9])
def test_the_finiteness_test_of_the_step_sees_every_entry(n, bad):
    """The step's test of the law's motion (the BLAS norm) is not finite as soon as one
    entry is not, wherever it is, and is the norm otherwise."""
    x = np.linspace(-1.0, 1.0, n)
    assert _fast.dnrm2(x) == pytest.approx(np.linalg.norm(x), rel=1e-15)
    assert _fast.dnrm2(np.full(n, 1e300)) == pytest.approx(math.sqrt(n) * 1e300)
    for i in range(n):
        y = x.copy()
        y[i] = bad
        assert not math.isfinite(_fast.dnrm2(y))


@pytest.mark.parametrize("field, value", [("dt", True), ("alpha", False), ("tol", True),
                                          ("acceleration_limit", True),
                                          ("acceleration_limit", 0.0),
                                          ("max_iterations", True)])
def test_tracking_config_refuses_booleans_and_bad_limits(field, value):
    from projik.solve.step import TrackingConfig
    with pytest.raises(InvalidParameter, match=field):
        TrackingConfig(**{field: value})
