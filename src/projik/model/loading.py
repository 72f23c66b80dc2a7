"""Loading robots: bundled names, robot files (``.toml``), URDFs, and arms inside bigger models.

:func:`load_robot` is the one entry point; :func:`list_robots` lists the bundled names.

A URDF is read in four steps:

1. **Meshes.** Every ``package://PKG/rest`` URI is resolved against, in this order: the
   folders the caller gives (``package_dirs``, ``--package-dir``), the folders of
   ``ROS_PACKAGE_PATH``, the URDF's own ancestor folders (the first that holds a directory
   named ``PKG``), and example-robot-data's share folder. ``file://`` URIs and plain paths
   (relative to the URDF's folder) are taken as they are. A mesh that is still not found is
   left out: the kinematic and dynamic model loads anyway (the URDF's inertias give
   :math:`M(q)`), one :class:`~projik.errors.MissingMeshWarning` names the first missing
   mesh, and the visual model gets simple shapes (a capsule per link between the joint
   origins) so that the viewer still shows the arm. Without collision geometry the obstacle
   objective (12) is an error, not a silent zero.
2. **Continuous joints** become revolute joints with an unbounded range (lower = -inf,
   upper = +inf in the Pinocchio model). Pinocchio's own model of a URDF ``continuous``
   joint (``JointModelRUB*``) stores the angle as a unit (cos, sin) pair, so that
   ``nq = nv + 1``; the laws, projections and objectives of projik work on a vector of
   angles, :math:`q \\in R^n` with ``nq == nv``. A revolute joint with an infinite range is
   the same joint with its angle as one number; the joint-limit objective (11) ignores
   infinite ranges, and plots draw no limit line for them.
3. **The chain.** The joints on the kinematic chain between the ``base`` frame (default: the
   model's root) and the ``ee`` frame are kept; every other joint (the other arm, the legs,
   the fingers, the wheels, a floating or planar base) is locked, at the model's neutral
   value or at the value given in ``locked``, with Pinocchio's ``buildReducedModel``.
   Joints with more than one degree of freedom on the chain (a floating base) are locked at
   their neutral placement too. The world of the reduced model is the ``base`` frame, so
   absolute points (``--start``, ``--end``, ``--centre``) are given in it.
4. **The starting posture**: ``q0`` if given, else the catalogue entry's posture for a
   bundled name, else the middle of each joint's range (0 for an unbounded joint).
"""

from __future__ import annotations

import importlib.metadata
import importlib.resources
import math
import os
import warnings
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

import coal
import numpy as np
import pinocchio as pin

from ..errors import (
    DimensionError,
    FrameNotFound,
    InvalidParameter,
    MissingMeshWarning,
    ProjikError,
    UnknownRobot,
)
from .robot import Robot

#: The package name example-robot-data's URDFs use in their ``package://`` URIs.
ERD_PACKAGE = "example-robot-data"
#: The environment variable naming projik's cache folder (see :func:`cache_folder`).
CACHE_VARIABLE = "PROJIK_CACHE"
#: Radius of the capsules drawn for links whose meshes are missing [m].
STICK_RADIUS = 0.025
#: Joint ranges wider than this [rad or m] count as unbounded for the default posture.
_UNBOUNDED = 1e3


# ----------------------------------------------------------------------------- catalogue
@dataclass(frozen=True)
class ArmEntry:
    """A bundled arm: where its URDF is inside example-robot-data and how to load it.

    Attributes:
        name: The name given to ``--robot`` / :func:`load_robot`.
        urdf: Path of the URDF inside example-robot-data's ``robots/`` folder.
        base: Base frame of the arm (the world of the task).
        tool: Tool (end-effector) frame.
        locked: ``(joint, value)`` pairs of joints locked at a value other than neutral
            [rad or m].
        q0: Default starting posture of the arm's joints [rad or m], or ``None`` for the
            middle of the joint ranges.
        notes: What the entry is, and anything a user should know.
    """

    name: str
    urdf: str
    base: str
    tool: str
    locked: tuple[tuple[str, float], ...] = ()
    q0: tuple[float, ...] | None = None
    notes: str = ""


_PANDA_READY = (0.0, -math.pi / 4, 0.0, -3 * math.pi / 4, 0.0, math.pi / 2, math.pi / 4)

