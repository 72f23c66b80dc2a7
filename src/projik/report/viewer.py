"""Meshcat views of a run: a self-contained offline animation page and a live viewer.

- :func:`write_animation_html` writes a page that plays the run in 3-D with no server and no
  network: meshcat's viewer script (shipped with the ``meshcat`` package) is inlined, and so
  is every scene command, packed in meshcat's wire format (three.js JSON objects in msgpack)
  by this module itself: the robot's visual geometry (primitives for ``cobot7``, the mesh
  files of the Panda with their textures), the desired path, the end-effector trace, the
  obstacle spheres, the camera, and one animation clip per moving body. Writing it starts no
  process and imports neither meshcat nor Pinocchio's visualizer (which pulls trimesh), so
  it takes a fraction of a second. The page plays the run in real time, looping;
  ``page.html#t=2.5`` shows it paused at ``t = 2.5 s`` instead.
- :class:`LiveViewer` plays a run in a browser connected to a Meshcat server (Pinocchio's
  :class:`~pinocchio.visualize.MeshcatVisualizer` on a subprocess of
  :class:`meshcat.Visualizer`), in real time scaled by a speed factor. It draws the same
  scene with the same commands. Its server is stopped by :meth:`LiveViewer.close`, so
  nothing is left running.
"""

from __future__ import annotations

import base64
import contextlib
import functools
import importlib.util
import io
import itertools
import math
import mimetypes
import os
import re
import socket
import struct
import subprocess
import time
import warnings
from collections.abc import Iterable
from pathlib import Path
from typing import TYPE_CHECKING, Any

import coal
import numpy as np
import pinocchio as pin
import umsgpack

from ..errors import ProjikError
from ..model.robot import Robot
from ..solve.objectives import Sphere
from ..solve.tracking import TrackingResult

if TYPE_CHECKING:  # imported by the live viewer only: meshcat and Pinocchio's visualizer
    import meshcat  # pulls zmq, tornado and IPython
    from pinocchio.visualize import MeshcatVisualizer

#: Meshcat node of the robot (Pinocchio's default root name) and of projik's own drawings.
ROBOT_NODE = "pinocchio"
SCENE_NODE = "projik"
PATH_COLOUR = 0x2CA02C      # desired path: green
TRACE_COLOUR = 0xD62728     # end-effector trace: red
OBSTACLE_COLOUR = 0x9467BD  # obstacles: purple, half transparent
#: Radii of the tubes drawn along the desired path (wide, see-through) and the end-effector
#: trace (thin, opaque, inside it while the error is small) [m].
PATH_RADIUS = 0.007
TRACE_RADIUS = 0.003
#: Vertical field of view of meshcat's default perspective camera [deg].
CAMERA_FOV_DEG = 75.0
#: Direction from the scene centre to the camera, in the world (front, right, above).
CAMERA_DIRECTION = (1.0, -0.65, 0.55)
#: Most points of a drawn polyline (a long trace is thinned evenly, keeping both ends).
POLYLINE_POINTS = 400
#: Highest rate at which :meth:`LiveViewer.play` updates the browser [Hz].
LIVE_FPS = 40.0
#: Segments around a drawn sphere and cylinder (meshcat's own choice for spheres).
_SPHERE_SEGMENTS = 20
_CYLINDER_SEGMENTS = 32

# Runs one scene command (base64 of its msgpack bytes) as the page is parsed, in order.
_LOADER_SCRIPT = """<script>
function projikCommand(b64) {
    var text = atob(b64), bytes = new Uint8Array(text.length);
    for (var i = 0; i < text.length; i++) { bytes[i] = text.charCodeAt(i); }
    viewer.handle_command_bytearray(bytes);
}
</script>"""

# ``page.html#t=2.5``: pause the animation at t = 2.5 s (after all commands have run).
_CONTROL_SCRIPT = """<script>
(function () {
    var match = /[#&]t=([-+0-9.eE]+)/.exec(window.location.hash);
    if (match === null || viewer.animator.actions.length === 0) { return; }
    var t = parseFloat(match[1]);
    viewer.animator.pause();
    viewer.animator.seek(t);
    viewer.animator.display_progress(t);
})();
</script>"""

_PAGE = """<!DOCTYPE html>
<html>
<head>
<meta charset="utf-8">
<title>{title}</title>
<style>
body {{ margin: 0; }}
#meshcat-pane {{ width: 100vw; height: 100vh; overflow: hidden; }}
</style>
</head>
<body>
<div id="meshcat-pane"></div>
<script>
{viewer_js}
</script>
<script>
var viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));
</script>
{loader}
<script>
{commands}
</script>
{control}
</body>
</html>
"""


