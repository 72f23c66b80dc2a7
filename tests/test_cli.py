"""The command line's own helpers: negative vector values (split_negative_values) and the
progress line on a terminal (silent on fast parts, one line for a slow one)."""

from __future__ import annotations

import argparse
import csv
import json
import os
import pty
import re
import subprocess
import sys
import time
import warnings
from pathlib import Path

import numpy as np
import pytest

from projik.cli import figures, parsing, progress
from projik.cli import run_trajectory as cli
from projik.cli.parsing import split_negative_values, value_flags
from projik.cli.progress import Progress
from projik.cli.run_trajectory import build_parser

REPO = Path(__file__).resolve().parents[1]
SCRIPT = REPO / "scripts" / "run_trajectory.py"
# 30 steps of the paper's line, slow enough to stay below cobot7's velocity limits (0.57 x
# at most), so that stderr holds only what a test is about (0.3 s would reach 2.84 x: a
# warning line)
SHORT = ["--duration", "1.5", "--dt", "0.05"]


# ----------------------------------------------------- value parsers shared by the scripts
@pytest.mark.parametrize(("parse", "text", "value"), [
    (parsing.vector_type(3, "p"), "-1,2.5,1e-3", (-1.0, 2.5, 1e-3)),
    (parsing.vector_type(None, "q"), "0.5", (0.5,)),
    (parsing.finite_number, "-2", -2.0),
    (parsing.positive_number, "1e-12", 1e-12),
    (parsing.integer_at_least(2), "2", 2),
])
def test_value_parsers_accept(parse, text, value):
    assert parse(text) == value


@pytest.mark.parametrize(("parse", "text", "message"), [
    (parsing.vector_type(3, "p"), "1,2", "p must be 3 finite comma-separated numbers, got '1,2'"),
    (parsing.vector_type(3, "p"), "1,x,2", "p must be 3 comma-separated numbers, got '1,x,2'"),
    (parsing.vector_type(None, "q"), "1,nan", "q must be finite comma-separated numbers"),
    (parsing.finite_number, "inf", "expected a finite number, got 'inf'"),
    (parsing.finite_number, "a", "expected a number, got 'a'"),
    (parsing.positive_number, "0", "expected a positive number, got '0'"),
    (parsing.positive_number, "inf", "expected a positive number, got 'inf'"),
    (parsing.positive_number, "a", "expected a positive number, got 'a'"),
    (parsing.integer_at_least(1), "0", "expected a positive integer, got '0'"),
    (parsing.integer_at_least(2), "1.5", "expected an integer >= 2, got '1.5'"),
])
def test_value_parsers_refuse_with_the_reason(parse, text, message):
    with pytest.raises(argparse.ArgumentTypeError, match=re.escape(message)):
        parse(text)


# ------------------------------------------------------------------- negative values
def test_split_negative_values_joins_only_number_like_values():
    flags = ["--end", "--obstacle", "--alpha", "--out"]
    argv = ["--end", "-0.1,0,0.9", "--obstacle", "-.2,-1e-3,0.3,0.05", "--alpha", "-0.5",
            "--out", "-results", "--no-plots", "--end=-1,2,3", "--", "--end", "-1,0,0"]
    assert split_negative_values(argv, flags) == [
        "--end=-0.1,0,0.9", "--obstacle=-.2,-1e-3,0.3,0.05", "--alpha=-0.5",
        "--out", "-results", "--no-plots", "--end=-1,2,3", "--", "--end", "-1,0,0"]
    # an unknown flag, a flag with no value left, a value that is a flag: untouched
    assert split_negative_values(["--radius", "-1", "--end"], ["--end"]) == [
        "--radius", "-1", "--end"]
    assert split_negative_values(["--end", "--start", "1,2,3"], ["--end", "--start"]) == [
        "--end", "--start", "1,2,3"]
    assert split_negative_values(["--alpha", "-inf"], ["--alpha"]) == ["--alpha=-inf"]


def test_value_flags_are_the_options_that_take_one_value():
    flags = set(value_flags(build_parser()))
    assert {"--start", "--end", "--centre", "--obstacle", "--alpha", "--dt", "--out"} <= flags
    assert not flags & {"--no-plots", "--no-html", "--viz", "--help", "-h"}


def _run(*args: str, cwd: Path, **kwargs) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(SCRIPT), *args], cwd=cwd, capture_output=True,
                          text=True, timeout=300, **kwargs)


