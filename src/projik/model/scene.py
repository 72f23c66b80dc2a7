"""The world the robot moves in: a :class:`Scene` of named, fixed objects, read from a file.

A scene file is TOML (``.toml``) or YAML (``.yaml``/``.yml``, when PyYAML is installed). It
holds one list, ``objects``; each object has a ``name`` (unique), a ``shape`` and a pose in
the robot's world frame (its base)::

    [[objects]]
    name = "table"
    shape = "box"
    size = [0.8, 1.2, 0.04]        # full edge lengths x, y, z [m]
    position = [0.55, 0.0, -0.02]  # centre [m]
    rpy = [0.0, 0.0, 0.0]          # roll, pitch, yaw [rad] (or quaternion = [w, x, y, z])

The shapes and their fields: ``box`` (``size``), ``sphere`` (``radius``), ``cylinder`` and
``capsule`` (``radius``, ``length``: along the object's z axis, without the capsule's
caps), ``mesh`` (``file``: STL, OBJ or DAE, relative to the scene file; ``scale``: one
number or three, default 1). ``position`` defaults to the origin and the rotation to none.
A malformed file raises one :class:`~projik.errors.SceneFileError` that names the file,
the object and the field.

Each object gives its coal collision geometry (:meth:`SceneObject.geometry`) and its
placement (:meth:`SceneObject.placement`), so that the distances to the robot's collision
geometry are coal's (:mod:`projik.model.collision`).
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass
from pathlib import Path

import coal
import numpy as np
import pinocchio as pin

from ..errors import ProjikError, SceneFileError

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

#: The shapes a scene object can have.
SHAPES = ("box", "sphere", "cylinder", "capsule", "mesh")
#: The size fields of each shape (beyond ``name``, ``shape``, ``position``, the rotation).
SHAPE_FIELDS = {"box": ("size",), "sphere": ("radius",), "cylinder": ("radius", "length"),
                "capsule": ("radius", "length"), "mesh": ("file", "scale")}
_POSE_FIELDS = ("name", "shape", "position", "rpy", "quaternion", "color")


@dataclass(frozen=True)
class SceneObject:
    """One fixed object of the world.

    Attributes:
        name: Its name (unique in the scene).
        shape: One of :data:`SHAPES`.
        size: ``box``: full edge lengths (x, y, z) [m]; ``sphere``: (radius,) [m];
            ``cylinder``, ``capsule``: (radius, length) [m]; ``mesh``: the scale (x, y, z).
        position: Centre (origin of the object's frame) in the world [m].
        quaternion: Its orientation (w, x, y, z), unit.
        mesh: The mesh file (``mesh`` only), else ``None``.
        color: RGBA in [0, 1] for the viewer.
    """

    name: str
    shape: str
    size: tuple[float, ...]
    position: tuple[float, float, float] = (0.0, 0.0, 0.0)
    quaternion: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0)
    mesh: str | None = None
    color: tuple[float, float, float, float] = (0.6, 0.45, 0.3, 0.6)

    def placement(self) -> pin.SE3:
        """The object's frame in the world (rotation, position [m])."""
        w, x, y, z = self.quaternion
        rotation = pin.Quaternion(w, x, y, z).normalized().matrix()
        return pin.SE3(rotation, np.asarray(self.position, float))

    def geometry(self) -> coal.CollisionGeometry:
        """The coal shape of the object, in its own frame (a mesh is read by coal's
        :class:`coal.MeshLoader`)."""
        if self.shape == "box":
            return coal.Box(*map(float, self.size))
        if self.shape == "sphere":
            return coal.Sphere(float(self.size[0]))
        if self.shape == "cylinder":
            return coal.Cylinder(float(self.size[0]), float(self.size[1]))
        if self.shape == "capsule":
            return coal.Capsule(float(self.size[0]), float(self.size[1]))
        return coal.MeshLoader().load(str(self.mesh), np.asarray(self.size, float))

    def geometry_object(self) -> pin.GeometryObject:
        """The object as a Pinocchio geometry fixed to the world (joint 0), named after it."""
        obj = pin.GeometryObject(self.name, 0, 0, self.placement(), self.geometry())
        obj.meshColor = np.asarray(self.color, float)
        if self.mesh is not None:
            obj.meshPath = str(self.mesh)
            obj.meshScale = np.asarray(self.size, float)
        return obj


@dataclass(frozen=True)
class Scene:
    """The fixed objects of the world, in the robot's world (base) frame.

    Attributes:
        objects: The :class:`SceneObject` s, in file order.
        path: The file it was read from (``None`` when built in Python).
    """

    objects: tuple[SceneObject, ...] = ()
    path: str | None = None

    def __post_init__(self):
        names = [o.name for o in self.objects]
        twice = sorted({n for n in names if names.count(n) > 1})
        if twice:
            raise ProjikError(f"scene object names must be unique: {', '.join(twice)}")

    def __len__(self) -> int:
        return len(self.objects)

    def __getitem__(self, name: str) -> SceneObject:
        for obj in self.objects:
            if obj.name == name:
                return obj
        raise KeyError(name)

    @property
    def names(self) -> list[str]:
        """The object names, in order."""
        return [o.name for o in self.objects]

    def plus_spheres(self, spheres) -> Scene:
        """This scene and obstacle spheres (anything with ``centre`` [m] and ``radius``
        [m], e.g. ``--obstacle``'s), named ``obstacle_0``, ``obstacle_1`` ..."""
        extra = tuple(SceneObject(f"obstacle_{k}", "sphere", (float(s.radius),),
                                  tuple(float(c) for c in s.centre))
                      for k, s in enumerate(spheres))
        return Scene(self.objects + extra, self.path)


def load_scene(path) -> Scene:
    """Read a scene file (TOML, or YAML when PyYAML is installed); see the module docstring.

    Raises:
        SceneFileError: a missing or unreadable file, a syntax error, an unknown or missing
            field, a value of the wrong type or out of its domain (the message names the
            file, the object and the field).
    """
    path = Path(path)
    data = _read(path)
    if not isinstance(data, dict):
        raise SceneFileError(path, "objects", "the file must hold a table with a list "
                                              "'objects'")
    unknown = sorted(set(data) - {"objects"})
    if unknown:
        raise SceneFileError(path, unknown[0], "unknown top-level field (the file holds one "
                                               "list, 'objects')")
    items = data.get("objects")
    if not isinstance(items, list) or not items:
        raise SceneFileError(path, "objects", "expected a non-empty list of objects "
                                              "([[objects]] tables)")
    objects, seen = [], set()
    for k, item in enumerate(items):
        obj = _object(path, k, item)
        if obj.name in seen:
            raise SceneFileError(path, "name", "used by an earlier object", obj.name)
        seen.add(obj.name)
        objects.append(obj)
    return Scene(tuple(objects), str(path))


def _read(path: Path):
    """The parsed file (a dict for a well-formed file)."""
    suffix = path.suffix.lower()
    if suffix not in (".toml", ".yaml", ".yml"):
        raise SceneFileError(path, "file", "a scene file is .toml, .yaml or .yml")
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise SceneFileError(path, "file", f"cannot be read: {exc}") from None
    if suffix == ".toml":
        try:
            return tomllib.loads(text)
        except tomllib.TOMLDecodeError as exc:
            raise SceneFileError(path, "file", f"not valid TOML: {exc}") from None
    try:
        import yaml  # optional dependency: only for YAML scene files
    except ImportError:
        raise SceneFileError(path, "file", "reading YAML needs PyYAML; use TOML") from None
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise SceneFileError(path, "file", f"not valid YAML: {exc}") from None


def _object(path: Path, k: int, item) -> SceneObject:
    """Object ``k`` (0-based) of the file, checked."""
    label = f"#{k + 1}"
    if not isinstance(item, dict):
        raise SceneFileError(path, "objects", "expected a table of fields", label)
    name = item.get("name")
    if not isinstance(name, str) or not name.strip():
        raise SceneFileError(path, "name", "missing or not a non-empty string", label)
    shape = item.get("shape")
    if shape not in SHAPES:
        raise SceneFileError(path, "shape", f"expected one of {', '.join(SHAPES)}, got "
                                            f"{shape!r}", name)
    allowed = _POSE_FIELDS + SHAPE_FIELDS[shape]
    unknown = sorted(set(item) - set(allowed))
    if unknown:
        raise SceneFileError(path, unknown[0], f"unknown field for a {shape} (fields: "
                                               f"{', '.join(allowed)})", name)
    position = _vector(path, name, item, "position", 3, default=(0.0, 0.0, 0.0))
    quaternion = _rotation(path, name, item)
    color = _vector(path, name, item, "color", 4, default=(0.6, 0.45, 0.3, 0.6))
    if not all(0.0 <= c <= 1.0 for c in color):
        raise SceneFileError(path, "color", "RGBA values must be in [0, 1]", name)
    size, mesh = _size(path, name, shape, item)
    return SceneObject(name, shape, size, position, quaternion, mesh, color)


def _number(path, name, field, value) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) \
            or not math.isfinite(value):
        raise SceneFileError(path, field, f"expected a finite number, got {value!r}", name)
    return float(value)


