"""Collision pairs held in the step: the distance rows against finite differences, the
damper's correction, the Panda under the shelf of examples/panda_table_shelf.toml and the
Panda line that folds its hand into its own arm, every recorded posture checked by coal on
fresh geometry data; and the step API's CollisionError, after which the tracker is as it
was."""

from __future__ import annotations

import json

import numpy as np
import pinocchio as pin
import pytest
from coal_checks import distances_along
from dh_models import REPO
from script_helpers import run_trajectory

from projik import CollisionError, LinearTrajectory, ProjectedIK, Target, TrackingConfig
from projik.model.collision import DEFAULT_CLEARANCE
from projik.solve.clearance import Clearance
from projik.solve.tracking import STATUSES, Tracker

SCENE = REPO / "examples" / "panda_table_shelf.toml"
#: The line of the scene file's comment: its end is under the shelf, where the unguarded
#: arm puts link 6 into the board.
START, UNDER_SHELF = "0.307,0,0.487", "0.6,0,0.7"
#: The end of the line from the Panda's default posture that folds a finger into link 1.
FOLD_END = (0.05, 0.0, 0.25)


def smallest_distance(robot, pairs, q) -> np.ndarray:
    """The smallest distance [m] over every pair at every row of ``q``, computed by coal
    on the meshes with a fresh Pinocchio and geometry data (nothing of the run's)."""
    return distances_along(robot, pairs.geometry_model, q)


def shelf_run(tmp_path, *extra):
    out = tmp_path / "run"
    proc = run_trajectory("--robot", "panda", "--scene", SCENE, "--start", START, "--end",
                          UNDER_SHELF, "--duration", "1", "--dt", "0.002", "--no-plots",
                          "--no-html", "--out", out, *extra, cwd=tmp_path)
    rows = np.loadtxt(out / "trajectory.csv", delimiter=",", skiprows=1)
    return proc, json.loads((out / "summary.json").read_text()), rows[:, 1:8]


def test_a_distance_row_is_the_derivative_of_the_distance(panda, pair_sets):
    clearance = Clearance(panda, pair_sets, influence=0.3)
    rng = np.random.default_rng(3)
    checked = 0
    for _ in range(6):
        q = rng.uniform(panda.lower, panda.upper)
        near = clearance.near(q)
        v = rng.normal(size=panda.dof)
        for i, (s, k) in enumerate(near.keys):
            if near.distance[i] < 0.02:  # touching: no smooth distance to compare
                continue
            pairs, eps = clearance.sets[s], 1e-6
            ahead = pairs.witness(panda, clearance.data, q + eps * v, k)[0]
            behind = pairs.witness(panda, clearance.data, q - eps * v, k)[0]
            assert near.rows[i].dot(v) == pytest.approx((ahead - behind) / (2 * eps),
                                                        abs=1e-4)
            checked += 1
    assert checked > 20


def test_the_motion_bound_never_skips_a_pair_that_came_near(panda, pair_sets):
    pairs = pair_sets[0]
    rng = np.random.default_rng(4)
    data = panda.model.createData()
    for _ in range(40):
        q = rng.uniform(panda.lower, panda.upper)
        dq = rng.normal(size=panda.dof) * 0.05
        k = int(rng.integers(len(pairs)))
        d0, d1 = (pairs.witness(panda, data, x, k)[0] for x in (q, q + dq))
        assert abs(d1 - d0) <= pairs.lipschitz[k].dot(np.abs(dq)) + 1e-12


def test_the_damper_keeps_the_task_and_meets_its_rows():
    rng = np.random.default_rng(5)
    J, rows, u = rng.normal(size=(3, 7)), rng.normal(size=(4, 7)), rng.normal(size=7)
    bounds = rows.dot(u) + np.array([0.5, -1.0, 0.2, -0.3])  # rows 0 and 2 broken
    clearance = Clearance.__new__(Clearance)
    corrected, active = clearance.correct(u, J, None, rows, bounds)
    assert sorted(active)[:2] == [0, 2]
    np.testing.assert_allclose(J.dot(corrected), J.dot(u), atol=1e-12)
    assert np.all(rows.dot(corrected) >= bounds - 1e-12)
    same, none = clearance.correct(u, J, None, rows, rows.dot(u) - 1.0)
    assert same is u and none == []


