"""DH table -> URDF, built with yourdfpy's model classes and written by its XML writer.

Frames. In the ``standard`` convention joint *i* rotates about :math:`z_{i-1}`, so the link
it moves has its URDF frame at DH frame *i-1* turned by :math:`q_i`, and the next joint's
fixed origin is :math:`R_z(\\theta^0_i) T_z(d_i) T_x(a_i) R_x(\\alpha_i)`. In the ``modified``
convention the joint origin is :math:`R_x(\\alpha_{i-1}) T_x(a_{i-1}) T_z(d_i) R_z(\\theta^0_i)`
and each link frame *is* DH frame *i*. Either way a fixed joint places the end-effector
link ``ee_frame`` so that its world placement is the DH product :math:`A_1 \\cdots A_n` (eq. 2).

Bodies. Each link is a uniform solid cylinder along the segment between its joint and the
next joint (or the end effector), with the row's mass and radius (a solid sphere when that
segment has zero length); visual and collision geometry are that cylinder plus a sphere
at the joint, so Meshcat can draw the arm and coal can compute distances.

Compiled files. Every URDF this module writes starts with a comment that holds the digest
of what it was compiled from (:func:`description_digest`: the DH table and this module's own
source). :func:`compiled_urdf` reads a URDF file beside the robot file instead of compiling
again when that digest matches, so loading the bundled ``cobot7`` does not import yourdfpy
(and trimesh, about 1.5 s) at all; yourdfpy is imported only when a model must be compiled.
"""

from __future__ import annotations

import hashlib
import re
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from .description import RobotDescription, dh_transform

if TYPE_CHECKING:  # yourdfpy pulls in trimesh (about 1.5 s): imported only to compile
    import yourdfpy

BASE_LINK = "base_link"
_COLORS = {
    "projik_light": (0.82, 0.84, 0.86, 1.0),
    "projik_accent": (0.95, 0.55, 0.15, 1.0),
    "projik_dark": (0.25, 0.27, 0.30, 1.0),
}
_MIN_LENGTH = 1e-9  # [m] below this a segment counts as zero-length
#: First comment of every compiled URDF; ``{digest}`` is :func:`description_digest`.
STAMP = "<!-- compiled by projik.model.urdf from the DH table of '{name}'; digest {digest} -->"
_STAMP = re.compile(r"<!-- compiled by projik\.(?:model\.)?urdf from the DH table of '[^']*'; "
                    r"digest (?P<digest>[0-9a-f]{64}) -->")


def link_name(index: int, description: RobotDescription) -> str:
    """URDF name of the link moved by joint ``index`` (1-based); 0 is the base."""
    return BASE_LINK if index == 0 else f"{description.joints[index - 1].name}_link"


def joint_origins(description: RobotDescription) -> list[np.ndarray]:
    """Fixed origins (4x4) of joints 1..n and of the end-effector joint, in their parent link."""
    rows = description.joints
    if description.convention == "standard":
        fixed = [dh_transform(j.d, j.a, j.alpha, j.theta_offset, "standard") for j in rows]
        return [np.eye(4), *fixed]
    # modified: Rx(alpha) Tx(a) Tz(d) Rz(offset) == Rx(alpha) Tx(a) Rz(offset) Tz(d)
    fixed = [dh_transform(j.d, j.a, j.alpha, j.theta_offset, "modified") for j in rows]
    return [*fixed, np.eye(4)]


def _rotation_z_to(u: np.ndarray) -> np.ndarray:
    """A rotation matrix taking the z axis onto the unit vector ``u``."""
    z = np.array([0.0, 0.0, 1.0])
    c = float(z @ u)
    if c > 1.0 - 1e-12:
        return np.eye(3)
    if c < -1.0 + 1e-12:
        return np.diag([1.0, -1.0, -1.0])
    axis = np.cross(z, u)
    s = np.linalg.norm(axis)
    k = axis / s
    K = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + s * K + (1.0 - c) * (K @ K)


def _pose(rotation: np.ndarray, translation) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = rotation
    T[:3, 3] = translation
    return T


def cylinder_inertia(mass: float, radius: float, length: float) -> np.ndarray:
    """Inertia of a solid cylinder about its centre, axis along z [kg m^2]."""
    side = mass * (3.0 * radius**2 + length**2) / 12.0
    return np.diag([side, side, 0.5 * mass * radius**2])


def _link(name: str, segment: np.ndarray, radius: float, mass: float | None,
          material: yourdfpy.Material, joint_material: yourdfpy.Material) -> yourdfpy.Link:
    import yourdfpy

    length = float(np.linalg.norm(segment))
    visuals, collisions = [], []
    sphere = yourdfpy.Geometry(sphere=yourdfpy.Sphere(radius=1.15 * radius))
    visuals.append(yourdfpy.Visual(name=f"{name}_joint", origin=np.eye(4), geometry=sphere,
                                   material=joint_material))
    collisions.append(yourdfpy.Collision(name=f"{name}_joint", origin=np.eye(4),
                                         geometry=sphere))
    if length > _MIN_LENGTH:
        R = _rotation_z_to(segment / length)
        origin = _pose(R, segment / 2.0)
        cyl = yourdfpy.Geometry(cylinder=yourdfpy.Cylinder(radius=radius, length=length))
        visuals.append(yourdfpy.Visual(name=f"{name}_body", origin=origin, geometry=cyl,
                                       material=material))
        collisions.append(yourdfpy.Collision(name=f"{name}_body", origin=origin, geometry=cyl))
        inertia = R @ cylinder_inertia(mass or 0.0, radius, length) @ R.T
        com = segment / 2.0
    else:
        inertia = np.eye(3) * 0.4 * (mass or 0.0) * radius**2
        com = np.zeros(3)
    inertial = None
    if mass is not None:
        inertial = yourdfpy.Inertial(origin=_pose(np.eye(3), com), mass=mass, inertia=inertia)
    return yourdfpy.Link(name=name, inertial=inertial, visuals=visuals, collisions=collisions)


