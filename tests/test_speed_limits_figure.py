"""The limits page's figure of the fast line three ways (docs/speed_limits.png): a valid
image, numbers that say what the page says (the limits held in the step, toppra's timing
faster but within a quarter, the paper's law beyond them), and still those of a fresh run
of scripts/make_docs_figures.py's drawing."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from matplotlib.image import imread
from script_helpers import load_script

from projik import load_robot

REPO = Path(__file__).resolve().parents[1]
DOCS = REPO / "docs"
STALE = "docs/ is stale: run `python scripts/make_docs_figures.py` and commit docs/"


def _script():
    return load_script(REPO / "scripts" / "make_docs_figures.py", "make_docs_figures")


@pytest.fixture(scope="module")
def committed() -> dict:
    return json.loads((DOCS / "figures.json").read_text())["speed_limits"]


def test_the_figure_is_an_image_and_its_numbers_are_those_of_the_page(committed):
    image = imread(DOCS / "speed_limits.png")
    assert image.shape[1] > 800 and image.shape[0] > 400
    assert image[..., :3].std() > 0.05
    toppra = committed["duration_toppra_s"]
    assert committed["max_speed_ratio_hard"] <= 1.0 + 1e-9  # held in the step
    assert committed["max_speed_ratio_retime"] <= 1.0 + 1e-9
    assert committed["max_speed_ratio_soft"] > 2.0  # the paper's law: beyond them
    assert toppra < committed["duration_retime_s"] < committed["duration_hard_s"]
    assert committed["duration_hard_s"] <= 1.25 * toppra
    assert committed["duration_soft_s"] == committed["duration_nominal_s"] == 0.4
    page = (DOCS / "limits.md").read_text()
    assert "(speed_limits.png)" in page
    for key in ("duration_hard_s", "duration_retime_s", "duration_toppra_s"):
        assert f"{committed[key]:.3f}" in page, key
    assert f"{committed['max_speed_ratio_soft']:.2f}" in page


def test_a_fresh_drawing_gives_the_committed_numbers(committed, tmp_path):
    fresh = _script().speed_figure(load_robot("cobot7"), tmp_path)
    assert set(fresh) == set(committed), STALE
    for key, value in committed.items():
        if isinstance(value, float):
            assert fresh[key] == pytest.approx(value, rel=1e-6), f"{key}; {STALE}"
        else:
            assert fresh[key] == value, f"{key}; {STALE}"
    assert imread(tmp_path / "speed_limits.png").shape == imread(DOCS / "speed_limits.png").shape
