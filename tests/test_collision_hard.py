"""Hard limits with collision pairs: on the Panda line that folds its hand into its own arm,
``limits="hard"`` keeps the joint speed limits at every recorded step (the commanded speed
and the motion between two samples) and every pair at least the margin apart (coal on the
meshes, on the recorded postures, with data of the test's own), or stops with a reason.
Without the collision rows saturated again, the damper's correction drove a joint to about
three times its speed limit on this line."""

from __future__ import annotations

import json
import re

import numpy as np
import pytest
from coal_checks import distances_along
from script_helpers import run_trajectory

from projik import LinearTrajectory, TrackingConfig
from projik.model.collision import DEFAULT_CLEARANCE, self_collision_pairs
from projik.model.limits import velocity_limits
from projik.model.loading import load_robot
from projik.solve.tracking import Tracker

FOLD_END = (0.05, 0.0, 0.25)
#: Rounding allowed on a speed bound (relative).
ROUNDING = 1e-9


@pytest.fixture(scope="module")
def panda():
    return load_robot("panda")


@pytest.fixture(scope="module")
def body(panda):
    return self_collision_pairs(panda)


def smallest_distance(robot, pairs, q) -> float:
    """The smallest distance [m] over every pair and every row of ``q``, by coal on the
    collision meshes, with a fresh Pinocchio and geometry data."""
    return float(distances_along(robot, pairs.geometry_model, q).min())


def speed_ratio(robot, t, q, qdot) -> np.ndarray:
    """Per recorded step, the largest ``max(|q̇_i|, |Δq_i| / Δt) / v_i`` over the joints."""
    v = velocity_limits(robot)
    moved = np.abs(np.diff(q, axis=0)) / np.diff(t)[:, None]
    commanded = np.abs(qdot) / v
    return np.maximum(commanded[1:], moved / v).max(axis=1)


@pytest.mark.parametrize("level", ["velocity", "acceleration"])
def test_the_fold_line_keeps_the_speed_limits_and_the_margin_or_stops(panda, body, level):
    a = panda.ee_pose(panda.nominal).translation
    path = LinearTrajectory(a, np.array(FOLD_END), 5.0)
    result = Tracker(panda, path, TrackingConfig(dt=5e-3, limits="hard", level=level),
                     pairs=[body]).run()
    h = result.history
    assert speed_ratio(panda, h.t, h.q, h.qdot).max() <= 1.0 + ROUNDING
    assert smallest_distance(panda, body, h.q) >= DEFAULT_CLEARANCE
    assert h.position_error_norm.max() <= 1e-12
    # the path cannot be followed to its end: the run says which pair holds it back
    assert result.status == "collision", result.message
    assert h.t[-1] > 1.0 and re.search(r"'panda_link\d' and 'panda_\w+'", result.message)


def test_the_command_line_writes_a_history_that_keeps_the_limits(tmp_path, panda, body):
    out = tmp_path / "run"
    end = ",".join(map(str, FOLD_END))
    proc = run_trajectory("--robot", "panda", "--end", end, "--duration", "5", "--dt",
                          "0.005", "--limits", "hard", "--no-plots", "--no-html", "--out",
                          out, cwd=tmp_path)
    summary = json.loads((out / "summary.json").read_text())
    assert proc.returncode == 1 and proc.stderr.startswith("error: "), proc.stderr
    assert summary["status"] == "collision"
    header = (out / "trajectory.csv").read_text().splitlines()[0].split(",")
    rows = np.loadtxt(out / "trajectory.csv", delimiter=",", skiprows=1)
    t = rows[:, header.index("t")]
    q = rows[:, [header.index(f"q{i}") for i in range(1, 8)]]
    qdot = rows[:, [header.index(f"qd{i}") for i in range(1, 8)]]
    assert len(t) > 100 and speed_ratio(panda, t, q, qdot).max() <= 1.0 + ROUNDING
    assert smallest_distance(panda, body, q) >= DEFAULT_CLEARANCE