#: The serial arms of example-robot-data that projik knows by name (``--robot NAME``).
#: Their postures (except the Panda's, its ready posture) were chosen among 80 seeded random
#: postures inside the joint ranges: the one with the largest smallest manipulability along
#: the ``--relative`` line and circle, at both levels, among those that track them.
ARMS: dict[str, ArmEntry] = {e.name: e for e in (
    ArmEntry("panda", "panda_description/urdf/panda.urdf", "panda_link0", "panda_hand_tcp",
             q0=_PANDA_READY, notes="Franka Emika Panda, 7 DOF; the fingers are locked"),
    ArmEntry("ur3", "ur_description/urdf/ur3_robot.urdf", "base_link", "tool0",
             q0=(1.06, 1.73, 0.89, -0.66, 0.38, 0.32),
             notes="Universal Robots UR3, 6 DOF"),
    ArmEntry("ur5", "ur_description/urdf/ur5_robot.urdf", "base_link", "tool0",
             q0=(-0.54, 1.17, -1.07, 0.67, 1.44, -2.32),
             notes="Universal Robots UR5, 6 DOF"),
    ArmEntry("ur10", "ur_description/urdf/ur10_robot.urdf", "base_link", "tool0",
             q0=(0.26, -2.37, -1.47, -0.26, 0.12, -1.88),
             notes="Universal Robots UR10, 6 DOF"),
    ArmEntry("kinova", "kinova_description/robots/kinova.urdf", "j2s6s200_link_base",
             "j2s6s200_end_effector", q0=(0.82, 1.44, 1.5, -0.88, 1.3, 1.38),
             notes="Kinova Jaco 2 (j2s6s200), 6 DOF, three continuous joints"),
    ArmEntry("xarm7", "xarm_description/urdf/xarm7.urdf", "link_base", "link_eef",
             q0=(-0.54, -1.25, -2.11, 1.39, -1.83, -0.18, 2.42), notes="UFactory xArm 7, 7 DOF"),
    ArmEntry("z1", "z1_description/urdf/z1.urdf", "link00", "gripperStator",
             q0=(-0.7, 2.21, -1.19, -0.69, -0.17, 1.37),
             notes="Unitree Z1, 6 DOF; the gripper joint is locked"),
    ArmEntry("so100", "so_arm_description/urdf/so100.urdf", "base", "gripper",
             q0=(1.03, 2.68, -1.3, -0.59, -1.32),
             notes="SO-ARM100, 5 DOF; the jaw is locked"),
    ArmEntry("so101", "so_arm_description/urdf/so101.urdf", "base_link", "gripper_frame_link",
             q0=(0.95, -0.95, 1.23, 0.48, -0.61),
             notes="SO-101, 5 DOF; the jaw is locked"),
    ArmEntry("finger_edu", "finger_edu_description/robots/finger_edu.urdf", "base_link",
             "finger_tip_link", q0=(-0.98, 0.2, 1.98),
             notes="one finger of the TriFinger platform, 3 DOF: no redundancy left for the "
                   "position task"),
    ArmEntry("twodof", "asr_twodof_description/urdf/TwoDofs.urdf", "ground", "EE",
             q0=(0.5, 1.0), notes="planar 2-DOF arm: too few joints for the position task"),
    ArmEntry("talos_arm", "talos_data/robots/talos_left_arm.urdf", "arm_left_1_link",
             "wrist_left_ft_tool_link", q0=(0.66, -1.95, -1.39, -0.68, 0.9, 0.45),
             notes="TALOS left arm file, 6 DOF (arm_left_2..7); "
             "the gripper is locked"),
    ArmEntry("talos_left", "talos_data/robots/talos_reduced.urdf", "torso_2_link",
             "wrist_left_ft_tool_link", q0=(-1.02, 0.71, -0.06, -1.21, 0.47, 0.09, 0.44),
             notes="left arm of the TALOS humanoid, 7 DOF, from the torso; the legs, torso, "
                   "head, right arm and grippers are locked"),
    ArmEntry("baxter_left", "baxter_description/urdf/baxter.urdf", "torso", "left_gripper",
             q0=(-0.12, -0.11, -0.48, 1.44, -2.03, 0.03, 1.29),
             notes="left arm of the dual-arm Baxter, 7 DOF; the right arm and head are locked"),
    ArmEntry("tiago", "tiago_description/robots/tiago_no_hand.urdf", "base_footprint",
             "arm_tool_link", q0=(0.12, 1.33, -1.02, 0.11, 0.05, -1.15, -0.32, -0.04),
             notes="TIAGo mobile manipulator, 8 DOF from its base: the prismatic torso lift "
                   "[m] and the 7-DOF arm; the wheels (continuous) and head are locked"),
    ArmEntry("pr2_left", "pr2_description/urdf/pr2.urdf", "base_footprint",
             "l_gripper_tool_frame",
             q0=(0.12, -0.14, -0.06, 2.48, -1.23, 1.41, -0.47, -0.91),
             notes="left arm of the PR2, 8 DOF from its base: the prismatic torso lift [m] and "
                   "a 7-DOF arm with two continuous joints; the rest is locked"),
)}


