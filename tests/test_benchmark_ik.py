"""scripts/benchmark_ik.py --quick on one robot: the JSON it writes and its checks."""

from __future__ import annotations

import importlib.util
import json
import subprocess
import sys
import time
from pathlib import Path

import pytest
from script_helpers import load_script

SCRIPT = Path(__file__).resolve().parents[1] / "scripts" / "benchmark_ik.py"


def test_quick_benchmark_on_cobot7(tmp_path):
    # a budget of 20 ms: on a loaded machine 5 ms can cut a few solves short
    r = subprocess.run([sys.executable, str(SCRIPT), "--quick", "--robots", "cobot7",
                        "--timeout", "0.02", "--out", str(tmp_path)], capture_output=True,
                       text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    data = json.loads((tmp_path / "bench_ik.json").read_text())
    rows = {(row["solver"], row["tolerance"]): row for row in data["rows"]}
    for tol in (1e-5, 1e-12):
        row = rows[("projik", tol)]
        assert row["poses"] == 100 and row["successes"] >= 99
        assert row["outside_limits"] == 0 and row["successes"] <= row["verified"] <= row[
            "claimed"]
        assert 0 < row["median_ms"] <= row["p99_ms"] <= row["max_ms"]
    peers = {"trac-ik": "pytracik", "rtb-ik_LM": "roboticstoolbox"}
    for solver, module in peers.items():
        installed = importlib.util.find_spec(module) is not None
        assert ((solver, 1e-5) in rows) == installed
        if installed:
            assert "read_lower" in rows[(solver, 1e-5)]["limits"]
    if importlib.util.find_spec("pytracik") is not None:
        # the limits are set from the URDF, as doubles stored in float32
        assert rows[("trac-ik", 1e-5)]["limits"]["max_abs_difference_after_set"] < 1e-6
    assert [b["workers"] for b in data["batch"]] == [1, 2]
    assert all(b["solves_per_s"] > 0 for b in data["batch"])
    assert "projik" in r.stdout and "solves/s" in r.stdout


def test_bad_argument_is_one_error_line():
    r = subprocess.run([sys.executable, str(SCRIPT), "--robots", "kuka"], capture_output=True,
                       text=True, timeout=60)
    assert r.returncode == 2 and r.stderr.startswith("error: ") and \
        len(r.stderr.strip().splitlines()) == 1


def _load_script():
    return load_script(SCRIPT, "benchmark_ik")


def test_solvers_take_turns_by_blocks_and_every_claim_is_verified():
    bench = _load_script()
    calls = []

    class Fake:
        def __init__(self, name, good):
            self.name, self.good = name, good
            self.settings, self.limits = {}, {}

        def solve(self, target, seed):
            calls.append((self.name, target))
            return True, self.good(target)

    class Check:  # residuals of a "configuration": (dp, dr, inside)
        def residuals(self, q, target):
            return q

    solvers = [Fake("a", lambda t: (0.0, 0.0, True)),
               Fake("b", lambda t: (1.0, 0.0, True) if t == 4 else (0.0, 0.0, True)),
               Fake("c", lambda t: (0.0, 0.0, t != 0))]
    rows = bench.run_robot("x", list(range(7)), None, solvers, Check(), 1e-5, 1.0, block=3)
    expected = ([("a", t) for t in (0, 1, 2)] + [("b", t) for t in (0, 1, 2)]
                + [("c", t) for t in (0, 1, 2)] + [("b", t) for t in (3, 4, 5)]
                + [("c", t) for t in (3, 4, 5)] + [("a", t) for t in (3, 4, 5)]
                + [("c", 6), ("a", 6), ("b", 6)])
    assert calls == expected
    by = {r["solver"]: r for r in rows}
    assert [by[n]["claimed"] for n in "abc"] == [7, 7, 7]
    assert [by[n]["successes"] for n in "abc"] == [7, 6, 6]
    assert by["c"]["outside_limits"] == 1 and by["b"]["verified"] == 6
    assert all(by[n]["poses"] == 7 for n in "abc")


def test_the_peers_solve_the_arms_chain_from_its_base(tmp_path):
    # the peers' chains start at the arm's base frame (not the base link's own incoming
    # transform), with the arm's joints only, numbered from 0: their forward kinematics
    # is Pinocchio's, and ik_LM converges on a sub-chain of a bigger robot
    bench = _load_script()
    from projik.model.loading import load_robot

    have_rtb = importlib.util.find_spec("roboticstoolbox") is not None
    have_tracik = importlib.util.find_spec("pytracik") is not None
    if not (have_rtb or have_tracik):
        pytest.skip("neither peer is installed")
    for name in ("kinova", "talos_left", "baxter_left"):
        robot = load_robot(name, geometry=False)
        urdf = bench.kinematic_urdf(robot, tmp_path)
        base = bench.arm_base(name, robot)
        _, poses = bench.make_targets(robot, 3, 5)
        mid = bench.seed_configuration(robot)
        verifier = bench.Verifier(robot)
        peers = []
        if have_rtb:
            peers.append(bench.RtbSolver(robot, urdf, 1e-6, base))
        if have_tracik:
            peers.append(bench.TracIKSolver(robot, urdf, 1e-6, 0.05, base))
        for peer in peers:
            assert peer.limits["fk_difference_vs_pinocchio"] <= bench.FK_AGREEMENT, name
            solved = 0
            for target in poses:
                ok, q = peer.solve(target, mid)
                dp, dr, inside = verifier.residuals(q, target)
                solved += bool(ok and dp <= 1e-6 and dr <= 1e-6)
            assert solved >= 2, (name, peer.name)


def test_all_is_every_catalogue_arm_of_five_joints_or_more():
    bench = _load_script()
    names = bench.all_arms()
    assert {"panda", "ur5", "cobot7", "kinova", "z1", "so101", "tiago"} <= set(names)
    assert "finger_edu" not in names and "twodof" not in names
    assert bench.build_parser().parse_args(["--robots", "all"]).robots == ["all"]


def test_summary_gives_the_ratios_of_one_run():
    bench = _load_script()

    def row(solver, tol, rate, mean, median, task="pose"):
        return {"robot": "arm", "task": task, "dof": 6, "solver": solver, "tolerance": tol,
                "success_rate": rate, "mean_ms": mean, "median_ms": median}

    rows = [row("projik", 1e-5, 1.0, 0.04, 0.03), row("projik", 1e-12, 0.999, 0.05, 0.04),
            row("rtb-ik_LM", 1e-5, 0.99, 0.1, 0.05), row("trac-ik", 1e-5, 0.98, 0.4, 0.3),
            row("projik", 1e-5, 1.0, 0.02, 0.02, "position"),
            row("rtb-ik_LM", 1e-5, 1.0, 0.04, 0.01, "position")]
    lines = bench.summary(rows).splitlines()
    assert len(lines) == 4
    pose = [c.strip() for c in lines[2].strip("|").split("|")]
    assert pose == ["arm (6), pose", "100.00 %", "99.90 %", "99.00 %", "98.00 %", "0.40", "0.60",
                    "0.10", "0.10"]
    position = [c.strip() for c in lines[3].strip("|").split("|")]
    assert position[0] == "arm (6), position" and position[4] == "-" and position[5:7] == [
        "0.50", "2.00"]


def test_repeat_counts_the_fastest_of_each_targets_solves():
    bench = _load_script()
    answers = iter([(0.0, 0.0, False), (0.0, 0.0, True), (1.0, 1.0, True), (0.0, 0.0, True)])

    class Slow:  # its first solve of each target is slow and outside the limits
        name, settings, limits = "s", {}, {}
        calls = 0

        def solve(self, target, seed):
            Slow.calls += 1
            if Slow.calls % 2:
                time.sleep(0.01)
            return True, next(answers)

    class Check:
        def residuals(self, q, target):
            return q

    row, = bench.run_robot("x", [0, 1], None, [Slow()], Check(), 1e-5, 1.0, block=2, repeat=2)
    assert Slow.calls == 4 and row["claimed"] == 2
    assert row["successes"] == 2 and row["outside_limits"] == 0  # the fast answers
    assert row["max_ms"] < 10.0
