"""Waypoint paths (stops and blend, with and without orientations, timed by ``t`` or by
speed limits) and waypoint files: derivatives against central finite differences of the
position and of the rotation, the curve through every waypoint, continuity of the twist
and its derivative across waypoints (blend), stops and rest at the ends, the speed limits,
every malformed file as a PathFileError naming line and column, and the command line."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from projik.cli.run_trajectory import main
from projik.errors import InvalidParameter, PathFileError
from projik.paths.targets import Path as PathProtocol
from projik.paths.waypoints import DEFAULT_ANGULAR_SPEED_LIMIT, WaypointPath, load_waypoints

REPO = Path(__file__).resolve().parents[1]
SEAM = REPO / "examples" / "seam.csv"
H = 1e-5  # central-difference step [s]

X = np.array([[0.50, -0.20, 0.30], [0.53, -0.12, 0.34], [0.50, 0.00, 0.40],
              [0.56, 0.08, 0.41], [0.52, 0.16, 0.47], [0.50, 0.24, 0.45]])
ROTATION_VECTORS = np.array([[0.0, 0.0, 0.0], [0.2, -0.1, 0.3], [0.5, 0.2, 0.1],
                             [0.3, 0.6, -0.4], [1.2, 0.4, 0.2], [1.0, -0.8, 1.5]])
R = np.array([pin.exp3(r) for r in ROTATION_VECTORS])


def _wxyz(rotation) -> list[float]:
    q = pin.Quaternion(rotation)
    return [q.w, q.x, q.y, q.z]


Q = np.array([_wxyz(r) for r in R])
Q[3] *= -1.0  # the same orientation with the other sign: the path must not care
T = np.array([0.0, 0.6, 1.5, 1.9, 2.8, 3.5])


def _paths() -> dict[str, WaypointPath]:
    limits = {"speed_limit": 0.2, "angular_speed_limit": 0.8}
    return {
        "stops-positions-speed": WaypointPath(X, speed_limit=0.2),
        "stops-positions-t": WaypointPath(X, times=T),
        "stops-quaternions-speed": WaypointPath(X, Q, **limits),
        "stops-quaternions-t": WaypointPath(X, Q, T),
        "blend-positions-speed": WaypointPath(X, speed_limit=0.2, blend=True),
        "blend-positions-t": WaypointPath(X, times=T, blend=True),
        "blend-quaternions-speed": WaypointPath(X, Q, blend=True, **limits),
        "blend-quaternions-t": WaypointPath(X, Q, T, blend=True),
        "blend-quaternions-late-start": WaypointPath(X, Q, T + 0.5, blend=True),
    }


PATHS = _paths()


def _times_near_waypoints(path: WaypointPath, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    inner = path.times[1:-1]
    return np.concatenate((rng.uniform(2 * H, path.duration - 2 * H, 25),
                           inner + 1e-3, inner - 1e-3, inner + 3 * H, inner - 3 * H))


def _twist_fd(path, t: float) -> tuple[np.ndarray, np.ndarray]:
    plus, minus = path.target(t + H), path.target(t - H)
    v = (plus.position - minus.position) / (2 * H)
    w = (np.zeros(3) if plus.rotation is None
         else pin.log3(plus.rotation @ minus.rotation.T) / (2 * H))
    return np.concatenate((v, w)), (plus.velocity - minus.velocity) / (2 * H)


# -------------------------------------------------------------------------- derivatives
@pytest.mark.parametrize("name", list(PATHS))
def test_twist_and_acceleration_match_finite_differences(name):
    path = PATHS[name]
    err_v = err_a = scale_v = scale_a = 0.0
    for t in _times_near_waypoints(path, 1):
        target = path.target(float(t))
        fd_v, fd_a = _twist_fd(path, float(t))
        err_v = max(err_v, float(np.max(np.abs(target.velocity - fd_v))))
        err_a = max(err_a, float(np.max(np.abs(target.acceleration - fd_a))))
        scale_v = max(scale_v, float(np.max(np.abs(target.velocity))))
        scale_a = max(scale_a, float(np.max(np.abs(target.acceleration))))
    assert scale_v > 0.05 and scale_a > 0.05  # the path moves
    # measured: <= 5e-9 and 8e-8 on these paths; a missing term of the angular
    # acceleration gives 7e-2 or more
    assert err_v <= 1e-7 * (1.0 + scale_v)
    assert err_a <= 1e-6 * (1.0 + scale_a)


@pytest.mark.parametrize("name", list(PATHS))
def test_targets_sample_and_target_agree(name):
    path = PATHS[name]
    times = np.concatenate(([-1.0, 0.0, path.duration, path.duration + 1.0], path.times,
                            _times_near_waypoints(path, 2)))
    many = path.targets(times)
    x, v, a = path.sample_many(times)
    for k, t in enumerate(times):
        one = path.target(float(t))
        np.testing.assert_array_equal(many[k].position, one.position)
        np.testing.assert_array_equal(many[k].velocity, one.velocity)
        np.testing.assert_array_equal(many[k].acceleration, one.acceleration)
        np.testing.assert_array_equal(x[k], one.position)
        np.testing.assert_array_equal(v[k], one.linear_velocity)
        np.testing.assert_array_equal(a[k], one.linear_acceleration)
        assert (one.rotation is None) == (path.rotations is None)
    assert isinstance(path, PathProtocol)
    assert path.points(11).shape == (11, 3)


# ------------------------------------------------------------------------- geometry
@pytest.mark.parametrize("name", list(PATHS))
def test_passes_through_every_waypoint_at_its_time(name):
    path = PATHS[name]
    for i, target in enumerate(path.targets(path.times)):
        np.testing.assert_allclose(target.position, X[i], rtol=0, atol=1e-15)
        if path.rotations is not None:
            np.testing.assert_allclose(target.rotation, R[i], rtol=0, atol=1e-14)
    if "-t" in name or "late-start" in name:
        np.testing.assert_allclose(path.times, T + (0.5 if "late" in name else 0.0),
                                   rtol=0, atol=1e-12)


@pytest.mark.parametrize("name", list(PATHS))
def test_rest_to_rest_at_both_ends(name):
    path = PATHS[name]
    for t in (0.0, path.duration):
        target = path.target(t)
        np.testing.assert_array_equal(target.velocity, np.zeros(6))
        np.testing.assert_array_equal(target.acceleration, np.zeros(6))
    # the law tends to rest smoothly: 1e-6 s inside, velocity O(dt^2) and acceleration O(dt)
    start, end = path.times[0], path.duration
    for t in (start + 1e-6, end - 1e-6):
        target = path.target(t)
        assert np.max(np.abs(target.velocity)) <= 1e-8
        assert np.max(np.abs(target.acceleration)) <= 1e-3


@pytest.mark.parametrize("name", [n for n in PATHS if n.startswith("stops")])
def test_stops_at_every_waypoint_and_goes_straight(name):
    path = PATHS[name]
    for i, t in enumerate(path.times):
        target = path.target(float(t))
        np.testing.assert_array_equal(target.velocity, np.zeros(6))
        np.testing.assert_array_equal(target.acceleration, np.zeros(6))
        if 0 < i:  # just before the stop the speed is tiny, in the middle it is not
            assert np.linalg.norm(path.target(float(t) - 1e-6).velocity) <= 1e-8
            mid = 0.5 * (path.times[i - 1] + t)
            assert np.linalg.norm(path.target(float(mid)).linear_velocity) > 1e-3
    # between two waypoints the position stays on the segment, the rotation turns about
    # one fixed world axis (the shortest way, whatever the quaternion's sign)
    for i in range(len(X) - 1):
        ts = np.linspace(path.times[i], path.times[i + 1], 9)[1:-1]
        d = X[i + 1] - X[i]
        for target in path.targets(ts):
            assert np.linalg.norm(np.cross(target.position - X[i], d)) <= 1e-15
            if path.rotations is not None:
                axis = pin.log3(R[i].T @ R[i + 1])
                assert np.linalg.norm(axis) <= math.pi
                world = R[i] @ axis
                assert np.linalg.norm(np.cross(target.angular_velocity, world)) <= 1e-13


@pytest.mark.parametrize("name", [n for n in PATHS if n.startswith("blend")])
def test_blend_is_twice_differentiable_across_waypoints(name):
    """Left and right limits at each inner waypoint (t_i -/+ 1e-7 s) agree: the jump is no
    larger than the change a continuous twist makes over 2e-7 s (bounded by the slope over
    +/- 1e-4 s); a jump of the twist or of its derivative would exceed it by far."""
    path = PATHS[name]
    delta, wide = 1e-7, 1e-4
    for t in path.times[1:-1]:
        left, right = path.target(t - delta), path.target(t + delta)
        far_left, far_right = path.target(t - wide), path.target(t + wide)
        for field in ("velocity", "acceleration"):
            jump = np.abs(getattr(right, field) - getattr(left, field))
            slope = np.abs(getattr(far_right, field) - getattr(far_left, field)) / (2 * wide)
            assert np.all(jump <= 4.0 * slope * 2 * delta + 1e-12), (field, t, jump)
        # and it does not stop there
        assert np.linalg.norm(path.target(float(t)).velocity) > 1e-3


def test_stops_are_not_blended():
    """The continuity test above tells a C2 blend from a curve that is not: the stops
    version has zero velocity at each waypoint, the blend does not."""
    stops, blend = PATHS["stops-positions-t"], PATHS["blend-positions-t"]
    for t in T[1:-1]:
        assert np.linalg.norm(stops.target(float(t)).velocity) == 0.0
        assert np.linalg.norm(blend.target(float(t)).velocity) > 1e-2


def test_blend_rotation_unwraps_a_turn_of_more_than_pi():
    """Waypoints about +z by 0, 1.5, 3.0, 4.5 and 6.0 rad (each log3 <= pi): the blend turns
    on one way through the whole 6 rad, never back by 2 pi."""
    angles = [0.0, 1.5, 3.0, 4.5, 6.0]
    quats = [_wxyz(pin.exp3(np.array([0.0, 0.0, a]))) for a in angles]
    positions = np.column_stack((np.linspace(0.4, 0.5, 5), np.zeros(5), np.full(5, 0.3)))
    path = WaypointPath(positions, quats, times=[0.0, 1.0, 2.0, 3.0, 4.0], blend=True)
    ts = np.linspace(0.0, 4.0, 801)
    targets = path.targets(ts)
    heading = np.unwrap([math.atan2(t.rotation[1, 0], t.rotation[0, 0]) for t in targets])
    assert heading[-1] == pytest.approx(6.0, abs=1e-12)
    assert np.all(np.diff(heading) >= -1e-12)
    assert all(t.angular_velocity[2] >= -1e-12 for t in targets)


def test_blend_quaternion_sign_does_not_matter():
    flipped = Q * np.array([[1], [-1], [1], [-1], [-1], [1]])
    a = WaypointPath(X, Q, T, blend=True)
    b = WaypointPath(X, flipped, T, blend=True)
    for ta, tb in zip(a.targets(np.linspace(0, 3.5, 50)), b.targets(np.linspace(0, 3.5, 50)),
                      strict=True):
        np.testing.assert_allclose(ta.rotation, tb.rotation, rtol=0, atol=1e-14)
        np.testing.assert_allclose(ta.velocity, tb.velocity, rtol=0, atol=1e-12)


# ----------------------------------------------------------------------------- timing
def test_stops_durations_from_the_speed_limits():
    path = PATHS["stops-quaternions-speed"]
    lengths = np.linalg.norm(np.diff(X, axis=0), axis=1)
    angles = np.array([np.linalg.norm(pin.log3(R[i].T @ R[i + 1])) for i in range(5)])
    expected = np.maximum(2 * lengths / 0.2, 2 * angles / 0.8)
    np.testing.assert_allclose(np.diff(path.times), expected, rtol=1e-14)
    # each segment peaks at its own limit or below, and one of the two limits is reached
    for i in range(5):
        mid = path.target(0.5 * (path.times[i] + path.times[i + 1]))
        speed, turn = np.linalg.norm(mid.linear_velocity), np.linalg.norm(mid.angular_velocity)
        assert speed <= 0.2 * (1 + 1e-12) and turn <= 0.8 * (1 + 1e-12)
        assert max(speed / 0.2, turn / 0.8) == pytest.approx(1.0, rel=1e-12)
    # the default angular limit
    default = WaypointPath(X, Q, speed_limit=10.0)
    assert np.linalg.norm(default.target(0.5 * default.times[5] + 0.5 * default.times[4])
                          .angular_velocity) <= DEFAULT_ANGULAR_SPEED_LIMIT * (1 + 1e-12)


@pytest.mark.parametrize("quaternions", [None, Q])
def test_blend_duration_keeps_the_peak_speeds_at_the_limits(quaternions):
    path = WaypointPath(X, quaternions, speed_limit=0.2, angular_speed_limit=0.8, blend=True)
    ts = np.linspace(0.0, path.duration, 40001)
    targets = path.targets(ts)
    speed = max(np.linalg.norm(t.linear_velocity) for t in targets)
    turn = max(np.linalg.norm(t.angular_velocity) for t in targets)
    assert speed <= 0.2 * (1 + 1e-6) and turn <= 0.8 * (1 + 1e-6)
    assert max(speed / 0.2, turn / 0.8) >= 1 - 1e-6  # and no slower than it must be


def test_duration_stretches_the_limits_timing():
    fast = WaypointPath(X, Q, speed_limit=0.2, angular_speed_limit=0.8)
    slow = WaypointPath(X, Q, speed_limit=0.2, angular_speed_limit=0.8, duration=30.0)
    assert slow.duration == pytest.approx(30.0, rel=1e-15)
    np.testing.assert_allclose(slow.times, fast.times * 30.0 / fast.duration, rtol=1e-14)
    blended = WaypointPath(X, speed_limit=0.2, blend=True, duration=20.0)
    assert blended.duration == 20.0
    for i, target in enumerate(blended.targets(blended.times)):
        np.testing.assert_allclose(target.position, X[i], rtol=0, atol=1e-12)
    with pytest.raises(InvalidParameter, match="shorter than the"):
        WaypointPath(X, Q, speed_limit=0.2, angular_speed_limit=0.8, duration=1.0)
    with pytest.raises(InvalidParameter, match="shorter than the"):
        WaypointPath(X, speed_limit=0.2, blend=True, duration=1.0)


def test_a_late_first_time_holds_the_first_waypoint():
    for blend in (False, True):
        path = WaypointPath(X, Q, T + 0.5, blend=blend)
        assert path.duration == pytest.approx(4.0)
        for t in (0.0, 0.2, 0.5):
            target = path.target(t)
            np.testing.assert_allclose(target.position, X[0], rtol=0, atol=1e-15)
            np.testing.assert_allclose(target.rotation, R[0], rtol=0, atol=1e-15)
            np.testing.assert_array_equal(target.velocity, np.zeros(6))


def test_a_position_path_anchors_to_the_start_orientation():
    path = PATHS["blend-positions-t"]
    start = pin.exp3(np.array([0.1, 0.2, 0.3]))
    held = path.anchored(start)
    assert held is not path
    target = held.target(1.0)
    np.testing.assert_array_equal(target.rotation, start)
    np.testing.assert_array_equal(target.angular_velocity, np.zeros(3))
    np.testing.assert_array_equal(target.position, path.target(1.0).position)
    oriented = PATHS["blend-quaternions-t"]
    assert oriented.anchored(start) is oriented  # absolute rotations


def test_constructor_errors_say_what_to_give():
    with pytest.raises(InvalidParameter, match="--speed-limit"):
        WaypointPath(X)
    with pytest.raises(InvalidParameter, match="drop one or the other"):
        WaypointPath(X, times=T, speed_limit=0.1)
    with pytest.raises(InvalidParameter, match="at least two waypoints"):
        WaypointPath(X[:1], speed_limit=0.1)
    with pytest.raises(InvalidParameter, match=r"\(N, 3\)"):
        WaypointPath(X[:, :2], speed_limit=0.1)
    with pytest.raises(InvalidParameter, match="quaternions"):
        WaypointPath(X, Q[:, :3], speed_limit=0.1)
    with pytest.raises(InvalidParameter, match="speed_limit must be a positive"):
        WaypointPath(X, speed_limit=-1.0)
    with pytest.raises(InvalidParameter, match="same pose as waypoint 1"):
        WaypointPath(np.vstack((X[:2], X[1:])), speed_limit=0.1)
    # a pose held in place is fine with times: the segment is a dwell
    dwell = WaypointPath(np.vstack((X[:2], X[1:])), times=np.arange(7.0))
    np.testing.assert_array_equal(dwell.target(1.5).position, X[1])
    # rotation matrices are accepted too, and must be rotations
    assert WaypointPath(X, R, T).target(1.0).is_pose
    with pytest.raises(InvalidParameter, match="waypoint 2, rotation"):
        WaypointPath(X, np.concatenate((R[:2], 2 * R[2:])), T)


# ---------------------------------------------------------------------------- files
def _write(tmp_path: Path, text: str | bytes, name: str = "path.csv") -> Path:
    file = tmp_path / name
    if isinstance(text, bytes):
        file.write_bytes(text)
    else:
        file.write_text(text)
    return file


def test_example_seam_file():
    path = load_waypoints(SEAM)
    assert len(path.positions) >= 6 and path.rotations is not None
    assert path.name == "seam.csv" and path.duration == 5.0
    blended = load_waypoints(SEAM, blend=True)
    np.testing.assert_allclose(blended.times, path.times, rtol=0, atol=1e-12)
    # the first orientation is the tool's at A from cobot7's nominal posture, the seam
    # runs from A to B, and the tool tilts along it
    np.testing.assert_allclose(path.positions[0], [0.52, -0.26, 0.28], atol=1e-12)
    np.testing.assert_allclose(path.positions[-1], [0.52, 0.26, 0.478], atol=1e-12)
    tilt = max(np.linalg.norm(pin.log3(path.rotations[0].T @ r)) for r in path.rotations)
    assert tilt > 0.2


def test_file_columns_in_any_order_with_spaces_comments_and_case(tmp_path):
    lines = ["# waypoints", "", " QX , t ,z, qw,  y, qy ,x,qz "]
    for i in range(6):
        w, x, y, z = Q[i]
        cells = [float(v) for v in (x, T[i], X[i, 2], w, X[i, 1], y, X[i, 0], z)]
        lines.append(" {!r}, {!r} ,{!r}, {!r},{!r} , {!r},{!r},{!r}".format(*cells))
        if i == 2:
            lines.append("   ")
    path = load_waypoints(_write(tmp_path, "\n".join(lines) + "\n"), blend=True)
    reference = WaypointPath(X, Q, T, blend=True)
    for a, b in zip(path.targets(np.linspace(0, 3.5, 30)),
                    reference.targets(np.linspace(0, 3.5, 30)), strict=True):
        np.testing.assert_allclose(a.position, b.position, rtol=0, atol=1e-15)
        np.testing.assert_allclose(a.rotation, b.rotation, rtol=0, atol=1e-15)


def test_file_with_a_byte_order_mark_and_no_t_column(tmp_path):
    text = "\ufeffx,y,z\n" + "\n".join(",".join(repr(float(v)) for v in row) for row in X) + "\n"
    file = _write(tmp_path, text.encode("utf-8"))
    path = load_waypoints(file, speed_limit=0.2)
    np.testing.assert_allclose(path.times, WaypointPath(X, speed_limit=0.2).times, rtol=1e-15)


GOOD_ROWS = "0.5,0.0,0.3,1,0,0,0,0\n0.5,0.1,0.3,1,0,0,0,1\n0.5,0.2,0.3,1,0,0,0,2\n"
HEADER = "x,y,z,qw,qx,qy,qz,t\n"
MALFORMED = {
    # name: (file text, line, column, fragment of the problem)
    "missing y": ("x,z\n0.5,0.3\n0.6,0.3\n", 1, "y", "missing"),
    "missing two": ("x\n0.5\n0.6\n", 1, "y,z", "missing"),
    "partial quaternion": ("x,y,z,qw,qx\n0.5,0,0.3,1,0\n0.6,0,0.3,1,0\n", 1, "qy,qz",
                           "all four"),
    "unknown column": ("x,y,z,speed\n0.5,0,0.3,1\n0.6,0,0.3,1\n", 1, "speed", "unknown"),
    "column twice": ("x,y,z,x\n0.5,0,0.3,1\n0.6,0,0.3,1\n", 1, "x", "twice"),
    "nan": (HEADER + "0.5,0.0,0.3,1,0,0,0,0\n0.5,0.1,nan,1,0,0,0,1\n", 3, "z", "finite"),
    "inf": (HEADER + "0.5,0.0,0.3,1,0,0,0,0\n0.5,0.1,0.3,1,0,0,0,inf\n", 3, "t", "finite"),
    "not a number": (HEADER + "0.5,0.0,0.3,1,0,0,0,0\n0.5,abc,0.3,1,0,0,0,1\n", 3, "y",
                     "not a number"),
    "empty cell": (HEADER + "0.5,0.0,0.3,1,0,0,0,0\n0.5,0.1,0.3,1,,0,0,1\n", 3, "qx",
                   "empty cell"),
    "short row": (HEADER + "0.5,0.0,0.3,1,0,0,0,0\n0.5,0.1,0.3,1,0,0,0\n", 3, None,
                  "expected 8 cells"),
    "t not increasing": (HEADER + GOOD_ROWS + "0.5,0.3,0.3,1,0,0,0,2\n", 5, "t",
                         "increase strictly"),
    "t decreasing": (HEADER + GOOD_ROWS.replace(",2\n", ",0.5\n"), 4, "t",
                     "increase strictly"),
    "negative first t": (HEADER + GOOD_ROWS.replace(",0\n", ",-1\n", 1), 2, "t", ">= 0"),
    "zero quaternion": (HEADER + GOOD_ROWS.replace("1,0,0,0,1\n", "0,0,0,0,1\n"), 3,
                        "qw,qx,qy,qz", "zero norm"),
    "non-unit quaternion": (HEADER + GOOD_ROWS.replace("1,0,0,0,2\n", "2,0,0,0,2\n"), 4,
                            "qw,qx,qy,qz", "not a unit quaternion"),
    "one row": ("# one\nx,y,z,t\n0.5,0,0.3,0\n", 3, None, "at least two waypoints"),
    "header only": ("x,y,z\n", 1, None, "at least two waypoints"),
    "empty file": ("", 1, None, "empty"),
    "comments only": ("# nothing\n\n", 1, None, "empty"),
    "not utf-8": (b"x,y,z,t\n0.5,0,0.3,0\n0.5,0.1,0.3,1\n0.5,0.2,\xff0.3,2\n", 4, "z",
                  "not UTF-8"),
    "same pose twice": ("x,y,z\n0.5,0,0.3\n0.5,0.1,0.3\n0.5,0.1,0.3\n", 4, None,
                        "same pose as waypoint 1"),
    "no speed limit": ("x,y,z\n0.5,0,0.3\n0.5,0.1,0.3\n", None, None, "--speed-limit"),
}


@pytest.mark.parametrize("case", list(MALFORMED))
def test_malformed_file_names_line_and_column(tmp_path, case):
    text, line, column, fragment = MALFORMED[case]
    file = _write(tmp_path, text)
    with pytest.raises(PathFileError) as info:
        load_waypoints(file)
    err = info.value
    assert (err.line, err.column) == (line, column)
    assert fragment in err.problem
    where = str(file) + (f":{line}" if line is not None else "")
    if column is not None:
        where += f": {'columns' if ',' in column else 'column'} '{column}'"
    assert str(err) == f"{where}: {err.problem}"


def test_unreadable_files(tmp_path):
    with pytest.raises(PathFileError, match="no such file"):
        load_waypoints(tmp_path / "missing.csv")
    with pytest.raises(PathFileError, match="cannot read"):
        load_waypoints(tmp_path)  # a directory
    file = _write(tmp_path, HEADER + GOOD_ROWS)
    with pytest.raises(PathFileError, match="drop one or the other"):
        load_waypoints(file, speed_limit=0.1)


# ------------------------------------------------------------------------ command line
def _cli(capsys, *argv: str) -> tuple[int, list[str], str]:
    code = main(list(argv))
    captured = capsys.readouterr()
    return code, [line for line in captured.err.splitlines() if line.strip()], captured.out


@pytest.mark.parametrize("case", ["nan", "missing y", "t not increasing", "zero quaternion",
                                  "no speed limit", "not utf-8", "empty file"])
def test_cli_malformed_file_is_one_error_line_and_writes_nothing(tmp_path, capsys, case):
    text, line, column, fragment = MALFORMED[case]
    file = _write(tmp_path, text)
    out = tmp_path / "out"
    code, err, _ = _cli(capsys, "--traj", str(file), "--out", str(out), "--no-plots",
                        "--no-html", "--dt", "0.01")
    assert code == 2
    assert len(err) == 1 and err[0].startswith(f"error: {file}"), err
    if line is not None:
        assert err[0].startswith(f"error: {file}:{line}: ")
    if column is not None:
        assert f"'{column}'" in err[0]
    assert fragment in err[0]
    assert not out.exists()


@pytest.mark.parametrize(("argv", "fragment"), [
    (["--traj", str(SEAM), "--rotate", "0,0,1"], "--rotate is for --traj linear or curve"),
    (["--traj", str(SEAM), "--start", "0.5,0,0.3"], "--start is for --traj linear"),
    (["--traj", str(SEAM), "--centre", "0.5,0,0.3", "--rotate", "0,0,1"],
     "--centre and --rotate are for"),
    (["--traj", "linear", "--blend"], "--blend is for a waypoint file"),
    (["--traj", "curve", "--speed-limit", "0.1"], "--speed-limit is for a waypoint file"),
    (["--traj", "spiral"], "invalid choice: 'spiral' (choose linear, curve or a waypoint"),
    (["--traj", "linear", "--rotate", "0,1"], "rotation vector"),
    (["--traj", str(SEAM), "--speed-limit", "0.1"], "drop one or the other"),
])
def test_cli_path_options_that_do_not_apply(tmp_path, capsys, argv, fragment):
    out = tmp_path / "out"
    with_exit = None
    try:
        code, err, _ = _cli(capsys, *argv, "--out", str(out), "--no-plots", "--no-html")
    except SystemExit as exc:  # argparse errors
        with_exit = exc.code
        err = [line for line in capsys.readouterr().err.splitlines() if line.strip()]
        code = with_exit
    assert code == 2
    assert len(err) == 1 and err[0].startswith("error: ") and fragment in err[0], err
    assert not out.exists()


@pytest.mark.parametrize("extra", [[], ["--blend"], ["--blend", "--level", "acceleration"]])
def test_cli_tracks_the_example_seam(tmp_path, capsys, extra):
    """The position task on the example file, with stops and blended."""
    out = tmp_path / "seam"
    code, err, stdout = _cli(capsys, "--traj", str(SEAM), *extra, "--dt", "0.01", "--out",
                             str(out), "--no-plots", "--no-html")
    assert code == 0, err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["traj"] == "seam.csv" and summary["status"] == "ok"
    assert summary["steps"] == 500
    assert summary["max_position_error_m"] <= 1e-12
    assert summary["max_velocity_residual"] <= 1e-12


def test_cli_waypoint_file_without_t_and_its_default_output_folder(tmp_path):
    """As a user runs it: a subprocess, a file with no t column timed by --speed-limit,
    written to results/<file stem>/."""
    file = _write(tmp_path, "x, y, z\n0.52, -0.26, 0.28\n0.54, -0.1, 0.33\n0.52, 0.1, 0.4\n",
                  "untimed.csv")
    proc = subprocess.run([sys.executable, str(REPO / "scripts" / "run_trajectory.py"),
                           "--traj", str(file), "--speed-limit", "0.2", "--blend", "--dt",
                           "0.01", "--no-plots", "--no-html"], cwd=tmp_path,
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    summary = json.loads((tmp_path / "results" / "untimed" / "summary.json").read_text())
    assert summary["status"] == "ok" and summary["max_position_error_m"] <= 1e-12
    expected = WaypointPath([[0.52, -0.26, 0.28], [0.54, -0.1, 0.33], [0.52, 0.1, 0.4]],
                            speed_limit=0.2, blend=True)
    assert summary["steps"] == math.ceil(expected.duration / 0.01 - 1e-9)


@pytest.mark.parametrize("count", [2, 3])
@pytest.mark.parametrize("timed", [False, True])
def test_short_blends(count, timed):
    """Two and three waypoints: the end conditions of the spline on few knots."""
    times = T[:count] if timed else None
    limits = {} if timed else {"speed_limit": 0.2, "angular_speed_limit": 0.8}
    path = WaypointPath(X[:count], Q[:count], times, blend=True, **limits)
    for i, target in enumerate(path.targets(path.times)):
        np.testing.assert_allclose(target.position, X[i], rtol=0, atol=1e-15)
        np.testing.assert_allclose(target.rotation, R[i], rtol=0, atol=1e-14)
    for t in (0.0, path.duration):
        np.testing.assert_array_equal(path.target(t).velocity, np.zeros(6))
        np.testing.assert_array_equal(path.target(t).acceleration, np.zeros(6))
    for t in np.linspace(2 * H, path.duration - 2 * H, 15):
        target = path.target(float(t))
        fd_v, fd_a = _twist_fd(path, float(t))
        np.testing.assert_allclose(target.velocity, fd_v, rtol=0, atol=1e-7)
        np.testing.assert_allclose(target.acceleration, fd_a, rtol=0, atol=1e-6)


@pytest.mark.parametrize("extra", [[], ["--blend", "--level", "acceleration", "--weight",
                                        "mass"]])
def test_cli_pose_task_on_the_example_seam(tmp_path, capsys, extra):
    """The 6-row task on the tilting seam: position and orientation held to machine
    precision against the file's poses."""
    out = tmp_path / "seam"
    code, err, _ = _cli(capsys, "--traj", str(SEAM), "--task", "pose", *extra, "--dt", "0.01",
                        "--out", str(out), "--no-plots", "--no-html")
    assert code == 0, err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "ok"
    assert summary["max_position_error_m"] <= 1e-12
    assert summary["max_orientation_error_rad"] <= 1e-12
    assert summary["max_velocity_residual"] <= 1e-12