@dataclass(frozen=True)
class RobotInfo:
    """One line of ``--robot list``.

    Attributes:
        name: Bundled name. dof: Number of joints of the arm. base, tool: Frame names.
        source: Where the description comes from. notes: What the entry is.
    """

    name: str
    dof: int
    base: str
    tool: str
    source: str
    notes: str = ""


def list_robots() -> list[RobotInfo]:
    """The bundled robots (``cobot7`` and :data:`ARMS`), with their dof (the kinematic model
    is built for each, without meshes)."""
    cobot = load_robot("cobot7")
    infos = [RobotInfo("cobot7", cobot.dof, "base_link" if cobot.model.existFrame("base_link")
                       else cobot.model.frames[1].name, cobot.ee_frame,
                       "projik robots/cobot7.toml", "the paper's 7-DOF cobot (Table 1)")]
    for entry in ARMS.values():
        try:
            dof = load_robot(entry.name, geometry=False).dof
        except ProjikError:  # example-robot-data missing
            dof = 0
        infos.append(RobotInfo(entry.name, dof, entry.base, entry.tool,
                               f"example-robot-data {entry.urdf}", entry.notes))
    return infos


# ----------------------------------------------------------------------------- files
def bundled_robot_file(name: str = "cobot7") -> Path:
    """Path of a robot file bundled with projik (``robots/<name>.toml``)."""
    path = importlib.resources.files("projik.robots") / f"{name}.toml"
    return Path(str(path))


def example_robot_data_dir() -> Path:
    """The folder that holds example-robot-data's robots (its ``robots/`` directory).

    Raises:
        UnknownRobot: when example-robot-data is not installed.
    """
    try:
        dist = importlib.metadata.distribution("example-robot-data")
    except importlib.metadata.PackageNotFoundError:
        raise UnknownRobot("example-robot-data is not installed "
                           "(pip install example-robot-data)") from None
    for file in dist.files or []:
        parts = Path(str(file)).parts
        if ERD_PACKAGE in parts and parts[-1] == "panda.urdf":
            root = Path(str(dist.locate_file(file)))
            while root.name != "robots":
                root = root.parent
            return root
    raise UnknownRobot("example-robot-data has no robots folder")


def _erd_share_dir() -> Path | None:
    """The folder that holds ``example-robot-data/`` (so ``package://example-robot-data/...``
    resolves), or ``None`` when example-robot-data is not installed."""
    try:
        return example_robot_data_dir().parent.parent
    except UnknownRobot:
        return None


def package_search_path(urdf_path: str | Path | None = None,
                        package_dirs=None) -> list[Path]:
    """The folders searched for ``package://`` packages, in order: ``package_dirs``, the
    entries of ``ROS_PACKAGE_PATH``, the ancestors of ``urdf_path``'s folder, and
    example-robot-data's share folder."""
    dirs = [Path(d) for d in (package_dirs or [])]
    dirs += [Path(d) for d in os.environ.get("ROS_PACKAGE_PATH", "").split(os.pathsep) if d]
    if urdf_path is not None:
        folder = Path(urdf_path).resolve().parent
        dirs += [folder, *folder.parents]
    share = _erd_share_dir()
    if share is not None:
        dirs.append(share)
    unique: list[Path] = []
    for d in dirs:
        if d not in unique:
            unique.append(d)
    return unique


def resolve_mesh(uri: str, urdf_path: str | Path | None = None,
                 search: list[Path] | None = None) -> Path | None:
    """The file a URDF mesh URI names, or ``None`` when it cannot be found.

    Args:
        uri: ``package://PKG/rest``, ``file:///abs/path``, an absolute path, or a path
            relative to the URDF's folder.
        urdf_path: The URDF file (for relative paths and its ancestor folders).
        search: Package folders (default: :func:`package_search_path` of ``urdf_path``).
    """
    if uri.startswith("package://"):
        rest = uri[len("package://"):].lstrip("/")
        package, _, inner = rest.partition("/")
        for d in (search if search is not None else package_search_path(urdf_path)):
            for candidate in (d / package / inner, d / inner if d.name == package else None):
                if candidate is not None and candidate.is_file():
                    return candidate.resolve()
        return None
    if uri.startswith("file://"):
        uri = uri[len("file://"):]
    path = Path(uri)
    if not path.is_absolute() and urdf_path is not None:
        path = Path(urdf_path).resolve().parent / path
    return path.resolve() if path.is_file() else None


