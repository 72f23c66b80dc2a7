"""scripts/reachability.py and projik.cli.reachability: the grid, its checks, the figure."""

from __future__ import annotations

import csv
import subprocess
import sys
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from script_helpers import error_line

from projik.cli.reachability import main, reachability_grid

SCRIPT = Path(__file__).resolve().parents[1] / "scripts" / "reachability.py"


def _fd_position_jacobian(robot, q, h=1e-7):
    J = np.zeros((3, robot.dof))
    for i in range(robot.dof):
        dq = np.zeros(robot.dof)
        dq[i] = h
        J[:, i] = (robot.ee_pose(q + dq).translation - robot.ee_pose(q - dq).translation) / (2 * h)
    return J


def test_script_writes_png_and_csv_and_the_grid_checks_out(cobot7, tmp_path):
    out = tmp_path / "map.png"
    r = subprocess.run([sys.executable, str(SCRIPT), "--resolution", "7", "--half-width",
                        "1.2", "--centre", "0,0.3", "--timeout", "0.01", "--out", str(out)],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and out.stat().st_size > 20_000
    rows = list(csv.DictReader(out.with_suffix(".csv").open()))
    assert len(rows) == 49
    names = [f"q_{n}" for n in cobot7.joint_names]
    reached = 0
    for row in rows:
        p = np.array([float(row[c]) for c in "xyz"])
        q = np.array([float(row[n]) for n in names])
        assert np.all(q >= cobot7.lower) and np.all(q <= cobot7.upper)
        assert abs(p[1]) < 1e-15  # the xz plane at y = 0
        if row["success"] == "1":
            reached += 1
            assert np.linalg.norm(cobot7.ee_pose(q).translation - p) <= 1e-10
            J = _fd_position_jacobian(cobot7, q)
            m = np.sqrt(np.linalg.det(J @ J.T))
            assert float(row["manipulability"]) == pytest.approx(m, rel=1e-5)
        else:
            assert row["manipulability"] == ""
            assert float(row["position_error_m"]) > 1e-10
    # the corners (1.2 m out, 1.5 m from the shoulder) are out of reach, the centre is not
    assert 0 < reached < 49
    assert f"{reached} reached" in r.stdout


def test_pose_grid_holds_the_orientation(panda):
    R = pin.rpy.rpyToMatrix(np.pi, 0.0, 0.0)
    grid = reachability_grid("panda", "xy", 0.4, (0.45, 0.0), 0.15, 3, R,
                             position_tolerance=1e-10, orientation_tolerance=1e-10,
                             timeout=0.5)
    assert grid.success.shape == (3, 3) and grid.success.all()
    for idx in np.ndindex(3, 3):
        T = panda.ee_pose(grid.q[idx])
        assert np.linalg.norm(T.translation - grid.points[idx]) <= 1e-10
        assert np.linalg.norm(pin.log3(R @ T.rotation.T)) <= 1e-10
        assert grid.points[idx][2] == 0.4


@pytest.mark.parametrize("args, words", [
    (["--plane", "ab"], "invalid choice"),
    (["--resolution", "1"], ">= 2"),
    (["--robot", "nope"], "unknown robot"),
    (["--centre", "1"], "2 finite"),
])
def test_bad_input(args, words, capsys):
    line = error_line(main, args, capsys)
    assert words in line, line
