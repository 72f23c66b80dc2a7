"""scripts/run_trajectory.py as a user runs it: a subprocess, its exit code, its one-line
errors, and the files it writes (summary.json, trajectory.csv)."""

from __future__ import annotations

import csv
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]
SCRIPT = REPO / "scripts" / "run_trajectory.py"
TIMEOUT = 300  # [s] generous: the default run takes about 2 s
EXACT = 1e-12
HEADER = (["t"] + [f"q{i}" for i in range(1, 8)] + [f"qd{i}" for i in range(1, 8)]
          + ["x", "y", "z", "xd", "yd", "zd", "err", "phi", "proj_iters"])
SUMMARY_KEYS = ("robot", "traj", "level", "weight", "objective", "projection", "dt", "steps",
                "status", "max_position_error_m", "rms_position_error_m",
                "max_velocity_residual", "min_manipulability", "min_joint_limit_margin_rad",
                "min_obstacle_clearance_m", "max_projection_iterations", "wall_time_s",
                "us_per_step")


def _run(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(SCRIPT), *args], cwd=cwd, capture_output=True,
                          text=True, timeout=TIMEOUT)


def _read_csv(path: Path) -> tuple[list[str], np.ndarray]:
    with path.open() as f:
        header = next(csv.reader(f))
    return header, np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)


def _assert_one_error_line(proc: subprocess.CompletedProcess) -> str:
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith("error: "), proc.stderr
    assert "Traceback" not in proc.stderr + proc.stdout
    return lines[0]


# ------------------------------------------------------------------- the README's command
@pytest.fixture(scope="module")
def default_run(tmp_path_factory):
    """``scripts/run_trajectory.py --traj linear``: the full 5 s at dt = 1 ms."""
    out = tmp_path_factory.mktemp("linear")
    proc = _run("--traj", "linear", "--out", str(out), cwd=out)
    return proc, out


def test_default_run_succeeds(default_run):
    proc, out = default_run
    assert proc.returncode == 0, proc.stderr
    assert "Traceback" not in proc.stderr
    assert "status" in proc.stdout and "ok" in proc.stdout
    assert (out / "summary.json").is_file()
    assert (out / "trajectory.csv").is_file()
    assert not list(out.glob("*.tmp"))  # the atomic writers left nothing behind
    assert (out / "animation.html").stat().st_size > 0
    assert sorted(p.name for p in out.glob("*.png")) == [
        "configuration.png", "error.png", "joints.png", "objective.png"]


def test_default_run_summary(default_run):
    _, out = default_run
    s = json.loads((out / "summary.json").read_text())
    for key in SUMMARY_KEYS:
        assert key in s, key
    assert s["robot"] == "cobot7"
    assert s["traj"] == "linear"
    assert (s["level"], s["weight"]) == ("velocity", "identity")
    assert (s["objective"], s["projection"]) == ("manipulability", "both")
    assert s["dt"] == 0.001
    assert s["steps"] == 5000
    assert s["status"] == "ok"
    assert s["max_position_error_m"] <= EXACT  # measured 5e-15
    assert 0.0 <= s["rms_position_error_m"] <= s["max_position_error_m"]
    assert s["max_velocity_residual"] <= EXACT
    assert s["min_manipulability"] > 0.01  # measured 0.0986
    assert s["min_joint_limit_margin_rad"] > 0.0  # measured 0.76
    assert s["min_obstacle_clearance_m"] is None  # no obstacle in this run
    assert isinstance(s["max_projection_iterations"], int)
    assert 1 <= s["max_projection_iterations"] <= 100
    assert s["wall_time_s"] > 0.0
    assert s["us_per_step"] > 0.0


def test_default_run_trajectory_csv(default_run):
    _, out = default_run
    header, rows = _read_csv(out / "trajectory.csv")
    assert header == HEADER
    assert rows.shape == (5001, len(HEADER))
    col = {name: i for i, name in enumerate(header)}
    t = rows[:, col["t"]]
    np.testing.assert_allclose(t, np.arange(5001) * 0.001, atol=1e-12)
    x = rows[:, [col["x"], col["y"], col["z"]]]
    xd = rows[:, [col["xd"], col["yd"], col["zd"]]]
    np.testing.assert_allclose(xd[0], [0.52, -0.26, 0.28], atol=1e-15)  # the paper's A
    np.testing.assert_allclose(xd[-1], [0.52, 0.26, 0.478], atol=1e-15)  # and B
    err = rows[:, col["err"]]
    assert err.max() <= EXACT
    np.testing.assert_allclose(err, np.linalg.norm(xd - x, axis=1), atol=1e-15)
    iters = rows[:, col["proj_iters"]]
    np.testing.assert_array_equal(iters, np.round(iters))
    assert iters.min() >= 0
    assert np.all(rows[:, col["phi"]] > 0.01)  # manipulability along the run


