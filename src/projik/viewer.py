"""Meshcat views of a run: a self-contained offline animation page and a live viewer.

Both start Pinocchio's :class:`~pinocchio.visualize.MeshcatVisualizer` on a local Meshcat
server (a subprocess of :class:`meshcat.Visualizer`), load the robot's visual and collision
geometry (primitives for ``cobot7``, example-robot-data meshes for the Panda), and draw the
desired path, the end-effector trace and the obstacle spheres.

- :func:`write_animation_html` records the run as a ``meshcat.animation.Animation`` (the
  transforms of the visual geometry nodes, never geometry), asks the server for its static
  page and writes it to a file that needs no network: meshcat inlines its JavaScript and
  every mesh. The page plays the run in real time, looping; ``page.html#t=2.5`` shows it
  paused at ``t = 2.5 s`` instead.
- :class:`LiveViewer` plays a run in a browser connected to the server, in real time
  scaled by a speed factor.

The server process is stopped by :func:`write_animation_html` before it returns and by
:meth:`LiveViewer.close`, so nothing is left running.
"""

from __future__ import annotations

import contextlib
import io
import math
import os
import re
import socket
import subprocess
import time
import warnings
from pathlib import Path

import numpy as np
import pinocchio as pin

with warnings.catch_warnings():  # meshcat's server module imports zmq's deprecated ioloop
    warnings.simplefilter("ignore", DeprecationWarning)
    import meshcat
    import meshcat.geometry as mg
    from meshcat.animation import Animation
    from pinocchio.visualize import MeshcatVisualizer

from .errors import ProjikError
from .objectives import Sphere
from .robot import Robot
from .tracking import TrackingResult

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

_FETCH = re.compile(
    r'fetch\("data:application/octet-binary;base64,(?P<data>[A-Za-z0-9+/=]*)"\)'
    r"\s*\.then\(res => res\.arrayBuffer\(\)\)"
    r"\s*\.then\(buffer => viewer\.handle_command_bytearray\(new Uint8Array\(buffer\)\)\);")

# Runs the scene's commands in order as the page is parsed (meshcat's own page fetches each
# one asynchronously, so a later transform may land after the animation has been seeked).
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


# ----------------------------------------------------------------------------- scene
def _tube(points: np.ndarray, radius: float, sides: int = 8) -> mg.TriangularMeshGeometry:
    """A closed-ring tube of ``radius`` [m] along a polyline (WebGL lines are 1 px wide).

    Ring frames are parallel-transported along the tangent, so the tube does not twist.
    """
    p = np.asarray(points, float)
    tangents = np.gradient(p, axis=0)
    tangents /= np.maximum(np.linalg.norm(tangents, axis=1, keepdims=True), 1e-12)
    helper = np.array([0.0, 0.0, 1.0]) if abs(tangents[0, 2]) < 0.9 else np.array([1.0, 0, 0])
    normal = np.cross(tangents[0], helper)
    normal /= np.linalg.norm(normal)
    angles = 2.0 * np.pi * np.arange(sides) / sides
    rings = []
    for k, tangent in enumerate(tangents):
        normal = normal - (normal @ tangent) * tangent
        normal /= max(np.linalg.norm(normal), 1e-12)
        binormal = np.cross(tangent, normal)
        rings.append(p[k] + radius * (np.outer(np.cos(angles), normal)
                                      + np.outer(np.sin(angles), binormal)))
    vertices = np.concatenate(rings)
    faces = []
    for k in range(len(p) - 1):
        for j in range(sides):
            a, b = k * sides + j, k * sides + (j + 1) % sides
            faces += [(a, b, a + sides), (b, b + sides, a + sides)]
    return mg.TriangularMeshGeometry(vertices.astype(np.float32), np.array(faces, np.uint32))


def _draw_polyline(node, points, colour: int, radius: float, opacity: float = 1.0) -> None:
    points = _finite_rows(points)
    if len(points) > POLYLINE_POINTS:
        points = points[np.unique(np.linspace(0, len(points) - 1, POLYLINE_POINTS).round()
                                  .astype(int))]
    material = mg.MeshPhongMaterial(color=colour, opacity=opacity)
    if len(points) >= 2:
        node.set_object(_tube(points, radius), material)
    elif len(points) == 1:
        node.set_object(mg.Sphere(2 * radius), material)
        node.set_transform(pin.SE3(np.eye(3), points[0]).homogeneous)


def _finite_rows(points) -> np.ndarray:
    p = np.asarray(points if points is not None else np.empty((0, 3)), float).reshape(-1, 3)
    return p[np.all(np.isfinite(p), axis=1)]


def draw_scene(viewer: meshcat.Visualizer, trajectory_points=None, trace=None,
               obstacles=()) -> None:
    """Desired path (green), end-effector trace (red) and obstacle spheres under
    ``/meshcat/projik``; replaces what was drawn there before."""
    scene = viewer[SCENE_NODE]
    scene.delete()
    _draw_polyline(scene["desired_path"], trajectory_points, PATH_COLOUR, PATH_RADIUS, 0.4)
    _draw_polyline(scene["ee_trace"], trace, TRACE_COLOUR, TRACE_RADIUS)
    for k, sphere in enumerate(obstacles):
        node = scene[f"obstacle_{k}"]
        node.set_object(mg.Sphere(float(sphere.radius)),
                        mg.MeshPhongMaterial(color=OBSTACLE_COLOUR, opacity=0.5))
        node.set_transform(pin.SE3(np.eye(3), np.asarray(sphere.centre, float)).homogeneous)


