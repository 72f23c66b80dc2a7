"""World scenes: the scene file's reader under hypothesis (valid files load with their
objects and poses, mutated ones give one error naming the file, the object and the field),
hand-written malformed files through run_trajectory.py (one ``error:`` line, exit 2), the
distance to the scene checked against coal, and the scene drawn by the viewer."""

from __future__ import annotations

import base64
import json
import math
import re
import tempfile
from pathlib import Path

import coal
import numpy as np
import pinocchio as pin
import pytest
from dh_models import REPO
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from script_helpers import error_line, run_trajectory

import projik
from projik.cli.run_trajectory import main as run_main
from projik.errors import SceneFileError
from projik.model.collision import scene_pairs
from projik.model.loading import example_robot_data_dir
from projik.model.scene import SHAPES, Scene, SceneObject, load_scene
from projik.report.viewer import scene_bounds, scene_commands

EXAMPLE = REPO / "examples" / "panda_table_shelf.toml"
SETTINGS = settings(max_examples=40, deadline=None,
                    suppress_health_check=[HealthCheck.too_slow])


# ------------------------------------------------------------------ writing scene files
def _toml_value(v) -> str:
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    return repr(float(v)) if isinstance(v, float) else str(v)


def scene_toml(objects: list[dict]) -> str:
    """A TOML scene file of ``objects`` (dicts of fields)."""
    parts = []
    for obj in objects:
        parts.append("[[objects]]")
        parts += [f"{k} = {_toml_value(v)}" for k, v in obj.items()]
        parts.append("")
    return "\n".join(parts)


def _write(text: str, suffix: str = ".toml") -> Path:
    folder = Path(tempfile.mkdtemp(prefix="projik_scene_"))
    path = folder / f"scene{suffix}"
    path.write_text(text)
    return path


finite = st.floats(-2.0, 2.0, allow_nan=False)
length = st.floats(0.01, 1.0, allow_nan=False)
angle = st.floats(-math.pi, math.pi, allow_nan=False)


@st.composite
def scene_object(draw, name: str) -> dict:
    shape = draw(st.sampled_from(["box", "sphere", "cylinder", "capsule"]))
    obj = {"name": name, "shape": shape, "position": draw(st.lists(finite, min_size=3,
                                                                    max_size=3))}
    if shape == "box":
        obj["size"] = draw(st.lists(length, min_size=3, max_size=3))
    else:
        obj["radius"] = draw(length)
        if shape != "sphere":
            obj["length"] = draw(length)
    rotation = draw(st.sampled_from(["none", "rpy", "quaternion"]))
    if rotation == "rpy":
        obj["rpy"] = draw(st.lists(angle, min_size=3, max_size=3))
    elif rotation == "quaternion":
        q = np.array(draw(st.lists(st.floats(-1, 1), min_size=4, max_size=4)))
        if np.linalg.norm(q) < 0.1:
            q = np.array([1.0, 0.0, 0.0, 0.0])
        obj["quaternion"] = (q / np.linalg.norm(q)).tolist()
    return obj


@st.composite
def scene_objects(draw) -> list[dict]:
    n = draw(st.integers(1, 5))
    names = draw(st.lists(st.from_regex(r"[a-z][a-z0-9_]{0,8}", fullmatch=True),
                          min_size=n, max_size=n, unique=True))
    return [draw(scene_object(name)) for name in names]


def _expected_rotation(obj: dict) -> np.ndarray:
    if "rpy" in obj:
        return pin.rpy.rpyToMatrix(*obj["rpy"])
    if "quaternion" in obj:
        w, x, y, z = obj["quaternion"]
        return pin.Quaternion(w, x, y, z).normalized().matrix()
    return np.eye(3)


@SETTINGS
@given(scene_objects())
def test_a_valid_scene_file_loads_with_its_objects_and_poses(objects):
    scene = load_scene(_write(scene_toml(objects)))
    assert scene.names == [o["name"] for o in objects]
    for obj, loaded in zip(objects, scene.objects, strict=True):
        assert loaded.shape == obj["shape"]
        placement = loaded.placement()
        assert np.allclose(placement.translation, obj["position"], atol=1e-12)
        assert np.allclose(placement.rotation, _expected_rotation(obj), atol=1e-9)
        shape = loaded.geometry()
        if obj["shape"] == "box":
            assert np.allclose(2 * shape.halfSide, obj["size"], atol=1e-12)
        else:
            assert shape.radius == pytest.approx(obj["radius"], abs=1e-12)
        if obj["shape"] in ("cylinder", "capsule"):
            assert 2 * shape.halfLength == pytest.approx(obj["length"], abs=1e-12)