@dataclass
class PreparedURDF:
    """A URDF rewritten for Pinocchio (see the module docstring).

    Attributes:
        xml: The URDF text with resolved absolute mesh paths, without the missing meshes,
            and with the continuous joints made revolute.
        continuous: Names of the joints that were ``continuous`` (unbounded).
        missing_visual, missing_collision: URIs of the meshes that were not found.
        search: The package folders searched.
        renamed: Joints renamed because a link has the same name (old -> new name).
    """

    xml: str
    continuous: list[str] = field(default_factory=list)
    renamed: dict[str, str] = field(default_factory=dict)
    missing_visual: list[str] = field(default_factory=list)
    missing_collision: list[str] = field(default_factory=list)
    search: list[Path] = field(default_factory=list)


def prepare_urdf(path: str | Path, package_dirs=None, text: str | None = None) -> PreparedURDF:
    """Resolve the meshes and rewrite the continuous joints of a URDF (steps 1-2 of the
    module docstring).

    Args:
        path: The URDF file (also the base of relative mesh paths when ``text`` is given).
        package_dirs: Folders searched first for ``package://`` packages.
        text: The URDF text, when it is not read from ``path``.

    Raises:
        ProjikError: when the file is not XML or has no ``<robot>`` root.
    """
    path = Path(path)
    try:
        raw = path.read_bytes() if text is None else text.encode()
        root = ET.fromstring(raw)
    except (OSError, ET.ParseError, UnicodeDecodeError) as exc:
        raise ProjikError(f"{path}: not a readable URDF: {exc}") from None
    if root.tag != "robot":
        raise ProjikError(f"{path}: not a URDF (root element <{root.tag}>, expected <robot>)")
    search = package_search_path(path, package_dirs)
    prepared = PreparedURDF("", search=search)
    for link in root.findall("link"):
        for kind, missing in (("visual", prepared.missing_visual),
                              ("collision", prepared.missing_collision)):
            for element in link.findall(kind):
                mesh = element.find("geometry/mesh")
                if mesh is None or "filename" not in mesh.attrib:
                    continue
                found = resolve_mesh(mesh.attrib["filename"], path, search)
                if found is None:
                    missing.append(mesh.attrib["filename"])
                    link.remove(element)
                else:
                    mesh.attrib["filename"] = str(found)
    # a joint named like a link gives two frames of one name (Pinocchio then cannot look
    # the name up): such a joint is renamed <name>_joint
    links = {link.attrib.get("name") for link in root.findall("link")}
    renamed = {}
    for joint in root.findall("joint"):
        if joint.attrib.get("name") in links:
            renamed[joint.attrib["name"]] = joint.attrib["name"] + "_joint"
            joint.attrib["name"] += "_joint"
    for mimic in root.iter("mimic"):
        if mimic.attrib.get("joint") in renamed:
            mimic.attrib["joint"] = renamed[mimic.attrib["joint"]]
    prepared.renamed = renamed
    for joint in root.findall("joint"):
        if joint.attrib.get("type") == "continuous":
            joint.attrib["type"] = "revolute"
            limit = joint.find("limit")
            if limit is None:
                limit = ET.SubElement(joint, "limit")
            limit.attrib.setdefault("effort", "0")
            limit.attrib.setdefault("velocity", "0")
            # placeholders: the Pinocchio model gets -inf/+inf after parsing
            limit.attrib["lower"], limit.attrib["upper"] = "-1", "1"
            prepared.continuous.append(joint.attrib.get("name", ""))
    prepared.xml = ET.tostring(root, encoding="unicode")
    return prepared


def _warn_missing(path: Path, prepared: PreparedURDF) -> None:
    missing = prepared.missing_visual + [m for m in prepared.missing_collision
                                         if m not in prepared.missing_visual]
    if not missing:
        return
    more = f" and {len(missing) - 1} more" if len(missing) > 1 else ""
    warnings.warn(MissingMeshWarning(
        f"{path}: mesh {missing[0]}{more} not found (searched --package-dir, "
        "ROS_PACKAGE_PATH, the URDF's folders and example-robot-data); the model loads "
        "without them, the viewer draws simple shapes"), stacklevel=3)


