"""The checks before a run (projik.cli.preflight): the tolerance floor against runs that do and
do not reach it, the memory estimate against tracemalloc, the output folder, obstacles on
the desired path, and each edge through run_trajectory.py (exit code, one line, nothing
written)."""

from __future__ import annotations

import gc
import json
import math
import tracemalloc
from pathlib import Path

import numpy as np
import pytest
from script_helpers import run_trajectory

from projik.cli.preflight import (
    EPS,
    MEMORY_LIMIT_BYTES,
    PathHead,
    check_steps,
    check_tolerance,
    history_row_bytes,
    measure_row_bytes,
    memory_limit_bytes,
    path_obstacle_warnings,
    preflight,
    prepare_output,
    run_memory_bytes,
    sample_path,
    step_count,
    tolerance_floor,
)
from projik.errors import PreflightError
from projik.paths.trajectories import POINT_A, POINT_B, LinearTrajectory, MotionLaw, make_trajectory
from projik.solve.objectives import Sphere, make_objective
from projik.solve.tracking import TrackingConfig, track


# -------------------------------------------------------------------------- tolerance
def test_tolerance_floor_by_hand():
    assert tolerance_floor([[3.0, 4.0, 0.0], [0.0, 1.0, 0.0]]) == pytest.approx(2 * EPS * 5)
    assert tolerance_floor([[0.0, 0.1, 0.0]], "pose") == pytest.approx(2 * EPS)  # [rad] rows
    # the paper's line: B is the farthest point from the base, |B| = 0.7534 m
    _, points = sample_path(make_trajectory("linear"))
    assert tolerance_floor(points) == pytest.approx(2 * EPS * np.linalg.norm(POINT_B))


@pytest.mark.parametrize("traj", ["linear", "curve"])
@pytest.mark.parametrize("task", ["position", "pose"])
def test_the_default_tolerance_passes(traj, task):
    _, points = sample_path(make_trajectory(traj))
    floor = check_tolerance(1e-13, points, task)
    assert 1e-13 > 100 * floor


def test_the_floor_is_where_runs_stop(robot):
    """Below the floor a run cannot keep its tolerance; at twice the floor it can (5 s of
    the paper's line at 1 ms, on cobot7 and the Panda)."""
    path = make_trajectory("linear")
    floor = tolerance_floor(sample_path(path)[1])
    below = track(robot, path, TrackingConfig(tol=0.6 * floor))
    assert below.status == "unreachable", robot.name
    above = track(robot, path, TrackingConfig(tol=2.0 * floor))
    assert above.status == "ok", (robot.name, above.message)
    with pytest.raises(PreflightError, match="cannot be reached.*smallest reachable"):
        check_tolerance(0.6 * floor, sample_path(path)[1])


# ----------------------------------------------------------------------------- memory
def test_step_count_matches_the_loop(cobot7):
    assert step_count(5.0, 1e-3) == 5000
    assert step_count(1.0, 0.3) == 4  # the last step shortened
    assert step_count(1e6, 1e-6) == 10**12
    result = track(cobot7, LinearTrajectory(duration=1.0), TrackingConfig(dt=0.3))
    assert result.steps == step_count(1.0, 0.3)


def test_history_row_bytes_is_the_history_of_the_loop(cobot7):
    h = track(cobot7, LinearTrajectory(duration=1.0), TrackingConfig(dt=0.01)).history
    arrays = [v for v in vars(h).values() if isinstance(v, np.ndarray)]
    assert sum(v.nbytes for v in arrays) == len(h) * history_row_bytes(7)


@pytest.mark.parametrize("task, level", [("position", "velocity"), ("pose", "acceleration")])
def test_memory_estimate_against_tracemalloc(cobot7, task, level):
    """The probe's measured bytes per step predict a 10 times longer run's peak; the
    estimate from the fields does not exceed it (it is the floor of a measurement)."""
    steps, rows = 1000, 3 if task == "position" else 6
    config = TrackingConfig(task=task, level=level)

    def run(path):
        track(cobot7, path, config, make_objective("manipulability", cobot7, task))

    path = LinearTrajectory(duration=steps * 1e-3)
    gc.collect()
    tracemalloc.start()
    try:
        run(path)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    probed = measure_row_bytes(lambda count: run(PathHead(path, count * 1e-3)))
    assert 0.7 < peak / (probed * (steps + 1)) < 1.5, (peak, probed)
    assert run_memory_bytes(steps, cobot7.dof, rows) < 1.25 * peak
    _, need = check_steps(path.duration, 1e-3, cobot7.dof, rows, row_bytes=probed)
    assert need == max(run_memory_bytes(steps, cobot7.dof, rows), int(probed * (steps + 1)))


def test_path_head_is_the_start_of_the_path():
    path = LinearTrajectory(duration=5.0)
    head = PathHead(path, 0.1)
    assert head.duration == 0.1 and head.name == "linear"
    np.testing.assert_array_equal(head.sample_many(np.array([0.05]))[0],
                                  path.sample_many(np.array([0.05]))[0])
    assert PathHead(path, 10.0).duration == 5.0


def test_huge_step_counts_are_refused():
    with pytest.raises(PreflightError) as err:
        check_steps(1e6, 1e-6, 7)
    message = str(err.value)
    assert "1,000,000,000,000 steps" in message and "PiB" in message and "--dt" in message
    steps, need = check_steps(5.0, 1e-3, 7)
    assert steps == 5000 and need < 50 * 1024**2
    with pytest.raises(PreflightError, match="5,000 steps"):
        check_steps(5.0, 1e-3, 7, limit=need - 1)
    assert check_steps(5.0, 1e-3, 7, runs=2)[1] > need
    assert 0 < memory_limit_bytes() <= MEMORY_LIMIT_BYTES