def _set(**fields):
    """A mutation that sets ``fields`` (dropping the other rotation field first)."""
    def mutate(obj):
        for key in ("rpy", "quaternion"):
            if key in fields:
                obj.pop("quaternion" if key == "rpy" else "rpy", None)
        obj.update(fields)
    return mutate


def _drop(field):
    return lambda obj: obj.pop(field)


#: Mutations of a valid object: (the field the error must name, the mutation).
MUTATIONS = [
    ("position", _set(position=[0.0, 1.0])),
    ("position", _set(position=[0.0, "a", 1.0])),
    ("shape", _set(shape="cone")),
    ("rpy", _set(rpy=[0.0, 0.0])),
    ("rpy", _set(rpy=[0.0, float("inf"), 0.0])),
    ("quaternion", _set(quaternion=[1.0, 1.0, 0.0, 0.0])),
    ("colour", _set(colour=[1, 0, 0, 1])),
    ("color", _set(color=[2.0, 0.0, 0.0, 1.0])),
]


@st.composite
def mutated(draw):
    objects = draw(scene_objects())
    k = draw(st.integers(0, len(objects) - 1))
    obj = objects[k]
    options = list(MUTATIONS)
    if obj["shape"] == "box":
        options += [("size", _set(size=[0.1, -0.2, 0.1])), ("size", _drop("size")),
                    ("radius", _set(radius=0.1))]
    else:
        options += [("radius", _set(radius=0.0)), ("radius", _set(radius=True)),
                    ("radius", _drop("radius")), ("size", _set(size=[1, 1, 1]))]
    field, mutate = draw(st.sampled_from(options))
    mutate(obj)
    return objects, obj["name"], field


@SETTINGS
@given(mutated())
def test_a_mutated_scene_file_names_the_object_and_the_field(case):
    objects, name, field = case
    path = _write(scene_toml(objects))
    with pytest.raises(SceneFileError) as info:
        load_scene(path)
    err = info.value
    assert (err.obj, err.field) == (name, field), str(err)
    assert str(err).startswith(f"{path}: object '{name}', field '{field}': ")


# -------------------------------------------------------- malformed files, as a user sees
MALFORMED = {
    "syntax": ("[[objects]\nname = 'a'\n", None, "file"),
    "no objects": ("title = 'x'\n", None, "title"),
    "empty list": ("objects = []\n", None, "objects"),
    "no name": ("[[objects]]\nshape = 'box'\nsize = [1, 1, 1]\n", "#1", "name"),
    "bad shape": ("[[objects]]\nname = 'a'\nshape = 'cone'\n", "a", "shape"),
    "no size": ("[[objects]]\nname = 'a'\nshape = 'box'\n", "a", "size"),
    "negative radius": ("[[objects]]\nname = 'ball'\nshape = 'sphere'\nradius = -0.1\n",
                        "ball", "radius"),
    "short position": ("[[objects]]\nname = 'a'\nshape = 'sphere'\nradius = 0.1\n"
                       "position = [0, 1]\n", "a", "position"),
    "text in rpy": ("[[objects]]\nname = 'a'\nshape = 'sphere'\nradius = 0.1\n"
                    "rpy = [0, 'x', 0]\n", "a", "rpy"),
    "not unit": ("[[objects]]\nname = 'a'\nshape = 'sphere'\nradius = 0.1\n"
                 "quaternion = [1, 1, 0, 0]\n", "a", "quaternion"),
    "unknown field": ("[[objects]]\nname = 'a'\nshape = 'cylinder'\nradius = 0.1\n"
                      "length = 0.2\nheight = 0.3\n", "a", "height"),
    "twice": ("[[objects]]\nname = 'a'\nshape = 'sphere'\nradius = 0.1\n"
              "[[objects]]\nname = 'a'\nshape = 'sphere'\nradius = 0.2\n", "a", "name"),
    "missing mesh": ("[[objects]]\nname = 'part'\nshape = 'mesh'\nfile = 'nowhere.stl'\n",
                     "part", "file"),
    "no length": ("[[objects]]\nname = 'rod'\nshape = 'capsule'\nradius = 0.1\n", "rod",
                  "length"),
}


