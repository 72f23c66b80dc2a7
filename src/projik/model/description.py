"""Robot description: the DH table of a robot file (TOML), as validated frozen dataclasses.

A robot file has one ``[robot]`` table and one ``[[joints]]`` table per DH row::

    [robot]
    name = "cobot7"
    convention = "standard"        # "standard" (the paper's eq. 1) or "modified" (Craig)
    ee_frame = "ee"
    nominal = [0.0, 0.8, 0.0, 1.2, 0.0, 0.8, 0.0]   # rad

    [[joints]]
    name = "joint1"
    d = 0.28                # m
    a = 0.0                 # m
    alpha = 1.5707963267948966   # rad
    theta_offset = 0.0      # rad, optional
    lower = -2.9671         # rad
    upper = 2.9671          # rad
    velocity = 1.71         # rad/s
    mass = 3.0              # kg
    radius = 0.05           # m
    acceleration = 10.0     # rad/s^2, optional: bounds --retime (default: no limit)

In the ``standard`` convention row *i* gives
:math:`A_i = R_z(\\theta_i + \\theta^0_i) T_z(d_i) T_x(a_i) R_x(\\alpha_i)` (the paper's eq. 1);
in ``modified`` (Craig) row *i* holds :math:`\\alpha_{i-1}, a_{i-1}, d_i, \\theta_i` and
:math:`A_i = R_x(\\alpha_{i-1}) T_x(a_{i-1}) R_z(\\theta_i + \\theta^0_i) T_z(d_i)`.
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import RobotFileError

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

CONVENTIONS = ("standard", "modified")

_ROBOT_KEYS = {"name": str, "convention": str, "ee_frame": str, "nominal": list}
_ROBOT_REQUIRED = ("name", "convention", "ee_frame", "nominal")
_JOINT_KEYS = ("name", "d", "a", "alpha", "theta_offset", "lower", "upper", "velocity",
               "mass", "radius", "effort", "armature", "acceleration")
# Optional keys and their defaults. ``effort`` [N m] only fills the URDF's <limit effort>;
# ``armature`` [kg m^2] (reflected rotor inertia) is added to M(q) by Pinocchio, URDF has no tag.
# ``acceleration`` [rad/s^2] bounds the retimed paths only (URDF has no tag; inf: no limit).
_JOINT_OPTIONAL = {"theta_offset": 0.0, "effort": 100.0, "armature": 0.0,
                   "acceleration": math.inf}
#: Largest magnitude accepted for each joint field (a huge number is a typo, and it would
#: overflow the inertia or the URDF): lengths [m], angles [rad], speed [rad/s], mass [kg],
#: effort [N m], armature [kg m^2], acceleration [rad/s^2].
MAX_MAGNITUDE = {"d": 100.0, "a": 100.0, "alpha": 100.0, "theta_offset": 100.0,
                 "lower": 100.0, "upper": 100.0, "velocity": 1e4, "mass": 1e5, "radius": 10.0,
                 "effort": 1e7, "armature": 1e4, "acceleration": 1e6}


@dataclass(frozen=True)
class DHJoint:
    """One row of a DH table, with the joint's limits and the link's mass.

    Attributes:
        name: Joint name (also names the link it moves).
        d: Offset along the previous z axis [m].
        a: Length along the common normal [m].
        alpha: Twist about the x axis [rad].
        theta_offset: Constant added to the joint variable, ``theta = q + theta_offset`` [rad].
        lower: Lower joint limit [rad].
        upper: Upper joint limit [rad].
        velocity: Joint speed limit [rad/s].
        mass: Mass of the link moved by this joint [kg].
        radius: Radius of the link's cylinder, for its inertia and its geometry [m].
        effort: Joint torque limit, written to the URDF only [N m].
        armature: Reflected rotor inertia of the joint's drive, added to the diagonal of
            :math:`M(q)` [kg m^2]; URDF has no tag for it, so it lives in the robot file only.
        acceleration: Joint acceleration limit [rad/s^2], for the retiming of a path
            (``--retime``); ``inf`` (the default) when the file gives none. Robot file only.
    """

    name: str
    d: float
    a: float
    alpha: float
    theta_offset: float
    lower: float
    upper: float
    velocity: float
    mass: float
    radius: float
    effort: float = 100.0
    armature: float = 0.0
    acceleration: float = math.inf

    def transform(self, q: float, convention: str = "standard") -> np.ndarray:
        """Homogeneous transform :math:`A_i(q)` of this row (eq. 1), a 4x4 array [m]."""
        return dh_transform(self.d, self.a, self.alpha, q + self.theta_offset, convention)


@dataclass(frozen=True)
class RobotDescription:
    """A validated robot file.

    Attributes:
        name: Robot name.
        convention: ``"standard"`` or ``"modified"``.
        ee_frame: Name of the end-effector frame in the compiled URDF.
        nominal: Posture a run starts from before the first projection [rad].
        joints: DH rows, base to tip.
        source: Path of the file it was read from (``"<string>"`` when parsed from text).
    """

    name: str
    convention: str
    ee_frame: str
    nominal: tuple[float, ...]
    joints: tuple[DHJoint, ...]
    source: str = "<string>"

    @property
    def dof(self) -> int:
        return len(self.joints)

    @property
    def lower(self) -> np.ndarray:
        return np.array([j.lower for j in self.joints])

    @property
    def upper(self) -> np.ndarray:
        return np.array([j.upper for j in self.joints])

    def forward_kinematics(self, q) -> np.ndarray:
        """End-effector pose as the plain DH product :math:`A_1 \\cdots A_n` (eq. 2), 4x4.

        Independent of Pinocchio and of the URDF: the tests compare the two.
        """
        q = np.asarray(q, dtype=float)
        T = np.eye(4)
        for joint, qi in zip(self.joints, q, strict=True):
            T = T @ joint.transform(qi, self.convention)
        return T


def dh_transform(d: float, a: float, alpha: float, theta: float, convention: str) -> np.ndarray:
    """One DH transform (eq. 1) as a 4x4 array.

    Args:
        d: [m]. a: [m]. alpha: [rad]. theta: joint angle including its offset [rad].
        convention: ``"standard"``: ``Rz(theta) Tz(d) Tx(a) Rx(alpha)``;
            ``"modified"``: ``Rx(alpha) Tx(a) Rz(theta) Tz(d)`` (row holds alpha_{i-1}, a_{i-1}).
    """
    ct, st = math.cos(theta), math.sin(theta)
    ca, sa = math.cos(alpha), math.sin(alpha)
    if convention == "standard":
        return np.array([
            [ct, -st * ca, st * sa, a * ct],
            [st, ct * ca, -ct * sa, a * st],
            [0.0, sa, ca, d],
            [0.0, 0.0, 0.0, 1.0],
        ])
    if convention == "modified":
        return np.array([
            [ct, -st, 0.0, a],
            [st * ca, ct * ca, -sa, -sa * d],
            [st * sa, ct * sa, ca, ca * d],
            [0.0, 0.0, 0.0, 1.0],
        ])
    raise ValueError(f"unknown DH convention {convention!r}; choose one of {CONVENTIONS}")


def _number(value, path, field, joint=None) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise RobotFileError(path, field, f"expected a number, got {type(value).__name__} "
                             f"{value!r}", joint)
    value = float(value)
    if not math.isfinite(value):
        raise RobotFileError(path, field, f"must be finite, got {value}", joint)
    return value


def parse_description(data: dict, source: str = "<string>") -> RobotDescription:
    """Validate the parsed TOML of a robot file into a :class:`RobotDescription`.

    Raises:
        RobotFileError: naming ``source``, the joint and the field at fault.
    """
    path = source
    robot = _robot_table(data, path)
    rows = data["joints"]
    if not isinstance(rows, list) or not rows:
        raise RobotFileError(path, "joints", "expected at least one [[joints]] table")
    joints: list[DHJoint] = []
    seen: set[str] = set()
    for index, row in enumerate(rows):
        joints.append(_joint(row, index, path, seen))
    nominal_values = _nominal(robot["nominal"], joints, path)
    if robot["ee_frame"] in seen:
        raise RobotFileError(path, "robot.ee_frame", f"{robot['ee_frame']!r} is also a joint name")
    return RobotDescription(name=robot["name"], convention=robot["convention"],
                            ee_frame=robot["ee_frame"], nominal=nominal_values,
                            joints=tuple(joints), source=path)


def _robot_table(data, path: str) -> dict:
    """The ``[robot]`` table of a robot file's data, checked (and the top-level keys)."""
    if not isinstance(data, dict):
        raise RobotFileError(path, "<root>", "expected a table")
    unknown = set(data) - {"robot", "joints"}
    if unknown:
        raise RobotFileError(path, sorted(unknown)[0], "unknown top-level key; expected "
                             "[robot] and [[joints]]")
    if "robot" not in data:
        raise RobotFileError(path, "robot", "missing [robot] table")
    if "joints" not in data:
        raise RobotFileError(path, "joints", "missing [[joints]] tables")
    robot = data["robot"]
    if not isinstance(robot, dict):
        raise RobotFileError(path, "robot", "expected a table")
    for key in robot:
        if key not in _ROBOT_KEYS:
            raise RobotFileError(path, f"robot.{key}", "unknown key; expected one of "
                                 + ", ".join(_ROBOT_KEYS))
    for key in _ROBOT_REQUIRED:
        if key not in robot:
            raise RobotFileError(path, f"robot.{key}", "missing")
    for key in ("name", "convention", "ee_frame"):
        if not isinstance(robot[key], str) or not robot[key]:
            raise RobotFileError(path, f"robot.{key}", f"expected a non-empty string, got "
                                 f"{robot[key]!r}")
    if robot["convention"] not in CONVENTIONS:
        raise RobotFileError(path, "robot.convention", f"unknown convention "
                             f"{robot['convention']!r}; choose one of {', '.join(CONVENTIONS)}")
    return robot


