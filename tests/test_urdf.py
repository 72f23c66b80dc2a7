"""The URDF compiled from a DH table: its forward kinematics (Pinocchio and yourdfpy) is the
DH product of eq. (2), its joint frames sit where the paper's closed forms put them, the
committed cobot7.urdf is up to date, and its inertials and collision shapes are sound."""

from __future__ import annotations

import math
import shutil
import subprocess
import sys
from dataclasses import replace

import coal
import numpy as np
import pinocchio as pin
import pytest
import yourdfpy
from dh_models import (
    COBOT7_TOML,
    COBOT7_URDF,
    dh_frames,
    dh_modified,
    dh_standard,
    joint_row,
    random_rows,
    robot_toml,
    rot_x,
    rot_z,
    trans,
)

from projik.model.description import dh_transform, load_description, parse_text
from projik.model.robot import Robot
from projik.model.urdf import (
    compiled_urdf,
    description_digest,
    link_name,
    stamped_digest,
    urdf_string,
    write_urdf,
)

N_CONFIGS = 100
FK_TOL = 1e-12


@pytest.fixture(scope="module")
def cobot7() -> Robot:
    return Robot.from_toml(COBOT7_TOML)


def _random_q(rng, robot: Robot, n: int = N_CONFIGS) -> np.ndarray:
    return rng.uniform(robot.lower, robot.upper, size=(n, robot.dof))


def _random_table_robot(seed: int, convention: str) -> tuple[Robot, list[dict]]:
    rows = random_rows(np.random.default_rng(seed), 7)
    return Robot.from_description(parse_text(robot_toml(rows, convention=convention))), rows


# ------------------------------------------------------------ the test's own DH maths
def test_notes_matrix_is_the_product_of_elementary_transforms():
    rng = np.random.default_rng(1)
    for _ in range(50):
        d, a = rng.uniform(-0.5, 0.5, 2)
        alpha, theta = rng.uniform(-math.pi, math.pi, 2)
        elementary = rot_z(theta) @ trans(z=d) @ trans(x=a) @ rot_x(alpha)
        np.testing.assert_allclose(dh_standard(d, a, alpha, theta), elementary, atol=1e-15)
        np.testing.assert_allclose(dh_transform(d, a, alpha, theta, "standard"),
                                   dh_standard(d, a, alpha, theta), atol=1e-15)
        np.testing.assert_allclose(dh_transform(d, a, alpha, theta, "modified"),
                                   dh_modified(d, a, alpha, theta), atol=1e-15)


# ------------------------------------------------------------------- (a) FK = DH product
def _check_fk(robot: Robot, rows, convention: str, q_samples: np.ndarray) -> None:
    description = robot.description
    worst_own = worst_description = 0.0
    for q in q_samples:
        T_pin = robot.ee_pose(q).homogeneous
        T_own = dh_frames(rows, q, convention)[-1]
        T_desc = description.forward_kinematics(q)
        worst_own = max(worst_own, np.abs(T_pin - T_own).max())
        worst_description = max(worst_description, np.abs(T_pin - T_desc).max())
    assert worst_own <= FK_TOL, f"Pinocchio vs the test's DH product: {worst_own:.3e}"
    assert worst_description <= FK_TOL, (f"Pinocchio vs RobotDescription.forward_kinematics: "
                                         f"{worst_description:.3e}")


def test_cobot7_fk_is_the_dh_product(cobot7):
    rng = np.random.default_rng(2)
    _check_fk(cobot7, cobot7.description.joints, "standard", _random_q(rng, cobot7))


@pytest.mark.parametrize("convention", ["standard", "modified"])
@pytest.mark.parametrize("seed", [10, 11, 12])
def test_random_table_fk_is_the_dh_product(convention, seed):
    robot, rows = _random_table_robot(seed, convention)
    assert robot.description.convention == convention
    assert any(abs(row["a"]) > 0 for row in rows) and all(row["theta_offset"] != 0
                                                           for row in rows)
    rng = np.random.default_rng(seed + 100)
    _check_fk(robot, rows, convention, rng.uniform(-2 * math.pi, 2 * math.pi,
                                                   size=(N_CONFIGS, 7)))


