"""The Meshcat views: the offline animation page (its scene commands, its animation tracks,
no network, and what headless Chromium renders of it) and the live viewer (free ports, the
scene the server holds, playback, clean shutdown)."""

from __future__ import annotations

import base64
import os
import re
import shutil
import subprocess
import time
import urllib.error
import urllib.request
from dataclasses import replace
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
import umsgpack
from matplotlib.image import imread

from projik.errors import ProjikError
from projik.model.loading import load_robot
from projik.paths.trajectories import make_trajectory
from projik.report.viewer import (
    LIVE_FPS,
    LiveViewer,
    moving_visual_nodes,
    sample_indices,
    write_animation_html,
)
from projik.solve.objectives import Sphere, make_objective
from projik.solve.tracking import TrackingConfig, track

DURATION = 1.0  # [s] a short run keeps the set fast
DT = 0.01
MAX_FRAMES = 40
OBSTACLE = Sphere((0.40, 0.0, 0.52), 0.06)
VISUALS = "/meshcat/pinocchio/visuals/"
CHROMIUM_TIMEOUT = 120  # [s] per screenshot, generous for a loaded machine
WINDOW = (800, 600)
# Hides the robot and projik's drawings: the empty scene (background, grid, axes).
EMPTY_SCENE = ('<script>viewer.scene_tree.find(["meshcat"]).object.visible = false; '
               'viewer.set_dirty();</script>')
# Fail the first time the page touches the network (DNS for any host fails).
NO_NETWORK = '--host-resolver-rules=MAP * ~NOTFOUND'


# -------------------------------------------------------------------------- helpers
def scene_commands(html: str) -> list[dict]:
    """The msgpack commands inside a page: ours (``projikCommand("...")``) or meshcat's
    (``fetch("data:...;base64,...")``)."""
    blobs = re.findall(r'projikCommand\("([A-Za-z0-9+/=]*)"\)', html)
    blobs += re.findall(r'data:application/octet-binary;base64,([A-Za-z0-9+/=]*)"', html)
    return [umsgpack.unpackb(base64.b64decode(b)) for b in blobs]


def _run(robot_name: str):
    robot = load_robot(robot_name)
    trajectory = make_trajectory("linear", duration=DURATION)
    result = track(robot, trajectory, TrackingConfig(dt=DT),
                   make_objective("manipulability", robot))
    assert result.status == "ok", result.message
    return robot, result, trajectory.points(100)


def _placement(robot, q, geometry_index: int) -> pin.SE3:
    data, gdata = robot.model.createData(), robot.visual_model.createData()
    pin.forwardKinematics(robot.model, data, q)
    pin.updateGeometryPlacements(robot.model, data, robot.visual_model, gdata)
    return gdata.oMg[geometry_index]


@pytest.fixture(scope="module")
def cobot_run():
    return _run("cobot7")


@pytest.fixture(scope="module")
def cobot_page(cobot_run, tmp_path_factory):
    robot, result, points = cobot_run
    path = tmp_path_factory.mktemp("cobot_html") / "animation.html"
    out = write_animation_html(robot, result, path, trajectory_points=points,
                               obstacles=[OBSTACLE], max_frames=MAX_FRAMES)
    assert out == path
    return path, path.read_text()


@pytest.fixture(scope="module")
def panda_page(tmp_path_factory):
    robot, result, points = _run("panda")
    path = tmp_path_factory.mktemp("panda_html") / "animation.html"
    write_animation_html(robot, result, path, trajectory_points=points, max_frames=MAX_FRAMES)
    return robot, result, path, path.read_text()


