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
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import yourdfpy
from lxml import etree

from .description import RobotDescription, dh_transform

BASE_LINK = "base_link"
_COLORS = {
    "projik_light": (0.82, 0.84, 0.86, 1.0),
    "projik_accent": (0.95, 0.55, 0.15, 1.0),
    "projik_dark": (0.25, 0.27, 0.30, 1.0),
}
_MIN_LENGTH = 1e-9  # [m] below this a segment counts as zero-length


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


def urdf_string(description: RobotDescription) -> str:
    """The URDF XML of a robot description, as written by yourdfpy."""
    urdf = yourdfpy.URDF(robot=build_urdf_model(description), build_scene_graph=False,
                         load_meshes=False)
    tree = urdf.write_xml()  # yourdfpy's writer; pretty-printed so the committed file diffs well
    return etree.tostring(tree, xml_declaration=True, pretty_print=True,
                          encoding="utf-8").decode()


def write_urdf(description: RobotDescription, path: str | Path) -> Path:
    """Write the URDF of ``description`` to ``path`` atomically; returns the path."""
    path = Path(path)
    text = urdf_string(description)
    tmp = path.with_name(path.name + ".tmp")
    try:
        tmp.write_text(text)
        tmp.replace(path)
    except BaseException:
        tmp.unlink(missing_ok=True)  # a failed write leaves nothing behind
        raise
    return path
