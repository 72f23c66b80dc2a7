"""Shared fixtures: the two bundled robots, loaded once per test session.

Tests only read them (Pinocchio's data is scratch space that every call overwrites).
"""

import pytest

from projik.model.loading import load_robot
from projik.model.robot import Robot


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
