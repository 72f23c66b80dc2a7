"""Waypoint files and targets files under hypothesis: valid files, dressed in every way the
conventions allow, and the same files mutated (a column dropped, repeated or misspelt, a
cell too many or too few, a huge cell, a bad byte, a huge number, NaN, any text). Each file
is either read whole, every column it has used and every number finite, or refused with a
PathFileError; the scripts refuse the same files with one ``error:`` line and exit 2."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pinocchio as pin
import pytest
from dh_models import REPO
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st
from script_helpers import run_trajectory

from projik.errors import PathFileError
from projik.paths.targetfiles import read_targets
from projik.paths.waypoints import load_waypoints

pytestmark = pytest.mark.filterwarnings("error::RuntimeWarning")  # not even a warning
SETTINGS = settings(max_examples=200, deadline=None,
                    suppress_health_check=[HealthCheck.function_scoped_fixture,
                                           HealthCheck.too_slow])
QUATERNION = ["qw", "qx", "qy", "qz"]
RPY = ["roll", "pitch", "yaw"]
WAYPOINT_COLUMNS = {"x", "y", "z", *QUATERNION, "t"}
TARGET_COLUMNS = {"x", "y", "z", *QUATERNION, *RPY}

coordinate = st.floats(-1.0, 1.0, allow_nan=False).map(lambda v: round(v, 6))
odd_cells = st.one_of(
    st.sampled_from(["nan", "NaN", "inf", "-Infinity", "1e308", "-1e308", "1e400", "1e-400",
                     "1e300", "0x10", "1_0", "", " ", "1.5.2", "e3", "+.5", "-0", "١",
                     "1" * 101, "1" * 200_000]),
    st.floats().map(repr),
    st.text(st.characters(blacklist_characters='\n\r"', blacklist_categories=("Cs",)),
            max_size=12))


@st.composite
def table(draw, kind: str):
    """(header names, rows of cell texts) of a valid file of ``kind``."""
    n = draw(st.integers(2, 6))
    names = ["x", "y", "z"]
    orientation = draw(st.sampled_from(["none", "quaternion"] + (["rpy"] if kind == "targets"
                                                                   else [])))
    names += {"none": [], "quaternion": QUATERNION, "rpy": RPY}[orientation]
    timed = kind == "waypoints" and draw(st.booleans())
    if timed:
        names.append("t")
    rows, t = [], 0.0
    for i in range(n):
        cells = {c: draw(coordinate) for c in "xyz"}
        cells["x"] += i  # no two waypoints at the same place
        if orientation == "quaternion":
            q = np.array([draw(st.floats(-1, 1)) for _ in range(4)]) + [2.0, 0, 0, 0]
            cells.update(zip(QUATERNION, (q / np.linalg.norm(q)).tolist(), strict=True))
        elif orientation == "rpy":
            cells.update({c: draw(st.floats(-3, 3)) for c in RPY})
        if timed:
            t += draw(st.floats(0.01, 2.0))
            cells["t"] = t
        rows.append([repr(float(cells[c])) for c in names])
    order = draw(st.permutations(range(len(names))))
    return [names[k] for k in order], [[row[k] for k in order] for row in rows]


GROUPS = [QUATERNION, RPY, ["t"]]
MUTATIONS = ["cell"] * 6 + ["extra", "short", "drop", "drop group", "duplicate", "misspell"]


def _mutate(draw, what, names, rows) -> None:
    if not names:
        return
    col = draw(st.integers(0, len(names) - 1))
    row = draw(st.integers(0, len(rows) - 1))
    if what == "drop" and len(names) > 1:
        _mutate_drop(names, rows, col)
    elif what == "drop group":  # a whole optional group: still a valid file
        for name in next((g for g in GROUPS if names[col] in g), []):
            if name in names:
                _mutate_drop(names, rows, names.index(name))
    elif what == "duplicate":
        names.append(names[col])
        for r in rows:
            r.append(r[col] if col < len(r) else "0")
    elif what == "misspell":
        name = names[col]
        k = draw(st.integers(0, len(name)))
        names[col] = draw(st.sampled_from([name[:k] + name[k + 1:], name[:k] + "w" + name[k:],
                                           name + "s", "index", ""]))
    elif what == "extra":
        rows[row].append(draw(st.sampled_from(["0", "1.5", ""])))
    elif what == "short" and len(rows[row]) > 1:
        del rows[row][col % len(rows[row])]
    elif what == "cell" and rows[row]:
        rows[row][col % len(rows[row])] = draw(odd_cells)


def _mutate_drop(names, rows, col) -> None:
    del names[col]
    for r in rows:
        if col < len(r):
            del r[col]


@st.composite
def mutated(draw, names, rows):
    """The table with one or two mutations, most of them of one cell."""
    names, rows = list(names), [list(r) for r in rows]
    for _ in range(draw(st.sampled_from([1, 1, 1, 2]))):
        _mutate(draw, draw(st.sampled_from(MUTATIONS)), names, rows)
    return names, rows


@st.composite
def dressed(draw, names, rows, bad_byte=False) -> bytes:
    """The file's bytes: case, spaces, comments, blank lines, CRLF and a BOM drawn."""
    pad = st.sampled_from(["", " ", "  ", "\t"])
    header = ",".join(draw(pad) + (n.upper() if draw(st.booleans()) else n) + draw(pad)
                      for n in names)
    lines = [header] + [",".join(draw(pad) + c + draw(pad) for c in r) for r in rows]
    for _ in range(draw(st.integers(0, 3))):
        at = draw(st.integers(0, len(lines)))
        lines.insert(at, draw(st.sampled_from(["# a comment, with commas", "", "   ",
                                               "  # indented"])))
    end = draw(st.sampled_from(["\n", "\r\n"]))
    data = (end.join(lines) + end).encode("utf-8")
    if draw(st.booleans()):
        data = b"\xef\xbb\xbf" + data
    if bad_byte:
        at = draw(st.integers(0, len(data) - 1))
        data = data[:at] + draw(st.sampled_from([b"\xff", b"\xe9", b"\xc3", b"\x80"])) + data[at:]
    return data


