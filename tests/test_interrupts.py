"""Interruptions and busy outputs: SIGINT and SIGTERM keep a run's history, a batch resumes
where it stopped, a second run into the same output is refused or kept apart, and numpy's
warnings stay off stderr.

The signals go to the real scripts in subprocesses, each in a session of its own so that a
SIGINT to its process group is what a Ctrl-C on a terminal sends; the tests wait for a sign
that the run has started (its output lock, or a row on disk) rather than a fixed time.
"""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from script_helpers import RUN_TRAJECTORY

from projik.cli import run_trajectory as trajectory_cli
from projik.cli import solve_ik as solve_cli
from projik.cli.interrupts import LOCK_NAME
from projik.paths.trajectories import make_trajectory
from projik.report.results import OUTPUT_FILES
from projik.solve.tracking import Tracker, TrackingConfig

SOLVE_IK = RUN_TRAJECTORY.with_name("solve_ik.py")
#: Long enough that the tracking loop is still running when the signal comes.
LONG_RUN = ["--duration", "150", "--no-html", "--no-plots"]


def _start(script: Path, *args) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, str(script), *map(str, args)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)


def _wait_for(condition, process: subprocess.Popen, timeout: float = 120.0) -> None:
    """Poll until ``condition()`` holds (fails if the process ends first)."""
    deadline = time.monotonic() + timeout
    while not condition():
        assert process.poll() is None, process.communicate()
        assert time.monotonic() < deadline, "the run did not start"
        time.sleep(0.02)


def _send(process: subprocess.Popen, signum: int, group: bool) -> tuple[int, str, str]:
    if group:  # what a Ctrl-C on a terminal does: the whole process group
        os.killpg(process.pid, signum)
    else:
        process.send_signal(signum)
    out, err = process.communicate(timeout=120)
    return process.returncode, out, err


def _whole_rows(path: Path) -> list[list[str]]:
    """The rows of a CSV after its header, checking the file ends a line and every row has
    the header's cells."""
    text = path.read_text()
    assert text.endswith("\n")
    header, *rows = list(csv.reader(text.splitlines()))
    assert all(len(row) == len(header) for row in rows)
    return rows


# ------------------------------------------------------------------- run_trajectory.py
@pytest.mark.parametrize(("signum", "group", "code"), [(signal.SIGINT, True, 130),
                                                       (signal.SIGTERM, False, 143)])
def test_an_interrupted_run_keeps_its_history_and_its_folder_is_busy(tmp_path, signum,
                                                                     group, code):
    out = tmp_path / "out"
    run = _start(RUN_TRAJECTORY, *LONG_RUN, "--out", out)
    _wait_for(lambda: (out / LOCK_NAME).is_file(), run)
    if signum == signal.SIGTERM:  # meanwhile, a second run into the same folder
        second = subprocess.run([sys.executable, str(RUN_TRAJECTORY), "--duration", "0.1",
                                 "--no-plots", "--no-html",
                                 "--out", str(out)], capture_output=True, text=True,
                                timeout=120)
        assert second.returncode == 2, second.stderr
        assert second.stderr.count("\n") == 1 and second.stderr.startswith("error: ")
        assert f"in use by another run (pid {run.pid})" in second.stderr
    else:
        time.sleep(1.0)  # into the tracking loop, most likely
    returncode, stdout, stderr = _send(run, signum, group)
    assert returncode == code, stderr
    assert "Traceback" not in stderr
    name = signal.Signals(signum).name
    assert stderr.strip().splitlines()[-1].startswith(f"error: interrupted by {name}")
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "interrupted" and summary["interrupted_by"] == name
    assert summary["stop_reason"] == "interrupted"
    rows = _whole_rows(out / "trajectory.csv")
    assert len(rows) == (summary["steps"] + 1 if rows else 0)
    if rows:
        assert float(rows[-1][0]) == pytest.approx(summary["final_time_s"])
        assert float(rows[-1][0]) < 150.0
    assert sorted(p.name for p in out.iterdir()) == ["summary.json", "trajectory.csv"]


def test_the_loop_interrupted_returns_the_steps_taken(cobot7, monkeypatch):
    path = make_trajectory("linear", duration=0.05)
    tracker = Tracker(cobot7, path, TrackingConfig(dt=0.001))
    step, calls = tracker.ik.step, []

    def interrupted_at_the_tenth(*args):
        calls.append(1)
        if len(calls) == 10:
            raise KeyboardInterrupt
        return step(*args)

    monkeypatch.setattr(tracker.ik, "step", interrupted_at_the_tenth)
    result = tracker.run()
    assert result.status == "interrupted" and result.steps == 9
    assert len(result.history) == 10 and result.history.t[-1] == pytest.approx(0.009)
    assert result.summary()["status"] == "interrupted"