# ------------------------------------------------------------------------ a short run
def test_short_curve_run_at_the_acceleration_level_with_the_mass_weight(tmp_path):
    out = tmp_path / "curve"
    proc = _run("--traj", "curve", "--level", "acceleration", "--weight", "mass",
                "--duration", "1", "--dt", "0.01", "--limits", "ranges", "--out", str(out),
                cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    s = json.loads((out / "summary.json").read_text())
    assert (s["traj"], s["level"], s["weight"]) == ("curve", "acceleration", "mass")
    assert s["dt"] == 0.01 and s["steps"] == 100
    assert s["status"] == "ok"
    assert s["max_position_error_m"] <= EXACT
    assert s["max_velocity_residual"] <= EXACT
    assert s["min_joint_limit_margin_rad"] > 0.0
    header, rows = _read_csv(out / "trajectory.csv")
    assert header == HEADER
    assert rows.shape == (101, len(HEADER))


# ------------------------------------------------------------- the README's other commands
@pytest.mark.parametrize("args", [
    ["--traj", "curve"],
    ["--level", "acceleration", "--weight", "mass"],
    ["--objective", "obstacle"],
    ["--robot", "panda", "--task", "pose"],
    ["--projection", "none"],
])
def test_readme_commands(tmp_path, args):
    out = tmp_path / "out"
    proc = _run(*args, "--out", str(out), cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    s = json.loads((out / "summary.json").read_text())
    assert s["status"] == "ok", s["message"]
    assert s["steps"] == 5000
    if "none" in args:
        assert s["max_position_error_m"] > 1e-9  # the drift (measured 1.3e-4 m)
    else:
        assert s["max_position_error_m"] <= EXACT
        assert s["max_velocity_residual"] <= EXACT
    if "pose" in args:
        assert s["robot"] == "panda"
        assert s["max_orientation_error_rad"] <= EXACT
    if "obstacle" in args:
        assert s["min_obstacle_clearance_m"] > 0.01  # measured 0.076 m


# -------------------------------------------------------------------------- unreachable
def test_unreachable_end_stops_with_the_history_so_far(tmp_path):
    out = tmp_path / "far"
    proc = _run("--traj", "linear", "--end", "3,0,0", "--limits", "soft", "--out", str(out),
                cwd=tmp_path)  # soft: out of the arm's reach, not only of its ranges
    assert proc.returncode == 1, proc.stderr
    # the arm speeds up before it stops: its limit warnings come first, then one error
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert all(x.startswith("warning: ") for x in lines[:-1]), proc.stderr
    line = lines[-1]
    assert line.startswith("error: ") and "Traceback" not in proc.stderr
    assert "out of reach" in line
    assert "trajectory.csv" in line  # says where the history went
    s = json.loads((out / "summary.json").read_text())
    assert s["status"] == "unreachable" and s["stop_reason"] == "unreachable"
    # the speed limits slow the path as the arm stretches; it stops where the path leaves
    # the workspace (or, where the projection fails first, where it did not converge)
    assert "did not converge" in s["message"] or "leaves the workspace" in s["message"]
    assert s["max_position_error_m"] <= EXACT  # exact up to where it stopped
    header, rows = _read_csv(out / "trajectory.csv")
    assert header == HEADER
    assert 1 < rows.shape[0] < 5001
    assert rows[-1, 0] < 5.0


# -------------------------------------------------------------------------- bad input
@pytest.mark.parametrize(("args", "message"), [
    (["--traj", "spiral"], "invalid choice: 'spiral'"),
    (["--duration", "1e308"], "more than any run can take"),
    (["--start", "1,2"], "3 finite comma-separated numbers, got '1,2'"),
    (["--start", "1,a,2"], "3 comma-separated numbers, got '1,a,2'"),
    (["--dt", "-0.01"], "expected a positive number, got '-0.01'"),
    (["--alpha", "nan"], "expected a finite number, got 'nan'"),
    (["--robot", "no/such/robot.toml"], "robot file not found: no/such/robot.toml"),
    (["--level", "jerk"], "invalid choice: 'jerk'"),
])
def test_bad_input_exits_2_with_one_line(tmp_path, args, message):
    out = tmp_path / "out"
    proc = _run(*args, "--out", str(out), cwd=tmp_path)
    assert proc.returncode == 2, proc.stderr
    line = _assert_one_error_line(proc)
    assert message in line
    assert proc.stdout == ""
    assert not out.exists()  # nothing written
    assert not (tmp_path / "results").exists()


def test_help_lists_the_flags(tmp_path):
    proc = _run("--help", cwd=tmp_path)
    assert proc.returncode == 0
    assert proc.stderr == ""
    for flag in ("--traj", "--robot", "--task", "--level", "--weight", "--objective",
                 "--alpha", "--kd", "--projection", "--dt", "--duration", "--start", "--end",
                 "--centre", "--radius", "--obstacle", "--tol", "--out", "--no-plots",
                 "--no-html", "--viz", "--retime"):
        assert flag in proc.stdout, flag
    assert "linear" in proc.stdout and "curve" in proc.stdout


# ------------------------------------------------------------------------ live viewer
def test_viz_plays_and_exits_without_a_terminal(tmp_path):
    """``--viz`` with no terminal on stdin plays at once, prints the URL and shuts down."""
    proc = subprocess.run(
        [sys.executable, str(SCRIPT), "--duration", "0.2", "--dt", "0.01", "--viz",
         "--speed", "20", "--no-plots", "--no-html", "--out", str(tmp_path)],
        cwd=tmp_path, capture_output=True, text=True, timeout=TIMEOUT,
        stdin=subprocess.DEVNULL)
    assert proc.returncode == 0, proc.stderr
    urls = [line for line in proc.stdout.splitlines() if line.startswith("meshcat: http://")]
    assert len(urls) == 1, proc.stdout
    assert "127.0.0.1" in urls[0] or "localhost" in urls[0]
    assert "Traceback" not in proc.stderr