def _positive(path, name, item, field) -> float:
    if field not in item:
        raise SceneFileError(path, field, "missing", name)
    value = _number(path, name, field, item[field])
    if value <= 0.0:
        raise SceneFileError(path, field, f"must be positive [m], got {value:g}", name)
    return value


def _vector(path, name, item, field, n, default=None) -> tuple[float, ...]:
    if field not in item:
        if default is None:
            raise SceneFileError(path, field, "missing", name)
        return tuple(default)
    value = item[field]
    if not isinstance(value, list) or len(value) != n:
        raise SceneFileError(path, field, f"expected a list of {n} numbers, got {value!r}",
                             name)
    return tuple(_number(path, name, field, v) for v in value)


def _rotation(path, name, item) -> tuple[float, float, float, float]:
    """The orientation as a unit quaternion (w, x, y, z), from ``rpy`` [rad] or
    ``quaternion``."""
    if "rpy" in item and "quaternion" in item:
        raise SceneFileError(path, "quaternion", "give rpy or quaternion, not both", name)
    if "quaternion" in item:
        w, x, y, z = _vector(path, name, item, "quaternion", 4)
        norm = math.sqrt(w * w + x * x + y * y + z * z)
        if abs(norm - 1.0) > 1e-6:
            raise SceneFileError(path, "quaternion", f"must be a unit quaternion [w, x, y, "
                                                     f"z], its norm is {norm:.6g}", name)
        return (w / norm, x / norm, y / norm, z / norm)
    roll, pitch, yaw = _vector(path, name, item, "rpy", 3, default=(0.0, 0.0, 0.0))
    q = pin.Quaternion(pin.rpy.rpyToMatrix(roll, pitch, yaw))
    return (float(q.w), float(q.x), float(q.y), float(q.z))


