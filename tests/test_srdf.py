"""Self-collision pairs found by sampling (projik.model.srdf, scripts/make_srdf.py).

Checked against independent computations: the pairs left out as never in contact are not
in contact, by Pinocchio and coal on a fresh geometry model, at postures of another seed;
the contact counts of cobot7's capsules (no meshes: their hulls are themselves) are
recounted pair by pair; the written file is read back by Pinocchio and leaves exactly the
kept pairs; the shipped robots/cobot7.srdf is what the script makes today; a URDF of one's
own gets its SRDF beside it, an installed arm's goes to the cache.
"""

from __future__ import annotations

import shutil
import subprocess
import sys

import numpy as np
import pinocchio as pin
import pytest
from dh_models import REPO

from projik.errors import InvalidParameter
from projik.model.collision import DEFAULT_CLEARANCE, self_collision_pairs
from projik.model.loading import bundled_robot_file, cache_folder, load_robot
from projik.model.srdf import (
    CONTACT_MARGIN,
    REASONS,
    generate_srdf,
    robot_file,
    sample_postures,
    write_srdf,
)

MAKE_SRDF = REPO / "scripts" / "make_srdf.py"


@pytest.fixture(scope="module")
def cobot7():
    return load_robot("cobot7")


@pytest.fixture(scope="module")
def generated(cobot7):
    return generate_srdf(cobot7, 2000, seed=3)


def _link(model, g):
    return model.frames[g.parentFrame].name


def _with_margin(gm):
    """Fresh data of ``gm`` whose collision checks count a distance below the margin."""
    gd = gm.createData()
    for request in gd.collisionRequests:
        request.security_margin = CONTACT_MARGIN
    return gd


def _geometry_pairs(robot, link_pairs):
    """A fresh geometry model with every geometry pair between the given link pairs."""
    gm = robot.collision_model.copy()
    gm.removeAllCollisionPairs()
    wanted = {frozenset(p) for p in link_pairs}
    objects = list(gm.geometryObjects)
    for a in range(len(objects)):
        for b in range(a + 1, len(objects)):
            if frozenset((_link(robot.model, objects[a]),
                          _link(robot.model, objects[b]))) in wanted:
                gm.addCollisionPair(pin.CollisionPair(a, b))
    return gm


def test_contact_is_nearer_than_the_margin_the_step_keeps():
    assert CONTACT_MARGIN == DEFAULT_CLEARANCE


def test_every_pair_has_one_reason_or_is_kept(generated):
    counts = generated.counts()
    assert sum(counts.values()) == len(generated.pairs)
    assert counts["kept"] > 0 and counts["Adjacent"] >= 6
    assert all(p.reason in (None, *REASONS) for p in generated.pairs)
    assert all(p.contacts == 0 for p in generated.pairs if p.reason == "Never")
    assert all(0 < p.contacts < generated.samples for p in generated.kept)


def test_pairs_never_in_contact_are_not_at_other_postures(cobot7, generated):
    never = [(p.first, p.second) for p in generated.pairs if p.reason == "Never"]
    assert never
    gm = _geometry_pairs(cobot7, never)
    gd, data = _with_margin(gm), cobot7.model.createData()
    for q in sample_postures(cobot7, 300, seed=11):
        assert not pin.computeCollisions(cobot7.model, data, gm, gd, q, False)


def test_contact_counts_are_those_of_each_pair_alone(cobot7, generated):
    postures = sample_postures(cobot7, generated.samples, generated.seed)
    data = cobot7.model.createData()
    for pair in generated.kept[:3]:
        gm = _geometry_pairs(cobot7, [(pair.first, pair.second)])
        gd = _with_margin(gm)
        hits = sum(pin.computeCollisions(cobot7.model, data, gm, gd, q, True)
                   for q in postures)
        assert hits == pair.contacts


def test_the_written_file_leaves_exactly_the_kept_pairs(cobot7, generated, tmp_path):
    path = write_srdf(generated, tmp_path / "cobot7.srdf")
    pairs = self_collision_pairs(cobot7, path)
    found = {frozenset(label) for label in pairs.labels}
    assert found == {frozenset((p.first, p.second)) for p in generated.kept}
    assert pairs.srdf == path


def test_the_shipped_cobot7_srdf_is_what_the_script_makes(cobot7, tmp_path):
    shipped = bundled_robot_file().with_suffix(".srdf")
    assert self_collision_pairs(cobot7).srdf == shipped  # found beside robots/cobot7.toml
    out = tmp_path / "cobot7.srdf"
    done = subprocess.run([sys.executable, str(MAKE_SRDF), "--out", str(out)],
                          capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    assert "link pairs kept" in done.stdout
    assert out.read_text() == shipped.read_text()


def test_a_urdf_of_ones_own_gets_its_srdf_beside_it(tmp_path):
    urdf = tmp_path / "arm.urdf"
    shutil.copy(REPO / "robots" / "cobot7.urdf", urdf)
    robot = load_robot((str(urdf), "ee"))
    assert robot_file(robot) == urdf
    pairs = self_collision_pairs(robot)
    assert pairs.srdf == tmp_path / "arm.srdf" and pairs.srdf.is_file()
    assert len(pairs) == len(self_collision_pairs(robot, pairs.srdf))


def test_an_installed_arm_without_srdf_gets_one_in_the_cache():
    robot = load_robot("ur10")
    pairs = self_collision_pairs(robot)
    assert pairs.srdf is not None and pairs.srdf.parent == cache_folder()
    assert "site-packages" not in robot_file(robot).parent.parts or \
        not robot_file(robot).with_suffix(".srdf").exists()


@pytest.mark.parametrize("args, message", [
    (["--samples", "50"], ">= 100"),
    (["--robot", "twodof", "--out", "{tmp}/x.srdf"], "no two bodies"),
    (["--out", "{tmp}/exists.srdf"], "--force overwrites it"),
])
def test_bad_input_is_one_error_line(tmp_path, args, message):
    (tmp_path / "exists.srdf").write_text("mine")
    args = [a.replace("{tmp}", str(tmp_path)) for a in args]
    done = subprocess.run([sys.executable, str(MAKE_SRDF), *args], capture_output=True,
                          text=True, timeout=300)
    assert done.returncode == 2 and done.stderr.count("\n") == 1, done.stderr
    assert done.stderr.startswith("error: ") and message in done.stderr
    assert (tmp_path / "exists.srdf").read_text() == "mine"


def test_too_few_samples_are_refused(cobot7):
    with pytest.raises(InvalidParameter):
        generate_srdf(cobot7, 10)
    assert np.isfinite(sample_postures(cobot7, 5)).all()