@pytest.mark.parametrize("convention", ["standard", "modified"])
def test_fk_through_gimbal_lock_origins(convention):
    # alpha = theta_offset = pi/2 makes a modified origin Rx(alpha) Rz(offset) hit pitch
    # pi/2 in the URDF's roll-pitch-yaw; the round trip must still be exact.
    rows = [joint_row(f"g{i}", 0.1 * (i + 1), a=0.05, alpha=sign * math.pi / 2,
                      theta_offset=off * math.pi / 2, lower=-math.pi, upper=math.pi)
            for i, (sign, off) in enumerate([(1, 1), (-1, 1), (1, -1), (-1, -1), (1, 2)])]
    robot = Robot.from_description(parse_text(robot_toml(rows, convention=convention)))
    rng = np.random.default_rng(3)
    _check_fk(robot, rows, convention, rng.uniform(-math.pi, math.pi, size=(N_CONFIGS, 5)))


# ------------------------------------------- (b) closed forms and joint-frame placements
def _closed_forms(q, d) -> list[np.ndarray]:
    """r_O1 .. r_O4 of section 2.1 (NOTES.md), with r_O2 = [d2 s1, -d2 c1, d1]."""
    s1, c1 = math.sin(q[0]), math.cos(q[0])
    s2, c2 = math.sin(q[1]), math.cos(q[1])
    s3, c3 = math.sin(q[2]), math.cos(q[2])
    d1, d2, d3, d4 = d[:4]
    r1 = np.array([0.0, 0.0, d1])
    r2 = np.array([d2 * s1, -d2 * c1, d1])
    r3 = np.array([d2 * s1 + d3 * c1 * s2, -d2 * c1 + d3 * s1 * s2, d1 - d3 * c2])
    r4 = r3 + d4 * np.array([s1 * c3 - c1 * c2 * s3, -c1 * c3 - s1 * c2 * s3, -s2 * s3])
    return [r1, r2, r3, r4]


def test_closed_forms_are_the_origins_of_joint_frames(cobot7):
    d = [j.d for j in cobot7.description.joints]
    rng = np.random.default_rng(4)
    for q in _random_q(rng, cobot7):
        pin.forwardKinematics(cobot7.model, cobot7.data, q)
        for i, r in enumerate(_closed_forms(q, d), start=1):
            # Standard DH: frame i is where joint i+1 sits (Pinocchio's joint 0 is the universe).
            np.testing.assert_allclose(cobot7.data.oMi[i + 1].translation, r, rtol=0,
                                       atol=1e-12, err_msg=f"r_O{i} at q={q}")


def test_joint_placements_are_dh_frames_turned_by_q(cobot7):
    # The full placement, rotation included, of every joint and of the end effector; r_O5..r_O7
    # are only checked here, against the matrix product.
    rows = cobot7.description.joints
    rng = np.random.default_rng(5)
    for q in _random_q(rng, cobot7):
        frames = dh_frames(rows, q, "standard")
        pin.forwardKinematics(cobot7.model, cobot7.data, q)
        for i in range(1, 8):
            # Joint i turns DH frame i-1 by q_i about its z axis.
            expected = frames[i - 1] @ rot_z(q[i - 1])
            np.testing.assert_allclose(cobot7.data.oMi[i].homogeneous, expected, rtol=0,
                                       atol=1e-12)
        np.testing.assert_allclose(cobot7.ee_pose(q).homogeneous, frames[7], rtol=0,
                                   atol=1e-12)


def test_modified_link_frames_are_dh_frames():
    robot, rows = _random_table_robot(20, "modified")
    rng = np.random.default_rng(6)
    for q in rng.uniform(-math.pi, math.pi, size=(20, 7)):
        frames = dh_frames(rows, q, "modified")
        pin.forwardKinematics(robot.model, robot.data, q)
        for i in range(1, 8):
            np.testing.assert_allclose(robot.data.oMi[i].homogeneous, frames[i], rtol=0,
                                       atol=1e-12)