# ------------------------------------------------------------- meshcat's wire format
def _column_major(matrix: np.ndarray) -> list[float]:
    """A 4x4 matrix as three.js reads it (``Matrix4.fromArray``: column by column)."""
    return np.asarray(matrix, float).T.ravel().tolist()


class _Ids:
    """Deterministic identifiers for the three.js objects of one page (the page is
    reproducible byte for byte)."""

    def __init__(self) -> None:
        self._count = itertools.count()

    def __call__(self) -> str:
        return f"projik-{next(self._count):06d}"


def _material(ids: _Ids, colour: int, opacity: float = 1.0) -> dict:
    return {"uuid": ids(), "type": "MeshPhongMaterial", "color": int(colour), "side": 2,
            "transparent": bool(opacity < 1.0), "opacity": float(opacity)}


def _mesh(ids: _Ids, geometry: dict, material: dict, matrix=None) -> dict:
    """A three.js scene-object JSON: one mesh of ``geometry`` and ``material``."""
    return {"metadata": {"version": 4.5, "type": "Object"},
            "geometries": [geometry], "materials": [material],
            "object": {"uuid": ids(), "type": "Mesh", "geometry": geometry["uuid"],
                       "material": material["uuid"],
                       "matrix": _column_major(np.eye(4) if matrix is None else matrix)}}


def _buffer(array: np.ndarray, dtype, code: int) -> dict:
    """A three.js buffer attribute: ``array`` rows as items, packed as a msgpack extension
    (meshcat's typed-array codes: 0x16 Uint32Array, 0x17 Float32Array)."""
    a = np.ascontiguousarray(array, dtype=dtype)
    return {"itemSize": a.shape[1] if a.ndim == 2 else 1,
            "type": {np.float32: "Float32Array", np.uint32: "Uint32Array"}[dtype],
            "array": umsgpack.Ext(code, a.tobytes()), "normalized": False}


def _triangles(ids: _Ids, vertices: np.ndarray, faces: np.ndarray) -> dict:
    return {"uuid": ids(), "type": "BufferGeometry",
            "data": {"attributes": {"position": _buffer(vertices, np.float32, 0x17)},
                     "index": _buffer(faces.reshape(-1), np.uint32, 0x16)}}


def _sphere(ids: _Ids, radius: float) -> dict:
    return {"uuid": ids(), "type": "SphereGeometry", "radius": float(radius),
            "widthSegments": _SPHERE_SEGMENTS, "heightSegments": _SPHERE_SEGMENTS}


def _set_object(path: str, obj: dict) -> dict:
    return {"type": "set_object", "path": path, "object": obj}


def _set_transform(path: str, matrix) -> dict:
    return {"type": "set_transform", "path": path, "matrix": _column_major(matrix)}


def _set_property(path: str, name: str, value) -> dict:
    return {"type": "set_property", "path": path, "property": name, "value": value}


def _translation(point) -> np.ndarray:
    T = np.eye(4)
    T[:3, 3] = point
    return T


# --------------------------------------------------------------------- robot geometry
#: three.js cylinders stand on the y axis, coal's on z: turn them by +90 deg about x.
_Y_TO_Z = np.array([[1.0, 0, 0, 0], [0, 0, -1.0, 0], [0, 1.0, 0, 0], [0, 0, 0, 1.0]])


def _colour(rgba) -> int:
    r, g, b = (min(max(int(float(c) * 255), 0), 255) for c in rgba[:3])
    return (r << 16) | (g << 8) | b


def _lathe(profile: np.ndarray, sides: int = _CYLINDER_SEGMENTS) -> tuple[np.ndarray,
                                                                              np.ndarray]:
    """Vertices and faces of the surface swept by ``profile`` (rows ``(r, z)``) about z."""
    angles = 2.0 * np.pi * np.arange(sides) / sides
    r, z = profile[:, :1], profile[:, 1:]
    vertices = np.stack([r * np.cos(angles), r * np.sin(angles),
                         np.broadcast_to(z, (len(profile), sides))], axis=-1).reshape(-1, 3)
    k, j = np.meshgrid(np.arange(len(profile) - 1), np.arange(sides), indexing="ij")
    a, b = k * sides + j, k * sides + (j + 1) % sides
    faces = np.concatenate([np.stack([a, b, a + sides], -1), np.stack([b, b + sides, a + sides],
                                                                        -1)]).reshape(-1, 3)
    return vertices, faces


