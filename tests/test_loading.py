"""projik.model.loading: package:// resolution, continuous and prismatic joints, sub-chains, missing
meshes, default postures, the catalogue, and the command-line flags that reach them.

Every kinematic check compares with Pinocchio's own model of the unmodified URDF."""

from __future__ import annotations

import functools
import math
import warnings
import xml.etree.ElementTree as ET

import numpy as np
import pinocchio as pin
import pytest
from script_helpers import error_line

from projik import errors
from projik.cli import run_trajectory as cli
from projik.model.loading import (
    ARMS,
    default_posture,
    example_robot_data_dir,
    list_robots,
    load_robot,
    load_urdf,
    package_search_path,
    prepare_urdf,
    resolve_mesh,
)
from projik.model.robot import Robot
from projik.report.results import csv_header
from projik.solve.objectives import Sphere, make_objective

ROBOTS = example_robot_data_dir()
UR5 = ROBOTS / "ur_description" / "urdf" / "ur5_robot.urdf"
KINOVA = ROBOTS / "kinova_description" / "robots" / "kinova.urdf"
TALOS = ROBOTS / "talos_data" / "robots" / "talos_reduced.urdf"
TIAGO = ROBOTS / "tiago_description" / "robots" / "tiago_no_hand.urdf"
WRIST = "wrist_left_ft_tool_link"


@functools.cache
def _full(path) -> tuple[pin.Model, pin.Data]:
    model = pin.buildModelFromUrdf(str(path))
    return model, model.createData()


def _full_placement(path, frame: str, values: dict[str, float]) -> pin.SE3:
    """Placement of ``frame`` in Pinocchio's model of the unmodified URDF, with the joints
    at ``values`` [rad] (neutral otherwise; continuous joints as their cos/sin pair)."""
    model, data = _full(path)
    q = pin.neutral(model)
    for name, value in values.items():
        joint = model.joints[model.getJointId(name)]
        if joint.nq == 2:
            q[joint.idx_q:joint.idx_q + 2] = (math.cos(value), math.sin(value))
        else:
            q[joint.idx_q] = value
    pin.framesForwardKinematics(model, data, q)
    return data.oMf[model.getFrameId(frame)].copy()


def _random_q(robot: Robot, rng) -> np.ndarray:
    lo = np.where(np.isfinite(robot.lower), robot.lower, -math.pi)
    hi = np.where(np.isfinite(robot.upper), robot.upper, math.pi)
    return lo + (hi - lo) * rng.random(robot.dof)


# ------------------------------------------------------------------- package:// paths
def _package_tree(tmp_path, name: str):
    """A folder holding package ``pkg`` with ``meshes/m.stl`` whose text is ``name``."""
    folder = tmp_path / name
    (folder / "pkg" / "meshes").mkdir(parents=True)
    (folder / "pkg" / "meshes" / "m.stl").write_text(name)
    return folder


def test_package_uris_resolve_in_the_documented_order(tmp_path, monkeypatch):
    user, ros, tree = (_package_tree(tmp_path, n) for n in ("user", "ros", "tree"))
    urdf = tree / "pkg" / "urdf" / "arm.urdf"
    urdf.parent.mkdir()
    uri = "package://pkg/meshes/m.stl"

    def found(dirs=None):
        return resolve_mesh(uri, urdf, package_search_path(urdf, dirs)).read_text()

    monkeypatch.setenv("ROS_PACKAGE_PATH", str(ros))
    assert found([user]) == "user"  # the caller's folders first
    assert found() == "ros"  # then ROS_PACKAGE_PATH
    monkeypatch.setenv("ROS_PACKAGE_PATH", str(ros / "pkg"))  # an entry that is the package
    assert found() == "ros"
    monkeypatch.delenv("ROS_PACKAGE_PATH")
    assert found() == "tree"  # then the URDF's ancestor that holds pkg/
    assert resolve_mesh("package://nothere/m.stl", urdf) is None
    assert resolve_mesh("../meshes/m.stl", tree / "pkg" / "urdf" / "arm.urdf").read_text() == \
        "tree"  # a relative path is relative to the URDF's folder
    assert resolve_mesh(f"file://{user / 'pkg' / 'meshes' / 'm.stl'}", urdf).read_text() == \
        "user"


