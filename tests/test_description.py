"""Robot files: the valid ones parse to the right values, every malformed one is refused
with a :class:`RobotFileError` naming the file, the joint and the field; the loaders
refuse unknown robots and frames with messages that list the valid choices."""

from __future__ import annotations

import math
import shutil

import numpy as np
import pytest
from dh_models import COBOT7_TOML, COBOT7_URDF, joint_row, robot_header, robot_toml, three_rows

from projik.errors import FrameNotFound, RobotFileError, UnknownRobot
from projik.model.description import load_description, parse_text
from projik.model.loading import load_robot, load_urdf
from projik.model.robot import Robot


# ------------------------------------------------------------------------- valid files
def test_cobot7_file_is_table_1_of_the_paper():
    description = load_description(COBOT7_TOML)
    assert description.name == "cobot7"
    assert description.convention == "standard"
    assert description.ee_frame == "ee"
    assert description.dof == 7
    half_pi = math.pi / 2
    np.testing.assert_array_equal([j.d for j in description.joints],
                                  [0.28, 0.10, 0.33, -0.10, 0.32, 0.10, 0.10])
    np.testing.assert_array_equal([j.a for j in description.joints], np.zeros(7))
    np.testing.assert_allclose([j.alpha for j in description.joints],
                               [half_pi, half_pi, -half_pi, half_pi, -half_pi, half_pi, 0.0],
                               rtol=0, atol=1e-15)
    np.testing.assert_array_equal([j.theta_offset for j in description.joints], np.zeros(7))
    assert np.all(description.lower < description.upper)
    assert np.all(description.lower <= description.nominal)
    assert np.all(np.asarray(description.nominal) <= description.upper)
    assert description.source == str(COBOT7_TOML)


def test_valid_text_parses_with_defaults():
    rows = three_rows()
    description = parse_text(robot_toml(rows, nominal=[0.1, -0.2, 0.5]), "mem.toml")
    assert description.source == "mem.toml"
    assert [j.name for j in description.joints] == ["j1", "j2", "j3"]
    assert description.nominal == (0.1, -0.2, 0.5)
    assert description.joints[1].theta_offset == 0.3
    assert description.joints[1].a == 0.25
    assert description.joints[2].lower == -1.0
    assert all(j.effort == 100.0 for j in description.joints)  # the documented default
    row = dict(joint_row("solo", 0.1))
    del row["theta_offset"]
    solo = parse_text(robot_toml([row]))
    assert solo.joints[0].theta_offset == 0.0


def test_integers_are_accepted_as_numbers():
    rows = [joint_row("j1", 1, a=0, alpha=0, lower=-2, upper=2, velocity=1, mass=2, radius=1)]
    description = parse_text(robot_toml(rows, nominal=[0]))
    joint = description.joints[0]
    assert (joint.d, joint.lower, joint.upper, joint.mass) == (1.0, -2.0, 2.0, 2.0)
    assert isinstance(joint.d, float)


# ---------------------------------------------------------------------- malformed files
def _drop(mapping: dict, key: str) -> dict:
    out = dict(mapping)
    del out[key]
    return out


def _with(mapping: dict, **changes) -> dict:
    return {**mapping, **changes}


def _case(joint_changes=None, header_changes=None, drop_joint_key=None,
          drop_header_key=None, index=1):
    """TOML text of :func:`three_rows` with one change to joint ``index`` or to [robot]."""
    rows = three_rows()
    if joint_changes:
        rows[index] = _with(rows[index], **joint_changes)
    if drop_joint_key:
        rows[index] = _drop(rows[index], drop_joint_key)
    header = robot_header(rows)
    if header_changes:
        header = _with(header, **header_changes)
    if drop_header_key:
        header = _drop(header, drop_header_key)
    return robot_toml(rows, header)