# ------------------------------------------------------------------------------ chain
def _rename_duplicate_frames(model: pin.Model) -> None:
    """Give unique names to frames that share one (a URDF may name a fixed joint like its
    child link): the body frame keeps the name, the others get ``_<type>`` appended."""
    seen: dict[str, int] = {}
    for f in model.frames:
        seen[f.name] = seen.get(f.name, 0) + 1
    for i, frame in enumerate(model.frames):
        if seen[frame.name] > 1 and frame.type != pin.FrameType.BODY:
            frame.name = f"{frame.name}_{str(frame.type).rsplit('.', 1)[-1].lower()}"
            model.frames[i] = frame


def _frame_id(model: pin.Model, frame: str, source: str) -> int:
    if not model.existFrame(frame):  # links first: what --ee and --base usually name
        links = [f.name for f in model.frames[1:] if f.type == pin.FrameType.BODY]
        raise FrameNotFound(frame, links + [f.name for f in model.frames[1:]
                                            if f.type != pin.FrameType.BODY], source)
    return model.getFrameId(frame)


def _chain_frames(model: pin.Model, joints: list[int]) -> list[str]:
    return [f.name for f in model.frames if f.parentJoint in joints]


def select_chain(model: pin.Model, ee: str, base: str | None = None,
                 locked: dict[str, float] | None = None,
                 source: str = "model") -> tuple[list[int], np.ndarray]:
    """Which joints to keep for the arm from ``base`` to ``ee``, and the configuration the
    others are locked at.

    Returns:
        ``(lock_ids, q_ref)``: the ids of the joints to lock and a full configuration of
        ``model`` holding their values (neutral, or ``locked``).

    Raises:
        FrameNotFound: for an unknown ``ee`` or ``base`` frame (the message lists frames).
        ProjikError: when ``base`` is not on the chain from the root to ``ee``, for an
            unknown or multi-DOF joint in ``locked``, or when no joint is left.
    """
    ee_id = _frame_id(model, ee, source)
    ee_joint = model.frames[ee_id].parentJoint
    chain = [int(j) for j in model.supports[ee_joint]]  # universe first
    start = 0
    if base is not None:
        base_joint = model.frames[_frame_id(model, base, source)].parentJoint
        if base_joint not in chain:
            raise ProjikError(f"base frame '{base}' is not on the chain from the root of "
                              f"{source} to '{ee}'; frames on that chain: "
                              + ", ".join(_chain_frames(model, chain)))
        start = chain.index(base_joint) + 1
    locked = dict(locked or {})
    names = list(model.names)
    for joint, value in locked.items():
        if joint not in names[1:]:
            raise ProjikError(f"joint '{joint}' to lock is not in {source}; joints: "
                              + ", ".join(names[1:]))
        if model.joints[model.getJointId(joint)].nq != 1:
            raise ProjikError(f"joint '{joint}' of {source} has "
                              f"{model.joints[model.getJointId(joint)].nq} coordinates; "
                              "only 1-DOF joints can be locked at a value")
        if not math.isfinite(value):
            raise InvalidParameter(f"lock value of joint '{joint}' must be finite, got {value}")
    keep = [j for j in chain[start:] if j != 0 and model.joints[j].nq == 1
            and model.joints[j].nv == 1 and names[j] not in locked]
    if not keep:
        raise ProjikError(f"no joint is left to move between "
                          f"'{base or model.frames[1].name}' and '{ee}' in {source}")
    q_ref = pin.neutral(model)
    for joint, value in locked.items():
        q_ref[model.joints[model.getJointId(joint)].idx_q] = value
    lock_ids = [j for j in range(1, model.njoints) if j not in keep]
    return lock_ids, q_ref


def _reroot(model: pin.Model, geometries: list[pin.GeometryModel], base: str) -> None:
    """Make the (now fixed) ``base`` frame the world: every placement attached to the
    universe is premultiplied by the inverse of the base frame's placement."""
    data = model.createData()
    pin.forwardKinematics(model, data, pin.neutral(model))
    base_id = model.getFrameId(base)
    oMb = pin.updateFramePlacement(model, data, base_id).copy()
    if oMb.isIdentity(1e-14):
        return
    bMo = oMb.inverse()
    for j in range(1, model.njoints):
        if model.parents[j] == 0:
            model.jointPlacements[j] = bMo * model.jointPlacements[j]
    for i, frame in enumerate(model.frames):
        if i > 0 and frame.parentJoint == 0:
            frame.placement = bMo * frame.placement
            model.frames[i] = frame
    for gm in geometries:
        for i, g in enumerate(gm.geometryObjects):
            if g.parentJoint == 0:
                g.placement = bMo * g.placement
                gm.geometryObjects[i] = g