def _capsule_profile(half_length: float, radius: float, steps: int = 8) -> np.ndarray:
    """``(r, z)`` from the bottom pole to the top pole of a capsule along z."""
    theta = np.linspace(-0.5 * np.pi, 0.0, steps + 1)
    bottom = np.column_stack([radius * np.cos(theta), -half_length + radius * np.sin(theta)])
    top = np.column_stack([radius * np.cos(-theta[::-1]), half_length
                           + radius * np.sin(-theta[::-1])])
    return np.concatenate([bottom, top])


@functools.lru_cache(maxsize=64)
def _file_data_uri(path: str) -> str:
    mime = mimetypes.guess_type(path)[0] or "application/octet-stream"
    return f"data:{mime};base64," + base64.b64encode(Path(path).read_bytes()).decode("ascii")


_IMAGES = re.compile(r"<library_images\b.*?</library_images>", re.DOTALL)
_INIT_FROM = re.compile(r"<init_from>\s*([^<]*?)\s*</init_from>")


@functools.lru_cache(maxsize=64)
def _collada(path: str) -> tuple[str, tuple[tuple[str, str], ...]]:
    """A COLLADA file's text and its textures as data URIs (read once per process)."""
    text = Path(path).read_text(encoding="utf-8", errors="replace")
    resources = []
    for block in _IMAGES.findall(text):
        for ref in _INIT_FROM.findall(block):
            image = Path(ref[7:] if ref.startswith("file://") else ref)
            if not image.is_absolute():
                image = Path(path).parent / image
            if not image.is_file():
                raise ProjikError(f"{path}: texture {ref!r} not found")
            resources.append((ref, _file_data_uri(str(image.resolve()))))
    return text, tuple(resources)


@functools.lru_cache(maxsize=64)
def _file_bytes(path: str) -> bytes:
    return Path(path).read_bytes()


def _geometry_object(ids: _Ids, geometry: pin.GeometryObject) -> dict | None:
    """The three.js object of one Pinocchio geometry (``None`` if it cannot be drawn).

    Primitives (sphere, box, cylinder, cone, capsule) are drawn from their dimensions in
    the geometry's colour; mesh files (``.dae`` with their textures, ``.stl``, ``.obj``) are
    inlined as they are, scaled by ``meshScale`` in the node's transform.
    """
    shape, colour = geometry.geometry, geometry.meshColor
    material = _material(ids, _colour(colour), float(colour[3]))
    if isinstance(shape, coal.Sphere):
        return _mesh(ids, _sphere(ids, shape.radius), material)
    if isinstance(shape, coal.Box):
        w, h, d = (2.0 * np.asarray(shape.halfSide, float)).tolist()
        return _mesh(ids, {"uuid": ids(), "type": "BoxGeometry", "width": w, "height": h,
                           "depth": d}, material)
    if isinstance(shape, coal.Cylinder | coal.Cone):
        top = 0.0 if isinstance(shape, coal.Cone) else float(shape.radius)
        return _mesh(ids, {"uuid": ids(), "type": "CylinderGeometry", "radiusTop": top,
                           "radiusBottom": float(shape.radius),
                           "height": 2.0 * float(shape.halfLength),
                           "radialSegments": _CYLINDER_SEGMENTS}, material, _Y_TO_Z)
    if isinstance(shape, coal.Capsule):
        vertices, faces = _lathe(_capsule_profile(float(shape.halfLength),
                                                  float(shape.radius)))
        return _mesh(ids, _triangles(ids, vertices, faces), material)
    path = geometry.meshPath
    suffix = Path(path).suffix.lower()
    if not (path and Path(path).is_file()) or suffix not in (".dae", ".stl", ".obj"):
        return None
    if suffix == ".dae":  # a COLLADA file carries its own materials and textures
        text, resources = _collada(path)
        return {"metadata": {"version": 4.5, "type": "Object"}, "geometries": [],
                "materials": [],
                "object": {"uuid": ids(), "type": "_meshfile_object", "format": "dae",
                           "data": text, "resources": dict(resources),
                           "matrix": _column_major(np.eye(4))}}
    data: Any = (umsgpack.Ext(0x12, _file_bytes(path)) if suffix == ".stl"
                 else _file_bytes(path).decode("utf-8", errors="replace"))
    return _mesh(ids, {"uuid": ids(), "type": "_meshfile_geometry", "format": suffix[1:],
                       "data": data}, material)


def visual_node(geometry: pin.GeometryObject) -> str:
    """Meshcat path of a visual geometry (the name Pinocchio's visualizer gives it)."""
    return f"/meshcat/{ROBOT_NODE}/visuals/{geometry.name}"