# ----------------------------------------------------------------- the page's content
def _check_tracks(robot, result, html, max_frames):
    commands = scene_commands(html)
    animations = [c for c in commands if c["type"] == "set_animation"]
    assert len(animations) == 1
    clips = {a["path"]: a["clip"] for a in animations[0]["animations"]}
    moving = {i: g.name for i, g in enumerate(robot.visual_model.geometryObjects)
              if g.parentJoint != 0}
    assert moving, "the robot has no moving visual geometry"
    assert set(clips) == {VISUALS + name for name in moving.values()}
    objects = {c["path"] for c in commands if c["type"] == "set_object"}
    assert {VISUALS + name for name in moving.values()} <= objects
    h = result.history
    rows = sample_indices(h.t, max_frames, 30.0)
    assert 2 <= len(rows) <= max_frames
    for i, name in moving.items():
        clip = clips[VISUALS + name]
        tracks = {t["name"]: t for t in clip["tracks"]}
        assert set(tracks) == {".position", ".quaternion"}
        for track_ in tracks.values():
            times = np.array([k["time"] for k in track_["keys"]]) / clip["fps"]
            np.testing.assert_allclose(times, h.t[rows], atol=1e-9)
        for key in (0, -1):  # the recorded poses are the robot's at those rows
            M = _placement(robot, h.q[rows[key]], i)
            np.testing.assert_allclose(tracks[".position"]["keys"][key]["value"],
                                       M.translation, atol=1e-9)
            x, y, z, w = tracks[".quaternion"]["keys"][key]["value"]
            R = pin.Quaternion(w, x, y, z).toRotationMatrix()
            np.testing.assert_allclose(R, M.rotation, atol=1e-9)


def test_cobot_page_animates_every_moving_visual(cobot_run, cobot_page):
    robot, result, _ = cobot_run
    _check_tracks(robot, result, cobot_page[1], MAX_FRAMES)


def test_panda_page_animates_every_mesh(panda_page):
    robot, result, _, html = panda_page
    _check_tracks(robot, result, html, MAX_FRAMES)
    meshes = [c for c in scene_commands(html) if c["type"] == "set_object"
              and c["path"].startswith(VISUALS)]
    # the meshes are inside the page (collada text), not referenced by a file or URL
    assert meshes and all("_meshfile" in str(c["object"]) for c in meshes)


def test_page_draws_path_trace_and_obstacles(cobot_page):
    commands = scene_commands(cobot_page[1])
    objects = {c["path"] for c in commands if c["type"] == "set_object"}
    assert {"/meshcat/projik/desired_path", "/meshcat/projik/ee_trace",
            "/meshcat/projik/obstacle_0"} <= objects
    placed = {c["path"]: c["matrix"] for c in commands if c["type"] == "set_transform"}
    matrix = np.array(placed["/meshcat/projik/obstacle_0"]).reshape(4, 4).T
    np.testing.assert_allclose(matrix[:3, 3], OBSTACLE.centre)


#: Hosts that only name XML namespaces (three.js, COLLADA files): never fetched.
NAMESPACE_HOSTS = {"www.w3.org", "www.collada.org"}


def _hosts(text: str) -> set[str]:
    return set(re.findall(r"\b(?:https?|wss?|ftp)://([a-z0-9.-]+)", text, re.IGNORECASE))


@pytest.mark.parametrize("page", ["cobot_page", "panda_page"])
def test_page_needs_no_network(page, request):
    html = request.getfixturevalue(page)[-1]
    assert "<script" in html and "MeshCat.Viewer" in html  # meshcat's JS is inlined
    assert not re.search(r"<(script|link|img|iframe|source)\b[^>]*\b(src|href)\s*=", html,
                         re.IGNORECASE)
    assert "fetch(" not in html.split("projikCommand")[-1]  # every command was inlined
    assert _hosts(html) <= NAMESPACE_HOSTS
    for command in scene_commands(html):
        assert _hosts(str(command)) <= NAMESPACE_HOSTS, command["path"]
        obj = command.get("object", {}).get("object", {})
        if obj.get("type") == "_meshfile_object":  # a mesh's textures travel with it
            assert all(str(v).startswith("data:") for v in obj.get("resources", {}).values())
            for ref in re.findall(r"<init_from>([^<]*)</init_from>", obj.get("data", "")):
                assert ref in obj.get("resources", {}), ref