# --------------------------------------------------------------------- (c) yourdfpy FK
def test_yourdfpy_fk_of_committed_urdf_agrees_with_pinocchio(cobot7):
    urdf = yourdfpy.URDF.load(str(COBOT7_URDF), build_scene_graph=True, load_meshes=False)
    assert urdf.actuated_joint_names == [f"joint{i}" for i in range(1, 8)]
    rng = np.random.default_rng(7)
    worst = 0.0
    for q in _random_q(rng, cobot7, 50):
        urdf.update_cfg(q)
        T_yourdfpy = urdf.get_transform("ee", "base_link")
        worst = max(worst, np.abs(T_yourdfpy - cobot7.ee_pose(q).homogeneous).max())
    assert worst <= 1e-10, f"yourdfpy vs Pinocchio: {worst:.3e}"


def test_yourdfpy_reads_limits_and_masses_of_committed_urdf():
    description = load_description(COBOT7_TOML)
    urdf = yourdfpy.URDF.load(str(COBOT7_URDF), build_scene_graph=False, load_meshes=False)
    for row in description.joints:
        joint = urdf.joint_map[row.name]
        assert joint.type == "revolute"
        assert (joint.limit.lower, joint.limit.upper) == (row.lower, row.upper)
        assert joint.limit.velocity == row.velocity
        assert joint.limit.effort == row.effort
        assert urdf.link_map[f"{row.name}_link"].inertial.mass == row.mass
    assert urdf.joint_map["ee_fixed"].type == "fixed"


# --------------------------------------------------------- (d) the committed URDF is fresh
def test_committed_urdf_is_up_to_date():
    fresh = urdf_string(load_description(COBOT7_TOML))
    committed = COBOT7_URDF.read_text()
    assert committed == fresh, (
        "robots/cobot7.urdf is stale: rerun `python scripts/build_urdf.py robots/cobot7.toml`")