def _placements(robot: Robot, q, data: pin.Data, gdata: pin.GeometryData) -> None:
    pin.forwardKinematics(robot.model, data, np.asarray(q, float))
    pin.updateGeometryPlacements(robot.model, data, robot.visual_model, gdata)


def _node_matrix(placement: pin.SE3, scale) -> np.ndarray:
    T = placement.homogeneous
    T[:3, :3] = T[:3, :3] * np.asarray(scale, float)  # a mesh's scale, in its own axes
    return T


def robot_commands(robot: Robot, q, ids: _Ids | None = None) -> list[dict]:
    """Commands that draw the robot's visual geometry at configuration ``q`` [rad].

    A geometry that cannot be drawn (an unsupported shape or mesh format, a missing mesh
    file) is left out with one warning naming it.
    """
    ids = ids or _Ids()
    data, gdata = robot.model.createData(), robot.visual_model.createData()
    _placements(robot, q, data, gdata)
    commands, skipped = [], []
    for i, geometry in enumerate(robot.visual_model.geometryObjects):
        obj = _geometry_object(ids, geometry)
        if obj is None:
            skipped.append(geometry.name)
            continue
        node = visual_node(geometry)
        commands.append(_set_object(node, obj))
        commands.append(_set_transform(node, _node_matrix(gdata.oMg[i], geometry.meshScale)))
    if skipped:
        warnings.warn(f"robot '{robot.name}': cannot draw the visual geometry "
                      f"{', '.join(skipped)} (supported: sphere, box, cylinder, cone, capsule, "
                      ".dae, .stl, .obj)", UserWarning, stacklevel=2)
    return commands


# ----------------------------------------------------------------------------- scene
def _tube(ids: _Ids, points: np.ndarray, radius: float, sides: int = 8) -> dict:
    """A closed-ring tube of ``radius`` [m] along a polyline (WebGL lines are 1 px wide).

    Ring frames are parallel-transported along the tangent, so the tube does not twist.
    """
    p = np.asarray(points, float)
    tangents = np.gradient(p, axis=0)
    tangents /= np.maximum(np.linalg.norm(tangents, axis=1, keepdims=True), 1e-12)
    helper = np.array([0.0, 0.0, 1.0]) if abs(tangents[0, 2]) < 0.9 else np.array([1.0, 0, 0])
    normal = np.cross(tangents[0], helper)
    normal /= np.linalg.norm(normal)
    normals = np.empty_like(p)
    for k, tangent in enumerate(tangents):
        normal = normal - (normal @ tangent) * tangent
        normal /= max(np.linalg.norm(normal), 1e-12)
        normals[k] = normal
    binormals = np.cross(tangents, normals)
    angles = 2.0 * np.pi * np.arange(sides) / sides
    vertices = (p[:, None, :] + radius * (np.cos(angles)[None, :, None] * normals[:, None, :]
                                          + np.sin(angles)[None, :, None]
                                          * binormals[:, None, :])).reshape(-1, 3)
    k, j = np.meshgrid(np.arange(len(p) - 1), np.arange(sides), indexing="ij")
    a, b = k * sides + j, k * sides + (j + 1) % sides
    faces = np.stack([np.stack([a, b, a + sides], -1), np.stack([b, b + sides, a + sides], -1)],
                     axis=2).reshape(-1, 3)
    return _triangles(ids, vertices, faces)


def _finite_rows(points) -> np.ndarray:
    p = np.asarray(points if points is not None else np.empty((0, 3)), float).reshape(-1, 3)
    return p[np.all(np.isfinite(p), axis=1)]


def _polyline(ids: _Ids, node: str, points, colour: int, radius: float,
              opacity: float = 1.0) -> list[dict]:
    points = _finite_rows(points)
    if len(points) > POLYLINE_POINTS:
        points = points[np.unique(np.linspace(0, len(points) - 1, POLYLINE_POINTS).round()
                                  .astype(int))]
    material = _material(ids, colour, opacity)
    if len(points) >= 2:
        return [_set_object(node, _mesh(ids, _tube(ids, points, radius), material))]
    if len(points) == 1:
        return [_set_object(node, _mesh(ids, _sphere(ids, 2 * radius), material)),
                _set_transform(node, _translation(points[0]))]
    return []


