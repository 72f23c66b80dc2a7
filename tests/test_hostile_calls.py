"""The step API and the single-pose solver under hypothesis: generated arguments (time
steps of every type and value; targets with random, huge and non-finite positions,
velocities, accelerations and rotations; postures and joint velocities; seeds and random
states). Each call ends in success with finite numbers or in a ProjikError, never another
exception; a refused call leaves the tracker as it was (its next step is bit for bit that
of a tracker that never saw the call), and the tracker stays usable."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pinocchio as pin
import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

import projik
from projik.errors import ProjikError
from projik.paths.targets import Target
from projik.solve.ik import IKSolver

SETTINGS = settings(max_examples=150, deadline=None, derandomize=True,
                    suppress_health_check=[HealthCheck.too_slow])
CONFIGS = (dict(), dict(task="pose", level="acceleration", weight="mass"),
           dict(level="acceleration", projection="velocity"))
DT0 = 0.001

# ------------------------------------------------------------------- strategies
ODD = st.one_of(st.none(), st.booleans(), st.complex_numbers(), st.text(max_size=6),
                st.just("0.001"), st.just(object()), st.just([0.001]))
FLOAT = st.floats(allow_nan=True, allow_infinity=True)
SCALAR = st.one_of(FLOAT, st.floats(-2.0, 2.0), st.integers(-10, 10),
                   st.sampled_from([1e6, -1e6, 1e7, 1e154, 1e300, 1e308, 5e-324]))
GOOD_DT = st.floats(1e-4, 1e-2)
DT = st.one_of(GOOD_DT, GOOD_DT, GOOD_DT, FLOAT, st.integers(-3, 3),
               st.sampled_from([1e-9, 1e-10, 1e6, 1e7, np.float32(0.002), np.int64(1)]), ODD)


def vectors(size: int, scale: float):
    """Vectors around zero of ``size`` entries (of ``scale``), wild ones, wrong sizes and
    things that are not vectors."""
    good = st.lists(st.floats(-scale, scale), min_size=size, max_size=size)
    return st.one_of(
        good, good, good, st.lists(st.sampled_from([0.0, scale, -scale]), min_size=size,
                                   max_size=size),
        st.lists(SCALAR, min_size=size, max_size=size),
        st.lists(st.floats(-scale, scale), max_size=size + 3), ODD,
        st.lists(st.one_of(SCALAR, ODD), min_size=size, max_size=size))


@st.composite
def rotations(draw):
    """``None``, random rotations, rotations a little off, and matrices that are none."""
    kind = draw(st.sampled_from(["none", "unit", "unit", "unit", "off", "any", "odd"]))
    if kind == "none":
        return None
    if kind == "odd":
        return draw(ODD)
    if kind == "any":
        return draw(st.lists(st.lists(SCALAR, min_size=3, max_size=3), min_size=3,
                             max_size=3))
    w = draw(st.lists(st.floats(-1.0, 1.0), min_size=4, max_size=4))
    norm = math.sqrt(sum(x * x for x in w))
    q = pin.Quaternion(*(np.array(w) / norm)) if norm > 0.1 else pin.Quaternion(1, 0, 0, 0)
    R = q.toRotationMatrix()
    return R + draw(st.floats(-1e-3, 1e-3)) * np.eye(3) if kind == "off" else R


# -------------------------------------------------------------------- trackers
_TRACKERS: dict = {}


def _tracker(robot, index: int):
    """The tracker of ``CONFIGS[index]`` (made once), its line, and the reference step
    from the start: what the first step of a tracker gives that saw nothing else."""
    if index not in _TRACKERS:
        config = projik.TrackingConfig(**CONFIGS[index])
        ik = projik.ProjectedIK(robot, config, projik.Manipulability())
        path = projik.LinearTrajectory(duration=1.0)
        if config.task == "pose":
            path = path.anchored(robot.ee_pose(robot.nominal).rotation)
        ik.reset(robot.nominal, path.target(0.0))
        _TRACKERS[index] = (ik, path, ik.step(path.target(DT0), DT0))
    ik, path, reference = _TRACKERS[index]
    ik.reset(robot.nominal, path.target(0.0))
    return ik, path, reference


def _assert_finite(result: projik.StepResult) -> None:
    for array in (result.q, result.qdot, result.qddot, result.placement, result.jacobian,
                  result.velocity_desired, result.position_desired):
        assert np.all(np.isfinite(array)), result
    assert all(map(math.isfinite, result.error_floats + (result.t, result.h, result.phi)))


def _assert_as_before(ik, path, before, reference) -> None:
    """Nothing moved: the last record is the same, and the next step is the reference's."""
    assert ik.last is before
    result = ik.step(path.target(DT0), DT0)
    assert result.error_floats == reference.error_floats
    for a, b in ((result.q, reference.q), (result.qdot, reference.qdot),
                 (result.qddot, reference.qddot)):
        np.testing.assert_array_equal(a, b)