@pytest.mark.parametrize("case", sorted(MALFORMED))
def test_a_malformed_scene_file_is_one_error_line_of_run_trajectory(case, capsys, tmp_path):
    text, obj, field = MALFORMED[case]
    path = tmp_path / "scene.toml"
    path.write_text(text)
    line = error_line(run_main, ["--scene", str(path), "--dt", "0.05", "--no-plots",
                                 "--no-html", "--out", str(tmp_path / "out")], capsys)
    where = f"object '{obj}', " if obj is not None else ""
    assert line.startswith(f"error: {path}: {where}field '{field}': "), line
    assert not (tmp_path / "out" / "summary.json").exists()


def test_the_script_itself_refuses_a_malformed_scene(tmp_path):
    path = tmp_path / "scene.toml"
    path.write_text(MALFORMED["negative radius"][0])
    proc = run_trajectory("--scene", path, "--no-plots", "--no-html", "--out",
                          tmp_path / "out", cwd=tmp_path)
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 2 and len(lines) == 1, proc.stderr
    assert lines[0].startswith(f"error: {path}: object 'ball', field 'radius': ")


def test_a_missing_or_foreign_scene_file_is_an_error(tmp_path):
    with pytest.raises(SceneFileError, match="cannot be read"):
        load_scene(tmp_path / "none.toml")
    (tmp_path / "scene.json").write_text("{}")
    with pytest.raises(SceneFileError, match=r"\.toml, \.yaml or \.yml"):
        load_scene(tmp_path / "scene.json")


# ------------------------------------------------------------------------- the example
def test_the_example_scene_and_its_yaml_twin_load_alike(tmp_path):
    yaml = pytest.importorskip("yaml")
    import tomllib

    scene = load_scene(EXAMPLE)
    assert scene.names == ["table", "shelf", "left_post", "right_post", "bin"]
    assert {o.shape for o in scene.objects} == {"box", "cylinder", "capsule"}
    twin = tmp_path / "scene.yaml"
    twin.write_text(yaml.safe_dump(tomllib.loads(EXAMPLE.read_text())))
    other = load_scene(twin)
    assert [o.name for o in other.objects] == scene.names
    for a, b in zip(scene.objects, other.objects, strict=True):
        assert a.placement().isApprox(b.placement(), 1e-12) and a.size == b.size


def test_a_mesh_object_is_read_by_coal(tmp_path):
    stl = example_robot_data_dir() / "panda_description" / "meshes" / "collision" / "link0.stl"
    path = tmp_path / "scene.toml"
    path.write_text(f"[[objects]]\nname = 'base'\nshape = 'mesh'\nfile = '{stl}'\n"
                    "scale = 2.0\nposition = [1, 0, 0]\n")
    obj = load_scene(path)["base"]
    geometry = obj.geometry()
    geometry.computeLocalAABB()
    plain = coal.MeshLoader().load(str(stl), np.ones(3))
    plain.computeLocalAABB()
    assert geometry.aabb_radius == pytest.approx(2 * plain.aabb_radius, rel=1e-9)


def test_the_python_api_exports_the_scene():
    assert projik.Scene is Scene and projik.load_scene is load_scene
    scene = Scene((SceneObject("ball", "sphere", (0.1,), (0.5, 0.0, 0.5)),))
    assert scene.names == ["ball"] and len(scene) == 1
    with pytest.raises(projik.ProjikError, match="unique"):
        Scene(scene.objects * 2)
    assert set(SHAPES) == {"box", "sphere", "cylinder", "capsule", "mesh"}


def _independent_distance(robot, q, link_geometry: str, obj: SceneObject) -> float:
    """coal's distance between one robot geometry and one object, placed by hand."""
    gm = robot.collision_model
    g = gm.geometryObjects[gm.getGeometryId(link_geometry)]
    pin.framesForwardKinematics(robot.model, robot.data, q)
    oMg = robot.data.oMi[g.parentJoint] * g.placement
    request, result = coal.DistanceRequest(), coal.DistanceResult()
    return coal.distance(g.geometry, coal.Transform3s(oMg.rotation, oMg.translation),
                         obj.geometry(), coal.Transform3s(obj.placement().rotation,
                                                          obj.placement().translation),
                         request, result)


