"""scripts/solve_ik.py end to end: one pose, a CSV batch, exit codes and one-line errors."""

from __future__ import annotations

import csv
import subprocess
import sys
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from script_helpers import error_line

from projik.cli.solve_ik import build_parser, main

SCRIPT = Path(__file__).resolve().parents[1] / "scripts" / "solve_ik.py"


def run(*args, cwd=None):
    return subprocess.run([sys.executable, str(SCRIPT), *map(str, args)], capture_output=True,
                          text=True, timeout=120, cwd=cwd)


def _q_line(stdout: str) -> np.ndarray:
    line = next(s for s in stdout.splitlines() if s.strip().startswith("q = "))
    return np.array([float(v) for v in line.split("=", 1)[1].split(",")])


def test_one_pose_with_rpy_is_solved_and_checked(panda):
    rpy = (3.0, 0.2, -0.4)
    r = run("--robot", "panda", "--position", "0.4,-0.1,0.5", "--rpy", ",".join(map(str, rpy)))
    assert r.returncode == 0, r.stderr
    q = _q_line(r.stdout)
    T = panda.ee_pose(q)
    assert np.linalg.norm(T.translation - [0.4, -0.1, 0.5]) <= 1e-11
    R = pin.rpy.rpyToMatrix(*rpy)
    assert np.linalg.norm(pin.log3(R @ T.rotation.T)) <= 1e-11
    assert np.all(q >= panda.lower) and np.all(q <= panda.upper)


def test_negative_vectors_are_values_not_flags(cobot7, tmp_path):
    out = tmp_path / "one.csv"
    r = run("--position", "-0.1,0.3,0.4", "--seed-q", "-0.2,0.8,0,1.2,0,0.8,0", "--out", out)
    assert r.returncode == 0, r.stderr
    q = _q_line(r.stdout)
    assert np.linalg.norm(cobot7.ee_pose(q).translation - [-0.1, 0.3, 0.4]) <= 1e-11
    rows = list(csv.DictReader(out.open()))
    assert len(rows) == 1 and rows[0]["success"] == "1"
    # and the equals form
    r2 = run("--position=-0.1,0.3,0.4", "--quat", "0,1,0,0")
    assert r2.returncode == 0, r2.stderr


def test_negative_vectors_parse_as_values_and_a_missing_value_is_an_error(capsys):
    parser = build_parser()
    args = parser.parse_args(["--position", "-0.1,0,0.5", "--tol", "1e-9", "--rpy", "-.5,0,0"])
    assert args.position == (-0.1, 0.0, 0.5) and args.tol == 1e-9
    assert args.rpy == (-0.5, 0.0, 0.0)
    with pytest.raises(SystemExit) as exc:
        parser.parse_args(["--position", "--tol"])  # --tol is a flag, not the position
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["error: argument --position: expected one argument"]


def test_unreachable_exits_1_with_the_best_residual():
    r = run("--position", "3,0,0.3", "--timeout", "0.02")
    assert r.returncode == 1
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: not solved") and "best residual" \
        in lines[0]


@pytest.mark.parametrize("args, words", [
    pytest.param(["--position", "1,2"], "3 finite comma-separated numbers, got '1,2'", id="count"),
    pytest.param(["--position", "1,2,x"], "numbers", id="not-a-number"),
    pytest.param(["--robot", "nope", "--position", "1,2,3"], "ur5", id="unknown-robot"),
    pytest.param(["--position", "0.3,0,0.4", "--quat", "0,0,0,0"], "zero norm",
                 id="zero-quaternion"),
    pytest.param(["--position", "0.3,0,0.4", "--seed-q", "1,2"], "7 joints", id="seed-size"),
    pytest.param(["--quat", "1,0,0,0"], "--position", id="no-position"),
    pytest.param(["--tol", "-1", "--position", "0.3,0,0.4"], "positive", id="negative-tol"),
    pytest.param(["--targets", "missing.csv"], "not found", id="missing-file"),
    pytest.param(["--position", "0.3,0,0.4", "--rpy", "0,0,0", "--quat", "1,0,0,0"],
                 "not allowed", id="quat-and-rpy"),
])
def test_bad_input_is_one_error_line_and_exit_2(args, words, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    line = error_line(main, args, capsys)
    assert words in line, line


def test_bad_input_through_the_script():
    r = run("--position", "1,2")
    assert r.returncode == 2 and r.stderr.startswith("error: ") and "Traceback" not in r.stderr


def test_batch_writes_every_row_and_a_summary(cobot7, tmp_path):
    rng = np.random.default_rng(4)
    qs = rng.uniform(cobot7.lower, cobot7.upper, (50, 7))
    path = tmp_path / "targets.csv"
    with path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["x", "y", "z", "roll", "pitch", "yaw"])
        for q in qs:
            T = cobot7.ee_pose(q)
            w.writerow([*T.translation, *pin.rpy.matrixToRpy(T.rotation)])
        w.writerow([3.0, 0.0, 0.3, 0.0, 0.0, 0.0])  # unreachable, last
    out = tmp_path / "solved.csv"
    r = run("--targets", path, "--out", out, "--tol", "1e-10", "--timeout", "0.2")
    assert r.returncode == 1
    assert "50/51" in r.stdout and "solves/s" in r.stdout
    assert "[" in r.stderr and "51/51" in r.stderr  # the progress bar
    assert r.stderr.strip().splitlines()[-1].startswith("error: 1 of 51")
    rows = list(csv.DictReader(out.open()))
    assert [int(row["index"]) for row in rows] == list(range(51))
    assert sum(int(row["success"]) for row in rows) == 50 and rows[-1]["success"] == "0"
    names = [f"q_{n}" for n in cobot7.joint_names]
    for row, q in zip(rows[:50], qs, strict=True):
        sol = np.array([float(row[n]) for n in names])
        assert np.all(sol >= cobot7.lower) and np.all(sol <= cobot7.upper)
        T = cobot7.ee_pose(q)
        assert np.linalg.norm(cobot7.ee_pose(sol).translation - T.translation) <= 1e-10
    assert float(rows[-1]["position_error_m"]) > 1.0


def test_batch_bad_row_names_line_and_column(tmp_path, capsys):
    path = tmp_path / "bad.csv"
    path.write_text("x,y,z\n0.3,0.1,0.4\n0.3,oops,0.4\n")
    assert main(["--targets", str(path)]) == 2
    err = capsys.readouterr().err
    assert f"{path}:3: column 'y': not a number" in err and len(err.strip().splitlines()) == 1
    path.write_text("x,y\n1,2\n")
    assert main(["--targets", str(path)]) == 2
    assert f"{path}:1: column 'z': missing" in capsys.readouterr().err
