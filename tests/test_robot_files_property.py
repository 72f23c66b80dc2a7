"""Robot files under hypothesis: generated DH tables compile to URDFs whose kinematics is the
independent DH product, and generated malformed files give ``scripts/build_urdf.py`` exit 2,
one ``error:`` line naming the file and the field, and no output file.

``scripts/build_urdf.py`` runs in-process here (its ``main``), so that each example costs
milliseconds; tests/test_build_urdf.py runs it as a subprocess.
"""

from __future__ import annotations

import contextlib
import io
import math
import tempfile
from pathlib import Path

import numpy as np
import pinocchio as pin
from dh_models import BUILD_URDF, dh_frames, joint_row, robot_header, robot_toml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from script_helpers import load_script

FK_TOL = 1e-12
SETTINGS = settings(max_examples=30, deadline=None,
                    suppress_health_check=[HealthCheck.too_slow])


def _load_script():
    return load_script(BUILD_URDF, "build_urdf_property")


SCRIPT = _load_script()


def _build(source: Path, output: Path) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = SCRIPT.main([str(source), "-o", str(output)])
    return code, out.getvalue(), err.getvalue()


# ------------------------------------------------------------------------ valid tables
_special = st.sampled_from([0.0, math.pi / 2, -math.pi / 2, math.pi])
_angle = st.one_of(_special, st.floats(-math.pi, math.pi))
_length = st.floats(-0.4, 0.4)


@st.composite
def dh_tables(draw):
    """A valid robot file: 3 to 12 rows, either convention, random offsets and limits."""
    n = draw(st.integers(3, 12))
    rows = []
    for i in range(n):
        lower = draw(st.floats(-3.0, 0.0))
        upper = draw(st.floats(0.0, 3.0).filter(lambda u, lo=lower: u - lo > 1e-3))
        rows.append(joint_row(
            f"j{i + 1}", d=draw(_length), a=draw(_length), alpha=draw(_angle),
            theta_offset=draw(st.floats(-math.pi, math.pi)), lower=lower, upper=upper,
            velocity=draw(st.floats(0.1, 5.0)), mass=draw(st.floats(0.05, 5.0)),
            radius=draw(st.floats(0.005, 0.08))))
    convention = draw(st.sampled_from(["standard", "modified"]))
    fractions = draw(st.lists(st.floats(0.0, 1.0), min_size=n, max_size=n))
    q = [r["lower"] + f * (r["upper"] - r["lower"]) for r, f in zip(rows, fractions,
                                                                    strict=True)]
    return rows, convention, q


@SETTINGS
@given(dh_tables())
def test_compiled_urdf_is_the_dh_product(table):
    rows, convention, q = table
    with tempfile.TemporaryDirectory() as tmp:
        source, output = Path(tmp) / "arm.toml", Path(tmp) / "arm.urdf"
        source.write_text(robot_toml(rows, convention=convention))
        code, _, err = _build(source, output)
        assert code == 0, err
        model = pin.buildModelFromUrdf(str(output))
    assert model.nq == len(rows)
    np.testing.assert_allclose(model.lowerPositionLimit, [r["lower"] for r in rows], atol=1e-12)
    np.testing.assert_allclose(model.upperPositionLimit, [r["upper"] for r in rows], atol=1e-12)
    data = model.createData()
    pin.framesForwardKinematics(model, data, np.array(q))
    T = data.oMf[model.getFrameId("tip")].homogeneous
    np.testing.assert_allclose(T, dh_frames(rows, q, convention)[-1], rtol=0, atol=FK_TOL)
    # the joint masses are the file's
    np.testing.assert_allclose([model.inertias[j].mass for j in range(1, model.njoints)],
                               [r["mass"] for r in rows], rtol=1e-12)


# -------------------------------------------------------------------- malformed files
_NUMERIC = ["d", "a", "alpha", "theta_offset", "lower", "upper", "velocity", "mass", "radius"]
_REQUIRED = ["name", "d", "a", "alpha", "lower", "upper", "velocity", "mass", "radius"]


@st.composite
def malformed_files(draw):
    """``(contents, field)``: a robot file with one defect, and the field the error must name
    (``<file>`` for bytes that are not UTF-8)."""
    n = draw(st.integers(1, 6))
    rows = [joint_row(f"j{i + 1}", d=0.1, a=0.2, alpha=0.3) for i in range(n)]
    header = robot_header(rows)
    k = draw(st.integers(0, n - 1))
    row = rows[k]
    kind = draw(st.sampled_from(["missing", "extra", "wrong type", "non-finite", "lower>upper",
                                 "negative", "empty", "non-utf8", "huge", "robot missing",
                                 "robot extra"]))
    if kind == "missing":
        field = draw(st.sampled_from(_REQUIRED[1:]))  # a row without a name is checked below
        del row[field]
    elif kind == "extra":
        field = draw(st.sampled_from(["mas", "length", "offset", "theta"]))
        row[field] = 1.0
    elif kind == "wrong type":
        field = draw(st.sampled_from(_NUMERIC))
        row[field] = draw(st.one_of(st.text("abcxyz 0.1", max_size=5), st.booleans(),
                                    st.lists(st.floats(0, 1), max_size=2)))
    elif kind == "non-finite":
        field = draw(st.sampled_from(_NUMERIC))
        row[field] = draw(st.sampled_from([math.nan, math.inf, -math.inf]))
    elif kind == "lower>upper":
        field = "lower"
        row["lower"], row["upper"] = 1.0, draw(st.floats(-2.0, 0.99))
    elif kind == "negative":
        field = draw(st.sampled_from(["mass", "velocity", "radius"]))
        row[field] = -draw(st.floats(0.0, 10.0))
    elif kind == "empty":
        field = "joints"
        rows, header = [], robot_header([])
    elif kind == "huge":
        field = draw(st.sampled_from(_NUMERIC))
        row[field] = draw(st.sampled_from([1.0, -1.0])) * draw(st.floats(1e6, 1e300))
        if field == "lower":  # keep lower <= upper so that the size is the fault
            row["lower"] = -abs(row["lower"])
        elif field == "upper":
            row["upper"] = abs(row["upper"])
    elif kind == "robot missing":
        field = draw(st.sampled_from(["name", "convention", "ee_frame", "nominal"]))
        del header[field]
        field = f"robot.{field}"
    elif kind == "robot extra":
        field = "robot.dof"
        header["dof"] = n
    else:  # non-utf8: bytes that no UTF-8 decoder accepts, somewhere in the text
        field = "<file>"
    text = robot_toml(rows, header).encode()
    if kind == "non-utf8":
        bad = draw(st.sampled_from([b"\xff", b"\xfe\xff", b"\xc3\x28", b"\x80abc"]))
        at = draw(st.integers(0, len(text)))
        text = text[:at] + bad + text[at:]
    return text, field


@SETTINGS
@given(malformed_files())
def test_malformed_file_exits_2_with_one_error_line_and_writes_nothing(case):
    contents, field = case
    with tempfile.TemporaryDirectory() as tmp:
        source, output = Path(tmp) / "bad arm.toml", Path(tmp) / "out.urdf"
        source.write_bytes(contents)
        code, out, err = _build(source, output)
        written = sorted(p.name for p in Path(tmp).iterdir())
    assert code == 2, (out, err)
    lines = err.splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("error: "), err
    assert str(source) in lines[0], err
    assert f"field '{field}'" in lines[0], err
    assert "Traceback" not in err
    assert written == ["bad arm.toml"]