def scene_commands(trajectory_points=None, trace=None, obstacles=(),
                   ids: _Ids | None = None) -> list[dict]:
    """Commands that draw the desired path (green), the end-effector trace (red), the
    obstacle spheres and the scene objects (:class:`~projik.model.scene.SceneObject`, in
    ``obstacles`` too) under ``/meshcat/projik``, replacing what was drawn there before."""
    ids = ids or _Ids()
    root = f"/meshcat/{SCENE_NODE}"
    commands = [{"type": "delete", "path": root}]
    commands += _polyline(ids, f"{root}/desired_path", trajectory_points, PATH_COLOUR,
                          PATH_RADIUS, 0.4)
    commands += _polyline(ids, f"{root}/ee_trace", trace, TRACE_COLOUR, TRACE_RADIUS)
    for k, sphere in enumerate(obstacles):
        if hasattr(sphere, "geometry_object"):  # a scene object: drawn as its shape
            commands += _scene_object(ids, f"{root}/scene/{sphere.name}", sphere)
            continue
        node = f"{root}/obstacle_{k}"
        commands.append(_set_object(node, _mesh(ids, _sphere(ids, float(sphere.radius)),
                                                _material(ids, OBSTACLE_COLOUR, 0.5))))
        commands.append(_set_transform(node, _translation(np.asarray(sphere.centre, float))))
    return commands


def _scene_object(ids: _Ids, node: str, item) -> list[dict]:
    """The commands that draw one :class:`~projik.model.scene.SceneObject` at its pose."""
    geometry = item.geometry_object()
    obj = _geometry_object(ids, geometry)
    if obj is None:
        return []
    return [_set_object(node, obj),
            _set_transform(node, _node_matrix(geometry.placement, geometry.meshScale))]


def scene_bounds(robot, configurations, extra_points=(), obstacles=()
                 ) -> tuple[np.ndarray, float]:
    """Centre [m] and radius [m] of a sphere around the joint origins at ``configurations``,
    the ``extra_points`` and the ``obstacles`` (plus 6 cm for the link radii).

    ``robot`` is anything with a Pinocchio ``model`` (a :class:`~projik.model.robot.Robot`)."""
    model = robot.model
    data = model.createData()
    points = [np.zeros((1, 3))]
    for q in configurations:
        pin.forwardKinematics(model, data, np.asarray(q, float))
        points.append(np.array([M.translation for M in data.oMi]))
    points.append(_finite_rows(extra_points))
    for sphere in obstacles:
        if hasattr(sphere, "geometry_object"):  # a scene object: its bounding sphere
            shape = sphere.geometry()
            shape.computeLocalAABB()
            c, r = np.asarray(sphere.position, float), float(shape.aabb_radius)
        else:
            c, r = np.asarray(sphere.centre, float), float(sphere.radius)
        points.append(c + r * np.vstack((np.eye(3), -np.eye(3))))
    p = np.concatenate(points)
    centre = 0.5 * (p.min(axis=0) + p.max(axis=0))
    radius = float(np.max(np.linalg.norm(p - centre, axis=1))) + 0.06
    return centre, radius


def camera_commands(centre, radius: float) -> list[dict]:
    """Commands that aim meshcat's default camera at ``centre`` [m] from far enough to see
    ``radius`` [m].

    This meshcat's orbit controls always look at the world origin, so the scene (robot,
    drawings, grid and axes) is shifted by ``-centre`` and the camera placed at
    ``distance * CAMERA_DIRECTION`` (in the camera's y-up frame: ``(x, z, -y)``).
    """
    shift = _translation(-np.asarray(centre, float))
    commands = [_set_transform(node, shift) for node in ("/meshcat", "/Grid", "/Axes")]
    direction = np.asarray(CAMERA_DIRECTION, float)
    direction /= np.linalg.norm(direction)
    distance = 0.9 * radius / math.sin(math.radians(CAMERA_FOV_DEG) / 2)
    x, y, z = (distance * direction).tolist()
    commands.append(_set_property("/Cameras/default/rotated/<object>", "position",
                                  [x, z, -y]))
    return commands


class _Lowered:
    """A ready command, in the shape ``meshcat``'s window sends (it calls ``lower()``)."""

    __slots__ = ("command",)

    def __init__(self, command: dict):
        self.command = command

    def lower(self) -> dict:
        return self.command


def send_commands(viewer: meshcat.Visualizer, commands: Iterable[dict]) -> None:
    """Send commands built by this module to a live meshcat viewer."""
    for command in commands:
        viewer.window.send(_Lowered(command))


def draw_scene(viewer: meshcat.Visualizer, trajectory_points=None, trace=None,
               obstacles=()) -> None:
    """Draw :func:`scene_commands` in a live meshcat viewer."""
    send_commands(viewer, scene_commands(trajectory_points, trace, obstacles))


def frame_camera(viewer: meshcat.Visualizer, centre, radius: float) -> None:
    """Aim a live viewer's camera (:func:`camera_commands`)."""
    send_commands(viewer, camera_commands(centre, radius))