def test_cobot_page_is_small(cobot_page):
    assert cobot_page[0].stat().st_size < 3_000_000


def test_short_histories_write_a_static_page(cobot_run, tmp_path):
    robot, result, points = cobot_run
    for rows in (0, 1):
        short = replace(result, history=result.history.truncate(rows))
        path = write_animation_html(robot, short, tmp_path / f"rows{rows}.html",
                                    trajectory_points=points)
        commands = scene_commands(path.read_text())
        assert not [c for c in commands if c["type"] == "set_animation"]
        assert any(c["path"].startswith(VISUALS) for c in commands
                   if c["type"] == "set_object")


def test_sample_indices_spread_and_cap():
    t = np.linspace(0.0, 5.0, 5001)
    rows = sample_indices(t, 150, 30.0)
    assert len(rows) == 150 and rows[0] == 0 and rows[-1] == 5000
    assert np.all(np.diff(rows) > 0)
    rows = sample_indices(t[::10][:101], 150, 30.0)  # 1 s at 30 per second: 31 of 101 rows
    assert len(rows) == 31 and rows[0] == 0 and rows[-1] == 100
    assert list(sample_indices(t[:11], 150, 30.0)) == [0, 10]  # always both ends
    assert len(sample_indices(np.zeros(1), 150, 30.0)) == 1
    assert len(sample_indices(np.zeros(0), 150, 30.0)) == 0


def test_bad_frame_settings_raise(cobot_run, tmp_path):
    robot, result, _ = cobot_run
    with pytest.raises(ProjikError, match="max_frames"):
        write_animation_html(robot, result, tmp_path / "x.html", max_frames=0)


# -------------------------------------------------------------- what Chromium renders
@pytest.fixture(scope="module")
def chromium():
    """Chromium: ``$CHROMIUM``, else ``chromium`` on the PATH; required when ``CI=true``."""
    path = os.environ.get("CHROMIUM") or shutil.which("chromium") or "/usr/bin/chromium"
    if not (os.path.isfile(path) and os.access(path, os.X_OK)):
        if os.environ.get("CI") == "true":
            pytest.fail("Chromium is required in CI (apt-get install chromium)")
        pytest.skip("Chromium is not installed")
    return path


def _chromium(chromium: str, url: str, png: Path, profile: Path) -> subprocess.Popen:
    args = [chromium, "--headless", "--no-sandbox", "--use-gl=swiftshader",
            "--enable-unsafe-swiftshader", "--disable-background-networking",
            "--disable-component-update", "--disable-sync", "--no-first-run", NO_NETWORK,
            f"--user-data-dir={profile}", f"--window-size={WINDOW[0]},{WINDOW[1]}",
            "--virtual-time-budget=1500", "--enable-logging=stderr", "--v=0",
            f"--screenshot={png}", url]
    return subprocess.Popen(args, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            text=True)


