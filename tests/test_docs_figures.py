"""The README's figures in docs/: valid images, and still the figures of the default run
(scripts/make_docs_figures.py rerun into a temporary folder must reproduce their numbers)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
from matplotlib.image import imread

REPO = Path(__file__).resolve().parents[1]
DOCS = REPO / "docs"
SCRIPT = REPO / "scripts" / "make_docs_figures.py"
FIGURES = ("configuration", "error", "joints", "objective")
EXACT = 1e-12  # [m] errors are ~1e-15 m: a fresh run agrees far below this
STALE = "docs/ is stale: run `python scripts/make_docs_figures.py` and commit docs/"


@pytest.fixture(scope="module")
def committed() -> dict:
    return json.loads((DOCS / "figures.json").read_text())


@pytest.fixture(scope="module")
def fresh(tmp_path_factory) -> tuple[Path, dict]:
    out = tmp_path_factory.mktemp("docs")
    proc = subprocess.run([sys.executable, str(SCRIPT), "--docs", str(out)], cwd=REPO,
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    return out, json.loads((out / "figures.json").read_text())


def test_docs_figures_are_valid_images(committed):
    assert committed["figures"] == [f"{name}.png" for name in FIGURES]
    for name in FIGURES:
        image = imread(DOCS / f"{name}.png")
        height, width = image.shape[:2]
        assert width > 300 and height > 200, name
        assert image[..., :3].std() > 0.05, f"{name}.png is blank"


def test_docs_figures_match_a_fresh_run(committed, fresh):
    out, record = fresh
    assert record["command"] == committed["command"]
    new, old = record["summary"], committed["summary"]
    assert set(new) == set(old), STALE
    for key in ("robot", "traj", "task", "level", "weight", "objective", "projection",
                "alpha", "kd", "dt", "steps", "status", "max_projection_iterations",
                "singular_steps"):
        assert new[key] == old[key], f"{key}: {old[key]!r} -> {new[key]!r}; {STALE}"
    assert new["status"] == "ok"
    for key in ("max_position_error_m", "rms_position_error_m"):
        assert abs(new[key] - old[key]) < EXACT, f"{key}; {STALE}"
    for key in ("min_manipulability", "min_joint_limit_margin_rad", "final_time_s",
                "unprojected_max_position_error_m"):
        assert new[key] == pytest.approx(old[key], rel=1e-6), f"{key}; {STALE}"
    for name in FIGURES:  # same pixel size as the committed ones
        assert imread(out / f"{name}.png").shape == imread(DOCS / f"{name}.png").shape, name