def _joint(row, index: int, path: str, seen: set[str]) -> DHJoint:
    """One ``[[joints]]`` table, checked; its name is added to ``seen``."""
    if not isinstance(row, dict):
        raise RobotFileError(path, f"joints[{index}]", "expected a table")
    name = row.get("name")
    if not isinstance(name, str) or not name:
        raise RobotFileError(path, f"joints[{index}].name", f"expected a non-empty string, "
                             f"got {name!r}")
    if name in seen:
        raise RobotFileError(path, "name", "duplicate joint name", name)
    seen.add(name)
    for key in row:
        if key not in _JOINT_KEYS:
            raise RobotFileError(path, key, "unknown key; expected one of "
                                 + ", ".join(_JOINT_KEYS), name)
    values = {}
    for key in _JOINT_KEYS[1:]:
        if key not in row:
            if key in _JOINT_OPTIONAL:
                values[key] = _JOINT_OPTIONAL[key]
                continue
            raise RobotFileError(path, key, "missing", name)
        values[key] = _number(row[key], path, key, name)
        if abs(values[key]) > MAX_MAGNITUDE[key]:
            raise RobotFileError(path, key, f"{values[key]:g} is beyond the largest "
                                 f"accepted magnitude {MAX_MAGNITUDE[key]:g}", name)
    if values["lower"] > values["upper"]:
        raise RobotFileError(path, "lower", f"lower limit {values['lower']} is above the "
                             f"upper limit {values['upper']}", name)
    for key in ("velocity", "mass", "radius", "effort", "acceleration"):
        if values[key] <= 0.0:
            raise RobotFileError(path, key, f"must be positive, got {values[key]}", name)
    if values["armature"] < 0.0:
        raise RobotFileError(path, "armature", f"must be non-negative, got "
                             f"{values['armature']}", name)
    return DHJoint(name=name, **values)