def build_urdf_model(description: RobotDescription) -> yourdfpy.Robot:
    """Compile a robot description into yourdfpy's URDF model (not yet written)."""
    import yourdfpy

    materials = {name: yourdfpy.Material(name=name, color=yourdfpy.Color(rgba=np.array(rgba)))
                 for name, rgba in _COLORS.items()}
    origins = joint_origins(description)
    rows = description.joints
    n = len(rows)
    links, joints = [], []
    for k in range(n + 1):
        segment = origins[k][:3, 3]
        radius = rows[max(k - 1, 0)].radius
        mass = rows[k - 1].mass if k > 0 else None
        body = materials["projik_accent" if k % 2 else "projik_light"]
        links.append(_link(link_name(k, description), segment, radius, mass, body,
                           materials["projik_dark"]))
    for i, row in enumerate(rows, start=1):
        joints.append(yourdfpy.Joint(
            name=row.name, type="revolute", parent=link_name(i - 1, description),
            child=link_name(i, description), origin=origins[i - 1],
            axis=np.array([0.0, 0.0, 1.0]),
            limit=yourdfpy.Limit(effort=row.effort, velocity=row.velocity, lower=row.lower,
                                 upper=row.upper)))
    ee_radius = 0.5 * rows[-1].radius
    ee_sphere = yourdfpy.Geometry(sphere=yourdfpy.Sphere(radius=ee_radius))
    links.append(yourdfpy.Link(
        name=description.ee_frame,
        visuals=[yourdfpy.Visual(name=f"{description.ee_frame}_tip", origin=np.eye(4),
                                 geometry=ee_sphere, material=materials["projik_dark"])],
        collisions=[yourdfpy.Collision(name=f"{description.ee_frame}_tip", origin=np.eye(4),
                                       geometry=ee_sphere)]))
    joints.append(yourdfpy.Joint(name=f"{description.ee_frame}_fixed", type="fixed",
                                 parent=link_name(n, description), child=description.ee_frame,
                                 origin=origins[n]))
    return yourdfpy.Robot(name=description.name, links=links, joints=joints,
                          materials=list(materials.values()))


def description_digest(description: RobotDescription) -> str:
    """SHA-256 (hex) of what a compiled URDF depends on: the DH table and this compiler.

    Covers every field of the description but its ``source`` path (a copy of a robot file
    compiles to the same URDF), and the source code of this module, so that a change of
    the compiler makes every file it wrote before out of date.
    """
    fields = (description.name, description.convention, description.ee_frame,
              description.nominal, description.joints)
    digest = hashlib.sha256(repr(fields).encode())
    digest.update(Path(__file__).read_bytes())
    return digest.hexdigest()


def urdf_string(description: RobotDescription) -> str:
    """The URDF XML of a robot description, as written by yourdfpy, with its digest stamp."""
    import yourdfpy
    from lxml import etree

    urdf = yourdfpy.URDF(robot=build_urdf_model(description), build_scene_graph=False,
                         load_meshes=False)
    tree = urdf.write_xml()  # yourdfpy's writer; pretty-printed so the committed file diffs well
    stamp = STAMP.format(name=description.name, digest=description_digest(description))
    tree.getroot().addprevious(etree.Comment(stamp[4:-3]))
    return etree.tostring(tree, xml_declaration=True, pretty_print=True,
                          encoding="utf-8").decode()


def stamped_digest(text: str) -> str | None:
    """The digest in the stamp of a URDF written by this module (``None`` without one)."""
    match = _STAMP.search(text, 0, 1000)
    return match["digest"] if match else None


def compiled_urdf(description: RobotDescription, urdf_file: str | Path | None = None) -> str:
    """The URDF of ``description``: read from a file compiled from it, or compiled now.

    Args:
        description: The DH table.
        urdf_file: A URDF that may hold the compiled table; by default the ``.urdf`` beside
            the robot file the description was read from. It is used only when its stamp
            holds :func:`description_digest` of ``description``; otherwise (no file, another
            or an older table, an older compiler) the table is compiled in memory.

    Returns:
        The URDF XML, the same text :func:`urdf_string` returns.
    """
    if urdf_file is None and description.source != "<string>":
        urdf_file = Path(description.source).with_suffix(".urdf")
    if urdf_file is not None:
        try:
            text = Path(urdf_file).read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError):
            text = ""
        if text and stamped_digest(text) == description_digest(description):
            return text
    return urdf_string(description)


def write_urdf(description: RobotDescription, path: str | Path) -> Path:
    """Write the URDF of ``description`` to ``path`` atomically; returns the path."""
    path = Path(path)
    text = urdf_string(description)
    tmp = path.with_name(path.name + ".tmp")
    try:
        tmp.write_text(text, encoding="utf-8")
        tmp.replace(path)
    except BaseException:
        tmp.unlink(missing_ok=True)  # a failed write leaves nothing behind
        raise
    return path