def test_bundled_cobot7_loads_from_its_urdf_without_compiling():
    """The committed URDF is up to date, so loading cobot7 reads it and never imports
    yourdfpy (nor trimesh, about 1.5 s)."""
    code = ("import sys; from projik.model.loading import load_robot; r = load_robot('cobot7'); "
            "print(r.dof, 'yourdfpy' in sys.modules, 'trimesh' in sys.modules, "
            "r.urdf == open(sys.argv[1]).read())")
    proc = subprocess.run([sys.executable, "-c", code, str(COBOT7_URDF)], capture_output=True,
                          text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.split() == ["7", "False", "False", "True"]


def test_compiled_urdf_reads_a_file_only_when_it_holds_that_table(tmp_path):
    description = load_description(COBOT7_TOML)
    fresh = urdf_string(description)
    digest = description_digest(description)
    assert stamped_digest(fresh) == digest and len(digest) == 64
    marked = fresh.replace("<robot ", "<!-- read back -->\n<robot ", 1)  # tells a read file
    urdf = tmp_path / "cobot7.urdf"
    urdf.write_text(marked)
    assert compiled_urdf(description, urdf) == marked
    # another table (one DH length changed), the same file: compiled afresh
    row = replace(description.joints[3], d=description.joints[3].d + 1e-9)
    other = replace(description, joints=(*description.joints[:3], row,
                                         *description.joints[4:]))
    assert description_digest(other) != digest
    assert compiled_urdf(other, urdf) == urdf_string(other)
    # a file without the stamp, with a wrong digest, or no file at all: compiled afresh
    for text in (marked.replace(digest, "0" * 64), marked.split("\n", 2)[2]):
        urdf.write_text(text)
        assert compiled_urdf(description, urdf) == fresh
    assert compiled_urdf(description, tmp_path / "missing.urdf") == fresh
    # the source path is not part of the digest; by default the file beside it is read
    toml = tmp_path / "copy.toml"
    shutil.copyfile(COBOT7_TOML, toml)
    copy = load_description(toml)
    assert description_digest(copy) == digest
    assert compiled_urdf(copy) == fresh  # no copy.urdf yet
    (tmp_path / "copy.urdf").write_text(marked)
    assert compiled_urdf(copy) == marked
    assert Robot.from_toml(toml).urdf == marked


# -------------------------------------------------------------------------- (e) inertials
def _check_inertials(robot: Robot) -> None:
    rows = robot.description.joints
    for i, row in enumerate(rows, start=1):
        inertia = robot.model.inertias[i]
        assert inertia.mass == pytest.approx(row.mass, rel=1e-15), row.name
        eigenvalues = np.linalg.eigvalsh(inertia.inertia)
        assert eigenvalues.min() > 0.0, f"{row.name}: inertia not positive definite"
        # A physical rigid body: each principal moment is at most the sum of the other two.
        assert eigenvalues[2] <= eigenvalues[0] + eigenvalues[1] + 1e-15, row.name
    assert pin.computeTotalMass(robot.model) == pytest.approx(sum(r.mass for r in rows))


def test_cobot7_inertials(cobot7):
    _check_inertials(cobot7)
    rows = cobot7.description.joints
    for i, row in enumerate(rows, start=1):
        # a = 0, so each link is a solid cylinder of length |d| along its joint's z axis.
        length = abs(row.d)
        side = row.mass * (3 * row.radius**2 + length**2) / 12
        axial = 0.5 * row.mass * row.radius**2
        inertia = cobot7.model.inertias[i]
        np.testing.assert_allclose(inertia.lever, [0.0, 0.0, row.d / 2], atol=1e-15)
        np.testing.assert_allclose(inertia.inertia, np.diag([side, side, axial]), rtol=1e-12,
                                   atol=1e-15)


@pytest.mark.parametrize("convention", ["standard", "modified"])
def test_random_table_inertials_are_cylinders_along_the_segment(convention):
    robot, rows = _random_table_robot(30, convention)
    _check_inertials(robot)
    for k in range(1, 8):
        # The link of joint k runs to the next joint (or, at the tip, to the end effector).
        if k < 7:
            segment = robot.model.jointPlacements[k + 1].translation
        else:
            segment = robot.model.frames[robot.ee_frame_id].placement.translation
        inertia = robot.model.inertias[k]
        length = np.linalg.norm(segment)
        mass, radius = rows[k - 1]["mass"], rows[k - 1]["radius"]
        if length < 1e-9:  # modified convention: the last link ends at its own origin
            np.testing.assert_allclose(inertia.inertia, 0.4 * mass * radius**2 * np.eye(3),
                                       rtol=1e-12)
            continue
        np.testing.assert_allclose(inertia.lever, segment / 2, atol=1e-15)
        values, vectors = np.linalg.eigh(inertia.inertia)
        side = mass * (3 * radius**2 + length**2) / 12
        axial = 0.5 * mass * radius**2
        np.testing.assert_allclose(sorted(values), sorted([side, side, axial]), rtol=1e-10)
        axis = vectors[:, int(np.argmin(np.abs(values - axial)))]
        if abs(side - axial) > 1e-6 * side:
            assert abs(abs(axis @ segment) / length - 1.0) < 1e-9, f"link {k}: axis off"


def test_zero_length_segment_gives_a_valid_model():
    rows = [joint_row("z1", 0.3, alpha=math.pi / 2, mass=2.0, radius=0.05),
            joint_row("z2", 0.0, a=0.0, alpha=-math.pi / 2, mass=1.5, radius=0.04),
            joint_row("z3", 0.25, a=0.1, alpha=0.0, mass=1.0, radius=0.03)]
    robot = Robot.from_description(parse_text(robot_toml(rows)))
    _check_inertials(robot)
    # The link of the zero-length row is a solid sphere at its joint.
    np.testing.assert_allclose(robot.model.inertias[2].lever, np.zeros(3), atol=0)
    np.testing.assert_allclose(robot.model.inertias[2].inertia, 0.4 * 1.5 * 0.04**2 * np.eye(3),
                               rtol=1e-12)
    names = [g.name for g in robot.collision_model.geometryObjects
             if g.parentJoint == 2]
    assert names == ["z2_link_0"], names  # its joint sphere only, no cylinder
    rng = np.random.default_rng(8)
    for q in rng.uniform(-3.0, 3.0, size=(N_CONFIGS, 3)):
        np.testing.assert_allclose(robot.ee_pose(q).homogeneous,
                                   dh_frames(rows, q, "standard")[-1], atol=FK_TOL)
        M = robot.mass_matrix(robot.kinematics(q))
        assert np.linalg.eigvalsh(M).min() > 0.0
        np.testing.assert_allclose(robot.inverse_mass_matrix(robot.kinematics(q)) @ M,
                                   np.eye(3), atol=1e-10)


# ------------------------------------------------------------------- (f) collision model
def test_collision_model_has_geometry_for_every_link(cobot7):
    links = [link_name(k, cobot7.description) for k in range(8)] + ["ee"]
    objects = cobot7.collision_model.geometryObjects
    by_link: dict[str, list[str]] = {}
    for g in objects:
        by_link.setdefault(cobot7.model.frames[g.parentFrame].name, []).append(
            type(g.geometry).__name__)
    assert sorted(by_link) == sorted(links)
    assert by_link["base_link"] == ["Sphere"]  # the base segment has zero length
    for k in range(1, 8):
        assert sorted(by_link[f"joint{k}_link"]) == ["Cylinder", "Sphere"]
    assert by_link["ee"] == ["Sphere"]
    assert len(objects) == 16


def _distance(geometry, placement: pin.SE3, obstacle, obstacle_center) -> float:
    request, result = coal.DistanceRequest(), coal.DistanceResult()
    return coal.distance(geometry, coal.Transform3s(placement.rotation, placement.translation),
                         obstacle, coal.Transform3s(np.eye(3), obstacle_center),
                         request, result)


def test_coal_distances_to_the_arm_match_the_geometry(cobot7):
    """Cylinders span consecutive DH origins, spheres sit on them, and coal's distance from a
    sphere obstacle to each shape is the exact one."""
    rows = cobot7.description.joints
    obstacle_radius = 0.05
    obstacle = coal.Sphere(obstacle_radius)
    rng = np.random.default_rng(9)
    for q in _random_q(rng, cobot7, 10):
        frames = dh_frames(rows, q, "standard")
        pin.forwardKinematics(cobot7.model, cobot7.data, q)
        pin.updateGeometryPlacements(cobot7.model, cobot7.data, cobot7.collision_model,
                                     cobot7.collision_data)
        for g, oMg in zip(cobot7.collision_model.geometryObjects,
                          cobot7.collision_data.oMg, strict=True):
            shape, k = g.geometry, g.parentJoint
            direction = rng.normal(size=3)
            if isinstance(shape, coal.Cylinder):
                axis = oMg.rotation[:, 2]
                ends = [oMg.translation + sign * shape.halfLength * axis for sign in (-1, 1)]
                expected_ends = [frames[k - 1][:3, 3], frames[k][:3, 3]]
                np.testing.assert_allclose(sorted(map(tuple, ends)),
                                           sorted(map(tuple, expected_ends)), atol=1e-12)
                assert shape.radius == rows[k - 1].radius
                direction = np.cross(axis, direction)  # off the side of the cylinder
            else:
                # Joint spheres sit on DH origin k-1; the tip sphere on the end effector.
                at = frames[7] if g.name.startswith("ee") else frames[max(k - 1, 0)]
                np.testing.assert_allclose(oMg.translation, at[:3, 3], atol=1e-12)
            direction /= np.linalg.norm(direction)
            gap = float(rng.uniform(0.1, 0.5))
            center = oMg.translation + (shape.radius + obstacle_radius + gap) * direction
            assert _distance(shape, oMg, obstacle, center) == pytest.approx(gap, abs=1e-9), g.name


def test_write_urdf_is_atomic_and_cleans_up(tmp_path):
    description = load_description(COBOT7_TOML)
    out = tmp_path / "robot.urdf"
    assert write_urdf(description, out) == out
    assert out.read_text() == urdf_string(description)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["robot.urdf"]
    blocked = tmp_path / "blocked.urdf"
    blocked.mkdir()  # the final rename fails: no temporary file may be left behind
    with pytest.raises(OSError):
        write_urdf(description, blocked)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["blocked.urdf", "robot.urdf"]