# ---------------------------------------------------------------------------- server
def _check_reachable(zmq_url: str, timeout: float = 2.0) -> None:
    """Fail fast on a server that is not there (meshcat would wait for its answer forever)."""
    match = re.fullmatch(r"tcp://([^:/]+):(\d+)", zmq_url)
    if match is None:
        raise ProjikError(f"zmq_url must look like tcp://127.0.0.1:6000, got {zmq_url!r}")
    try:
        socket.create_connection((match[1], int(match[2])), timeout).close()
    except OSError as exc:
        raise ProjikError(f"no Meshcat server at {zmq_url}: {exc}") from None


def _start(robot: Robot, zmq_url: str | None = None) -> MeshcatVisualizer:
    """A MeshcatVisualizer of ``robot`` on a new local server (or on ``zmq_url``)."""
    with warnings.catch_warnings():  # meshcat's server module imports zmq's deprecated ioloop
        warnings.simplefilter("ignore", DeprecationWarning)
        from pinocchio.visualize import MeshcatVisualizer
    if zmq_url is not None:
        _check_reachable(zmq_url)
    viz = MeshcatVisualizer(robot.model, robot.collision_model, robot.visual_model)
    with contextlib.redirect_stdout(io.StringIO()):  # meshcat prints its URL
        try:
            viz.initViewer(open=False, zmq_url=zmq_url)
        except (RuntimeError, OSError) as exc:
            raise ProjikError(f"cannot start the Meshcat server: {exc}") from None
    try:
        viz.loadViewerModel(rootNodeName=ROBOT_NODE)
    except BaseException:
        _stop(viz)
        raise
    return viz


def server_process(viz: MeshcatVisualizer) -> subprocess.Popen | None:
    """The Meshcat server subprocess started for ``viz`` (``None`` for an external one)."""
    return getattr(viz.viewer.window, "server_proc", None)


def _stop(viz: MeshcatVisualizer, timeout: float = 5.0) -> None:
    """Close the zmq connection and end the server process that ``viz`` started."""
    window = viz.viewer.window
    window.zmq_socket.close(linger=0)
    proc = server_process(viz)
    if proc is None:
        return
    if proc.poll() is None:
        proc.terminate()
        try:
            proc.wait(timeout)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout)
    for stream in (proc.stdout, proc.stderr):
        if stream is not None:
            stream.close()


# ------------------------------------------------------------------------- animation
def moving_visual_nodes(source) -> dict[int, str]:
    """Geometry index -> meshcat node name (without ``/meshcat/``) of every visual geometry
    on a moving body of ``source`` (a :class:`~projik.model.robot.Robot` or a visualizer: anything
    with a ``visual_model``)."""
    return {i: visual_node(g).removeprefix("/meshcat/")
            for i, g in enumerate(source.visual_model.geometryObjects) if g.parentJoint != 0}


def sample_indices(t: np.ndarray, max_frames: int, fps: float) -> np.ndarray:
    """Rows of a history to show: at most ``max_frames`` and about ``fps`` per second of
    ``t`` [s], evenly spread in time, always the first and the last row."""
    n = len(t)
    if n == 0:
        return np.zeros(0, dtype=int)
    span = float(t[-1] - t[0]) if n > 1 else 0.0
    frames = max(2, min(int(max_frames), int(math.ceil(span * fps)) + 1, n))
    if n == 1:
        return np.zeros(1, dtype=int)
    wanted = np.linspace(t[0], t[-1], frames)
    return np.unique(np.clip(np.searchsorted(t, wanted), 0, n - 1))