def _main_in_process(argv) -> int:
    return trajectory_cli.main([str(a) for a in argv])


def test_a_second_run_clears_the_first_runs_files_and_keeps_the_others(tmp_path, capsys):
    for name in ("error.png", "animation.html", "trajectory.csv.tmp"):  # an earlier run's
        (tmp_path / name).write_text("old")
    (tmp_path / "notes.txt").write_text("mine")
    (tmp_path / LOCK_NAME).write_text("999999999\n")  # left by a run that was killed
    short = ["--duration", "0.05", "--dt", "0.01", "--no-plots", "--no-html"]
    assert _main_in_process([*short, "--traj", "curve", "--out", tmp_path]) == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["notes.txt", "summary.json",
                                                          "trajectory.csv"]
    assert json.loads((tmp_path / "summary.json").read_text())["traj"] == "curve"
    assert set(OUTPUT_FILES) >= {"summary.json", "trajectory.csv", "animation.html"}
    capsys.readouterr()


def test_output_files_name_every_figure():
    from projik.report.plots import FIGURES

    assert {f"{name}.png" for name in FIGURES} <= set(OUTPUT_FILES)


# ------------------------------------------------------------------------- solve_ik.py
def _targets(robot, count: int, path: Path, seed: int = 3) -> Path:
    rng = np.random.default_rng(seed)
    with path.open("w", newline="") as fh:
        writer = csv.writer(fh)
        writer.writerow(["x", "y", "z", "qw", "qx", "qy", "qz"])
        for q in rng.uniform(robot.lower, robot.upper, (count, robot.dof)):
            pose = robot.ee_pose(q)
            quat = pin.Quaternion(pose.rotation)
            writer.writerow([*pose.translation, quat.w, quat.x, quat.y, quat.z])
    return path


def _rows_by_index(path: Path) -> dict[str, dict]:
    """The rows of a batch's output by index, without the solve time (a measurement)."""
    rows = list(csv.DictReader(path.open(newline="")))
    for row in rows:
        del row["time_s"]
    return {row["index"]: row for row in rows}


def test_a_resumed_batch_gives_the_rows_of_an_uninterrupted_one(cobot7, tmp_path, capsys):
    targets = _targets(cobot7, 6000, tmp_path / "targets.csv")
    options = ["--targets", targets, "--timeout", "1", "--no-progress"]
    out = tmp_path / "cut.csv"
    batch = _start(SOLVE_IK, *options, "--out", out)
    _wait_for(lambda: out.is_file() and out.read_text().count("\n") >= 2, batch)
    returncode, _, stderr = _send(batch, signal.SIGINT, group=True)
    assert returncode == 130 and "Traceback" not in stderr, stderr
    kept = _whole_rows(out)
    assert 1 <= len(kept) < 6000
    assert stderr.strip() == (f"error: interrupted by SIGINT: {len(kept)} of 6000 rows are in "
                              f"{out} (--resume solves the rest)")
    with out.open("a") as fh:
        fh.write("6000,0.1,0.2")  # a partial last line, as a kill in a write leaves it
    assert solve_cli.main([*map(str, options), "--out", str(out)]) == 2  # it exists
    assert f"{out} exists: --resume" in capsys.readouterr().err
    assert solve_cli.main([*map(str, options), "--out", str(out), "--resume"]) == 0
    assert f"resumed         {len(kept)} rows were in {out}" in capsys.readouterr().out
    whole = tmp_path / "whole.csv"
    assert solve_cli.main([*map(str, options), "--out", str(whole)]) == 0
    resumed, reference = _rows_by_index(out), _rows_by_index(whole)
    assert len(reference) == 6000 and resumed == reference
    assert [r["index"] for r in _rows_by_index(out).values()] == [str(i) for i in range(6000)]


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
def test_a_batch_interrupted_while_its_workers_start(cobot7, tmp_path, signum):
    targets = _targets(cobot7, 300, tmp_path / "targets.csv")
    out = tmp_path / "solved.csv"
    batch = _start(SOLVE_IK, "--targets", targets, "--out", out, "--workers", "2",
                   "--no-progress")
    _wait_for(lambda: out.is_file() and out.stat().st_size > 0, batch)
    returncode, _, stderr = _send(batch, signum, group=True)
    assert returncode == 128 + signum and "Traceback" not in stderr, stderr
    rows = _whole_rows(out)  # the header first, then whole rows only
    name = signal.Signals(signum).name
    assert stderr.strip() == (f"error: interrupted by {name}: {len(rows)} of 300 rows are in "
                              f"{out} (--resume solves the rest)")