def test_negative_point_obstacle_and_scalar_reach_the_run(tmp_path):
    out = tmp_path / "out"
    end, sphere = (0.52, -0.1, 0.4), (0.3, -0.25, 0.25, 0.05)
    proc = _run("--start", "0.52,-0.26,0.28", "--end", "0.52,-0.1,0.4",
                "--obstacle", "0.3,-0.25,0.25,0.05", "--alpha", "-0.5", *SHORT,
                "--no-plots", "--no-html", "--out", str(out), cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    s = json.loads((out / "summary.json").read_text())
    assert s["alpha"] == -0.5 and s["status"] == "ok"
    with (out / "trajectory.csv").open() as f:
        rows = list(csv.DictReader(f))
    last = rows[-1]
    np.testing.assert_allclose([float(last[k]) for k in ("xd", "yd", "zd")], end, atol=1e-12)
    # the clearance is measured to the sphere with the negative coordinate: at the start the
    # end effector sits at A, so the first row's clearance bounds the distance to it
    ee = np.array([float(rows[0][k]) for k in ("x", "y", "z")])
    distance = np.linalg.norm(ee - np.array(sphere[:3])) - sphere[3]
    assert s["min_obstacle_clearance_m"] <= distance + 1e-9


@pytest.mark.parametrize(("args", "message"), [
    (["--end", "-0.1,a,0.9"], "3 comma-separated numbers, got '-0.1,a,0.9'"),
    (["--obstacle", "-0.1,0,0.9,-0.05"], "obstacle radius must be positive"),
    (["--end", "-0.1,0"], "3 finite comma-separated numbers, got '-0.1,0'"),
    (["--centre", "-inf,0,0"], "3 finite comma-separated numbers, got '-inf,0,0'"),
])
def test_bad_negative_values_are_one_error_line(tmp_path, args, message):
    proc = _run(*args, "--out", str(tmp_path / "out"), cwd=tmp_path)
    assert proc.returncode == 2
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: "), proc.stderr
    assert message in lines[0]
    assert not (tmp_path / "out").exists()


# ------------------------------------------------------------------------- progress
class _Terminal:
    """A stderr that says it is a terminal and keeps what was written."""

    def __init__(self):
        self.text = ""

    def write(self, text):
        self.text += text

    def flush(self):
        pass

    def isatty(self):
        return True


def test_progress_announces_only_the_parts_that_last(monkeypatch):
    stream = _Terminal()
    monkeypatch.setattr(sys, "stderr", stream)
    progress = Progress(enabled=True, after=0.1)
    progress.stage("fast part")
    progress.stage("slow part")  # ends the fast one before its delay
    time.sleep(0.4)
    progress.stage("another fast part")
    progress.done()
    time.sleep(0.2)
    assert stream.text == "projik: slow part ...\n"
    Progress(enabled=False, after=0.0).stage("never")
    time.sleep(0.1)
    assert stream.text == "projik: slow part ...\n"


def _main_in_process(argv) -> int:
    numpy_errors = np.geterr()
    try:
        with warnings.catch_warnings():  # main() sets process-wide filters
            return cli.main(argv)
    finally:
        np.seterr(**numpy_errors)


@pytest.mark.parametrize("parallel", [True, False])
def test_a_slow_stage_of_the_run_prints_one_line(monkeypatch, tmp_path, parallel):
    """In-process run on a (fake) terminal: figures made slow on purpose are announced,
    the fast tracking and results are not; with two processes or one."""
    import projik.report.plots

    write_figures = projik.report.plots.write_figures

    def slow_figures(*args, **kwargs):
        time.sleep(1.0)
        return write_figures(*args, **kwargs)

    monkeypatch.setattr(projik.report.plots, "write_figures", slow_figures)
    monkeypatch.setattr(cli.PROGRESS, "after", 0.5)
    monkeypatch.setattr(progress, "stderr_is_terminal", lambda: True)
    if not parallel:
        monkeypatch.setattr(figures, "can_fork", lambda: False)
    stream = _Terminal()
    monkeypatch.setattr(sys, "stderr", stream)
    assert _main_in_process([*SHORT, "--out", str(tmp_path)]) == 0
    time.sleep(0.6)  # a stray announcement would have fired by now
    assert stream.text == "projik: writing figures ...\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        "animation.html", "configuration.png", "error.png", "joints.png", "objective.png",
        "summary.json", "trajectory.csv"]


def _no_child_left() -> bool:
    """Whether this process has no child left (running or not yet reaped)."""
    try:
        os.waitpid(-1, os.WNOHANG)
    except ChildProcessError:
        return True
    return False