def animation_command(robot: Robot, result: TrackingResult, indices,
                      fps: float = 30.0) -> dict:
    """The ``set_animation`` command of the moving visual geometry at the history rows
    ``indices``: one clip per body node with a position and a quaternion track.

    A key sits at ``t * fps`` frames of a clip running at ``fps``, i.e. at the run's own time
    ``t`` [s], so the animation plays in real time whatever the sampling. Quaternions keep
    their sign from one key to the next, so three.js interpolates the short way round.
    """
    h = result.history
    nodes = moving_visual_nodes(robot)
    rows = np.asarray(indices, dtype=int)
    data, gdata = robot.model.createData(), robot.visual_model.createData()
    ids = list(nodes)
    positions = np.empty((len(rows), len(ids), 3))
    quats = np.empty((len(rows), len(ids), 4))
    for f, k in enumerate(rows):
        _placements(robot, h.q[k], data, gdata)
        for g, i in enumerate(ids):
            M = gdata.oMg[i]
            positions[f, g] = M.translation
            quats[f, g] = pin.Quaternion(M.rotation).coeffs()  # x, y, z, w as three.js wants
    for f in range(1, len(rows)):  # continuous sign along each track
        flip = np.einsum("gi,gi->g", quats[f], quats[f - 1]) < 0
        quats[f, flip] *= -1.0
    times = (h.t[rows] * fps).tolist()
    animations = []
    for g, i in enumerate(ids):
        pos, quat = positions[:, g].tolist(), quats[:, g].tolist()
        animations.append({"path": "/meshcat/" + nodes[i], "clip": {
            "fps": fps, "name": "default", "tracks": [
                {"name": ".position", "type": "vector3",
                 "keys": [{"time": t, "value": v} for t, v in zip(times, pos, strict=True)]},
                {"name": ".quaternion", "type": "quaternion",
                 "keys": [{"time": t, "value": v} for t, v in zip(times, quat, strict=True)]},
            ]}})
    # three.js counts repetitions: looping until paused is infinitely many
    return {"type": "set_animation", "path": "", "animations": animations,
            "options": {"play": True, "repetitions": math.inf}}


@functools.lru_cache(maxsize=1)
def _viewer_script() -> str:
    """meshcat's browser viewer (``main.min.js``), found without importing meshcat."""
    spec = importlib.util.find_spec("meshcat")
    roots = list(spec.submodule_search_locations or []) if spec else []
    for root in roots:
        script = Path(root) / "viewer" / "dist" / "main.min.js"
        if script.is_file():
            return script.read_text(encoding="utf-8")
    raise ProjikError("meshcat's viewer script (meshcat/viewer/dist/main.min.js) is not "
                      "installed; reinstall the meshcat package")


_DOUBLE = struct.Struct(">Bd")


def _pack_into(obj, out: list) -> None:
    """Append the MessagePack bytes of ``obj`` to ``out``, as ``umsgpack.packb`` makes them
    (floats as float64, the shortest integer and length forms); what this does not handle
    itself (numpy scalars, Ext, subclasses ...) it hands to ``umsgpack.packb``."""
    kind = type(obj)
    if kind is float:
        out.append(_DOUBLE.pack(0xCB, obj))
    elif kind is list or kind is tuple:
        n = len(obj)
        out.append(bytes((0x90 | n,)) if n < 16 else
                   b"\xdc" + struct.pack(">H", n) if n < 2**16 else
                   b"\xdd" + struct.pack(">I", n))
        for item in obj:
            _pack_into(item, out)
    elif kind is dict:
        n = len(obj)
        out.append(bytes((0x80 | n,)) if n < 16 else
                   b"\xde" + struct.pack(">H", n) if n < 2**16 else
                   b"\xdf" + struct.pack(">I", n))
        for key, value in obj.items():
            _pack_into(key, out)
            _pack_into(value, out)
    elif kind is str and len(obj) < 32 and obj.isascii():
        out.append(bytes((0xA0 | len(obj),)) + obj.encode())
    elif obj is None or kind is bool:
        out.append(b"\xc0" if obj is None else b"\xc3" if obj else b"\xc2")
    elif kind is int and 0 <= obj < 128:
        out.append(bytes((obj,)))
    else:
        out.append(umsgpack.packb(obj))


def packb(obj) -> bytes:
    """``umsgpack.packb(obj)``, the same bytes, in about half its time on the commands
    of a page (one call per value is what a pure-Python packer costs)."""
    out: list[bytes] = []
    _pack_into(obj, out)
    return b"".join(out)


def page_html(commands: Iterable[dict], title: str = "projik") -> str:
    """A self-contained page that runs meshcat ``commands`` in order as it loads."""
    calls = "\n".join(f'projikCommand("{base64.b64encode(packb(c)).decode()}");'
                       for c in commands)
    safe_title = title.replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;")
    return _PAGE.format(title=safe_title, viewer_js=_viewer_script(), loader=_LOADER_SCRIPT,
                        commands=calls, control=_CONTROL_SCRIPT)