def test_example_robot_data_is_the_last_resort(tmp_path, monkeypatch):
    monkeypatch.delenv("ROS_PACKAGE_PATH", raising=False)
    urdf = tmp_path / "elsewhere" / "ur5.urdf"
    rest = "robots/ur_description/meshes/ur5/visual/base.dae"
    for uri in (f"package://example-robot-data/{rest}", f"package:///example-robot-data/{rest}"):
        assert resolve_mesh(uri, urdf) == (ROBOTS.parent / rest).resolve()


def test_every_mesh_of_the_catalogue_resolves():
    for entry in ARMS.values():
        prepared = prepare_urdf(ROBOTS / entry.urdf)
        assert prepared.missing_visual == [] and prepared.missing_collision == [], entry.name


# ----------------------------------------------------------------- continuous joints
def test_continuous_joints_are_unbounded_angles():
    robot = load_robot(str(KINOVA), "j2s6s200_end_effector", geometry=False)
    assert robot.model.nq == robot.model.nv == robot.dof == 6
    continuous = ["j2s6s200_joint_1", "j2s6s200_joint_4", "j2s6s200_joint_6"]
    for name in robot.joint_names:
        i = robot.joint_names.index(name)
        unbounded = name in continuous
        assert np.isinf(robot.lower[i]) == unbounded and np.isinf(robot.upper[i]) == unbounded
    rng = np.random.default_rng(3)
    for _ in range(5):
        q = _random_q(robot, rng)
        q[[0, 3, 5]] += 2 * math.pi * rng.integers(-2, 3, 3)  # any angle, no wrap needed
        expected = _full_placement(KINOVA, "j2s6s200_end_effector",
                                   dict(zip(robot.joint_names, q, strict=True)))
        np.testing.assert_allclose(robot.ee_pose(q).homogeneous, expected.homogeneous,
                                   rtol=0, atol=1e-12)


def test_joint_limit_objective_ignores_unbounded_joints():
    robot = load_robot("kinova", geometry=False)
    objective = make_objective("joint-limits", robot)
    q = robot.nominal + 0.3
    _, grad = objective.evaluate(robot, robot.kinematics(q))
    bounded = np.isfinite(robot.lower)
    assert np.all(grad[~bounded] == 0.0)
    lo, hi = robot.lower[bounded], robot.upper[bounded]
    np.testing.assert_allclose(grad[bounded], -(q[bounded] - 0.5 * (lo + hi)) / (hi - lo) ** 2,
                               rtol=1e-12)


# ------------------------------------------------------------------ prismatic joints
def test_prismatic_joints_keep_metres():
    robot = load_robot("tiago", geometry=False)
    assert robot.joint_names[0] == "torso_lift_joint"
    assert robot.joint_units == ["m"] + ["rad"] * 7
    limit = next(j for j in ET.parse(TIAGO).getroot().findall("joint")
                 if j.get("name") == "torso_lift_joint").find("limit")
    assert robot.lower[0] == pytest.approx(float(limit.get("lower")))
    assert robot.upper[0] == pytest.approx(float(limit.get("upper")))
    header = csv_header(robot.dof, robot.joint_units)
    assert header[1:3] == ["q1[m]", "q2"] and header[9:11] == ["qd1[m/s]", "qd2"]
    assert csv_header(3) == ["t", "q1", "q2", "q3", "qd1", "qd2", "qd3", "x", "y", "z", "xd",
                             "yd", "zd", "err", "phi", "proj_iters"]