# ----------------------------------------------------------------------------- output
def test_prepare_output(tmp_path):
    made = prepare_output(tmp_path / "a" / "b")
    assert made.is_dir() and list(made.iterdir()) == []  # the probe file is gone
    (tmp_path / "file").write_text("x")
    with pytest.raises(PreflightError, match="regular file"):
        prepare_output(tmp_path / "file" / "sub")
    with pytest.raises(PreflightError, match="a file of that name exists"):
        prepare_output(tmp_path / "file")


# -------------------------------------------------------------------------- obstacles
def test_the_path_entering_an_obstacle_is_found_at_its_time():
    path = LinearTrajectory(duration=5.0)
    a, b = np.array(POINT_A), np.array(POINT_B)
    centre, radius = 0.5 * (a + b), 0.05
    times, points = sample_path(path)
    lines = path_obstacle_warnings(times, points, [Sphere(tuple(a), radius),
                                                   Sphere((2.0, 0.0, 0.0), 0.1),
                                                   Sphere(tuple(centre), radius)])
    assert len(lines) == 2
    assert lines[0].startswith("warning: the desired path enters obstacle 0 ") and \
        lines[0].endswith("at t = 0.000 s")
    # independent: the law (17) reaches s = 1/2 - r/|B - A| at the time found by bisection
    s_in = 0.5 - radius / np.linalg.norm(b - a)
    law, lo, hi = MotionLaw(5.0), 0.0, 2.5
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if law(mid)[0] < s_in else (lo, mid)
    found = float(lines[1].rsplit("t = ", 1)[1].split()[0])
    assert "obstacle 2 " in lines[1]
    assert abs(found - hi) <= 5.0 / (len(times) - 1) + 1e-3


def test_preflight_writes_nothing_when_it_refuses(tmp_path):
    path = LinearTrajectory(duration=5.0)
    out = tmp_path / "out"

    class Arm:
        dof = 7

    with pytest.raises(PreflightError):
        preflight(Arm(), path, dt=1e-3, tol=1e-17, out=out)
    with pytest.raises(PreflightError):
        preflight(Arm(), path, dt=1e-9, tol=1e-13, out=out)
    assert not out.exists()
    report = preflight(Arm(), path, dt=1e-3, tol=1e-13, out=out,
                       obstacles=[Sphere(POINT_A, 0.05)])
    assert out.is_dir() and report.steps == 5000 and len(report.warnings) == 1


# ------------------------------------------------------------------------------ the CLI
def _one_line(proc, kind="error"):
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith(f"{kind}: "), proc.stderr
    assert "Traceback" not in proc.stderr + proc.stdout
    return lines[0]


def test_cli_refuses_a_huge_step_count(tmp_path):
    out = tmp_path / "out"
    proc = run_trajectory("--duration", "1e6", "--dt", "1e-6", "--out", str(out), cwd=tmp_path)
    assert proc.returncode == 2
    line = _one_line(proc)
    assert "1,000,000,000,000 steps" in line and "would need about" in line
    assert not out.exists() and proc.stdout == ""


@pytest.mark.parametrize("where", ["proc", "file"])
def test_cli_out_folder_that_cannot_be_created(tmp_path, where):
    if where == "proc":
        if not Path("/proc/self").is_dir():
            pytest.skip("no /proc on this system")
        out = Path("/proc") / f"projik-test-{tmp_path.name}" / "x"
    else:
        (tmp_path / "plain").write_text("a regular file\n")
        out = tmp_path / "plain" / "results"
    proc = run_trajectory("--dt", "0.01", "--out", str(out), cwd=tmp_path)
    assert proc.returncode == 2
    line = _one_line(proc)
    assert line.startswith(f"error: cannot create the output folder {out}")
    assert not out.exists()


def test_cli_refuses_an_unreachable_tolerance(tmp_path):
    out = tmp_path / "out"
    proc = run_trajectory("--tol", "1e-16", "--out", str(out), cwd=tmp_path)
    assert proc.returncode == 2
    line = _one_line(proc)
    floor = 2 * EPS * math.dist((0, 0, 0), POINT_B)
    assert "cannot be reached" in line and f"{floor:.2g} m" in line
    assert not out.exists()


def test_cli_says_the_path_enters_an_obstacle_before_the_run(tmp_path):
    """The issue's case: a sphere on the start point, the obstacle objective."""
    out = tmp_path / "out"
    a = ",".join(str(v) for v in POINT_A)
    proc = run_trajectory("--obstacle", f"{a},0.05", "--objective", "obstacle", "--dt", "0.01",
                          "--limits", "soft", "--no-plots", "--no-html", "--out", str(out),
                          cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert len(lines) == 2, proc.stderr
    assert lines[0] == ("warning: the desired path enters obstacle 0 (centre 0.520, -0.260, "
                        "0.280 m, radius 0.050 m) at t = 0.000 s")
    summary = json.loads((out / "summary.json").read_text())
    col = summary["collision"]
    assert col["first_time_s"] == 0.0 and col["depth_m"] > 0.05
    assert lines[1].startswith(f"warning: link '{col['link']}' enters obstacle 0")