def test_under_the_shelf_every_pair_keeps_the_margin_and_the_path_is_exact(
        tmp_path, panda, pair_sets):
    proc, summary, q = shelf_run(tmp_path)
    assert proc.returncode == 0 and summary["status"] == "ok", proc.stderr
    assert summary["max_position_error_m"] <= 1e-12
    for pairs in pair_sets:
        assert smallest_distance(panda, pairs, q).min() >= DEFAULT_CLEARANCE
    assert summary["min_scene_distance_m"] < 0.02  # the shelf was in the way
    assert "inside" not in proc.stderr


def test_with_soft_limits_the_same_line_goes_into_the_shelf(tmp_path, panda, pair_sets):
    proc, summary, q = shelf_run(tmp_path, "--limits", "soft")
    assert proc.returncode == 0 and summary["max_position_error_m"] <= 1e-12
    assert smallest_distance(panda, pair_sets[1], q).min() < 0.0
    assert summary["min_scene_distance_m"] < 0.0 and summary["scene_pair"][1] == "shelf"
    assert "inside scene object 'shelf'" in proc.stderr


@pytest.mark.parametrize("limits", [None, "ranges"])  # None: the defaults
def test_the_folding_line_keeps_the_margin_or_stops_naming_the_two_links(panda, pair_sets,
                                                                        limits):
    a = panda.ee_pose(panda.nominal).translation
    path = LinearTrajectory(a, np.array(FOLD_END), 2.0)
    config = TrackingConfig(dt=2e-3) if limits is None else TrackingConfig(dt=2e-3,
                                                                           limits=limits)
    result = Tracker(panda, path, config, pairs=[pair_sets[0]]).run()
    h = result.history
    assert result.status in ("ok", "collision") and "collision" in STATUSES
    assert h.position_error_norm.max() <= 1e-12
    assert smallest_distance(panda, pair_sets[0], h.q).min() >= DEFAULT_CLEARANCE
    if result.status == "collision":
        assert "'panda_link1' and 'panda_" in result.message
        assert "finger'" in result.message
        assert h.path_time[-1] < path.duration  # the path's own time: the limits slow it
    unguarded = Tracker(panda, path, TrackingConfig(dt=2e-3, limits="soft"),
                        pairs=[pair_sets[0]]).run()
    assert unguarded.status == "ok"
    assert smallest_distance(panda, pair_sets[0], unguarded.history.q).min() < 0.0


def test_a_refused_step_raises_collision_error_and_leaves_the_tracker_as_it_was(
        panda, pair_sets):
    def tracker():
        ik = ProjectedIK(panda, TrackingConfig(limits="ranges"), pairs=pair_sets)
        ik.reset(panda.nominal, Target(panda.ee_pose(panda.nominal).translation))
        return ik

    ik, twin = tracker(), tracker()
    a = panda.ee_pose(panda.nominal).translation
    with pytest.raises(CollisionError) as caught:
        ik.step(Target(np.array([0.6, 0.0, 0.86])), 1e-3)  # the tool in the shelf board
    err = caught.value
    assert err.status == "collision" and err.time == pytest.approx(1e-3)
    assert err.distance < err.margin == DEFAULT_CLEARANCE
    assert err.second == "shelf" and err.first.startswith("panda_")
    assert f"'{err.first}' and '{err.second}'" in str(err)
    for _ in range(3):  # the next steps are those of a tracker that was never refused
        target = Target(a + np.array([1e-4, 0.0, 0.0]), velocity=[0.1, 0.0, 0.0])
        a = target.position
        mine, theirs = ik.step(target, 1e-3), twin.step(target, 1e-3)
        assert mine.t == theirs.t
        np.testing.assert_array_equal(mine.q, theirs.q)
        np.testing.assert_array_equal(mine.qdot, theirs.qdot)


def test_the_pairs_found_near_are_every_pair_within_the_influence_distance(panda, pair_sets):
    clearance = Clearance(panda, pair_sets)
    rng = np.random.default_rng(6)
    q = panda.nominal.copy()
    for _ in range(60):  # a random walk, with jumps, through the workspace
        q = np.clip(q + rng.normal(size=panda.dof) * rng.choice([0.01, 0.2]), panda.lower,
                    panda.upper)
        near = clearance.near(q)
        every = set()
        for s, pairs in enumerate(clearance.sets):
            gm, gd = pairs.geometry_model, pairs.geometry_model.createData()
            pin.updateGeometryPlacements(panda.model, panda.model.createData(), gm, gd, q)
            pin.computeDistances(gm, gd)
            every |= {(s, k) for k, r in enumerate(gd.distanceResults)
                      if r.min_distance < clearance.influence}
        assert set(near.keys) == every