# ------------------------------------------------------------------------- sub-chains
def test_an_arm_taken_out_of_a_humanoid_is_the_full_models_arm():
    locked = {"arm_right_4_joint": -1.2, "torso_1_joint": 0.3, "leg_left_4_joint": 0.5}
    robot = load_robot(str(TALOS), WRIST, base="torso_2_link", locked=locked, geometry=False)
    assert robot.joint_names == [f"arm_left_{i}_joint" for i in range(1, 8)]
    assert robot.base_frame == "torso_2_link"
    assert {k: robot.locked_joints[k] for k in locked} == locked
    assert robot.locked_joints["leg_right_1_joint"] == 0.0  # off the chain: neutral
    rng = np.random.default_rng(5)
    for _ in range(4):
        q = _random_q(robot, rng)
        values = {**locked, **dict(zip(robot.joint_names, q, strict=True))}
        base = _full_placement(TALOS, "torso_2_link", values)
        tool = _full_placement(TALOS, WRIST, values)
        np.testing.assert_allclose(robot.ee_pose(q).homogeneous,
                                   (base.inverse() * tool).homogeneous, rtol=0, atol=1e-12)
        J = robot.kinematics(q).task_jacobian("position")
        h = 1e-6
        for k in range(robot.dof):
            dq = np.zeros(robot.dof)
            dq[k] = h
            fd = (robot.ee_pose(q + dq).translation - robot.ee_pose(q - dq).translation) / (2 * h)
            np.testing.assert_allclose(J[:, k], fd, atol=1e-8)


def test_a_joint_on_the_chain_can_be_locked():
    robot = load_robot(str(TALOS), WRIST, locked={"torso_1_joint": 0.3}, geometry=False)
    assert robot.joint_names == ["torso_2_joint"] + [f"arm_left_{i}_joint" for i in range(1, 8)]
    q = np.full(robot.dof, 0.2)
    values = {"torso_1_joint": 0.3, **dict(zip(robot.joint_names, q, strict=True))}
    np.testing.assert_allclose(robot.ee_pose(q).homogeneous,
                               _full_placement(TALOS, WRIST, values).homogeneous, atol=1e-12)


def test_chain_errors_name_the_valid_choices():
    with pytest.raises(errors.FrameNotFound, match="arm_left_7_link"):
        load_robot(str(TALOS), "no_such_frame", geometry=False)
    with pytest.raises(errors.FrameNotFound, match="torso_2_link"):
        load_robot(str(TALOS), WRIST, base="no_such_base", geometry=False)
    with pytest.raises(errors.ProjikError, match="frames on that chain: .*torso_2_link"):
        load_robot(str(TALOS), WRIST, base="arm_right_1_link", geometry=False)
    with pytest.raises(errors.ProjikError, match="joints: .*arm_left_1_joint"):
        load_robot(str(TALOS), WRIST, locked={"elbow": 0.1}, geometry=False)
    with pytest.raises(errors.UnknownRobot, match="--ee"):
        load_robot(str(TALOS))
    with pytest.raises(errors.UnknownRobot, match="ur5.*tiago"):
        load_robot("ur6")
    with pytest.raises(errors.ProjikError, match="no joint is left"):
        load_robot(str(UR5), "base_link", geometry=False)