def test_a_line_into_the_shelf_is_reported_and_checked_by_coal(panda, tmp_path):
    start = ",".join(f"{v:.6f}" for v in panda.ee_pose(panda.nominal).translation)
    proc = run_trajectory("--robot", "panda", "--scene", EXAMPLE, "--start", start,
                          "--end", "0.6,0,0.88", "--dt", "0.004", "--limits", "soft",
                          "--no-plots", "--out", tmp_path, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    summary = json.loads((tmp_path / "summary.json").read_text())
    d, (link, obj) = summary["min_scene_distance_m"], summary["scene_pair"]
    moving = sum(g.parentJoint != 0 for g in panda.collision_model.geometryObjects)
    assert d < 0.0 and obj == "shelf" and summary["scene_pairs"] == moving * 5
    warning = [line for line in proc.stderr.splitlines() if "scene object" in line]
    assert len(warning) == 1 and f"link '{link}' is {-d:.4f} m inside scene object " \
        f"'shelf'" in warning[0]
    rows = np.loadtxt(tmp_path / "trajectory.csv", delimiter=",", skiprows=1)
    t, q = rows[:, 0], rows[:, 1:8]
    k = int(np.flatnonzero(t == summary["min_scene_distance_time_s"])[0])
    shelf = load_scene(EXAMPLE)["shelf"]
    names = [g.name for g in panda.collision_model.geometryObjects
             if panda.model.frames[g.parentFrame].name == link]
    own = min(_independent_distance(panda, q[k], n, shelf) for n in names)
    assert own == pytest.approx(d, abs=1e-9)
    html = (tmp_path / "animation.html").read_text()
    packed = [base64.b64decode(m) for m in re.findall(r'projikCommand\("([^"]+)"\)', html)]
    assert any(b"/meshcat/projik/scene/shelf" in m for m in packed)  # the page draws it
    # before the first contact the recorded distances are all positive
    pairs = scene_pairs(panda, load_scene(EXAMPLE))
    first = int(np.flatnonzero(t == summary["scene_contact_time_s"])[0])
    assert pairs.closest(panda, q[first]).distance < 0.0
    assert pairs.closest(panda, q[first - 1]).distance >= 0.0


def test_the_viewer_draws_boxes_cylinders_and_capsules(panda):
    scene = load_scene(EXAMPLE)
    commands = scene_commands(None, None, list(scene.objects))
    drawn = {c["path"].rsplit("/", 1)[-1]: c for c in commands if c["type"] == "set_object"}
    assert set(drawn) == set(scene.names)
    kinds = {name: c["object"]["geometries"][0]["type"] for name, c in drawn.items()}
    assert kinds["table"] == "BoxGeometry" and kinds["left_post"] == "CylinderGeometry"
    box = drawn["table"]["object"]["geometries"][0]
    assert [box["width"], box["height"], box["depth"]] == pytest.approx([1.2, 1.4, 0.04])
    moved = {c["path"].rsplit("/", 1)[-1]: c["matrix"] for c in commands
             if c["type"] == "set_transform"}
    assert moved["shelf"][12:15] == pytest.approx([0.6, 0.0, 0.85])
    centre, radius = scene_bounds(panda, [panda.nominal], obstacles=list(scene.objects))
    assert np.linalg.norm(centre - np.array([0.3, 0.0, 0.0])) < radius


def test_reachability_reports_each_solution_distance_to_the_scene(tmp_path, capsys):
    from projik.cli.reachability import main as reach_main
    from projik.model.loading import load_robot

    out = tmp_path / "map.png"
    assert reach_main(["--robot", "panda", "--resolution", "3", "--half-width", "0.4",
                       "--scene", str(EXAMPLE),
                       "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    rows = np.genfromtxt(out.with_suffix(".csv"), delimiter=",", names=True)
    reached = rows[rows["success"] == 1]
    assert reached.size > 0
    cobot = load_robot("panda")  # the scene's robot (cobot7's base sphere is in its table)
    pairs = scene_pairs(cobot, load_scene(EXAMPLE))
    names = [n for n in rows.dtype.names if n.startswith("q_")]
    for row in reached:
        q = np.array([row[n] for n in names])
        assert row["scene_distance_m"] == pytest.approx(pairs.closest(cobot, q).distance,
                                                        abs=1e-9)
    inside = int(np.sum(reached["scene_distance_m"] < 0))
    assert f"{inside} of the reached points have a solution inside the scene" in printed