def test_an_error_in_the_figure_process_is_one_line(monkeypatch, tmp_path, capsys):
    """The figure process fails (a ProjikError while drawing): one error line, exit 2, and
    what this process wrote is there."""
    import projik.report.plots

    write_figures = projik.report.plots.write_figures
    here = os.getpid()

    def failing_in_the_worker(*args, **kwargs):
        if os.getpid() != here:
            raise cli.ProjikError("cannot draw the arm")
        return write_figures(*args, **kwargs)

    monkeypatch.setattr(projik.report.plots, "write_figures", failing_in_the_worker)
    monkeypatch.setattr(figures, "can_fork", lambda: True)
    assert _main_in_process([*SHORT, "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err == "error: cannot draw the arm\n"
    assert {"trajectory.csv", "summary.json", "animation.html"} <= {
        p.name for p in tmp_path.iterdir()}
    assert not list(tmp_path.glob("*.png"))  # drawn by the failing process only
    assert not list(tmp_path.glob("*.tmp"))
    assert _no_child_left()


def test_an_error_in_the_first_process_ends_the_second(monkeypatch, tmp_path, capsys):
    import projik.report.viewer

    def failing_page(*args, **kwargs):
        raise cli.ProjikError("cannot write the page")

    monkeypatch.setattr(projik.report.viewer, "write_animation_html", failing_page)
    monkeypatch.setattr(figures, "can_fork", lambda: True)
    assert _main_in_process([*SHORT, "--out", str(tmp_path)]) == 2
    assert capsys.readouterr().err == "error: cannot write the page\n"
    assert _no_child_left()
    # the figure process had its job and finished it: whole files, no temporary ones
    assert len(list(tmp_path.glob("*.png"))) == 4 and not list(tmp_path.glob("*.tmp"))


def test_warnings_come_before_the_one_error_line(monkeypatch, tmp_path, capsys):
    """A run above the velocity limits that then fails: its warning, then one error line
    last (the limits are reported before the page is written)."""
    import projik.report.viewer

    def failing_page(*args, **kwargs):
        raise cli.ProjikError("cannot write the page")

    monkeypatch.setattr(projik.report.viewer, "write_animation_html", failing_page)
    assert _main_in_process(["--duration", "0.3", "--dt", "0.01", "--limits", "ranges",
                             "--no-plots", "--out", str(tmp_path)]) == 2
    lines = capsys.readouterr().err.splitlines()
    assert lines[-1] == "error: cannot write the page"
    assert lines[:-1] == ["warning: joint 'joint1' reaches 2.84 x its velocity limit "
                          "(1.71 rad/s) at t = 0.160 s"]


def test_a_failure_before_the_figures_ends_the_figure_process(tmp_path, capsys, monkeypatch):
    """The figure process is forked before the robot is loaded: a bad robot file is still
    one error line, exit 2, and no process is left behind."""
    monkeypatch.setattr(figures, "can_fork", lambda: True)
    assert _main_in_process(["--robot", str(tmp_path / "none.toml"), "--out",
                             str(tmp_path / "out")]) == 2
    assert capsys.readouterr().err == f"error: robot file not found: {tmp_path / 'none.toml'}\n"
    assert _no_child_left()


def test_the_job_file_is_removed(tmp_path, monkeypatch):
    """The run goes to the figure process through a temporary pickle; none is left."""
    import tempfile

    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path / "tmp"))
    (tmp_path / "tmp").mkdir()
    monkeypatch.setattr(figures, "can_fork", lambda: True)
    assert _main_in_process([*SHORT, "--out", str(tmp_path / "out")]) == 0
    assert len(list((tmp_path / "out").glob("*.png"))) == 4
    assert not list((tmp_path / "tmp").iterdir())


def test_a_fast_run_on_a_terminal_is_silent(tmp_path):
    """stderr on a pseudo-terminal: a short run (tracking and results only, milliseconds)
    says nothing there, and exits 0."""
    master, slave = pty.openpty()
    try:
        proc = subprocess.run([sys.executable, str(SCRIPT), *SHORT, "--no-plots", "--no-html",
                               "--out", str(tmp_path)], cwd=tmp_path, stdout=subprocess.DEVNULL,
                              stderr=slave, timeout=300)
        os.close(slave)
        slave = -1
        chunks = []
        while True:
            try:
                chunk = os.read(master, 4096)
            except OSError:  # EIO: the terminal has no writer left
                break
            if not chunk:
                break
            chunks.append(chunk)
    finally:
        os.close(master)
        if slave >= 0:
            os.close(slave)
    assert proc.returncode == 0
    assert b"".join(chunks).decode() == ""


def test_the_figure_process_loads_the_robot_as_the_run_does(tmp_path, monkeypatch, capsys):
    """A locked joint (and a start posture of the free ones): the figure process draws the
    arm of the run, not the full model, and the loading's warnings are printed once."""
    monkeypatch.setattr(figures, "can_fork", lambda: True)
    urdf = REPO / "robots" / "cobot7.urdf"
    assert _main_in_process([*SHORT, "--robot", str(urdf), "--ee", "ee", "--lock",
                             "joint7=0.3", "--q0", "0,0.8,0,1.2,0,0.8", "--no-html",
                             "--out", str(tmp_path)]) == 0
    assert "error" not in capsys.readouterr().err
    assert len(list(tmp_path.glob("*.png"))) == 4