def test_resume_refuses_another_batchs_file_and_one_pose_refuses_to_overwrite(tmp_path,
                                                                              capsys):
    targets = tmp_path / "t.csv"
    targets.write_text("x,y,z\n0.3,0.1,0.4\n")
    other = tmp_path / "other.csv"
    other.write_text("index,x,y,z,success\n0,1,2,3,1\n")
    assert solve_cli.main(["--targets", str(targets), "--out", str(other), "--resume"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "its columns are not this batch's" in err
    assert other.read_text() == "index,x,y,z,success\n0,1,2,3,1\n"  # left as it was
    solved = tmp_path / "solved.csv"
    assert solve_cli.main(["--targets", str(targets), "--out", str(solved)]) == 0
    header, row = solved.read_text().splitlines()
    solved.write_text(f"{header}\n{row.replace(',0.3,', ',0.31,', 1)}\n")  # another target
    assert solve_cli.main(["--targets", str(targets), "--out", str(solved), "--resume"]) == 2
    assert "the row of index 0 is not the solve of that target" in capsys.readouterr().err
    one = tmp_path / "one.csv"
    one.write_text("mine\n")
    pose = ["--position", "0.3,0.1,0.4", "--out", str(one)]
    assert solve_cli.main(pose) == 2
    assert capsys.readouterr().err == f"error: {one} exists: --force overwrites it\n"
    assert solve_cli.main([*pose, "--force"]) == 0
    assert one.read_text().startswith("index,x,y,z,success")


# --------------------------------------------------------------------------- warnings
def test_a_huge_target_prints_no_raw_numpy_warning(tmp_path):
    targets = tmp_path / "huge.csv"
    targets.write_text("x,y,z\n1e308,1e308,1e308\n0.3,0.1,0.4\n")
    r = subprocess.run([sys.executable, str(SOLVE_IK), "--targets", str(targets), "--timeout",
                        "0.01", "--no-progress"], capture_output=True, text=True, timeout=120)
    assert r.returncode in (1, 2), r.stderr  # not solved, or refused as bad input
    assert "Warning" not in r.stderr and "Traceback" not in r.stderr
    assert all(line.startswith(("error: ", "warning: ")) for line in r.stderr.splitlines())


def test_an_interrupt_while_the_outputs_are_written_keeps_the_whole_run(tmp_path, capsys,
                                                                        monkeypatch):
    import projik.report.viewer

    def interrupted_page(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(projik.report.viewer, "write_animation_html", interrupted_page)
    argv = ["--duration", "0.05", "--dt", "0.01", "--no-plots", "--out", tmp_path]
    assert _main_in_process(argv) == 130
    err = capsys.readouterr().err.strip().splitlines()
    assert [line for line in err if line.startswith("error: ")] == err[-1:]
    assert err[-1].startswith("error: interrupted by SIGINT")
    assert err[-1].endswith("not written: animation.html")
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["status"] == "interrupted" and summary["skipped"] == ["animation.html"]
    # the whole run: its 5 nominal steps, or more when the speed limits slowed the path
    assert len(_whole_rows(tmp_path / "trajectory.csv")) == summary["steps"] + 1
    assert summary["steps"] >= 5
    assert summary["duration_s"] >= summary["nominal_duration_s"] == pytest.approx(0.05)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["summary.json", "trajectory.csv"]


def test_an_interrupt_before_the_first_step_writes_an_empty_history(tmp_path, capsys,
                                                                    monkeypatch):
    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(trajectory_cli, "_track", interrupted)
    argv = ["--duration", "0.05", "--dt", "0.01", "--no-plots", "--no-html", "--out", tmp_path]
    assert _main_in_process(argv) == 130
    assert capsys.readouterr().err.startswith("error: interrupted by SIGINT at t = 0.0000 s")
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["status"] == "interrupted" and summary["steps"] == 0
    assert summary["skipped"] == [] and summary["final_time_s"] is None
    assert _whole_rows(tmp_path / "trajectory.csv") == []
