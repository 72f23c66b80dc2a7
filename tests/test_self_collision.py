"""The robot's own body: self-collision pairs from the collision geometry and the SRDF, their
distances checked against coal computed by hand, the minimum along a path against every
sample, and the Panda line whose finger ends inside link 1 reported by run_trajectory.py."""

from __future__ import annotations

import json
import xml.etree.ElementTree as ET

import coal
import numpy as np
import pinocchio as pin
import pytest
from script_helpers import error_line, run_trajectory

from projik.cli.run_trajectory import main as run_main
from projik.model.collision import find_srdf, self_collision_pairs
from projik.model.loading import ARMS, example_robot_data_dir, load_robot

#: The end of the Panda line that folds a finger into link 1 (from its default posture).
FOLD_END = "0.05,0,0.25"


def coal_distance(robot, q, first: str, second: str) -> float:
    """Signed distance [m] of two named collision geometries at ``q``, placed by hand from
    the joint placements and computed by coal alone."""
    pin.forwardKinematics(robot.model, robot.data, np.asarray(q, float))
    gm = robot.collision_model
    shapes = []
    for name in (first, second):
        g = gm.geometryObjects[gm.getGeometryId(name)]
        oMg = robot.data.oMi[g.parentJoint] * g.placement
        shapes += [g.geometry, coal.Transform3s(oMg.rotation, oMg.translation)]
    return coal.distance(*shapes, coal.DistanceRequest(), coal.DistanceResult())


@pytest.fixture(scope="module")
def pairs(panda_module):
    return self_collision_pairs(panda_module)


@pytest.fixture(scope="module")
def panda_module():
    return load_robot("panda")


@pytest.fixture(scope="module")
def fold(panda_module, tmp_path_factory):
    """The Panda line from its default posture to :data:`FOLD_END`, run by the script
    with the pairs only reported (``--limits soft``)."""
    out = tmp_path_factory.mktemp("fold")
    start = ",".join(repr(float(v)) for v in panda_module.ee_pose(panda_module.nominal)
                     .translation)
    proc = run_trajectory("--robot", "panda", "--start", start, "--end", FOLD_END,
                          "--dt", "0.002", "--limits", "soft", "--no-plots", "--no-html",
                          "--out", out, cwd=out)
    rows = np.loadtxt(out / "trajectory.csv", delimiter=",", skiprows=1)
    return proc, json.loads((out / "summary.json").read_text()), rows[:, 0], rows[:, 1:8]


def test_the_panda_pairs_leave_out_adjacent_links_and_the_srdf(panda_module, pairs):
    srdf = example_robot_data_dir() / "panda_description" / "srdf" / "panda.srdf"
    assert pairs.srdf == srdf and find_srdf(panda_module.urdf) == srdf
    everything = self_collision_pairs(panda_module, srdf=False)
    assert 0 < len(pairs) < len(everything)
    model = panda_module.model
    objects = pairs.geometry_model.geometryObjects
    for pair in pairs.geometry_model.collisionPairs:
        a, b = objects[pair.first].parentJoint, objects[pair.second].parentJoint
        assert a != b and model.parents[a] != b and model.parents[b] != a
    disabled = {frozenset((e.get("link1"), e.get("link2")))
                for e in ET.parse(srdf).getroot().iter("disable_collisions")}
    assert not any(frozenset(label) in disabled for label in pairs.labels)
    assert any(frozenset(label) in disabled for label in everything.labels)


def test_the_default_posture_is_clear_and_coal_agrees(panda_module, pairs):
    c = pairs.closest(panda_module, panda_module.nominal)
    assert c.distance > 0.0
    assert coal_distance(panda_module, panda_module.nominal, c.first_geometry,
                         c.second_geometry) == pytest.approx(c.distance, abs=1e-9)


def test_the_folded_line_is_ok_but_reported_in_contact(fold, panda_module, pairs):
    proc, summary, t, q = fold
    assert proc.returncode == 0 and summary["status"] == "ok", proc.stderr
    assert summary["max_position_error_m"] < 1e-12
    d = summary["min_self_distance_m"]
    assert -0.01 < d < -0.001  # a finger a few millimetres inside link 1
    assert set(summary["self_pair"]) in ({"panda_link1", "panda_leftfinger"},
                                         {"panda_link1", "panda_rightfinger"})
    assert summary["self_pairs"] == len(pairs) and summary["srdf"].endswith("panda.srdf")
    lines = [line for line in proc.stderr.splitlines() if "self-collision" in line]
    assert len(lines) == 1 and lines[0].startswith("warning: links 'panda_link1' and ")
    assert f"{-d:.4f} m inside each other" in lines[0]
    assert "<-- self-collision" in proc.stdout
    # the posture in contact, checked by coal alone on the same pair
    k = int(np.flatnonzero(t == summary["min_self_distance_time_s"])[0])
    c = pairs.closest(panda_module, q[k])
    assert c.distance == pytest.approx(d, abs=1e-12)
    assert coal_distance(panda_module, q[k], c.first_geometry,
                         c.second_geometry) == pytest.approx(d, abs=1e-9)
    first = int(np.flatnonzero(t == summary["self_contact_time_s"])[0])
    assert pairs.closest(panda_module, q[first]).distance < 0.0
    assert pairs.closest(panda_module, q[first - 1]).distance >= 0.0


def test_the_path_minimum_is_that_of_every_sample(fold, panda_module, pairs):
    _, _, t, q = fold
    t, q = t[::8], q[::8]
    along = pairs.along(panda_module, t, q)
    every = np.array([pairs.closest(panda_module, qk).distance for qk in q])
    assert along.distance == every.min()
    assert along.time_s == t[int(np.argmin(every))]
    inside = np.flatnonzero(every < 0.0)
    assert along.contact_time_s == (t[inside[0]] if inside.size else None)
    assert along.evaluations < len(pairs) * len(q)  # the far pairs were skipped


def test_a_robot_without_srdf_leaves_out_the_pairs_touching_at_its_nominal_posture():
    cobot = load_robot("cobot7")
    pairs = self_collision_pairs(cobot, srdf=False)  # no SRDF at all, none generated
    assert pairs.srdf is None and len(pairs) > 0
    assert pairs.closest(cobot, cobot.nominal).distance > 0.0
    shipped = self_collision_pairs(cobot)  # robots/cobot7.srdf, found beside its file
    assert shipped.srdf is not None and shipped.srdf.name == "cobot7.srdf"
    assert 0 < len(shipped) < len(pairs)
    assert shipped.closest(cobot, cobot.nominal).distance > 0.0


@pytest.mark.parametrize("name", ["ur5", "xarm7", "z1", "baxter_left", "pr2_left"])
def test_the_srdf_beside_an_arm_is_found(name):
    path = find_srdf(example_robot_data_dir() / ARMS[name].urdf)
    assert path is not None and path.suffix == ".srdf"
    assert path.parent.parent == (example_robot_data_dir() / ARMS[name].urdf).parent.parent


def test_a_missing_srdf_is_one_error_line(capsys, tmp_path):
    line = error_line(run_main, ["--srdf", str(tmp_path / "none.srdf"), "--dt", "0.05",
                                 "--no-plots", "--no-html", "--out", str(tmp_path / "o")],
                      capsys)
    assert line == f"error: SRDF file not found: {tmp_path / 'none.srdf'}"