def _size(path, name, shape, item) -> tuple[tuple[float, ...], str | None]:
    """The shape's size fields, and the mesh file of a mesh."""
    if shape == "box":
        size = _vector(path, name, item, "size", 3)
        if min(size) <= 0.0:
            raise SceneFileError(path, "size", f"edge lengths must be positive [m], got "
                                               f"{list(size)}", name)
        return size, None
    if shape == "sphere":
        return (_positive(path, name, item, "radius"),), None
    if shape in ("cylinder", "capsule"):
        return (_positive(path, name, item, "radius"),
                _positive(path, name, item, "length")), None
    file = item.get("file")
    if not isinstance(file, str) or not file:
        raise SceneFileError(path, "file", "missing or not a file name", name)
    mesh = (path.parent / file).resolve()
    if mesh.suffix.lower() not in (".stl", ".obj", ".dae"):
        raise SceneFileError(path, "file", f"a mesh is .stl, .obj or .dae, got {file!r}", name)
    if not mesh.is_file():
        raise SceneFileError(path, "file", f"mesh not found: {mesh}", name)
    scale = item.get("scale", 1.0)
    if isinstance(scale, list):
        scale = _vector(path, name, item, "scale", 3)
    else:
        scale = (_number(path, name, "scale", scale),) * 3
    if min(scale) <= 0.0:
        raise SceneFileError(path, "scale", "must be positive", name)
    return scale, str(mesh)


__all__ = ["SHAPES", "SHAPE_FIELDS", "Scene", "SceneObject", "load_scene"]
