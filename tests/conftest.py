"""Shared fixtures: the two bundled robots, loaded once per test session.

Tests only read them (Pinocchio's data is scratch space that every call overwrites). The
batches' saved start tables go to a folder of the session, not the user's cache (the
scripts the tests run inherit it).
"""

import os
import tempfile

import pytest

from projik.model.loading import load_robot
from projik.model.robot import Robot

os.environ.setdefault("PROJIK_CACHE", tempfile.mkdtemp(prefix="projik-cache-"))


@pytest.fixture(scope="session")
def cobot7() -> Robot:
    return load_robot("cobot7")


@pytest.fixture(scope="session")
def panda() -> Robot:
    return load_robot("panda")


@pytest.fixture(params=["cobot7", "panda"])
def robot(request) -> Robot:
    """Each test that takes ``robot`` runs on both bundled robots."""
    return request.getfixturevalue(request.param)