def test_load_robot_resolves_every_spec_form():
    """One resolver: a name, a path, a (file, ee) pair, a dict of the arguments, a factory
    and a Robot all come to the same robot; anything else names the accepted forms."""
    by_name = load_robot("ur5", geometry=False)
    assert by_name.ee_frame == "tool0" and by_name.dof == 6
    pair = load_robot((UR5, "wrist_3_link"), geometry=False)
    assert pair.ee_frame == "wrist_3_link" and pair.dof == 6
    as_dict = load_robot({"spec": str(UR5), "ee": "tool0", "geometry": False})
    assert as_dict.ee_frame == "tool0"
    factory = load_robot(functools.partial(load_robot, "cobot7"))
    assert factory.name == load_robot("cobot7").name
    assert load_robot(by_name) is by_name
    q = np.linspace(-0.5, 0.5, 6)
    for other in (pair, as_dict):
        assert np.allclose(load_robot(str(UR5), "tool0", geometry=False).ee_pose(q).homogeneous,
                           as_dict.ee_pose(q).homogeneous)
        assert other.dof == 6
    with pytest.raises(errors.UnknownRobot, match="returned int"):
        load_robot(lambda: 3)
    with pytest.raises(errors.UnknownRobot, match="cannot make a robot from 3.5"):
        load_robot(3.5)
    with pytest.raises(TypeError, match="ee_frame"):
        load_robot("cobot7", ee_frame="ee")  # the older keyword name is gone


def test_load_urdf_locks_the_joints_it_is_given():
    robot = load_urdf(UR5, "tool0", locked={"wrist_3_joint": 0.5})
    assert robot.dof == 5 and robot.locked_joints == {"wrist_3_joint": 0.5}
    q = np.full(5, 0.1)
    values = {**dict(zip(robot.joint_names, q, strict=True)), "wrist_3_joint": 0.5}
    np.testing.assert_allclose(robot.ee_pose(q).homogeneous,
                               _full_placement(UR5, "tool0", values).homogeneous, atol=1e-12)


def test_the_loaders_live_in_loading_only():
    import projik
    import projik.model.loading as loading
    import projik.model.robot as robot_module

    for name in ("load_robot", "load_panda", "example_robot_data_dir", "bundled_robot_file"):
        assert callable(getattr(loading, name))
        assert not hasattr(robot_module, name)
    assert projik.load_robot is loading.load_robot


def test_a_joint_named_like_a_link_is_renamed():
    robot = load_robot("z1", geometry=False)  # gripperStator is a link and a joint there
    assert robot.ee_frame == "gripperStator" and robot.dof == 6
    assert "jointGripper" in robot.locked_joints


# ---------------------------------------------------------------------- missing meshes
@pytest.fixture(scope="module")
def meshless_urdf(tmp_path_factory):
    path = tmp_path_factory.mktemp("meshless") / "ur5.urdf"
    text = UR5.read_text().replace("package://example-robot-data/", "package://missing_pkg/")
    # its only primitive (a 1 cm collision box on ee_link) goes too: no collision geometry
    assert text.count('<box size="0.01 0.01 0.01"/>') >= 1
    text = text.replace('<box size="0.01 0.01 0.01"/>',
                        '<mesh filename="package://missing_pkg/box.stl"/>')
    path.write_text(text)
    return path


def test_missing_meshes_warn_once_and_the_model_still_loads(meshless_urdf):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        robot = load_robot(str(meshless_urdf), "tool0")
    mesh_warnings = [w for w in caught if issubclass(w.category, errors.MissingMeshWarning)]
    assert len(mesh_warnings) == 1
    message = str(mesh_warnings[0].message)
    assert "package://missing_pkg/robots/ur_description/meshes/ur5/visual/base.dae" in message
    assert "\n" not in message
    # the dynamics come from the URDF's inertias: the same M(q) as with the meshes
    with_meshes = load_robot(str(UR5), "tool0", geometry=False)
    q = np.array([0.1, -0.7, 1.2, -0.4, 0.9, 0.3])
    np.testing.assert_allclose(robot.mass_matrix(robot.kinematics(q)),
                               with_meshes.mass_matrix(with_meshes.kinematics(q)), atol=1e-14)
    # simple shapes on every moving joint instead of the meshes
    sticks = [g for g in robot.visual_model.geometryObjects if g.name.startswith("projik_stick")]
    assert {g.parentJoint for g in sticks} == set(range(1, robot.model.njoints))
    assert not [g for g in robot.collision_model.geometryObjects if g.parentJoint != 0]
    with pytest.raises(errors.ProjikError, match="no collision geometry"):
        make_objective("obstacle", robot, "position", [Sphere((0.3, 0.0, 0.3), 0.05)])


