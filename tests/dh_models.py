"""Tiny in-memory robots for the tests, and DH maths written independently of projik.

A robot file is built as TOML text from plain dicts (so a test can drop a key, add one or
give it a wrong type), then parsed with :func:`projik.model.description.parse_text`.

The DH transforms here do not use :func:`projik.model.description.dh_transform`: the standard one
is the matrix printed in ``shared/paper/NOTES.md`` (the paper's eq. 1), the modified one
(Craig) is composed from elementary rotations and translations.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
ROBOTS = REPO / "robots"
COBOT7_TOML = ROBOTS / "cobot7.toml"
COBOT7_URDF = ROBOTS / "cobot7.urdf"
BUILD_URDF = REPO / "scripts" / "build_urdf.py"


def _literal(value) -> str:
    """A Python value as a TOML literal (``nan``/``inf`` included, as TOML allows)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        return repr(value)
    if isinstance(value, int):
        return str(value)
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_literal(v) for v in value) + "]"
    raise TypeError(f"no TOML literal for {value!r}")


def joint_row(name: str, d: float, a: float = 0.0, alpha: float = 0.0,
              theta_offset: float = 0.0, lower: float = -3.0, upper: float = 3.0,
              velocity: float = 2.0, mass: float = 1.0, radius: float = 0.03) -> dict:
    """One ``[[joints]]`` row as a dict, with plausible defaults."""
    return {"name": name, "d": d, "a": a, "alpha": alpha, "theta_offset": theta_offset,
            "lower": lower, "upper": upper, "velocity": velocity, "mass": mass,
            "radius": radius}


def robot_header(rows: list[dict], convention: str = "standard", name: str = "tiny",
                 ee_frame: str = "tip", nominal=None) -> dict:
    """The ``[robot]`` table as a dict (nominal defaults to zeros)."""
    return {"name": name, "convention": convention, "ee_frame": ee_frame,
            "nominal": list(nominal) if nominal is not None else [0.0] * len(rows)}


def robot_toml(rows: list[dict], header: dict | None = None, **header_kwargs) -> str:
    """TOML text of a robot file from its ``[robot]`` dict and its ``[[joints]]`` dicts."""
    header = header if header is not None else robot_header(rows, **header_kwargs)
    lines = ["[robot]"]
    lines += [f"{key} = {_literal(value)}" for key, value in header.items()]
    for row in rows:
        lines += ["", "[[joints]]"]
        lines += [f"{key} = {_literal(value)}" for key, value in row.items()]
    return "\n".join(lines) + "\n"


def three_rows() -> list[dict]:
    """A valid three-joint arm."""
    return [joint_row("j1", 0.2, 0.0, math.pi / 2),
            joint_row("j2", 0.0, 0.25, 0.0, theta_offset=0.3),
            joint_row("j3", 0.1, 0.15, -math.pi / 2, lower=-1.0, upper=1.0)]


def random_rows(rng: np.random.Generator, n: int = 7) -> list[dict]:
    """``n`` random rows with non-zero ``a`` and ``theta_offset``.

    Twists mix the usual values (0, +-pi/2, pi) with arbitrary ones.
    """
    special = [0.0, math.pi / 2, -math.pi / 2, math.pi]
    rows = []
    for i in range(n):
        alpha = special[i % 4] if rng.random() < 0.5 else float(rng.uniform(-math.pi, math.pi))
        sign = rng.choice([-1.0, 1.0], size=2)
        rows.append(joint_row(
            f"r{i + 1}", d=float(rng.uniform(-0.4, 0.4)),
            a=float(sign[0] * rng.uniform(0.02, 0.3)), alpha=alpha,
            theta_offset=float(sign[1] * rng.uniform(0.1, math.pi)),
            lower=-math.pi, upper=math.pi, mass=float(rng.uniform(0.2, 3.0)),
            radius=float(rng.uniform(0.01, 0.05))))
    return rows


# ----------------------------------------------------------------- independent DH maths
def rot_x(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    T = np.eye(4)
    T[1:3, 1:3] = [[c, -s], [s, c]]
    return T


def rot_z(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    T = np.eye(4)
    T[0:2, 0:2] = [[c, -s], [s, c]]
    return T


def trans(x: float = 0.0, y: float = 0.0, z: float = 0.0) -> np.ndarray:
    T = np.eye(4)
    T[:3, 3] = (x, y, z)
    return T


def dh_standard(d: float, a: float, alpha: float, theta: float) -> np.ndarray:
    """The paper's eq. (1) as printed in NOTES.md: ``Rz(theta) Tz(d) Tx(a) Rx(alpha)``."""
    ct, st = math.cos(theta), math.sin(theta)
    ca, sa = math.cos(alpha), math.sin(alpha)
    return np.array([
        [ct, -st * ca, st * sa, a * ct],
        [st, ct * ca, -ct * sa, a * st],
        [0.0, sa, ca, d],
        [0.0, 0.0, 0.0, 1.0],
    ])


def dh_modified(d: float, a: float, alpha: float, theta: float) -> np.ndarray:
    """Craig's modified DH: ``Rx(alpha_{i-1}) Tx(a_{i-1}) Rz(theta_i) Tz(d_i)``."""
    return rot_x(alpha) @ trans(x=a) @ rot_z(theta) @ trans(z=d)


def dh_frames(rows, q, convention: str) -> list[np.ndarray]:
    """World placements of DH frames 0..n: ``[I, A1, A1 A2, ..., A1...An]``.

    ``rows`` are dicts (as from :func:`joint_row`) or :class:`projik.DHJoint`.
    """
    transform = dh_standard if convention == "standard" else dh_modified
    frames = [np.eye(4)]
    for row, qi in zip(rows, q, strict=True):
        d, a, alpha, offset = (_field(row, key) for key in ("d", "a", "alpha", "theta_offset"))
        frames.append(frames[-1] @ transform(d, a, alpha, qi + offset))
    return frames


def _field(row, key: str) -> float:
    if isinstance(row, dict):
        return float(row.get(key, 0.0))
    return float(getattr(row, key))