def _call(function, *args, **kwargs):
    """``function(*args, **kwargs)``, or the ProjikError it raised (anything else fails
    the test); numpy's overflow warnings of a diverging law are not the point here."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        try:
            return function(*args, **kwargs)
        except ProjikError as exc:
            event(f"{getattr(function, '__name__', '?')}: {type(exc).__name__}")
            return exc


# ------------------------------------------------------------------------ tests
@SETTINGS
@given(index=st.integers(0, len(CONFIGS) - 1), dt=DT,
       offset=st.one_of(vectors(3, 0.03), st.just([0.0, 0.0, 0.0])),
       rotation=rotations(), velocity=st.one_of(st.none(), vectors(3, 2.0), vectors(6, 1e6)),
       acceleration=st.one_of(st.none(), vectors(6, 10.0)))
def test_a_generated_step_succeeds_finite_or_raises_a_projik_error(
        cobot7, index, dt, offset, rotation, velocity, acceleration):
    ik, path, reference = _tracker(cobot7, index)
    before = ik.last
    start = path.target(DT0)
    try:
        position = start.position + np.asarray(offset, dtype=float)
    except (TypeError, ValueError):  # not numbers: given as they are
        position = offset
    if isinstance(rotation, str) and rotation == "":
        rotation = start.rotation
    target = _call(Target, position, rotation, velocity, acceleration)
    if isinstance(target, ProjikError):
        target = start  # the target refused: the time step alone
    outcome = _call(ik.step, target, dt)
    if isinstance(outcome, ProjikError):
        _assert_as_before(ik, path, before, reference)
    else:
        _assert_finite(outcome)
        after = _call(ik.step, Target(outcome.position, target.rotation), DT0)
        if not isinstance(after, ProjikError):
            _assert_finite(after)


@SETTINGS
@given(index=st.integers(0, len(CONFIGS) - 1),
       q0=st.one_of(vectors(7, 0.3), st.just(None)), qdot0=st.one_of(st.none(),
                                                                     vectors(7, 1e6)),
       t=st.one_of(st.just(0.0), SCALAR, ODD), with_target=st.booleans())
def test_a_generated_reset_succeeds_finite_or_raises_a_projik_error(
        cobot7, index, q0, qdot0, t, with_target):
    """``q0`` is an offset from the nominal posture when it is 7 numbers."""
    ik, path, reference = _tracker(cobot7, index)
    before = ik.last
    try:
        q0 = cobot7.nominal + np.asarray(q0, dtype=float)
    except (TypeError, ValueError):
        pass
    target = path.target(0.0) if with_target else None
    outcome = _call(ik.reset, q0, target, qdot0, t)
    if isinstance(outcome, ProjikError):
        _assert_as_before(ik, path, before, reference)
        return
    assert np.all(np.isfinite(outcome.q)) and np.all(np.isfinite(outcome.qdot))
    assert math.isfinite(outcome.t)
    nxt = _call(ik.step, Target(outcome.position, ik.last.placement[:3, :3]), DT0)
    if not isinstance(nxt, ProjikError):
        _assert_finite(nxt)


@pytest.fixture(scope="module")
def solver(cobot7):
    return IKSolver(cobot7, timeout=None, max_iterations=40)


@st.composite
def poses(draw):
    """Targets as solve_ik takes them, good and bad: placements and (4, 4) matrices of
    generated rotations and last rows, positions, Targets, odd things."""
    kind = draw(st.sampled_from(["se3", "matrix", "position", "odd"]))
    p = draw(st.lists(st.one_of(st.floats(-0.6, 0.6), SCALAR), min_size=3, max_size=3))
    if kind == "odd":
        return draw(st.one_of(ODD, vectors(3, 0.6)))
    if kind == "position":
        return p
    R = draw(rotations())
    R = np.eye(3) if R is None or isinstance(R, str) else R
    try:
        H = np.eye(4)
        H[:3, :3], H[:3, 3] = np.asarray(R, dtype=float), p
    except (TypeError, ValueError):
        return R
    if draw(st.booleans()):
        H[3] = draw(st.lists(st.sampled_from([0.0, 1.0, 1e-9, math.nan]), min_size=4,
                             max_size=4))
    return pin.SE3(H[:3, :3].copy(), H[:3, 3].copy()) if kind == "se3" else H


@SETTINGS
@given(target=poses(), seed=st.one_of(st.none(), vectors(7, 2.0)),
       random_state=st.one_of(st.integers(-3, 2**70), st.none(), ODD,
                              st.floats(allow_nan=True)))
def test_a_generated_solve_succeeds_finite_or_raises_a_projik_error(
        solver, target, seed, random_state):
    outcome = _call(solver.solve, target, seed, random_state)
    if not isinstance(outcome, ProjikError):
        assert np.all(np.isfinite(outcome.q)) and math.isfinite(outcome.position_error)
        assert outcome.orientation_error is None or math.isfinite(outcome.orientation_error)