def add_stick_figure(model: pin.Model, visual: pin.GeometryModel, ee_frame: str) -> int:
    """Draw the arm as capsules: one from each moving joint's origin to each child joint's
    origin (and to the end-effector frame on the last one), radius :data:`STICK_RADIUS`.

    Returns:
        The number of shapes added to ``visual``.
    """
    ee_id = model.getFrameId(ee_frame)
    added = 0
    colour = np.array([0.55, 0.6, 0.7, 1.0])
    for j in range(1, model.njoints):
        ends = [model.jointPlacements[c].translation for c in range(1, model.njoints)
                if model.parents[c] == j]
        if model.frames[ee_id].parentJoint == j:
            ends.append(model.frames[ee_id].placement.translation)
        shapes = [(coal.Sphere(1.2 * STICK_RADIUS), pin.SE3.Identity())]
        for end in ends:
            length = float(np.linalg.norm(end))
            if length < 1e-6:
                continue
            z = np.asarray(end) / length
            rotation = pin.Quaternion.FromTwoVectors(np.array([0.0, 0.0, 1.0]), z).matrix()
            shapes.append((coal.Capsule(STICK_RADIUS, length),
                           pin.SE3(rotation, 0.5 * np.asarray(end))))
        for k, (shape, placement) in enumerate(shapes):
            obj = pin.GeometryObject(f"projik_stick_{model.names[j]}_{k}", j, placement, shape)
            obj.meshColor = colour
            visual.addGeometryObject(obj)
            added += 1
    return added


# ----------------------------------------------------------------------------- loaders
def default_posture(model: pin.Model) -> np.ndarray:
    """The middle of each joint's range [rad or m]; 0 for an unbounded joint."""
    lo, hi = model.lowerPositionLimit, model.upperPositionLimit
    bounded = np.isfinite(lo) & np.isfinite(hi) & (np.abs(lo) < _UNBOUNDED) \
        & (np.abs(hi) < _UNBOUNDED) & (hi >= lo)
    with np.errstate(invalid="ignore"):  # -inf + inf where unbounded
        return np.where(bounded, 0.5 * (lo + hi), 0.0)


def check_posture(model: pin.Model, q0, source: str) -> np.ndarray:
    """``q0`` as an array of the model's size inside its joint limits.

    Raises:
        DimensionError: for a wrong number of values (the message names the joints).
        InvalidParameter: for a non-finite value or one outside its joint's range.
    """
    q = np.asarray(q0, dtype=float).reshape(-1)
    names = list(model.names[1:])
    if q.shape != (model.nq,):
        raise DimensionError(f"{source}: a posture needs {model.nq} values (joints "
                             f"{', '.join(names)}), got {q.size}")
    lo, hi = model.lowerPositionLimit, model.upperPositionLimit
    for i, name in enumerate(names):
        if not math.isfinite(q[i]):
            raise InvalidParameter(f"{source}: posture value of joint '{name}' is not finite")
        if not lo[i] - 1e-12 <= q[i] <= hi[i] + 1e-12:
            raise InvalidParameter(f"{source}: posture value {q[i]:g} of joint '{name}' is "
                                   f"outside its range [{lo[i]:g}, {hi[i]:g}]")
    return q


