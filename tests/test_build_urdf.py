"""scripts/build_urdf.py, run as a user runs it: a good robot file gives the committed URDF,
a bad one gives one ``error:`` line, exit code 2, no traceback and no file written."""

from __future__ import annotations

import math
import shutil
import subprocess
import sys

import pytest
from dh_models import BUILD_URDF, COBOT7_TOML, COBOT7_URDF, REPO, robot_toml, three_rows
from script_helpers import load_script


def _run(*args, cwd=None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(BUILD_URDF), *map(str, args)], cwd=cwd or REPO,
                          capture_output=True, text=True, timeout=60)


def _load_script():
    return load_script(BUILD_URDF, "build_urdf_script")


@pytest.fixture(scope="module")
def script():
    return _load_script()


def _assert_one_error_line(stderr: str, *fragments: str) -> None:
    assert "Traceback" not in stderr, stderr
    lines = stderr.splitlines()
    assert len(lines) == 1, stderr
    assert lines[0].startswith("error: "), stderr
    for fragment in fragments:
        assert fragment in lines[0], stderr


# --------------------------------------------------------------------------- success
def test_builds_the_committed_urdf(tmp_path):
    out = tmp_path / "cobot7.urdf"
    result = _run(COBOT7_TOML, "-o", out)
    assert result.returncode == 0, result.stderr
    assert result.stderr == ""
    assert out.read_bytes() == COBOT7_URDF.read_bytes()
    assert not (tmp_path / "cobot7.urdf.tmp").exists()


def test_default_output_is_beside_the_input(tmp_path):
    robot_file = tmp_path / "cobot7.toml"
    shutil.copy(COBOT7_TOML, robot_file)
    result = _run(robot_file)
    assert result.returncode == 0, result.stderr
    assert (tmp_path / "cobot7.urdf").read_bytes() == COBOT7_URDF.read_bytes()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["cobot7.toml", "cobot7.urdf"]


def test_main_in_process(script, tmp_path, capsys):
    robot_file = tmp_path / "tiny.toml"
    robot_file.write_text(robot_toml(three_rows()))
    assert script.main([str(robot_file)]) == 0
    text = (tmp_path / "tiny.urdf").read_text()
    assert '<robot name="tiny">' in text and 'name="j3"' in text
    assert capsys.readouterr().err == ""


# --------------------------------------------------------------------------- failures
def _malformed_text() -> str:
    rows = three_rows()
    rows[1]["d"] = math.nan
    return robot_toml(rows)


def test_malformed_file_exits_2_with_one_line_and_writes_nothing(tmp_path):
    robot_file = tmp_path / "bad.toml"
    robot_file.write_text(_malformed_text())
    result = _run(robot_file)
    assert result.returncode == 2
    _assert_one_error_line(result.stderr, str(robot_file), "joint 'j2'", "field 'd'")
    assert result.stdout == ""
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.toml"]


def test_malformed_file_leaves_an_existing_output_untouched(tmp_path):
    robot_file = tmp_path / "bad.toml"
    robot_file.write_text(robot_toml(three_rows()).replace("[robot", "[robot\n"))  # not TOML
    out = tmp_path / "kept.urdf"
    before = b"<robot name='previous'/>\n\x00 bytes that must survive"
    out.write_bytes(before)
    result = _run(robot_file, "-o", out)
    assert result.returncode == 2
    _assert_one_error_line(result.stderr, "not valid TOML")
    assert out.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.toml", "kept.urdf"]


def test_missing_robot_file(tmp_path):
    result = _run(tmp_path / "absent.toml")
    assert result.returncode == 2
    _assert_one_error_line(result.stderr, "absent.toml", "cannot read")
    assert list(tmp_path.iterdir()) == []


def test_argparse_errors_exit_2_without_traceback():
    result = _run()
    assert result.returncode == 2
    assert "Traceback" not in result.stderr
    assert "error: " in result.stderr and "robot_file" in result.stderr


@pytest.mark.parametrize("case", ["missing-key", "unknown-convention", "duplicate", "toml"])
def test_main_reports_every_robot_file_error_as_one_line(script, tmp_path, capsys, case):
    rows = three_rows()
    if case == "missing-key":
        del rows[0]["mass"]
    elif case == "duplicate":
        rows[2]["name"] = "j1"
    text = robot_toml(rows)
    if case == "unknown-convention":
        text = text.replace('"standard"', '"sideways"')
    elif case == "toml":
        text = text.replace("d = 0.2", "d = = 0.2")
    robot_file = tmp_path / "bad.toml"
    robot_file.write_text(text)
    out = tmp_path / "out.urdf"
    out.write_text("old")
    assert script.main([str(robot_file), "-o", str(out)]) == 2
    captured = capsys.readouterr()
    _assert_one_error_line(captured.err, str(robot_file))
    assert captured.out == ""
    assert out.read_text() == "old"
    assert not (tmp_path / "out.urdf.tmp").exists()


def test_main_reports_an_unwritable_output(script, tmp_path, capsys):
    out = tmp_path / "no_such_dir" / "out.urdf"
    assert script.main([str(COBOT7_TOML), "-o", str(out)]) == 2
    _assert_one_error_line(capsys.readouterr().err, "no_such_dir")
    assert not out.parent.exists()


def test_main_refuses_to_overwrite_its_input(script, tmp_path, capsys):
    robot_file = tmp_path / "robot.urdf"
    robot_file.write_text("keep")
    assert script.main([str(robot_file)]) == 2
    _assert_one_error_line(capsys.readouterr().err, "overwrite")
    assert robot_file.read_text() == "keep"


def test_main_argparse_errors_return_2(script, capsys):
    assert script.main(["--no-such-option"]) == 2
    assert script.main([]) == 2
    assert "Traceback" not in capsys.readouterr().err
    assert script.main(["--help"]) == 0
    assert "usage:" in capsys.readouterr().out


def test_output_that_is_a_directory_leaves_no_temporary_file(script, tmp_path, capsys):
    out = tmp_path / "out.urdf"
    out.mkdir()
    assert script.main([str(COBOT7_TOML), "-o", str(out)]) == 2
    _assert_one_error_line(capsys.readouterr().err, "out.urdf", "cannot write")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.urdf"]
    assert list(out.iterdir()) == []