def _oracle(data: bytes):
    """The header (lower case) and the rows as floats, read the simple way (``None`` when
    a cell is no float for Python)."""
    text = data.decode("utf-8").removeprefix("\ufeff")
    kept = [line.removesuffix("\r") for line in text.split("\n")]
    kept = [line for line in kept if line.strip() and not line.strip().startswith("#")]
    header = [c.strip().lower() for c in kept[0].split(",")]
    try:
        rows = np.array([[float(c) for c in line.split(",")] for line in kept[1:]])
    except ValueError:
        return header, None
    return header, rows


def _write(tmp_path, data: bytes):
    file = tmp_path / "hostile.csv"
    file.write_bytes(data)
    return file


def _read_whole(read, file, valid: bool):
    """``read(file)``, or ``None`` when it refuses the file, as an invalid one must be."""
    try:
        value = read(file)
    except PathFileError as exc:
        assert not valid, exc
        assert str(exc).startswith(str(file))
        event(f"refused: {exc.problem.split(':')[0][:30]}")
        return None
    event("read whole")
    return value


def _columns(data: bytes, known, rows_read: int):
    """The oracle's header and its columns by name, checked against a whole read: every
    column known, none twice, every row read."""
    header, rows = _oracle(data)
    assert set(header) <= known and len(set(header)) == len(header)
    assert rows is not None and rows.shape == (rows_read, len(header))
    return header, {name: rows[:, header.index(name)] for name in header}


def _check_waypoints(file, data: bytes, names, valid: bool, blend: bool) -> None:
    timed = "t" in [n.strip().lower() for n in names]
    path = _read_whole(lambda f: load_waypoints(f, blend=blend,
                                                speed_limit=None if timed else 0.5),
                       file, valid)
    if path is None:
        return
    header, col = _columns(data, WAYPOINT_COLUMNS, len(path.positions))
    np.testing.assert_array_equal(path.positions, np.column_stack([col[c] for c in "xyz"]))
    assert (path.rotations is not None) == ("qw" in header)
    if "qw" in header:
        q = np.column_stack([col[c] for c in QUATERNION])
        for R, qi in zip(path.rotations, q, strict=True):
            w, x, y, z = qi / np.linalg.norm(qi)
            np.testing.assert_allclose(R, pin.Quaternion(w, x, y, z).toRotationMatrix(),
                                       atol=1e-12)
    if "t" in header:
        np.testing.assert_array_equal(path.times, col["t"])
    samples = path.sample_many(np.linspace(0.0, path.duration, 50))
    assert np.isfinite(path.duration) and all(np.all(np.isfinite(s)) for s in samples)