def test_the_stick_figure_follows_the_joint_origins(meshless_urdf):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", errors.MissingMeshWarning)
        robot = load_robot(str(meshless_urdf), "tool0")
    model, data = robot.model, robot.data
    q = np.array([0.3, -1.0, 1.4, 0.2, -0.5, 0.7])
    gdata = robot.visual_model.createData()
    pin.forwardKinematics(model, data, q)
    pin.updateGeometryPlacements(model, data, robot.visual_model, gdata)
    pin.updateFramePlacements(model, data)
    for k, g in enumerate(robot.visual_model.geometryObjects):
        if not g.name.startswith("projik_stick") or g.name.endswith("_0"):
            continue  # the spheres sit at the joint origins
        M = gdata.oMg[k]
        half = g.geometry.halfLength
        ends = [M.act(np.array([0.0, 0.0, s * half])) for s in (-1, 1)]
        origin = data.oMi[g.parentJoint].translation
        targets = [data.oMi[c].translation for c in range(1, model.njoints)
                   if model.parents[c] == g.parentJoint] + [data.oMf[robot.ee_frame_id]
                                                              .translation]
        assert np.linalg.norm(ends[0] - origin) < 1e-12
        assert min(np.linalg.norm(ends[1] - t) for t in targets) < 1e-12


# ------------------------------------------------------------------ starting postures
def test_default_posture_is_the_middle_of_the_ranges():
    z1 = load_robot(str(ROBOTS / "z1_description" / "urdf" / "z1.urdf"), "gripperStator",
                    geometry=False)
    np.testing.assert_allclose(z1.nominal, 0.5 * (z1.lower + z1.upper))
    assert z1.nominal[1] == pytest.approx(0.5 * 2.96705973)
    kinova = load_robot(str(KINOVA), "j2s6s200_end_effector", geometry=False)
    unbounded = np.isinf(kinova.lower)
    assert unbounded.sum() == 3 and np.all(kinova.nominal[unbounded] == 0.0)
    lo, hi = kinova.lower[~unbounded], kinova.upper[~unbounded]
    np.testing.assert_allclose(default_posture(kinova.model)[~unbounded], 0.5 * (lo + hi))
    assert np.all(load_robot("ur5", geometry=False).nominal == ARMS["ur5"].q0)


def test_q0_is_checked():
    robot = load_robot("ur5", q0=[0.1] * 6, geometry=False)
    np.testing.assert_array_equal(robot.nominal, [0.1] * 6)
    with pytest.raises(errors.DimensionError, match="6 values .*shoulder_pan_joint"):
        load_robot("ur5", q0=[0.1] * 5, geometry=False)
    with pytest.raises(errors.InvalidParameter, match="elbow_joint"):
        load_robot("ur5", q0=[0, 0, 4.0, 0, 0, 0], geometry=False)
    np.testing.assert_array_equal(load_robot("cobot7", q0=[0.2] * 7).nominal, [0.2] * 7)


# ---------------------------------------------------------------------------- catalogue
def test_list_robots_names_the_catalogue():
    infos = {i.name: i for i in list_robots()}
    assert {"cobot7", "panda", "ur3", "ur5", "ur10"} <= set(infos)
    assert set(ARMS) | {"cobot7"} == set(infos)
    assert (infos["panda"].dof, infos["ur5"].dof, infos["tiago"].dof) == (7, 6, 8)
    assert (infos["ur5"].base, infos["ur5"].tool) == ("base_link", "tool0")
    for name, entry in ARMS.items():
        robot = load_robot(name, geometry=False)
        assert robot.model.existFrame(entry.base) and robot.ee_frame == entry.tool
        assert infos[name].dof == robot.dof == len(entry.q0 or robot.nominal)