@pytest.fixture(scope="module")
def screenshots(chromium, cobot_run, cobot_page, panda_page, tmp_path_factory):
    """All pictures at once (Chromium runs in parallel): name -> (RGB image, console)."""
    tmp = tmp_path_factory.mktemp("shots")
    duration = cobot_run[1].history.t[-1]
    pages = {}
    for name, path, html in (("cobot", cobot_page[0], cobot_page[1]),
                             ("panda", panda_page[2], panda_page[3])):
        empty = tmp / f"{name}_empty.html"
        empty.write_text(html.replace("</body>", EMPTY_SCENE + "</body>"))
        pages[name] = path
        pages[f"{name}_empty"] = empty
    jobs = {"cobot_start": ("cobot", 0.0), "cobot_start_again": ("cobot", 0.0),
            "cobot_end": ("cobot", duration),
            "cobot_empty": ("cobot_empty", 0.0), "panda_start": ("panda", 0.0),
            "panda_end": ("panda", duration), "panda_empty": ("panda_empty", 0.0)}
    procs = {}
    for shot, (page, t) in jobs.items():
        url = pages[page].resolve().as_uri() + f"#t={t}"
        procs[shot] = _chromium(chromium, url, tmp / f"{shot}.png", tmp / f"profile_{shot}")
    shots = {}
    for shot, proc in procs.items():
        try:
            _, stderr = proc.communicate(timeout=CHROMIUM_TIMEOUT)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.communicate()
            pytest.fail(f"Chromium did not finish the screenshot {shot}")
        png = tmp / f"{shot}.png"
        assert png.is_file(), f"no screenshot {shot}: {stderr[-2000:]}"
        console = [line for line in stderr.splitlines() if ":CONSOLE" in line
                   and "GL Driver Message" not in line]
        shots[shot] = (imread(png)[..., :3], console)
    return shots