# (id, text, field, joint, words the problem must contain)
MALFORMED = [
    ("missing-joint-key", _case(drop_joint_key="mass"), "mass", "j2", ["missing"]),
    ("missing-joint-d", _case(drop_joint_key="d", index=0), "d", "j1", ["missing"]),
    ("missing-robot-key", _case(drop_header_key="ee_frame"), "robot.ee_frame", None,
     ["missing"]),
    ("missing-nominal", _case(drop_header_key="nominal"), "robot.nominal", None, ["missing"]),
    ("unknown-robot-key", _case(header_changes={"colour": "red"}), "robot.colour", None,
     ["unknown key", "convention", "nominal"]),
    ("unknown-joint-key", _case(joint_changes={"dd": 0.1}, index=2), "dd", "j3",
     ["unknown key", "theta_offset", "radius"]),
    ("string-for-d", _case(joint_changes={"d": "0.1"}, index=0), "d", "j1",
     ["expected a number", "str", "'0.1'"]),
    ("bool-for-mass", _case(joint_changes={"mass": True}), "mass", "j2",
     ["expected a number", "bool"]),
    ("bool-for-alpha", _case(joint_changes={"alpha": False}, index=2), "alpha", "j3",
     ["expected a number", "bool"]),
    ("list-for-a", _case(joint_changes={"a": [0.1]}), "a", "j2", ["expected a number"]),
    ("nan-d", _case(joint_changes={"d": math.nan}), "d", "j2", ["finite", "nan"]),
    ("inf-upper", _case(joint_changes={"upper": math.inf}, index=0), "upper", "j1",
     ["finite", "inf"]),
    ("minus-inf-lower", _case(joint_changes={"lower": -math.inf}, index=2), "lower", "j3",
     ["finite", "-inf"]),
    ("nan-nominal", _case(header_changes={"nominal": [0.0, math.nan, 0.0]}),
     "robot.nominal", None, ["finite"]),
    ("lower-above-upper", _case(joint_changes={"lower": 1.5, "upper": -1.5}), "lower", "j2",
     ["1.5", "-1.5", "above"]),
    ("unknown-convention", _case(header_changes={"convention": "craig"}), "robot.convention",
     None, ["'craig'", "standard", "modified"]),
    ("duplicate-joint-name", _case(joint_changes={"name": "j1"}), "name", "j1",
     ["duplicate"]),
    ("nominal-too-short", _case(header_changes={"nominal": [0.0, 0.0]}), "robot.nominal",
     None, ["2 values", "3 joints"]),
    ("nominal-too-long", _case(header_changes={"nominal": [0.0] * 4}), "robot.nominal",
     None, ["4 values", "3 joints"]),
    ("nominal-not-a-list", _case(header_changes={"nominal": 0.0}), "robot.nominal", None,
     ["list"]),
    ("nominal-outside-limits", _case(header_changes={"nominal": [0.0, 0.0, 2.0]}),
     "robot.nominal", "j3", ["outside", "[-1.0, 1.0]"]),
    ("negative-mass", _case(joint_changes={"mass": -1.0}), "mass", "j2", ["positive"]),
    ("zero-radius", _case(joint_changes={"radius": 0.0}), "radius", "j2", ["positive"]),
    ("zero-velocity", _case(joint_changes={"velocity": 0.0}, index=0), "velocity", "j1",
     ["positive"]),
    ("ee-frame-is-a-joint", _case(header_changes={"ee_frame": "j2"}), "robot.ee_frame", None,
     ["'j2'"]),
    ("empty-name", _case(header_changes={"name": ""}), "robot.name", None,
     ["non-empty string"]),
    ("number-for-convention", _case(header_changes={"convention": 1}), "robot.convention",
     None, ["non-empty string"]),
    ("joint-without-name", _case(drop_joint_key="name"), "joints[1].name", None,
     ["non-empty string"]),
    ("unknown-top-level-key", _case() + "\n[extra]\nx = 1\n", "extra", None,
     ["unknown top-level key"]),
    ("no-joints", "[robot]\nname = 'x'\nconvention = 'standard'\nee_frame = 'tip'\n"
     "nominal = []\n", "joints", None, ["missing"]),
    ("empty-joints", "joints = []\n[robot]\nname = 'x'\nconvention = 'standard'\n"
     "ee_frame = 'tip'\nnominal = []\n", "joints", None, ["at least one"]),
    ("no-robot-table", robot_toml(three_rows()).split("\n\n", 1)[1], "robot", None,
     ["missing [robot]"]),
    ("invalid-toml", "[robot\nname = 'x'\n", "<toml>", None, ["not valid TOML"]),
    ("invalid-toml-value", _case().replace("d = 0.2", "d = 0.2.1"), "<toml>", None,
     ["not valid TOML"]),
]


