"""The fold-line pairing of scripts/benchmark.py (projik against pink's
SelfCollisionBarrier on the Panda's SRDF self pairs), run on a handful of steps: its rows
have their fields, pink is given projik's own pairs, and each row's clearance is the one coal
finds on the meshes at every recorded posture, computed here again with data of the test's
own. No timing is asserted."""

from __future__ import annotations

import json

import numpy as np
import pytest
from coal_checks import distances_along
from dh_models import REPO
from script_helpers import load_script

from projik.model.collision import self_collision_pairs
from projik.model.loading import load_robot

SCRIPT = REPO / "scripts" / "benchmark.py"
STEPS, REPEATS = 12, 2
FIELDS = {"name", "solver", "robot", "dof", "task", "level", "weight", "projection", "objective",
          "obstacles", "limits", "steps", "us_per_step_median", "us_per_step_p95",
          "us_per_step_mean", "samples", "max_position_error_m", "max_orientation_error_rad",
          "status", "note", "min_clearance_m", "clearance_pair", "clearance_time_s",
          "end_time_s", "end_gap_m"}
PROJIK = "projik collision panda fold, self pairs (44)"
PINK = [f"pink collision panda fold, self pairs (44), {g}" for g in ("meshes", "hulls")]


@pytest.fixture(scope="module")
def bench():
    return load_script(SCRIPT, "benchmark_fold")


@pytest.fixture(scope="module")
def panda():
    return load_robot("panda")


@pytest.fixture(scope="module")
def fold(bench, panda):
    lines = []
    out, runs = bench.collision_pink(panda, STEPS, REPEATS, lines.append)
    return out, runs, lines


def independent_clearance(robot, q):
    """The smallest distance over the SRDF self pairs at every posture of ``q``, by coal on
    the collision meshes, with pairs and data built here."""
    return float(distances_along(robot, self_collision_pairs(robot).geometry_model, q).min())


def test_the_rows_have_their_fields_and_their_lines(fold):
    out, runs, lines = fold
    rows = {r["name"]: r for r in out["rows"]}
    assert list(rows) == [PROJIK, *PINK]
    for name, row in rows.items():
        assert set(row) == FIELDS, name
        assert (row["robot"], row["task"], row["steps"]) == ("panda", "position", STEPS)
        assert any(line.startswith(name) for line in lines), name
    mine = rows[PROJIK]
    assert (mine["level"], mine["weight"], mine["projection"], mine["limits"]) == (
        "velocity", "identity", "both", "hard")  # the defaults
    assert mine["status"] == "ok" and mine["max_position_error_m"] <= 1e-12
    # this short line is too fast for the speed limits: the path is slowed, more steps
    assert mine["samples"] == REPEATS * (len(runs[PROJIK].t) - 1) > REPEATS * STEPS
    assert 0 < mine["us_per_step_median"] <= mine["us_per_step_p95"]


def test_each_clearance_is_the_one_coal_finds_on_the_recorded_postures(fold, panda):
    out, runs, _ = fold
    labels = self_collision_pairs(panda).labels
    for row in out["rows"]:
        if row["status"] == "not installed":
            continue
        run = runs[row["name"]]
        # nothing stopped these few steps (projik's, slowed by the speed limits, are more)
        assert len(run.q) == len(run.t) >= STEPS + 1
        assert row["min_clearance_m"] == pytest.approx(independent_clearance(panda, run.q),
                                                       abs=1e-9)
        assert row["min_clearance_m"] > 0.01  # a few steps from the nominal posture
        assert tuple(row["clearance_pair"]) in labels
        assert row["clearance_time_s"] in run.t.tolist()
        hand = panda.ee_pose(run.q[-1]).translation
        assert row["end_time_s"] == pytest.approx(run.t[-1])
        assert row["end_gap_m"] >= 0.0 and np.isfinite(row["max_position_error_m"])
        assert row["end_gap_m"] <= np.linalg.norm(hand - panda.ee_pose(run.q[0]).translation)


def test_pink_runs_on_the_same_pairs_and_is_paired_back_to_back(fold):
    pytest.importorskip("pink")
    pytest.importorskip("daqp")
    out, runs, lines = fold
    rows = {r["name"]: r for r in out["rows"]}
    assert set(out["paired"]) == set(PINK)
    for name in PINK:
        row = rows[name]
        assert row["status"] == "ok", row["note"]
        assert "SelfCollisionBarrier on the 44 pairs" in row["note"]
        assert row["max_position_error_m"] < 1e-2  # pink tracks, not exactly
        pair = out["paired"][name]
        assert len(pair["ratios"]) == REPEATS and all(r > 0 for r in pair["ratios"])
        assert pair["median"] == pytest.approx(float(np.median(pair["ratios"])))
        assert any("back-to-back pairs" in line for line in lines)
        # the run moved, so the two runs differ from the start posture
        assert not np.allclose(runs[name].q[-1], runs[name].q[0])


def test_without_pink_its_rows_say_not_installed(bench, panda, monkeypatch):
    monkeypatch.setattr(bench, "pink_available", lambda: "not installed (pink); pip ...")
    out, runs = bench.collision_pink(panda, 5, 1, lambda line: None)
    rows = {r["name"]: r for r in out["rows"]}
    assert rows[PROJIK]["status"] == "ok" and set(runs) == {PROJIK}
    for name in PINK:
        assert rows[name]["status"] == "not installed"
        assert rows[name]["us_per_step_median"] is None and "pink" in rows[name]["note"]
    assert out["paired"] == {}


def test_bench_json_holds_the_fold_section(bench, monkeypatch, tmp_path):
    """main() writes the fold rows into bench.json beside the other rows (the other rows
    left out here: scripts/benchmark.py's own test runs them)."""
    monkeypatch.setattr(bench, "run_benchmark", lambda steps, repeats: ([], {}, {}, {}))
    assert bench.main(["--steps", "10", "--repeats", "1", "--out", str(tmp_path)]) == 0
    written = json.loads((tmp_path / "bench.json").read_text())
    fold = written["collision_pink"]
    assert [r["name"] for r in fold["rows"]] == [PROJIK, *PINK]
    assert all(r["steps"] == 10 for r in fold["rows"])
    assert isinstance(fold["rows"][0]["min_clearance_m"], float)