def _changed(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Pixels whose colour differs noticeably (more than 0.1 summed over R, G, B)."""
    return np.abs(a - b).sum(axis=2) > 0.1


def _check_arm_visible_and_centred(empty, *pictures):
    """Against the empty scene, the middle of the frame shows the arm at each instant (the
    thin path tubes alone cover under 3 % of it), and over all instants the scene is centred
    (the changed pixels' centroid within 15 % of the frame's centre)."""
    shown = []
    for picture in pictures:
        assert picture.shape[:2] == (WINDOW[1], WINDOW[0])
        changed = _changed(picture, empty)
        height, width = changed.shape
        middle = changed[height // 4: 3 * height // 4, width // 4: 3 * width // 4]
        assert middle.mean() > 0.10, f"only {middle.mean():.1%} of the middle shows the arm"
        # the background around it is untouched: the corners show nothing
        assert not changed[:20, :20].any() and not changed[-20:, -20:].any()
        shown.append(changed)
    rows, cols = np.nonzero(np.logical_or.reduce(shown))
    assert abs(cols.mean() / width - 0.5) < 0.15, f"scene centred at x = {cols.mean():.0f} px"
    assert abs(rows.mean() / height - 0.5) < 0.15, f"scene centred at y = {rows.mean():.0f} px"


def test_chromium_shows_the_cobot_centred(screenshots):
    # nothing moves in the empty scene, so one reference serves every instant
    _check_arm_visible_and_centred(screenshots["cobot_empty"][0],
                                   screenshots["cobot_start"][0], screenshots["cobot_end"][0])


def test_chromium_shows_the_panda_meshes_centred(screenshots):
    _check_arm_visible_and_centred(screenshots["panda_empty"][0],
                                   screenshots["panda_start"][0], screenshots["panda_end"][0])


def test_chromium_animation_moves_the_arm(screenshots):
    """``#t=`` pauses the animation at that instant: the same instant twice gives the same
    picture, the start and the end of the run different ones, with the arm reaching up
    from A (z = 0.28 m) to B (z = 0.478 m)."""
    start, again = screenshots["cobot_start"][0], screenshots["cobot_start_again"][0]
    end, empty = screenshots["cobot_end"][0], screenshots["cobot_empty"][0]
    assert _changed(start, again).mean() < 1e-3
    assert _changed(start, end).mean() > 0.01
    rows_start = np.nonzero(_changed(start, empty))[0]
    rows_end = np.nonzero(_changed(end, empty))[0]
    assert rows_end.mean() < rows_start.mean() - 50  # higher on the screen [px]


def test_chromium_console_has_no_errors(screenshots):
    for shot, (_, console) in screenshots.items():
        errors = [line for line in console if "Uncaught" in line or "rror" in line]
        assert not errors, f"{shot}: {errors}"


# ------------------------------------------------------------------------ live viewer
def _get(url: str) -> bytes:
    with urllib.request.urlopen(url, timeout=10) as response:
        assert response.status == 200
        return response.read()


def test_live_viewer_plays_and_shuts_down(cobot_run):
    robot, result, points = cobot_run
    h = result.history
    with LiveViewer(robot) as live:
        proc = live.server_process
        assert proc is not None and proc.poll() is None
        assert re.fullmatch(r"http://127\.0\.0\.1:\d+/static/", live.url), live.url
        assert b"meshcat" in _get(live.url).lower()
        scene = scene_commands(live.viz.viewer.window.get_scene())
        objects = {c["path"] for c in scene if c["type"] == "set_object"}
        assert {VISUALS + g.name for g in robot.visual_model.geometryObjects} <= objects

        shown = []
        display = live.viz.display
        live.viz.display = lambda q: (shown.append(np.array(q)), display(q))
        speed = 4.0
        start = time.perf_counter()
        live.play(result, speed=speed, trajectory_points=points, obstacles=[OBSTACLE])
        elapsed = time.perf_counter() - start
        assert elapsed >= 0.95 * (h.t[-1] - h.t[0]) / speed  # real time, scaled
        assert 2 <= len(shown) <= LIVE_FPS * h.t[-1] / speed + 5  # rows were skipped
        np.testing.assert_array_equal(shown[-1], h.q[-1])

        scene = scene_commands(live.viz.viewer.window.get_scene())
        objects = {c["path"] for c in scene if c["type"] == "set_object"}
        assert {"/meshcat/projik/desired_path", "/meshcat/projik/ee_trace",
                "/meshcat/projik/obstacle_0"} <= objects
        placed = {c["path"]: c["matrix"] for c in scene if c["type"] == "set_transform"}
        for i, name in moving_visual_nodes(live.viz).items():  # the robot ends at q_N
            matrix = np.array(placed["/meshcat/" + name]).reshape(4, 4).T
            np.testing.assert_allclose(matrix, _placement(robot, h.q[-1], i).homogeneous,
                                       atol=1e-9)
        url = live.url
        with pytest.raises(ProjikError, match="speed"):
            live.play(result, speed=0.0)
    assert proc.poll() is not None, "the Meshcat server is still running"
    with pytest.raises(urllib.error.URLError):
        _get(url)
    live.close()  # a second close is harmless
    with pytest.raises(ProjikError, match="closed"):
        live.play(result)


def test_live_viewers_use_free_ports_and_share_a_server(cobot_run):
    robot = cobot_run[0]
    with LiveViewer(robot) as first, LiveViewer(robot) as second:
        assert first.url != second.url and first.zmq_url != second.zmq_url
        with LiveViewer(robot, zmq_url=first.zmq_url) as guest:
            assert guest.server_process is None
            assert guest.url == first.url
        # closing the guest leaves the server it borrowed running
        assert first.server_process.poll() is None
        assert b"meshcat" in _get(first.url).lower()
    assert first.server_process.poll() is not None
    assert second.server_process.poll() is not None
    with pytest.raises(ProjikError, match="no Meshcat server"):  # fails fast, no hang
        LiveViewer(robot, zmq_url=first.zmq_url)


def test_packb_makes_umsgpacks_bytes():
    """The page's packer gives umsgpack's bytes for every kind of value a command holds."""
    import umsgpack

    from projik.report.viewer import packb

    values = [None, True, False, 0, 127, 128, -1, -33, 70000, 2**33, 1.5, -0.0, float("inf"),
              np.float64(2.5), "a", "x" * 31, "y" * 32, "é", "", b"xy",
              umsgpack.Ext(0x12, b"abc"), list(range(20)), (1, 2.0), {"k": [1.0, 2.0]},
              {str(i): i for i in range(20)}, [0.25] * 70000]
    for value in values:
        assert packb(value) == umsgpack.packb(value)
        assert packb([value, {"a": value}]) == umsgpack.packb([value, {"a": value}])
