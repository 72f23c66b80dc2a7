"""The figures: valid PNGs of the intended size, drawn from exactly the run's arrays (the
error data, the arm's joint origins, the joint limits, the clearance), and no crash on an
empty or one-row history."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from matplotlib.image import imread

from projik.paths.trajectories import make_trajectory
from projik.report.plots import (
    DPI,
    ERROR_FLOOR,
    FIGURES,
    INSTANTS,
    arm_points,
    configuration_figure,
    error_figure,
    error_plot_data,
    joints_figure,
    objective_figure,
    objective_label,
    write_figures,
)
from projik.solve.objectives import Sphere, make_objective
from projik.solve.tracking import TrackingConfig, track

OBSTACLE = Sphere((0.40, 0.0, 0.52), 0.06)
TITLE = "cobot7, linear path, velocity level, W = I"


@pytest.fixture(scope="module")
def trajectory():
    return make_trajectory("linear", duration=1.0)


@pytest.fixture(scope="module")
def runs(cobot7, trajectory):
    """The run, the same run without projection, and a run with an obstacle."""
    config = TrackingConfig(dt=0.01)
    result = track(cobot7, trajectory, config, make_objective("manipulability", cobot7))
    baseline = track(cobot7, trajectory, replace(config, projection="none"),
                     make_objective("manipulability", cobot7))
    with_obstacle = track(cobot7, trajectory, config, make_objective("manipulability", cobot7),
                          obstacles=[OBSTACLE])
    for r in (result, baseline, with_obstacle):
        assert r.status == "ok", r.message
    return result, baseline, with_obstacle


@pytest.fixture(scope="module")
def written(cobot7, trajectory, runs, tmp_path_factory):
    result, baseline, _ = runs
    out = tmp_path_factory.mktemp("figures")
    return write_figures(cobot7, result, out, title=TITLE,
                         trajectory_points=trajectory.points(100), baseline=baseline,
                         obstacles=[OBSTACLE])


def _check_png(path, size_in):
    image = imread(path)
    height, width = image.shape[:2]
    assert (width, height) == (round(size_in[0] * DPI), round(size_in[1] * DPI))
    assert width > 300 and height > 200
    assert image[..., :3].std() > 0.05  # not a blank canvas
    return image


def test_write_figures_writes_four_valid_pngs(written, tmp_path):
    assert set(written) == set(FIGURES)
    sizes = {"configuration": (8, 6), "error": (8, 5), "joints": (8, 6), "objective": (8, 5)}
    for name, path in written.items():
        assert path.name == f"{name}.png" and path.is_file()
        assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        _check_png(path, sizes[name])
    assert not list(written["error"].parent.glob("*.tmp"))  # no temporary file left behind


def test_error_plot_data_is_the_history(runs):
    result, baseline, _ = runs
    h = result.history
    data = error_plot_data(result, baseline)
    np.testing.assert_array_equal(data["t"], h.t)
    for i, key in enumerate(("e1", "e2", "e3")):
        np.testing.assert_array_equal(data[key],
                                      np.maximum(np.abs(h.x_desired[:, i] - h.x[:, i]),
                                                 ERROR_FLOOR))
    np.testing.assert_array_equal(data["norm"],
                                  np.maximum(np.linalg.norm(h.error, axis=1), ERROR_FLOOR))
    np.testing.assert_array_equal(data["baseline_t"], baseline.history.t)
    np.testing.assert_array_equal(data["baseline_norm"],
                                  np.maximum(baseline.history.position_error_norm, ERROR_FLOOR))
    assert set(error_plot_data(result)) == {"t", "e1", "e2", "e3", "norm"}
    # the projection is what keeps the error tiny: the figure shows the gap
    assert data["norm"].max() < 1e-9 < data["baseline_norm"].max()


def test_error_figure_draws_exactly_that_data(runs):
    result, baseline, _ = runs
    data = error_plot_data(result, baseline)
    ax = error_figure(result, baseline, title=TITLE).axes[0]
    assert ax.get_yscale() == "log"
    lines = ax.get_lines()
    assert len(lines) == 5
    for line, key in zip(lines, ("e1", "e2", "e3", "norm", "baseline_norm"), strict=True):
        np.testing.assert_array_equal(line.get_ydata(), data[key])
    assert "[m]" in ax.get_ylabel() and "[s]" in ax.get_xlabel()


def test_configuration_figure_draws_the_arm_at_the_instants(cobot7, runs, trajectory):
    result = runs[0]
    h = result.history
    fig = configuration_figure(cobot7, result, title=TITLE,
                               trajectory_points=trajectory.points(50), obstacles=[OBSTACLE])
    ax = fig.axes[0]
    arms = [line for line in ax.get_lines() if line.get_label().startswith("arm, t = ")]
    assert len(arms) == INSTANTS
    first, last = arms[0].get_data_3d(), arms[-1].get_data_3d()
    # the arm polylines end at the recorded end-effector positions of the first/last rows
    np.testing.assert_allclose([c[-1] for c in first], h.x[0], atol=1e-12)
    np.testing.assert_allclose([c[-1] for c in last], h.x[-1], atol=1e-12)
    # the base first, then one point per joint, then the end effector
    assert len(first[0]) == cobot7.dof + 2
    np.testing.assert_allclose(arm_points(cobot7, h.q[0])[-1], h.x[0], atol=1e-12)
    spans = [np.diff(lim)[0] for lim in (ax.get_xlim(), ax.get_ylim(), ax.get_zlim())]
    np.testing.assert_allclose(spans, spans[0], rtol=1e-9)  # equal axis scaling
    assert all(label in (ax.get_xlabel() + ax.get_ylabel() + ax.get_zlabel())
               for label in ("x [m]", "y [m]", "z [m]"))
    assert TITLE in fig.get_suptitle()


def test_joints_figure_marks_the_limits(cobot7, runs):
    result = runs[0]
    fig = joints_figure(cobot7, result, title=TITLE)
    axes = [ax for ax in fig.axes if ax.axison]
    assert len(axes) == cobot7.dof + 1  # the joints, then their velocities
    for i, ax in enumerate(axes[:-1]):
        q_line, *limits = ax.get_lines()
        np.testing.assert_array_equal(q_line.get_ydata(), result.history.q[:, i])
        levels = sorted(line.get_ydata()[0] for line in limits)
        np.testing.assert_allclose(levels, [cobot7.lower[i], cobot7.upper[i]])
        assert "[rad]" in ax.get_ylabel()
    # the velocity panel: one curve per joint, then its +-limit lines in the same colour
    lines = axes[-1].get_lines()
    curves = [line for line in lines if len(line.get_xdata()) == len(result.history.t)
              and line.get_linestyle() == "-"]
    assert len(curves) == cobot7.dof
    for i, curve in enumerate(curves):
        np.testing.assert_array_equal(curve.get_ydata(), result.history.qdot[:, i])
        levels = sorted(line.get_ydata()[0] for line in lines
                        if line.get_linestyle() == "--" and line.get_color() == curve.get_color())
        np.testing.assert_allclose(levels, [-cobot7.velocity_limit[i], cobot7.velocity_limit[i]])
    assert "[rad/s]" in axes[-1].get_ylabel()


def test_objective_figure_labels_and_clearance(runs):
    result, _, with_obstacle = runs
    fig = objective_figure(result, title=TITLE)
    assert len(fig.axes) == 1  # no obstacle, no clearance panel
    np.testing.assert_array_equal(fig.axes[0].get_lines()[0].get_ydata(), result.history.phi)
    assert "manipulability" in fig.axes[0].get_ylabel()
    fig = objective_figure(with_obstacle, title=TITLE)
    assert len(fig.axes) == 2
    np.testing.assert_array_equal(fig.axes[1].get_lines()[0].get_ydata(),
                                  with_obstacle.history.clearance)
    assert "[m]" in fig.axes[1].get_ylabel()
    for name, unit in (("obstacle", "[m]"), ("joint-limits", "(11)"), ("none", "0")):
        assert unit in objective_label(replace(result, objective=name))


@pytest.mark.parametrize("rows", [0, 1])
def test_short_histories_still_draw(cobot7, runs, trajectory, tmp_path, rows):
    result, baseline, _ = runs
    short = replace(result, history=result.history.truncate(rows))
    written = write_figures(cobot7, short, tmp_path, title=TITLE,
                            trajectory_points=trajectory.points(20),
                            baseline=replace(baseline, history=baseline.history.truncate(rows)))
    for path in written.values():
        assert imread(path).shape[0] > 200
    data = error_plot_data(short)
    assert all(len(v) == rows for v in data.values())