def _check_targets(file, data: bytes, valid: bool) -> None:
    read = _read_whole(read_targets, file, valid)
    if read is None:
        return
    targets, orientation = read
    header, col = _columns(data, TARGET_COLUMNS, len(targets))
    assert sorted(orientation) == sorted(set(header) - {"x", "y", "z"})
    for i, target in enumerate(targets):
        np.testing.assert_array_equal(target.position, [col[c][i] for c in "xyz"])
        if not orientation:
            assert target.rotation is None
            continue
        assert np.all(np.isfinite(target.rotation))
        if orientation == QUATERNION:
            q = np.array([col[c][i] for c in QUATERNION])
            w, x, y, z = q / np.max(np.abs(q)) / np.linalg.norm(q / np.max(np.abs(q)))
            expected = pin.Quaternion(w, x, y, z).toRotationMatrix()
        else:
            expected = pin.rpy.rpyToMatrix(*[col[c][i] for c in RPY])
        np.testing.assert_allclose(target.rotation, expected, atol=1e-12)


# ------------------------------------------------------------------- in process
@SETTINGS
@given(data=st.data(), blend=st.booleans())
def test_valid_waypoint_files_are_read_whole(tmp_path, data, blend):
    names, rows = data.draw(table("waypoints"))
    content = data.draw(dressed(names, rows))
    _check_waypoints(_write(tmp_path, content), content, names, True, blend)


@SETTINGS
@given(data=st.data(), blend=st.booleans())
def test_mutated_waypoint_files_are_read_whole_or_refused(tmp_path, data, blend):
    names, rows = data.draw(table("waypoints"))
    names, rows = data.draw(mutated(names, rows))
    content = data.draw(dressed(names, rows))
    _check_waypoints(_write(tmp_path, content), content, names, False, blend)


@SETTINGS
@given(data=st.data())
def test_valid_target_files_are_read_whole(tmp_path, data):
    names, rows = data.draw(table("targets"))
    content = data.draw(dressed(names, rows))
    _check_targets(_write(tmp_path, content), content, True)


@SETTINGS
@given(data=st.data())
def test_mutated_target_files_are_read_whole_or_refused(tmp_path, data):
    names, rows = data.draw(table("targets"))
    names, rows = data.draw(mutated(names, rows))
    content = data.draw(dressed(names, rows))
    _check_targets(_write(tmp_path, content), content, False)


@settings(max_examples=100, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data(), kind=st.sampled_from(["waypoints", "targets"]))
def test_a_byte_that_is_not_utf8_anywhere_is_refused(tmp_path, data, kind):
    names, rows = data.draw(table(kind))
    content = data.draw(dressed(names, rows, bad_byte=True))
    file = _write(tmp_path, content)
    reader = read_targets if kind == "targets" else (
        lambda f: load_waypoints(f, speed_limit=0.5) if "t" not in names else load_waypoints(f))
    with pytest.raises(PathFileError, match="not UTF-8"):
        reader(file)


# ------------------------------------------------------------------- the scripts
BAD_FILES = {
    "cell too many": "x,y,z,t\n0.52,-0.26,0.28,0\n0.52,0.26,0.478,2,9\n",
    "last t 1e308": "x,y,z,t\n0.52,-0.26,0.28,0\n0.52,0.26,0.478,1e308\n",
    "huge cell": "x,y,z,t\n0.52,-0.26,0.28,0\n0.52,0.26," + "4" * 200_000 + ",2\n",
    "partial quaternion": "x,y,z,qw,qx,qy\n0.52,-0.26,0.28,1,0,0\n0.52,0.26,0.478,1,0,0\n",
}


def _one_error_line(result: subprocess.CompletedProcess, name: str) -> None:
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert result.returncode == 2, result.stderr
    assert "Traceback" not in result.stderr
    assert len(lines) == 1 and lines[0].startswith("error: "), result.stderr
    assert name in lines[0]


@pytest.mark.parametrize("case", list(BAD_FILES))
def test_run_trajectory_refuses_a_bad_file_in_one_line(tmp_path, case):
    file = tmp_path / "bad.csv"
    file.write_text(BAD_FILES[case])
    result = run_trajectory("--traj", file, "--out", tmp_path / "out", cwd=tmp_path)
    _one_error_line(result, str(file))


@pytest.mark.parametrize("content", [b"x,y,z,roll,pitch,yw\n0.4,0.1,0.5,0,0,0\n",
                                     b"x,y,z\n0.4,0.1,0.5,7\n0.4,\xff,0.5\n"])
def test_solve_ik_refuses_a_bad_file_in_one_line(tmp_path, content):
    file = tmp_path / "bad.csv"
    file.write_bytes(content)
    result = subprocess.run([sys.executable, str(REPO / "scripts" / "solve_ik.py"),
                             "--targets", str(file)], capture_output=True, text=True,
                            timeout=120, cwd=tmp_path)
    _one_error_line(result, str(file))
    assert not (tmp_path / "bad_solved.csv").exists()
