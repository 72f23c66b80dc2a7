"""Objective (12) on every collision pair: its value is the smallest pair distance coal
finds, its gradient that of finite differences (in penetration too), and
``--objective obstacle --scene FILE`` runs without ``--obstacle`` spheres."""

from __future__ import annotations

import json

import numpy as np
import pytest
from coal_checks import distances_along
from dh_models import REPO
from script_helpers import run_trajectory

from projik.errors import InvalidParameter
from projik.solve.objectives import ObstacleDistance, PairDistance, Sphere, make_objective

SCENE = REPO / "examples" / "panda_table_shelf.toml"


def smallest(robot, pair_sets, q) -> float:
    """The smallest distance [m] over every pair at ``q``, on the convex hulls (what the
    objective measures), with data of the test's own."""
    return min(float(distances_along(robot, pairs.hulls(robot).geometry_model, q)[0])
               for pairs in pair_sets)


def test_the_value_and_gradient_are_those_of_the_closest_pair(panda, pair_sets):
    objective = PairDistance(panda, pair_sets)
    rng = np.random.default_rng(4)
    signs = set()
    for _ in range(10):
        q = panda.nominal + rng.normal(0.0, 1.0, panda.dof)
        phi, grad = objective.evaluate(panda, panda.kinematics(q), gain=2.0)
        assert phi == pytest.approx(smallest(panda, pair_sets, q), abs=1e-9)
        assert objective.pair[0].startswith("panda_")
        signs.add(phi > 0)
        h, fd = 1e-6, np.zeros(panda.dof)
        for i in range(panda.dof):
            step = np.zeros(panda.dof)
            step[i] = h
            fd[i] = (objective.evaluate(panda, panda.kinematics(q + step))[0]
                     - objective.evaluate(panda, panda.kinematics(q - step))[0]) / (2 * h)
        np.testing.assert_allclose(grad, 2.0 * fd, atol=1e-7)
    assert signs == {True, False}  # clear postures and penetrating ones


def test_make_objective_takes_the_pairs_or_the_spheres(panda, pair_sets):
    assert isinstance(make_objective("obstacle", panda, pairs=list(pair_sets)), PairDistance)
    spheres = [Sphere((0.4, 0.0, 0.4), 0.05)]
    assert isinstance(make_objective("obstacle", panda, obstacles=spheres, pairs=[None]),
                      ObstacleDistance)
    with pytest.raises(InvalidParameter):
        PairDistance(panda, [None])


def test_the_command_line_pushes_from_the_scene_without_spheres(tmp_path):
    out = tmp_path / "run"
    proc = run_trajectory("--robot", "panda", "--scene", SCENE, "--start", "0.307,0,0.487",
                          "--end", "0.6,0,0.7", "--duration", "0.5", "--dt", "0.005",
                          "--objective", "obstacle", "--no-plots", "--no-html", "--out", out,
                          cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["objective"] == "obstacle" and summary["status"] == "ok"
    assert summary["max_position_error_m"] <= 1e-12
    assert "min scene distance [m]" in proc.stdout and "/ shelf, t = " in proc.stdout