def test_cli_lists_the_robots(capsys):
    assert cli.main(["--robot", "list"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0].split() == ["robot", "dof", "base", "->", "tool", "source"]
    rows = {line.split()[0]: line.split() for line in out[1:]}
    assert rows["ur5"][:5] == ["ur5", "6", "base_link", "->", "tool0"]
    assert rows["talos_left"][1:5] == ["7", "torso_2_link", "->", WRIST]


def test_cli_flags_parse():
    args = cli.build_parser().parse_args(
        ["--q0", "-0.5,1e-3,2", "--lock", "a=1.5", "--lock", "b=-2", "--package-dir", "x",
         "--package-dir", "y", "--base", "torso", "--relative", "--start", "-0.1,0.2,0.3"])
    assert args.q0 == (-0.5, 1e-3, 2.0)
    assert args.lock == [("a", 1.5), ("b", -2.0)]
    assert args.package_dir == ["x", "y"] and args.base == "torso" and args.relative
    assert args.start == (-0.1, 0.2, 0.3)


@pytest.mark.parametrize("argv, fragment", [
    (["--lock", "elbow"], "NAME=VALUE"),
    (["--lock", "elbow=nan"], "NAME=VALUE"),
    (["--q0", "0,x"], "comma-separated numbers"),
    (["--robot", "ur5", "--q0", "0,0"], "6 values"),
    (["--robot", "ur5", "--lock", "elbow=1"], "joints: shoulder_pan_joint"),
    (["--robot", "ur5", "--ee", "nope"], "available frames"),
    (["--robot", "twodof"], "needs at least 3 joints"),
    (["--robot", "so100", "--task", "pose"], "needs at least 6 joints"),
    (["--robot", "ur5", "--relative", "--start", "0,0,0"], "use one or the other"),
    (["--robot", "ur5", "--relative", "--objective", "obstacle"], "needs --obstacle"),
    (["--robot", "ur5", "--relative", "--traj", "curve", "--centre", "0,0,0"],
     "use one or the other"),
])
def test_cli_input_errors_are_one_line(argv, fragment, capsys, tmp_path):
    line = error_line(cli.main, [*argv, "--out", str(tmp_path / "out"), "--no-html",
                                 "--no-plots"], capsys)
    assert fragment in line, line


def test_package_dir_flag_finds_the_meshes(tmp_path, capsys):
    meshless_urdf = tmp_path / "ur5.urdf"
    meshless_urdf.write_text(UR5.read_text().replace("package://example-robot-data/",
                                                     "package://missing_pkg/"))
    # a folder holding a package named like the URDF's (a link to example-robot-data's)
    folder = tmp_path / "ws"
    folder.mkdir()
    (folder / "missing_pkg").symlink_to(ROBOTS.parent, target_is_directory=True)
    with warnings.catch_warnings():
        warnings.simplefilter("error", errors.MissingMeshWarning)  # no warning at all
        robot = load_robot(str(meshless_urdf), "tool0", package_dirs=[folder])
    assert robot.visual_model.ngeoms == load_robot("ur5").visual_model.ngeoms
    assert not [g for g in robot.visual_model.geometryObjects
                if g.name.startswith("projik_stick")]
    # the same through the command line: --package-dir silences the warning (a 1 s line
    # stays below the velocity limits, 0.61 x, so no velocity warning joins it)
    argv = ["--robot", str(meshless_urdf), "--ee", "tool0", "--q0",
            ",".join(map(str, ARMS["ur5"].q0)), "--relative", "--duration", "1.0",
            "--dt", "0.05", "--obstacle", "0,0,3,0.1", "--no-html", "--no-plots",
            "--out", str(tmp_path / "out")]
    assert cli.main(argv) == 0
    err = capsys.readouterr().err
    assert len(err.splitlines()) == 1
    assert err.startswith("warning: ") and "package://missing_pkg/" in err
    assert cli.main([*argv, "--package-dir", str(folder)]) == 0
    assert capsys.readouterr().err == ""