def _nominal(nominal, joints: list[DHJoint], path: str) -> tuple[float, ...]:
    """The ``robot.nominal`` posture [rad or m], checked against the joints' limits."""
    if not isinstance(nominal, list):
        raise RobotFileError(path, "robot.nominal", "expected a list of numbers")
    if len(nominal) != len(joints):
        raise RobotFileError(path, "robot.nominal", f"has {len(nominal)} values but the robot "
                             f"has {len(joints)} joints")
    nominal_values = tuple(_number(v, path, "robot.nominal") for v in nominal)
    for joint, value in zip(joints, nominal_values, strict=True):
        if not joint.lower <= value <= joint.upper:
            raise RobotFileError(path, "robot.nominal", f"{value} is outside the limits "
                                 f"[{joint.lower}, {joint.upper}]", joint.name)
    return nominal_values


def load_description(path: str | Path) -> RobotDescription:
    """Read and validate a robot file.

    Raises:
        RobotFileError: when the file cannot be read, is not valid TOML, or is malformed.
    """
    path = Path(path)
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise RobotFileError(str(path), "<file>", f"cannot read: {exc.strerror}") from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise RobotFileError(str(path), "<file>", f"not UTF-8 text: byte "
                             f"0x{raw[exc.start]:02x} at offset {exc.start}") from None
    return parse_text(text, str(path))


def parse_text(text: str, source: str = "<string>") -> RobotDescription:
    """Parse the TOML text of a robot file (see :func:`parse_description`)."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise RobotFileError(source, "<toml>", f"not valid TOML: {exc}") from None
    return parse_description(data, source)
