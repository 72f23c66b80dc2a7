"""scripts/benchmark.py, run as a user runs it (``--quick``): bench.json holds every row with
finite numbers, projik's projected runs are exact (position and orientation), the step-API
row is compared with its full-path row, and bad arguments give one ``error:`` line.

No timing is asserted: how fast a step is belongs to the benchmark, not to the tests.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest
from dh_models import REPO

BENCHMARK = REPO / "scripts" / "benchmark.py"

_PROJIK = [f"projik {case} {level}/{weight}/{projection}"
           for case in ("cobot7 position", "panda pose")
           for level in ("velocity", "acceleration")
           for weight in ("identity", "mass")
           for projection in ("both", "none")]
STEP_API = "projik step API cobot7"
COLLISION = "projik collision panda position"
STEP_API_FULL_PATH = "projik cobot7 position velocity/identity/both"
TURNING = "projik Panda pose, turning target"
SOFT = ["projik cobot7 position velocity/identity/both, limits soft",
        "projik cobot7 position acceleration/mass/both, limits soft"]
EXPECTED = {
    *_PROJIK, STEP_API, TURNING, *SOFT,
    "numpy-reference cobot7 position", "dls-reference cobot7 position",
    "numpy-reference panda pose", "dls-reference panda pose",
    "pink panda pose (posture cost 1e-3)", "pink panda pose (posture cost 1e-6)",
    "projik scaling chain7 velocity/identity/both",
    "projik scaling chain14 velocity/identity/both",
    "projik scaling chain28 velocity/identity/both",
    *(f"projik scaling cobot7 manipulability + clearance to {k} spheres" for k in (0, 1, 4, 16)),
    *(f"projik collision panda position, {label}" for label in (
        "no pairs", "self pairs (44)", "scene of 1 box", "scene of 10 boxes",
        "scene of 100 boxes", "scene of 1000 boxes")),
}
FIELDS = {"name", "solver", "robot", "dof", "task", "level", "weight", "projection", "objective",
          "obstacles", "limits", "steps", "us_per_step_median", "us_per_step_p95",
          "us_per_step_mean", "samples", "max_position_error_m", "max_orientation_error_rad",
          "status", "note"}


def _run(*args) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(BENCHMARK), *map(str, args)], cwd=REPO,
                          capture_output=True, text=True, timeout=600)


@pytest.fixture(scope="module")
def quick(tmp_path_factory):
    out = tmp_path_factory.mktemp("bench")
    result = _run("--quick", "--out", out)
    assert result.returncode == 0, result.stderr
    bench = json.loads((out / "bench.json").read_text())
    return bench, {r["name"]: r for r in bench["records"]}, result.stdout


def _not_installed(row) -> bool:
    return row["solver"] == "pink" and row["status"] == "not installed"


def test_every_row_is_there_once(quick):
    bench, rows, _ = quick
    names = [r["name"] for r in bench["records"]]
    assert len(names) == len(set(names))
    assert set(names) == EXPECTED


def test_rows_have_their_fields(quick):
    _, rows, _ = quick
    for row in rows.values():
        assert set(row) == FIELDS, row["name"]
        assert row["solver"] in ("projik", "numpy-reference", "dls-reference", "pink")
        assert row["task"] in ("position", "pose")
        assert row["steps"] == 300
    assert {rows[n]["dof"] for n in rows if "chain" in n} == {7, 14, 28}
    assert rows["projik panda pose velocity/identity/both"]["dof"] == 7
    assert [rows[f"projik scaling cobot7 manipulability + clearance to {k} spheres"]["obstacles"]
            for k in (0, 1, 4, 16)] == [0, 1, 4, 16]


def test_timings_and_errors_are_finite(quick):
    _, rows, _ = quick
    for name, row in rows.items():
        if _not_installed(row):
            assert row["us_per_step_median"] is None and row["us_per_step_p95"] is None
            assert row["note"], name
            continue
        assert row["status"] == "ok", (name, row["status"], row["note"])
        for key in ("us_per_step_median", "us_per_step_p95", "us_per_step_mean",
                    "max_position_error_m"):
            assert isinstance(row[key], float) and math.isfinite(row[key]), (name, key)
        assert 0 < row["us_per_step_median"] <= row["us_per_step_p95"], name
        assert row["samples"] > 0, name


def test_projected_projik_rows_are_exact(quick):
    _, rows, _ = quick
    both = [r for r in rows.values() if r["solver"] == "projik" and r["projection"] == "both"]
    # + step API, turning target, limits soft, collision table
    assert len(both) == 8 + 3 + 4 + 1 + 1 + 2 + 6
    for row in both:
        assert row["max_position_error_m"] <= 1e-12, (row["name"], row["max_position_error_m"])
        if row["task"] == "pose":
            assert row["max_orientation_error_rad"] <= 1e-12, row["name"]
        else:
            assert row["max_orientation_error_rad"] is None, row["name"]


def test_new_rows_say_what_they_ran(quick):
    _, rows, _ = quick
    for name in SOFT:
        assert rows[name]["limits"] == "soft"
        hard = rows[name.removesuffix(", limits soft")]
        assert hard["limits"] == "ranges"
        assert (rows[name]["level"], rows[name]["weight"]) == (hard["level"], hard["weight"])
    step = rows[STEP_API]
    assert (step["robot"], step["task"], step["level"], step["weight"], step["projection"],
            step["objective"], step["limits"]) == ("cobot7", "position", "velocity",
                                                   "identity", "both", "manipulability",
                                                   "ranges")
    assert step["samples"] == 2 * 300  # one stamp pair per step call, 2 timed runs
    # the same algorithm on the same targets as its full-path row: the same error, to
    # rounding (the full path's steps come from differences of the sample times)
    full = rows[STEP_API_FULL_PATH]["max_position_error_m"]
    assert abs(step["max_position_error_m"] - full) <= 0.1 * full + 1e-15
    turning = rows[TURNING]
    assert (turning["robot"], turning["task"], turning["level"], turning["weight"],
            turning["projection"]) == ("panda", "pose", "velocity", "identity", "both")
    assert "rotate (0, 0, 0.06) rad" in turning["note"]  # 1 rad scaled to 300 of 5000 steps
    assert isinstance(turning["max_orientation_error_rad"], float)


def test_step_api_ratio_is_interleaved(quick):
    bench, rows, stdout = quick
    ratio = bench["step_api_over_full_path"]
    assert (ratio["row"], ratio["full_path_row"]) == (STEP_API, STEP_API_FULL_PATH)
    assert len(ratio["ratios"]) == bench["machine"]["repeats"]
    assert all(np.isfinite(r) and r > 0 for r in ratio["ratios"])
    assert ratio["median"] == pytest.approx(float(np.median(ratio["ratios"])))
    # each round's ratio is that round's step-API run over that round's full-path run
    runs = bench["interleaved"]
    expected = [s / f for s, f in zip(runs[STEP_API]["medians"],
                                      runs[STEP_API_FULL_PATH]["medians"], strict=True)]
    assert ratio["ratios"] == pytest.approx(expected)
    [target] = [t for t in bench["targets"] if "ratio_at_most" in t
                and t["row"].startswith(STEP_API)]
    assert target["row"] == f"{STEP_API} / {STEP_API_FULL_PATH}"
    assert target["ratio_at_most"] == 1.25
    assert target["measured"] == ratio["median"]
    assert target["met"] == (ratio["median"] <= 1.25)
    assert f"{STEP_API} / {STEP_API_FULL_PATH}, in 2 interleaved rounds" in stdout
    assert f"target {STEP_API} / {STEP_API_FULL_PATH}: <= 1.25x" in stdout


def test_unprojected_runs_drift_and_the_references_track(quick):
    _, rows, _ = quick
    for name, row in rows.items():
        if row["solver"] == "projik" and row["projection"] == "none":
            assert row["max_position_error_m"] > 1e-9, name  # the projections do the work
    for robot in ("cobot7 position", "panda pose"):
        assert rows[f"dls-reference {robot}"]["max_position_error_m"] < 1e-5
        assert rows[f"numpy-reference {robot}"]["max_position_error_m"] < 1e-2
    for name in ("pink panda pose (posture cost 1e-3)", "pink panda pose (posture cost 1e-6)"):
        if not _not_installed(rows[name]):
            assert rows[name]["max_position_error_m"] < 1e-3, name


def test_machine_facts_and_comparisons(quick):
    bench, rows, stdout = quick
    machine = bench["machine"]
    for key in ("cpu", "cores", "python", "numpy", "pinocchio", "date"):
        assert machine[key], key
    assert machine["blas_threads"] == {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1",
                                       "MKL_NUM_THREADS": "1"}
    assert (machine["steps"], machine["repeats"]) == (300, 2)
    ratios = bench["pink_over_projik"]["ratios"]
    assert set(ratios) == {n for n in EXPECTED if n.startswith("pink")}
    for name, ratio in ratios.items():
        assert (ratio is None) == _not_installed(rows[name])
        if ratio is not None:
            assert ratio > 0
            assert f"{name} / projik panda pose velocity/identity/both:" in stdout
    for name in EXPECTED:
        assert name in stdout
    paired = bench["pink_over_projik"]["paired"]
    installed = {name for name in ratios if ratios[name] is not None}
    assert set(paired) == installed  # measured in pairs exactly when pink is there
    for name, pair in paired.items():
        assert len(pair["ratios"]) == machine["repeats"]
        assert all(np.isfinite(r) and r > 0 for r in pair["ratios"])
        assert pair["median"] == pytest.approx(float(np.median(pair["ratios"])))
        assert f"{name} / projik panda pose velocity/identity/both, in 2 back-to-back" in stdout


def test_the_collision_table_has_its_boxes_and_its_ratios(quick):
    bench, rows, stdout = quick
    table = {name: row for name, row in rows.items() if name.startswith(COLLISION)}
    assert [table[f"{COLLISION}, scene of {n} box{'es' if n > 1 else ''}"]["obstacles"]
            for n in (1, 10, 100, 1000)] == [1, 10, 100, 1000]
    ratios = {t["row"]: t for t in bench["targets"] if t["row"].startswith(COLLISION)}
    assert sorted(t["ratio_at_most"] for t in ratios.values()) == [2.0, 3.0]
    for name, target in ratios.items():
        top, bottom = (f"{COLLISION}, {part}" for part in
                       name.removeprefix(f"{COLLISION}, ").split(" / "))
        top = next(n for n in table if n.startswith(top))
        assert target["measured"] == pytest.approx(
            table[top]["us_per_step_median"] / table[bottom]["us_per_step_median"])
        assert f"target {name}: <= {target['ratio_at_most']:g}x" in stdout


def test_targets_read_the_interleaved_runs(quick):
    bench, rows, stdout = quick
    interleaved = bench["interleaved"]
    limits = {t["row"]: t for t in bench["targets"] if "us_per_step_at_most" in t}
    assert set(interleaved) == set(limits) == {
        "projik cobot7 position velocity/identity/both",
        "projik cobot7 position acceleration/mass/both", STEP_API}
    assert limits[STEP_API]["us_per_step_at_most"] == 25.0
    for name, runs in interleaved.items():
        assert len(runs["medians"]) == bench["machine"]["repeats"]
        assert all(np.isfinite(m) and m > 0 for m in runs["medians"])
        assert runs["median"] == pytest.approx(float(np.median(runs["medians"])))
        target = limits[name]
        assert target["measured"] == runs["median"]
        assert target["measured_in_table"] == rows[name]["us_per_step_median"]
        assert target["met"] == (runs["median"] <= target["us_per_step_at_most"])
        assert f"{name}, 2 runs interleaved with the other target rows" in stdout


@pytest.mark.parametrize("args, fragment", [
    (["--steps", "0"], "--steps"),
    (["--steps", "many"], "--steps"),
    (["--repeats", "0"], "--repeats"),
    (["--fast"], "--fast"),
])
def test_bad_arguments_give_one_error_line(args, fragment):
    result = _run(*args)
    assert result.returncode == 2
    assert "Traceback" not in result.stderr
    lines = result.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), result.stderr
    assert fragment in lines[0]
    assert result.stdout == ""


def test_out_that_is_a_file_is_refused(tmp_path):
    blocker = tmp_path / "bench"
    blocker.write_text("not a folder")
    result = _run("--quick", "--out", blocker)
    assert result.returncode == 2
    assert result.stderr.splitlines() == [f"error: --out {blocker} exists and is not a folder"]
    assert blocker.read_text() == "not a folder"