def _check_message(exc: RobotFileError, path, field, joint, words):
    message = str(exc)
    assert message.startswith(f"{path}: "), message
    assert f"field '{field}'" in message, message
    assert exc.field == field
    assert exc.path == str(path)
    if joint is None:
        assert "joint '" not in message, message
        assert exc.joint is None
    else:
        assert f"joint '{joint}'" in message, message
        assert exc.joint == joint
    for word in words:
        assert word in message, f"{word!r} not in {message!r}"


@pytest.mark.parametrize("text, field, joint, words", [case[1:] for case in MALFORMED],
                         ids=[case[0] for case in MALFORMED])
def test_malformed_file_is_refused_naming_file_joint_and_field(tmp_path, text, field,
                                                                joint, words):
    path = tmp_path / "broken_robot.toml"
    path.write_text(text)
    with pytest.raises(RobotFileError) as info:
        load_description(path)
    _check_message(info.value, path, field, joint, words)
    # The same text parsed from memory names the source it was given.
    with pytest.raises(RobotFileError) as info:
        parse_text(text, "in-memory.toml")
    _check_message(info.value, "in-memory.toml", field, joint, words)


def test_missing_file(tmp_path):
    path = tmp_path / "absent.toml"
    with pytest.raises(RobotFileError) as info:
        load_description(path)
    _check_message(info.value, path, "<file>", None, ["cannot read"])


def test_directory_instead_of_file(tmp_path):
    with pytest.raises(RobotFileError) as info:
        load_description(tmp_path)
    _check_message(info.value, tmp_path, "<file>", None, ["cannot read"])


def test_robot_from_malformed_toml_raises_robot_file_error(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text(_case(joint_changes={"d": math.nan}))
    with pytest.raises(RobotFileError, match="field 'd'"):
        Robot.from_toml(path)
    with pytest.raises(RobotFileError, match="joint 'j2'"):
        load_robot(str(path))


# ----------------------------------------------------------------- frames and robot names
def test_urdf_with_unknown_ee_frame_lists_the_frames():
    with pytest.raises(FrameNotFound) as info:
        load_urdf(COBOT7_URDF, "nope")
    exc = info.value
    assert exc.frame == "nope"
    expected = {"base_link", "ee", "ee_fixed"} | {f"joint{i}" for i in range(1, 8)} | {
        f"joint{i}_link" for i in range(1, 8)}
    assert expected <= set(exc.available)
    message = str(exc)
    assert "'nope'" in message
    for frame in ("ee", "joint7_link", "base_link"):
        assert frame in message


def test_load_robot_urdf_with_unknown_ee_frame(tmp_path):
    path = tmp_path / "copy.urdf"
    shutil.copy(COBOT7_URDF, path)
    with pytest.raises(FrameNotFound, match="available frames: .*joint1_link"):
        load_robot(str(path), "nope")


def test_robot_with_unknown_ee_frame_is_refused():
    robot = Robot.from_description(parse_text(robot_toml(three_rows())))
    assert robot.ee_frame == "tip"
    with pytest.raises(FrameNotFound, match="'elsewhere'.*available frames: .*tip"):
        Robot(robot.model, robot.collision_model, robot.visual_model, "elsewhere")


def test_load_robot_unknown_name_lists_the_choices():
    with pytest.raises(UnknownRobot) as info:
        load_robot("nonsense")
    message = str(info.value)
    assert "'nonsense'" in message
    assert "cobot7" in message and "panda" in message


def test_load_robot_missing_files(tmp_path):
    with pytest.raises(UnknownRobot, match="not found"):
        load_robot(str(tmp_path / "absent.toml"))
    with pytest.raises(UnknownRobot, match="not found"):
        load_robot(str(tmp_path / "absent.urdf"), "ee")


def test_load_robot_urdf_needs_an_ee_frame():
    with pytest.raises(UnknownRobot, match="end-effector frame"):
        load_robot(str(COBOT7_URDF))