def load_urdf(path: str | Path, ee: str, *, base: str | None = None, package_dirs=None,
              locked: dict[str, float] | None = None, q0=None, name: str | None = None,
              geometry: bool = True) -> Robot:
    """Load an arm from a URDF file (the steps of the module docstring).

    Args:
        path: The ``.urdf`` file.
        ee: End-effector frame (a link or joint name of the URDF).
        base: Base frame of the arm (default: the URDF's root); the world of the task.
        package_dirs: Folders searched first for ``package://`` packages.
        locked: Values [rad or m] of joints to lock (joints off the chain are locked at
            neutral without being named).
        q0: Starting posture of the arm's joints [rad or m]; default: the middle of the
            joint ranges (0 for unbounded joints).
        name: Robot name (default: the URDF's).
        geometry: ``False`` loads the kinematic and dynamic model only (empty geometry
            models, no mesh read): much faster, for runs without viewer or obstacles.

    Raises:
        UnknownRobot: for a missing file. FrameNotFound: for an unknown frame.
        ProjikError: for a URDF Pinocchio cannot read, or a bad chain, lock or posture.
    """
    path = Path(path)
    if not path.is_file():
        raise UnknownRobot(f"URDF file not found: {path}")
    prepared = prepare_urdf(path, package_dirs)
    try:
        model = pin.buildModelFromXML(prepared.xml)
        if geometry:
            collision = pin.buildGeomFromUrdfString(model, prepared.xml,
                                                    pin.GeometryType.COLLISION)
            visual = pin.buildGeomFromUrdfString(model, prepared.xml, pin.GeometryType.VISUAL)
        else:
            collision, visual = pin.GeometryModel(), pin.GeometryModel()
    except (RuntimeError, ValueError) as exc:
        raise ProjikError(f"{path}: Pinocchio cannot load this URDF: {exc}") from None
    if geometry:
        _warn_missing(path, prepared)
    _rename_duplicate_frames(model)
    _unbound(model, prepared.continuous)
    source = f"URDF {path.name}"
    lock_ids, q_ref = select_chain(model, ee, base, locked, source)
    locked_values = {model.names[j]: float(q_ref[model.joints[j].idx_q])
                     for j in lock_ids if model.joints[j].nq == 1}
    if lock_ids:
        model, (collision, visual) = pin.buildReducedModel(model, [collision, visual],
                                                           lock_ids, q_ref)
    if base is not None:
        _reroot(model, [collision, visual], base)
    if geometry and prepared.missing_visual:
        add_stick_figure(model, visual, ee)
    nominal = default_posture(model) if q0 is None else check_posture(model, q0, source)
    robot = Robot(model, collision, visual, ee, nominal, name or model.name, urdf=str(path),
                  package_dirs=[str(d) for d in prepared.search])
    robot.base_frame = base or model.frames[1].name
    robot.locked_joints = locked_values
    return robot


def _unbound(model: pin.Model, joints: list[str]) -> None:
    """Give the (once continuous) ``joints`` an unbounded range: -inf to +inf [rad]."""
    for joint in joints:
        if model.existJointName(joint):
            idx = model.joints[model.getJointId(joint)].idx_q
            model.lowerPositionLimit[idx] = -np.inf
            model.upperPositionLimit[idx] = np.inf


def load_panda(**kwargs) -> Robot:
    """Franka Panda from example-robot-data, fingers locked, end effector ``panda_hand_tcp``."""
    return load_robot("panda", **kwargs)


def _parse_locked(locked) -> dict[str, float]:
    if locked is None:
        return {}
    items = locked.items() if isinstance(locked, dict) else locked
    return {str(k): float(v) for k, v in items}


def load_robot(spec, ee: str | None = None, *, base: str | None = None, package_dirs=None,
               locked=None, q0=None, geometry: bool = True) -> Robot:
    """Load a robot by name, from a robot file (``.toml``) or from a URDF: the one resolver
    of robot specs (the command lines and :func:`~projik.solve.batch.solve_many`'s workers
    resolve theirs here).

    Args:
        spec: ``cobot7``, a name of :data:`ARMS` (``panda``, ``ur5``, ...; see
            :func:`list_robots`), a ``.toml`` robot file or a ``.urdf`` file (a ``str`` or a
            ``Path``). Also, as a spec a worker process can load: a ``(spec, ee)`` pair, a
            dict of this function's arguments (``{"spec": ..., "ee": ...}``), a picklable
            zero-argument callable that returns a :class:`~projik.model.robot.Robot`, or a
            Robot itself (returned as it is).
        ee: End-effector frame: required for a ``.urdf`` file; for a bundled arm it
            replaces the catalogue's tool frame.
        base: Base frame (see :func:`load_urdf`); for a bundled arm it replaces the
            catalogue's.
        package_dirs: Folders searched first for ``package://`` meshes.
        locked: ``{joint: value}`` (or ``(joint, value)`` pairs) of joints to lock [rad or m].
        q0: Starting posture [rad or m] (the robot's ``nominal``).
        geometry: ``False`` skips the meshes (see :func:`load_urdf`).

    Raises:
        UnknownRobot: for an unknown name, a missing file (the message lists the names), or
            a spec that names no robot.
        RobotFileError: for a malformed robot file.
        FrameNotFound: for a frame that is not in the model.
    """
    options = dict(base=base, package_dirs=package_dirs, locked=locked, q0=q0,
                   geometry=geometry)
    if isinstance(spec, Robot):
        return spec
    if isinstance(spec, dict):
        return load_robot(**spec)
    if isinstance(spec, (tuple, list)) and len(spec) == 2:
        return load_robot(spec[0], spec[1], **options)
    if callable(spec):
        return _from_factory(spec)
    if not isinstance(spec, (str, Path)):
        raise UnknownRobot(f"cannot make a robot from {spec!r}; give a name (cobot7, panda, "
                           "ur5, ...), a .toml or .urdf file, a (file, ee) pair or a factory")
    spec = str(spec)
    if spec == "cobot7" or Path(spec).suffix == ".toml":
        return _load_robot_file(spec, ee, base, _parse_locked(locked), q0)
    if spec in ARMS:
        return _load_arm(ARMS[spec], ee, **options)
    path = Path(spec)
    if path.suffix == ".urdf":
        if ee is None:
            raise UnknownRobot(f"{path}: a URDF needs the end-effector frame name (--ee FRAME)")
        options["locked"] = _parse_locked(locked)
        return load_urdf(path, ee, **options)
    raise UnknownRobot(f"unknown robot {spec!r}; choose one of cobot7, "
                       f"{', '.join(ARMS)}, or give a .toml or .urdf file")