def scene_bounds(viz: MeshcatVisualizer, configurations, extra_points=(),
                 obstacles=()) -> tuple[np.ndarray, float]:
    """Centre [m] and radius [m] of a sphere around the joint origins at ``configurations``,
    the ``extra_points`` and the ``obstacles`` (plus 6 cm for the link radii)."""
    points = [np.zeros((1, 3))]
    for q in configurations:
        pin.forwardKinematics(viz.model, viz.data, q)
        points.append(np.array([M.translation for M in viz.data.oMi]))
    points.append(_finite_rows(extra_points))
    for sphere in obstacles:
        c = np.asarray(sphere.centre, float)
        points.append(c + float(sphere.radius) * np.vstack((np.eye(3), -np.eye(3))))
    p = np.concatenate(points)
    centre = 0.5 * (p.min(axis=0) + p.max(axis=0))
    radius = float(np.max(np.linalg.norm(p - centre, axis=1))) + 0.06
    return centre, radius


def frame_camera(viewer: meshcat.Visualizer, centre, radius: float) -> None:
    """Aim meshcat's default camera at ``centre`` [m] from far enough to see ``radius`` [m].

    This meshcat's orbit controls always look at the world origin, so the scene (robot,
    drawings, grid and axes) is shifted by ``-centre`` and the camera placed at
    ``distance * CAMERA_DIRECTION`` (in the camera's y-up frame: ``(x, z, -y)``).
    """
    shift = pin.SE3(np.eye(3), -np.asarray(centre, float)).homogeneous
    for node in ("/meshcat", "/Grid", "/Axes"):
        viewer[node].set_transform(shift)
    direction = np.asarray(CAMERA_DIRECTION, float)
    direction /= np.linalg.norm(direction)
    distance = 0.9 * radius / math.sin(math.radians(CAMERA_FOV_DEG) / 2)
    x, y, z = distance * direction
    viewer["/Cameras/default/rotated/<object>"].set_property("position", [x, z, -y])


# ------------------------------------------------------------------------- animation
def moving_visual_nodes(viz: MeshcatVisualizer) -> dict[int, str]:
    """Geometry index -> meshcat node name of every visual geometry on a moving body."""
    return {i: viz.getViewerNodeName(g, pin.GeometryType.VISUAL)
            for i, g in enumerate(viz.visual_model.geometryObjects) if g.parentJoint != 0}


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


def build_animation(viz: MeshcatVisualizer, result: TrackingResult, indices,
                    fps: float = 30.0) -> Animation:
    """The transforms of the moving visual nodes at the history rows ``indices``.

    A key sits at ``t * fps`` frames of a clip running at ``fps``, i.e. at the run's own time
    ``t`` [s], so the animation plays in real time whatever the sampling.
    """
    h = result.history
    nodes = moving_visual_nodes(viz)
    anim = Animation(default_framerate=fps)
    last: dict[int, np.ndarray] = {}
    for k in indices:
        pin.forwardKinematics(viz.model, viz.data, h.q[k])
        pin.updateGeometryPlacements(viz.model, viz.data, viz.visual_model, viz.visual_data)
        with anim.at_frame(viz.viewer, float(h.t[k]) * fps) as frame:
            for i, name in nodes.items():
                M = viz.visual_data.oMg[i]
                quat = pin.Quaternion(M.rotation).coeffs()  # x, y, z, w as three.js wants
                if i in last and quat @ last[i] < 0:   # keep the sign continuous
                    quat = -quat
                last[i] = quat
                node = frame[name]
                node.set_property("position", "vector3", M.translation.tolist())
                node.set_property("quaternion", "quaternion", quat.tolist())
    return anim


def _inline_commands(html: str) -> str:
    """Replace meshcat's asynchronous ``fetch`` of each command by an in-order call."""
    inlined, count = _FETCH.subn(lambda m: f'projikCommand("{m["data"]}");', html)
    if count == 0:
        return html
    return inlined.replace("<body>", "<body>\n" + _LOADER_SCRIPT, 1)


def _add_control_script(html: str) -> str:
    head, sep, tail = html.rpartition("</body>")
    return head + _CONTROL_SCRIPT + "\n" + sep + tail if sep else html + _CONTROL_SCRIPT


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
    viz = _start(robot)
    try:
        indices = sample_indices(h.t, max_frames, fps)
        q0 = h.q[0] if len(h) else robot.nominal
        viz.display(q0)
        draw_scene(viz.viewer, trajectory_points, h.x, obstacles)
        frames = [h.q[k] for k in indices] or [q0]
        frame_camera(viz.viewer, *scene_bounds(viz, frames, _finite_rows(trajectory_points),
                                               obstacles))
        if len(indices) >= 2:
            anim = build_animation(viz, result, indices, fps)
            # loop until paused: three.js counts repetitions, so "forever" is infinity
            viz.viewer.set_animation(anim, play=True, repetitions=math.inf)
        html = viz.viewer.static_html()
    finally:
        _stop(viz)
    html = _add_control_script(_inline_commands(html))
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(html, encoding="utf-8")
    os.replace(tmp, path)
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
            frame_camera(self.viz.viewer, *scene_bounds(self.viz, [robot.nominal]))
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
        frame_camera(self.viz.viewer, *scene_bounds(self.viz, frames,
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


__all__ = ["LiveViewer", "write_animation_html", "build_animation", "sample_indices",
           "draw_scene", "frame_camera", "scene_bounds", "moving_visual_nodes",
           "server_process"]
