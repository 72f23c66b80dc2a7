"""Shared fixtures: the two bundled robots, loaded once per test session, and the Panda's
collision pairs with the example scene.

Tests only read them (Pinocchio's data is scratch space that every call overwrites). The
batches' saved start tables go to a folder of the session, not the user's cache (the
scripts the tests run inherit it).
"""

import os
import tempfile
from pathlib import Path

import pytest

from projik.model.collision import scene_pairs, self_collision_pairs
from projik.model.loading import load_robot
from projik.model.robot import Robot
from projik.model.scene import load_scene

os.environ.setdefault("PROJIK_CACHE", tempfile.mkdtemp(prefix="projik-cache-"))


@pytest.fixture(scope="session")
def cobot7() -> Robot:
    return load_robot("cobot7")


@pytest.fixture(scope="session")
def panda() -> Robot:
    return load_robot("panda")


@pytest.fixture(scope="session")
def pair_sets(panda):
    """The Panda's self-collision pairs and its pairs against the example scene of a table
    and a shelf (``examples/panda_table_shelf.toml``)."""
    scene = load_scene(Path(__file__).resolve().parents[1] / "examples" / "panda_table_shelf.toml")
    return self_collision_pairs(panda), scene_pairs(panda, scene)


@pytest.fixture(params=["cobot7", "panda"])
def robot(request) -> Robot:
    """Each test that takes ``robot`` runs on both bundled robots."""
    return request.getfixturevalue(request.param)