def _from_factory(factory) -> Robot:
    """The robot a zero-argument callable returns, checked."""
    robot = factory()
    if not isinstance(robot, Robot):
        raise UnknownRobot(f"robot factory {factory!r} returned {type(robot).__name__}, "
                           "not a projik Robot")
    return robot


def _load_robot_file(spec: str, ee, base, locked: dict, q0) -> Robot:
    """:func:`load_robot` of ``cobot7`` or a ``.toml`` robot file."""
    path = bundled_robot_file("cobot7") if spec == "cobot7" else Path(spec)
    if not path.is_file():
        raise UnknownRobot(f"robot file not found: {path}")
    if base is not None or locked:
        raise ProjikError("--base and --lock apply to URDF robots; a robot file is "
                          "already one chain")
    robot = Robot.from_toml(path)
    if ee is not None and ee != robot.ee_frame:
        robot = Robot(robot.model, robot.collision_model, robot.visual_model, ee,
                      robot.nominal, robot.name, description=robot.description,
                      urdf=robot.urdf)
    if q0 is not None:
        robot.nominal = check_posture(robot.model, q0, f"robot '{robot.name}'")
    return robot


def _load_arm(entry: ArmEntry, ee, *, base, package_dirs, locked, q0, geometry) -> Robot:
    """:func:`load_robot` of a bundled arm of :data:`ARMS`."""
    path = example_robot_data_dir() / entry.urdf
    lock = {**dict(entry.locked), **_parse_locked(locked)}
    tool = ee if ee is not None else entry.tool
    start = base if base is not None else entry.base
    robot = load_urdf(path, tool, base=start, package_dirs=package_dirs, locked=lock,
                      q0=q0, name=entry.name, geometry=geometry)
    # the entry's posture, unless the chain changed (other frames, a chain joint locked)
    if q0 is None and entry.q0 is not None and ee is None and base is None \
            and len(entry.q0) == robot.dof:
        robot.nominal = check_posture(robot.model, entry.q0, f"robot '{entry.name}'")
    return robot


def cache_folder() -> Path | None:
    """The folder where projik keeps what it computes once for a robot and reads back (the
    single-pose solver's table of stored starts, the self-collision pairs of an arm without
    an SRDF): the variable ``PROJIK_CACHE``, else ``$XDG_CACHE_HOME/projik``, else
    ``~/.cache/projik``; ``None`` (compute every time) when ``PROJIK_CACHE`` is ``off``."""
    value = os.environ.get(CACHE_VARIABLE, "")
    if value.lower() == "off":
        return None
    if value:
        return Path(value)
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "projik"


__all__ = [
    "ARMS",
    "CACHE_VARIABLE",
    "ArmEntry",
    "PreparedURDF",
    "RobotInfo",
    "add_stick_figure",
    "bundled_robot_file",
    "cache_folder",
    "check_posture",
    "default_posture",
    "example_robot_data_dir",
    "list_robots",
    "load_panda",
    "load_robot",
    "load_urdf",
    "package_search_path",
    "prepare_urdf",
    "resolve_mesh",
    "select_chain",
]
