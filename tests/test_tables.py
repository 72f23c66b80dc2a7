"""The one reader of CSV tables (projik.paths.tables) and the targets files built on it:
the conventions both file kinds share, and one test per way a file used to crash a reader
or be read as something else than it says."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from projik.errors import PathFileError
from projik.paths import tables
from projik.paths.tables import MAX_CELL_CHARS, TableFormat, read_table
from projik.paths.targetfiles import read_targets, unit_quaternion
from projik.paths.waypoints import WAYPOINT_FORMAT, load_waypoints

POSE = "0.4,-0.1,0.5"


def _write(tmp_path, content, name="table.csv"):
    file = tmp_path / name
    if isinstance(content, str):
        content = content.encode("utf-8")
    file.write_bytes(content)
    return file


def _refused(reader, file) -> PathFileError:
    with pytest.raises(PathFileError) as info:
        reader(file)
    return info.value


def _names(err: PathFileError, file, line: int, column: str | None) -> None:
    """The error names the file, the line and the column, in its one message."""
    assert (err.path, err.line, err.column) == (str(file), line, column)
    label = "" if column is None else (
        f": {'columns' if ',' in column else 'column'} '{column}'")
    assert str(err) == f"{file}:{line}{label}: {err.problem}"


# -------------------------------------------------------------- the shared conventions
def test_bom_comments_blank_lines_case_and_spaces_are_read_the_same_by_both(tmp_path):
    text = ("\ufeff# poses of the seam\r\n\r\n  # indented comment\r\n"
            " X , Y ,Z, QW,qx,Qy,qZ \r\n"
            "0.4, -0.1 ,0.5, 1,0,0,0\r\n   \r\n"
            "\"0.5\",0.1,0.5,0,1,0,0\r\n# the end\r\n")
    file = _write(tmp_path, text)
    targets, orientation = read_targets(file)
    assert orientation == ["qw", "qx", "qy", "qz"]
    np.testing.assert_array_equal(targets[1].position, [0.5, 0.1, 0.5])
    np.testing.assert_allclose(targets[1].rotation, np.diag([1.0, -1.0, -1.0]), atol=1e-15)
    path = load_waypoints(file, speed_limit=0.1)
    np.testing.assert_array_equal(path.positions, [[0.4, -0.1, 0.5], [0.5, 0.1, 0.5]])
    table = read_table(file, WAYPOINT_FORMAT)
    assert table.columns == ("x", "y", "z", "qw", "qx", "qy", "qz")
    assert table.lines == (5, 7) and table.header_line == 4


def test_rpy_targets_and_position_targets(tmp_path):
    targets, orientation = read_targets(_write(tmp_path, f"yaw,x,y,z,pitch,roll\n0.3,{POSE},"
                                                         "0.2,0.1\n"))
    assert orientation == ["roll", "pitch", "yaw"]
    np.testing.assert_allclose(targets[0].rotation, pin.rpy.rpyToMatrix(0.1, 0.2, 0.3),
                               rtol=0, atol=1e-15)
    targets, orientation = read_targets(_write(tmp_path, f"x,y,z\n{POSE}\n"))
    assert orientation == [] and targets[0].rotation is None


def test_a_format_of_ones_own(tmp_path):
    fmt = TableFormat("a gains file", ("k",), (("a", "b"),), ("a pair",), row="gain")
    file = _write(tmp_path, "b,k,a\n1,2,3\n")
    table = read_table(file, fmt)
    np.testing.assert_array_equal(table.column("k"), [2.0])
    np.testing.assert_array_equal(table.column("a", "b"), [[3.0, 1.0]])
    err = _refused(lambda f: read_table(f, fmt), _write(tmp_path, "k,a\n1,2\n"))
    assert "a pair needs all two of a,b" in err.problem


# ---------------------------------------------------------- 1. readers that crashed
def test_a_row_with_a_cell_too_many(tmp_path):
    file = _write(tmp_path, f"x,y,z\n{POSE}\n{POSE},7\n")
    for reader in (read_targets, load_waypoints):
        err = _refused(reader, file)
        _names(err, file, 3, None)
        assert err.problem == "expected 3 cells (x,y,z), got 4"


def test_a_row_with_a_cell_too_few(tmp_path):
    file = _write(tmp_path, f"x,y,z,t\n{POSE},0\n0.4,0.1\n")
    err = _refused(load_waypoints, file)
    _names(err, file, 3, None)
    assert "expected 4 cells (x,y,z,t), got 2" == err.problem


def test_a_byte_that_is_not_utf8(tmp_path):
    for content, line, column in ((b"x,y,z\n0.4,0.1,0.5\n0.4,\xe9,0.5\n", 3, "y"),
                                  (b"# caf\xe9\nx,y,z\n0.4,0.1,0.5\n", 1, None),
                                  (b"x,\xffy,z\n0.4,0.1,0.5\n", 1, None)):
        file = _write(tmp_path, content)
        err = _refused(read_targets, file)
        _names(err, file, line, column)
        assert err.problem.startswith("not UTF-8 text (byte 0x")


def test_a_cell_longer_than_the_limit(tmp_path):
    for huge in ("1" * 200_000, '"' + "1" * 200_000 + '"', "0." + "0" * MAX_CELL_CHARS):
        file = _write(tmp_path, f"x,y,z\n{POSE}\n0.4,{huge},0.5\n")
        err = _refused(read_targets, file)
        assert err.line == 3 and err.column in ("y", None)  # a quoted cell: csv's own limit
        assert str(MAX_CELL_CHARS) in err.problem


def test_a_file_larger_than_the_limit(tmp_path, monkeypatch):
    file = _write(tmp_path, f"x,y,z\n{POSE}\n" * 40)
    monkeypatch.setattr(tables, "MAX_FILE_BYTES", 100)
    err = _refused(read_targets, file)
    assert err.path == str(file) and "more than the 100" in err.problem
    sparse = tmp_path / "sparse.csv"  # a huge file is refused before it is read
    with sparse.open("wb") as fh:
        fh.truncate(2**30)
    assert "more than the 100" in _refused(read_targets, sparse).problem


def test_a_last_time_of_1e308(tmp_path):
    file = _write(tmp_path, f"x,y,z,t\n{POSE},0\n0.4,0.2,0.5,1e308\n")
    for blend in (False, True):
        err = _refused(lambda f, b=blend: load_waypoints(f, blend=b), file)
        _names(err, file, 3, "t")
        assert "at most 1e+09 s" in err.problem


@pytest.mark.parametrize("kwargs", [dict(speed_limit=1e-308), dict(speed_limit=1e308),
                                    dict(speed_limit=1e-308, blend=True),
                                    dict(speed_limit=1e308, blend=True),
                                    dict(speed_limit=1.0, duration=1e308)])
def test_speed_limits_and_durations_that_would_overflow(tmp_path, kwargs):
    file = _write(tmp_path, f"x,y,z\n{POSE}\n0.4,0.2,0.5\n")
    err = _refused(lambda f: load_waypoints(f, **kwargs), file)
    assert err.path == str(file) and ("a path may last" in err.problem
                                      or "shorter than 1e-09 s" in err.problem
                                      or "at most 1e+09 s" in err.problem)


# ------------------------------------------------------- 2. input silently changed
@pytest.mark.parametrize("header, missing", [("x,y,z,qw,qx,qy", "qz"),
                                             ("x,y,z,roll,pitch", "yaw")])
def test_part_of_an_orientation(tmp_path, header, missing):
    cells = header.count(",") + 1
    file = _write(tmp_path, f"{header}\n" + ",".join(["0.1"] * cells) + "\n")
    err = _refused(read_targets, file)
    _names(err, file, 1, missing)
    assert err.problem.startswith("missing: ") and "needs all" in err.problem


def test_a_misspelt_column(tmp_path):
    file = _write(tmp_path, f"x,y,z,roll,pitch,yw\n{POSE},0,0,0\n")
    err = _refused(read_targets, file)
    _names(err, file, 1, "yw")
    assert err.problem.startswith("unknown column (did you mean 'yaw'?)")
    assert "x,y,z and optionally qw,qx,qy,qz or roll,pitch,yaw" in err.problem


def test_a_column_given_twice(tmp_path):
    file = _write(tmp_path, f"x,y,z,X\n{POSE},0.9\n")
    for reader in (read_targets, load_waypoints):
        err = _refused(reader, file)
        _names(err, file, 1, "x")
        assert err.problem == "column given twice"


def test_both_orientations(tmp_path):
    file = _write(tmp_path, f"x,y,z,qw,qx,qy,qz,roll,pitch,yaw\n{POSE},1,0,0,0,0,0,0\n")
    err = _refused(read_targets, file)
    _names(err, file, 1, "qw,qx,qy,qz,roll,pitch,yaw")
    assert "not both" in err.problem


def test_a_huge_quaternion_is_normalized_not_the_identity(tmp_path):
    file = _write(tmp_path, f"x,y,z,qw,qx,qy,qz\n{POSE},1e300,1e300,0,0\n{POSE},1e-320,0,0,"
                            "1e-320\n")
    targets, _ = read_targets(file)
    half = np.sqrt(0.5)
    expected = pin.Quaternion(half, half, 0.0, 0.0).toRotationMatrix()
    np.testing.assert_allclose(targets[0].rotation, expected, atol=1e-15)
    expected = pin.Quaternion(half, 0.0, 0.0, half).toRotationMatrix()
    np.testing.assert_allclose(targets[1].rotation, expected, atol=1e-15)
    assert not np.allclose(targets[0].rotation, np.eye(3))


def test_a_zero_quaternion(tmp_path):
    file = _write(tmp_path, f"x,y,z,qw,qx,qy,qz\n{POSE},1,0,0,0\n{POSE},0,0,-0,0\n")
    err = _refused(read_targets, file)
    _names(err, file, 3, "qw,qx,qy,qz")
    assert "zero norm" in err.problem
    assert unit_quaternion([np.inf, 0, 0, 0]) is None and unit_quaternion([0] * 4) is None


@pytest.mark.parametrize("cell, fragment", [("nan", "finite"), ("-inf", "finite"),
                                            ("Infinity", "finite"),
                                            ("1e400", "beyond the range of a float64"),
                                            ("1_000", "not a number"), ("0x10", "not a number"),
                                            ("\u0661", "not a number"), ("", "empty cell"),
                                            ("1,5", "expected 3 cells")])
def test_cells_that_are_not_finite_decimal_numbers(tmp_path, cell, fragment):
    file = _write(tmp_path, f"x,y,z\n{POSE}\n0.4,{cell},0.5\n")
    for reader in (read_targets, load_waypoints):
        err = _refused(reader, file)
        _names(err, file, 3, None if "cells" in fragment else "y")
        assert fragment in err.problem


def test_the_targets_reader_now_accepts_what_the_waypoint_reader_accepts(tmp_path):
    # a BOM, comments and upper-case names were "missing column x" for the targets reader
    file = _write(tmp_path, f"\ufeff# a comment\nX,Y,Z\n{POSE}\n")
    targets, _ = read_targets(file)
    np.testing.assert_array_equal(targets[0].position, [0.4, -0.1, 0.5])


@pytest.mark.parametrize("text, line, column, fragment", [
    ("", 1, None, "empty"),
    ("# only a comment\n", 1, None, "empty"),
    ("x,y,z\n", 1, None, "at least one target"),
    ("x,y,z,\n0.4,0.1,0.5,\n", 1, None, "cell 4 is empty"),
    ("x,y\n0.4,0.1\n", 1, "z", "missing"),
    ("x,y,z,index\n0.4,0.1,0.5,0\n", 1, "index", "unknown column"),
    ("x,y,z\n0.4,\"0.1,0.5\n", 2, None, "quoted"),
])
def test_other_files_that_are_refused(tmp_path, text, line, column, fragment):
    file = _write(tmp_path, text)
    err = _refused(read_targets, file)
    _names(err, file, line, column)
    assert fragment in err.problem


def test_a_missing_file_and_a_folder(tmp_path):
    assert _refused(read_targets, tmp_path / "none.csv").problem == "no such file"
    assert _refused(read_targets, tmp_path).problem.startswith("cannot read")