def write_animation_html(robot: Robot, result: TrackingResult, path: str | Path, *,
                         trajectory_points=None, obstacles: list[Sphere] | tuple = (),
                         max_frames: int = 150, fps: float = 30.0) -> Path:
    """Write a self-contained page that animates ``result`` in 3-D (no network needed).

    Args:
        robot: The robot of the run.
        result: The run; its history is sampled down to at most ``max_frames`` frames.
        path: The ``.html`` file to write.
        trajectory_points: Desired path to draw [m], (K, 3).
        obstacles: Obstacle spheres to draw.
        max_frames: Most keyframes to record.
        fps: Keyframes per second of run time (before the ``max_frames`` cap).

    Returns:
        ``path``. Open it in a browser; append ``#t=<seconds>`` to show one instant.
    """
    path = Path(path)
    h = result.history
    if max_frames < 1 or not (math.isfinite(fps) and fps > 0):
        raise ProjikError(f"max_frames must be >= 1 and fps > 0, got {max_frames}, {fps}")
    indices = sample_indices(h.t, max_frames, fps)
    q0 = h.q[0] if len(h) else robot.nominal
    ids = _Ids()
    commands = robot_commands(robot, q0, ids)
    commands += scene_commands(trajectory_points, h.x, obstacles, ids)
    frames = [h.q[k] for k in indices] or [q0]
    commands += camera_commands(*scene_bounds(robot, frames, _finite_rows(trajectory_points),
                                              obstacles))
    if len(indices) >= 2:
        commands.append(animation_command(robot, result, indices, fps))
    html = page_html(commands, title=f"projik: {robot.name}")
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    try:
        tmp.write_text(html, encoding="utf-8")
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return path


# ------------------------------------------------------------------------------ live
class LiveViewer:
    """A Meshcat viewer to watch runs live in a browser.

    Starts a Meshcat server on free local ports (or connects to the one at ``zmq_url``)
    and loads the robot. Open :attr:`url` in a browser, then :meth:`play` a run.
    Use as a context manager, or call :meth:`close`, to shut the server down.

    Args:
        robot: The robot to show.
        zmq_url: A running Meshcat server's zmq address (``tcp://127.0.0.1:6000``); by
            default a new server is started (and stopped by :meth:`close`).
    """

    def __init__(self, robot: Robot, zmq_url: str | None = None):
        self.robot = robot
        self.viz = _start(robot, zmq_url)
        self._closed = False
        try:
            self.viz.display(robot.nominal)
            frame_camera(self.viz.viewer, *scene_bounds(robot, [robot.nominal]))
        except BaseException:
            self.close()
            raise

    @property
    def url(self) -> str:
        """Web address of the viewer (``http://127.0.0.1:<port>/static/``)."""
        return self.viz.viewer.url()

    @property
    def zmq_url(self) -> str:
        return self.viz.viewer.window.zmq_url

    @property
    def server_process(self) -> subprocess.Popen | None:
        """The server subprocess this viewer started (``None`` for an external server)."""
        return server_process(self.viz)

    def display(self, q) -> None:
        """Show the robot at configuration ``q`` [rad]."""
        self.viz.display(np.asarray(q, float))

    def play(self, result: TrackingResult, speed: float = 1.0, trajectory_points=None,
             obstacles: list[Sphere] | tuple = ()) -> None:
        """Play ``result`` in real time scaled by ``speed`` (2 = twice as fast).

        Draws the desired path, the end-effector trace and the obstacles, then shows the
        robot at most :data:`LIVE_FPS` times a second, skipping history rows in between.
        """
        if self._closed:
            raise ProjikError("the live viewer is closed")
        if not (math.isfinite(speed) and speed > 0):
            raise ProjikError(f"speed must be a positive number, got {speed!r}")
        h = result.history
        draw_scene(self.viz.viewer, trajectory_points, h.x, obstacles)
        frames = [h.q[k] for k in sample_indices(h.t, 50, 10.0)] or [self.robot.nominal]
        frame_camera(self.viz.viewer, *scene_bounds(self.robot, frames,
                                                    _finite_rows(trajectory_points), obstacles))
        if len(h) == 0:
            return
        start = time.perf_counter()
        while True:  # show the row of the current run time, then wait for the next frame
            run_time = h.t[0] + speed * (time.perf_counter() - start)
            k = int(np.searchsorted(h.t, run_time, side="right")) - 1
            k = min(max(k, 0), len(h) - 1)
            self.viz.display(h.q[k])
            if k == len(h) - 1:
                break
            time.sleep(1.0 / LIVE_FPS)

    def close(self) -> None:
        """Shut the server down (if this viewer started it). Safe to call twice."""
        if not self._closed:
            self._closed = True
            _stop(self.viz)

    def __enter__(self) -> LiveViewer:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __del__(self):
        with contextlib.suppress(Exception):
            self.close()


__all__ = ["LiveViewer", "write_animation_html", "page_html", "robot_commands",
           "scene_commands", "camera_commands", "animation_command", "send_commands",
           "sample_indices", "draw_scene", "frame_camera", "scene_bounds",
           "moving_visual_nodes", "visual_node", "server_process"]
