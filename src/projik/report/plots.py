"""Figures of a run, after the seed paper's Figs. 3 and 4, drawn on matplotlib's Agg canvas.

:func:`write_figures` writes four PNGs:

- ``configuration.png``: the arm (segments between joint origins, then to the end
  effector) at a few instants, in 3-D with equal axis scaling, with the desired path, the
  end-effector trace and the obstacle spheres (Fig. 3a/4a);
- ``error.png``: :math:`|e_1|, |e_2|, |e_3|` and :math:`\\lVert e\\rVert` [m] against time on a
  log scale, and the same run without projection when given (Fig. 3b/4b);
- ``joints.png``: :math:`q_1 \\dots q_n` [rad] against time with the joint limits (Fig. 3c/4c),
  and a last panel of the joint velocities [rad/s] with their limits :math:`\\pm\\dot q_{i,\\max}`;
- ``objective.png``: the null-space objective :math:`\\phi(q)` against time, and the obstacle
  clearance [m] when there are obstacles.

Each figure is also available as a function returning a :class:`~matplotlib.figure.Figure`;
none touches pyplot or the global backend, so the module is safe in any program.

Writing the four files is part of every run, so they are drawn cheaply: fixed margins
(:data:`MARGINS`) instead of matplotlib's constrained layout (which measured every text and
tick label twice per save, about half of the time), labels in plain Unicode text (``q₁``,
``‖e‖``, decades as ``10⁻¹⁴``) instead of mathtext (a parser that costs more than drawing
the curves), and a faster PNG compression level.
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import matplotlib
import numpy as np
import pinocchio as pin
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.ticker import FuncFormatter, NullFormatter

from ..errors import InvalidParameter
from ..model.limits import UNLIMITED_POSITION, velocity_limits
from ..model.robot import Robot
from ..solve.objectives import Sphere
from ..solve.tracking import TrackingResult

#: Errors are drawn on a log axis: exact zeros are raised to this floor [m].
ERROR_FLOOR = 1e-18
DPI = 110
FIGSIZE = (8.0, 5.0)
FIGSIZE_TALL = (8.0, 6.0)
#: How many instants ``configuration.png`` draws the arm at.
INSTANTS = 7
FIGURES = ("configuration", "error", "joints", "objective")
#: Fixed margins of each figure, as fractions of its width and height (room for the
#: suptitle, the axes titles and the tick and axis labels at :data:`DPI`).
MARGINS = {
    "configuration": {"left": 0.0, "right": 1.0, "bottom": 0.03, "top": 0.9},
    "error": {"left": 0.095, "right": 0.98, "bottom": 0.1, "top": 0.865},
    "joints": {"left": 0.085, "right": 0.985, "bottom": 0.085, "top": 0.885,
               "wspace": 0.2, "hspace": 0.16},
    "objective": {"left": 0.125, "right": 0.98, "bottom": 0.1, "top": 0.865,
                  "hspace": 0.12},
}


#: zlib level of the PNG files (matplotlib's default 6 costs a third more for 10 % smaller).
PNG_COMPRESSION = 3
_SUBSCRIPTS = str.maketrans("0123456789", "₀₁₂₃₄₅₆₇₈₉")
_SUPERSCRIPTS = str.maketrans("0123456789-", "⁰¹²³⁴⁵⁶⁷⁸⁹⁻")


def subscript(number: int) -> str:
    """``number`` in Unicode subscript digits (``12`` -> ``₁₂``)."""
    return str(number).translate(_SUBSCRIPTS)


def decade_label(value: float, _pos=None) -> str:
    """Tick label of a log axis: ``10⁻¹⁴`` for a power of ten, nothing otherwise."""
    if not (value > 0 and math.isfinite(value)):
        return ""
    exponent = round(math.log10(value))
    if abs(value / 10.0**exponent - 1.0) > 1e-9:
        return ""
    return "10" + str(exponent).translate(_SUPERSCRIPTS)


def _new_figure(name: str, size=FIGSIZE) -> Figure:
    fig = Figure(figsize=size, dpi=DPI)
    fig.subplots_adjust(**MARGINS[name])
    FigureCanvasAgg(fig)
    return fig


def _rows(points) -> np.ndarray:
    """``points`` as a (K, 3) array of finite rows (empty for ``None``)."""
    if points is None:
        return np.empty((0, 3))
    p = np.asarray(points, float).reshape(-1, 3)
    return p[np.all(np.isfinite(p), axis=1)]


def _no_samples(ax) -> None:
    text = getattr(ax, "text2D", ax.text)  # a 3-D axes places 2-D text with text2D
    text(0.5, 0.5, "no samples", transform=ax.transAxes, ha="center", va="center",
         color="0.4")


def instant_indices(rows: int, count: int = INSTANTS) -> np.ndarray:
    """``count`` history rows evenly spread from the first to the last (fewer if short)."""
    if rows <= 0:
        return np.zeros(0, dtype=int)
    return np.unique(np.round(np.linspace(0, rows - 1, min(count, rows))).astype(int))


# --------------------------------------------------------------------- configuration
def arm_points(robot: Robot, q, data: pin.Data | None = None) -> np.ndarray:
    """Joint origins [m] from the base to the end-effector's joint, then the end effector.

    Follows the parents of the end-effector's joint, so the polyline is the kinematic chain
    even when the model has other branches. Shape (m + 1, 3).
    """
    model = robot.model
    data = data if data is not None else model.createData()
    pin.forwardKinematics(model, data, np.asarray(q, float))
    chain, j = [], robot.ee_joint_id
    while True:
        chain.append(j)
        if j == 0:
            break
        j = model.parents[j]
    oMf = pin.updateFramePlacement(model, data, robot.ee_frame_id)
    return np.array([data.oMi[j].translation for j in reversed(chain)] + [oMf.translation])


def _sphere_surface(ax, sphere: Sphere, **style) -> np.ndarray:
    u, v = np.meshgrid(np.linspace(0, 2 * np.pi, 24), np.linspace(0, np.pi, 12))
    c, r = np.asarray(sphere.centre, float), float(sphere.radius)
    x, y, z = (c[0] + r * np.cos(u) * np.sin(v), c[1] + r * np.sin(u) * np.sin(v),
               c[2] + r * np.cos(v))
    ax.plot_surface(x, y, z, **style)
    return c + r * np.vstack((np.eye(3), -np.eye(3)))


def _equal_axes(ax, points: np.ndarray) -> None:
    """Same scale on x, y and z: a cube around ``points``."""
    lo, hi = points.min(axis=0), points.max(axis=0)
    centre, half = 0.5 * (lo + hi), 0.5 * max(float(np.max(hi - lo)), 0.1) * 1.05
    ax.set_xlim(centre[0] - half, centre[0] + half)
    ax.set_ylim(centre[1] - half, centre[1] + half)
    ax.set_zlim(centre[2] - half, centre[2] + half)
    ax.set_box_aspect((1.0, 1.0, 1.0))


def configuration_figure(robot: Robot, result: TrackingResult, *, title: str = "",
                         trajectory_points=None, obstacles=(), instants: int = INSTANTS
                         ) -> Figure:
    """The arm at ``instants`` instants along the path, in 3-D (paper Fig. 3a/4a)."""
    import mpl_toolkits.mplot3d  # noqa: F401  (registers the "3d" projection)

    fig = _new_figure("configuration", FIGSIZE_TALL)
    ax = fig.add_subplot(projection="3d")
    h = result.history
    seen = [np.zeros((1, 3))]
    path = _rows(trajectory_points)
    if len(path):
        ax.plot(*path.T, color="tab:green", lw=4.0, alpha=0.45, label="desired path")
        seen.append(path)
    trace = _rows(h.x)
    if len(trace):
        ax.plot(*trace.T, "--", color="tab:red", lw=1.2, label="end-effector trace")
        seen.append(trace)
    cmap = matplotlib.colormaps["viridis"]
    data = robot.model.createData()
    rows = instant_indices(len(h), instants)
    for j, k in enumerate(rows):
        arm = arm_points(robot, h.q[k], data)
        colour = cmap(0.9 * j / max(len(rows) - 1, 1))
        ax.plot(*arm.T, "-o", color=colour, lw=2.0, ms=3, label=f"arm, t = {h.t[k]:.2f} s")
        seen.append(arm)
    for sphere in obstacles:
        seen.append(_sphere_surface(ax, sphere, color="tab:purple", alpha=0.35, lw=0))
    if len(rows) == 0:
        _no_samples(ax)
    _equal_axes(ax, np.concatenate(seen))
    ax.view_init(elev=22, azim=-40)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    ax.set_title("Configuration along the path")
    ax.legend(loc="upper left", fontsize="x-small", bbox_to_anchor=(-0.05, 1.0))
    if title:
        fig.suptitle(title)
    return fig


# ---------------------------------------------------------------------------- error
def error_plot_data(result: TrackingResult, baseline: TrackingResult | None = None
                    ) -> dict[str, np.ndarray]:
    """The arrays ``error.png`` plots [s], [m].

    ``t``; ``e1, e2, e3``: :math:`|e_i|` with ``e = x_desired - x``; ``norm``:
    :math:`\\lVert e\\rVert`; with ``baseline``, ``baseline_t`` and ``baseline_norm``. Errors
    below :data:`ERROR_FLOOR` are raised to it for the log axis; NaN stays NaN (not drawn).
    """
    h = result.history
    e = np.abs(h.error)
    data = {"t": h.t.copy(),
            "e1": np.maximum(e[:, 0], ERROR_FLOOR),
            "e2": np.maximum(e[:, 1], ERROR_FLOOR),
            "e3": np.maximum(e[:, 2], ERROR_FLOOR),
            "norm": np.maximum(h.position_error_norm, ERROR_FLOOR)}
    if baseline is not None:
        data["baseline_t"] = baseline.history.t.copy()
        data["baseline_norm"] = np.maximum(baseline.history.position_error_norm, ERROR_FLOOR)
    return data


def error_figure(result: TrackingResult, baseline: TrackingResult | None = None, *,
                 title: str = "") -> Figure:
    """Position errors against time, log scale (paper Fig. 3b/4b)."""
    data = error_plot_data(result, baseline)
    fig = _new_figure("error")
    ax = fig.add_subplot()
    marker = "o" if len(data["t"]) == 1 else None
    for key, colour, label in (("e1", "tab:blue", "|e₁| (x)"),
                               ("e2", "tab:orange", "|e₂| (y)"),
                               ("e3", "tab:green", "|e₃| (z)")):
        ax.plot(data["t"], data[key], color=colour, lw=0.8, marker=marker, label=label)
    ax.plot(data["t"], data["norm"], color="black", lw=1.4, marker=marker,
            label="‖e‖")
    if "baseline_norm" in data:
        ax.plot(data["baseline_t"], data["baseline_norm"], "--", color="tab:red", lw=1.4,
                marker="o" if len(data["baseline_t"]) == 1 else None,
                label="‖e‖ without projection")
    ax.set_yscale("log")
    ax.yaxis.set_major_formatter(FuncFormatter(decade_label))
    ax.yaxis.set_minor_formatter(NullFormatter())
    if len(data["t"]) == 0:
        ax.set_ylim(ERROR_FLOOR, 1.0)
        _no_samples(ax)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("position error [m]")
    ax.set_title("End-effector position error e = x_desired − x"
                 f" (zeros drawn at {ERROR_FLOOR:.0e} m)")
    ax.grid(True, which="major", alpha=0.3)
    ax.legend(fontsize="small", ncols=2)
    if title:
        fig.suptitle(title)
    return fig


# --------------------------------------------------------------------------- joints
def joints_figure(robot: Robot, result: TrackingResult, *, title: str = "") -> Figure:
    """Joint positions against time with the joint limits (paper Fig. 3c/4c), and the
    joint velocities with their velocity limits in the panel after the last joint."""
    h = result.history
    n = robot.dof
    cols = 2 if n > 1 else 1
    rows = math.ceil((n + 1) / cols)
    fig = _new_figure("joints", FIGSIZE_TALL)
    axes = np.atleast_1d(fig.subplots(rows, cols, sharex=True, squeeze=False)).ravel()
    lower, upper = robot.lower, robot.upper
    marker = "o" if len(h) == 1 else None
    for i, ax in enumerate(axes):
        if i == n:
            velocity_panel(ax, robot, result)
            continue
        if i > n:
            ax.set_axis_off()
            continue
        ax.plot(h.t, h.q[:, i], color="tab:blue", lw=1.2, marker=marker, label="qᵢ")
        column = h.q[:, i]
        column = column[np.isfinite(column)]
        values = [float(column.min()), float(column.max())] if len(column) else []
        for limit in (lower[i], upper[i]):
            if np.isfinite(limit) and abs(limit) < UNLIMITED_POSITION:
                ax.axhline(limit, color="tab:red", ls="--", lw=1.0, label="joint limits")
                values.append(float(limit))
        if values:
            lo, hi = min(values), max(values)
            pad = 0.08 * max(hi - lo, 0.1)
            ax.set_ylim(lo - pad, hi + pad)
        ax.set_ylabel(f"q{subscript(i + 1)} [{robot.joint_units[i]}]")
        ax.grid(True, alpha=0.3)
        if i == 0:
            handles, labels = ax.get_legend_handles_labels()
            unique = dict(zip(labels, handles, strict=True))
            ax.legend(unique.values(), unique.keys(), fontsize="x-small", loc="best")
        if len(h) == 0:
            _no_samples(ax)
    for ax in axes[-cols:]:
        ax.set_xlabel("time [s]")
    fig.suptitle((title + "\n" if title else "") + "Joint positions and limits")
    return fig


def velocity_panel(ax, robot: Robot, result: TrackingResult) -> None:
    """Joint velocities [rad/s] against time, one colour per joint, each with its velocity
    limits :math:`\\pm\\dot q_{i,\\max}` dashed in the same colour (joints without a limit
    draw none)."""

    h = result.history
    limits = velocity_limits(robot)
    colours = matplotlib.colormaps["tab10"]
    marker = "o" if len(h) == 1 else None
    for i, name in enumerate(robot.joint_names):
        colour = colours(i % 10)
        label = f"{name}" + (f" (±{limits[i]:.2f})" if np.isfinite(limits[i]) else "")
        ax.plot(h.t, h.qdot[:, i], color=colour, lw=1.0, marker=marker, label=label)
        if np.isfinite(limits[i]):
            for sign in (1.0, -1.0):
                ax.axhline(sign * limits[i], color=colour, ls="--", lw=0.8)
    ax.set_ylabel(r"$\dot q_i$ [rad/s]")
    ax.set_title("joint velocities and limits", fontsize="small")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize="xx-small", ncols=2, loc="best")
    if len(h) == 0:
        _no_samples(ax)


# ------------------------------------------------------------------------ objective
def objective_label(result: TrackingResult) -> str:
    """Axis label of :math:`\\phi` for the run's objective, with its unit."""
    name = result.objective
    if name == "manipulability":
        unit = "[m³]" if result.config.task == "position" else "[-] (mixed units)"
        return "manipulability √det(J Jᵀ) " + unit
    if name == "joint-limits":
        return "joint-limit distance φ (11) [-]"
    if name == "obstacle":
        return "obstacle clearance φ [m]"
    if name == "none":
        return "φ = 0 (no objective)"
    return f"φ ({name})"


def clearance_panel(ax, t, clearance: dict) -> None:
    """The smallest distance of the collision pairs against time, against the margin.

    Args:
        ax: The axes.
        t: Times [s], (N,).
        clearance: ``margin`` (:math:`d_s` [m]), ``cap`` [m] (a sample where no pair is
            nearer reads ``cap``) and, per kind (``self``, ``scene``), the smallest
            distance [m] at every sample, (N,).
    """
    cap, margin = clearance["cap"], clearance["margin"]
    labels = {"self": "robot's own links", "scene": "robot and scene"}
    for kind, color in (("self", "tab:green"), ("scene", "tab:brown")):
        d = clearance.get(kind)
        if d is not None and np.isfinite(d).any():
            low = float(np.nanmin(d))
            note = f"min {low:.4f} m" if low < cap else f"farther than {cap:g} m"
            ax.plot(t, np.minimum(d, cap), color=color, lw=1.2,
                    label=f"{labels[kind]} ({note})")
    ax.axhline(margin, color="tab:red", lw=0.9, ls="--", label=f"margin {margin:g} m")
    ax.axhline(0.0, color="tab:red", lw=0.8, label="contact")
    ax.set_ylabel(f"smallest distance [m]\n(shown up to {cap:g} m)")
    ax.legend(fontsize="small")


def objective_figure(result: TrackingResult, *, title: str = "",
                     clearance: dict | None = None) -> Figure:
    """The objective :math:`\\phi(q)` against time, the obstacle clearance if any and
    the smallest distance of the collision pairs against the margin, when given
    (``clearance``: see :func:`clearance_panel`)."""
    h = result.history
    obstacle = np.isfinite(h.clearance).any() if len(h) else False
    separate = obstacle and result.objective != "obstacle"
    pairs = clearance is not None and len(h) > 0
    fig = _new_figure("objective", FIGSIZE_TALL if pairs else FIGSIZE)
    axes = fig.subplots(1 + separate + pairs, 1, sharex=True, squeeze=False).ravel()
    marker = "o" if len(h) == 1 else None
    ax = axes[0]
    ax.plot(h.t, h.phi, color="tab:blue", lw=1.4, marker=marker, label="φ(q)")
    ax.set_ylabel(objective_label(result))
    ax.set_title(f"Null-space objective: {result.objective}")
    if pairs:
        clearance_panel(axes[-1], h.t, clearance)
    if obstacle:
        target = axes[1] if separate else ax
        target.plot(h.t, h.clearance, "--" if not separate else "-", color="tab:purple",
                    lw=1.2, marker=marker, label="clearance to the nearest obstacle")
        target.axhline(0.0, color="tab:red", lw=0.8, label="contact")
        if separate:
            target.set_ylabel("obstacle clearance [m]")
        target.legend(fontsize="small")
    for a in axes:
        a.grid(True, alpha=0.3)
        if len(h) == 0:
            _no_samples(a)
    axes[-1].set_xlabel("time [s]")
    if title:
        fig.suptitle(title)
    return fig


# ---------------------------------------------------------------------------- files
def _save(fig: Figure, path: Path) -> Path:
    """Write ``fig`` as PNG through a temporary file, so a crash leaves no half image."""
    tmp = path.with_name(path.name + ".tmp")
    try:
        fig.savefig(tmp, format="png", dpi=DPI, pil_kwargs={"compress_level": PNG_COMPRESSION})
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return path


def write_figures(robot: Robot, result: TrackingResult, out_dir: str | Path, *,
                  title: str, trajectory_points, baseline: TrackingResult | None = None,
                  obstacles=(), only=None, clearance=None) -> dict[str, Path]:
    """Write ``configuration.png``, ``error.png``, ``joints.png`` and ``objective.png``.

    Args:
        robot: The robot of the run.
        result: The run.
        out_dir: Output folder (created).
        title: Figure title: robot, trajectory, level and weighting.
        trajectory_points: Desired path [m], (K, 3).
        baseline: The same run without projection, drawn in ``error.png``.
        obstacles: Obstacle spheres to draw in ``configuration.png``.
        only: Names of the figures to write (default: all of :data:`FIGURES`); two
            processes can share the work this way.
        clearance: The smallest distance of the collision pairs over time, drawn in
            ``objective.png`` against the margin (:func:`clearance_panel`), or ``None``.

    Returns:
        Figure name (``configuration``, ``error``, ``joints``, ``objective``) -> file.

    Raises:
        InvalidParameter: for a name in ``only`` that is not one of :data:`FIGURES`.
    """
    names = FIGURES if only is None else tuple(only)
    unknown = [name for name in names if name not in FIGURES]
    if unknown:
        raise InvalidParameter(f"unknown figure(s) {', '.join(map(repr, unknown))}; choose "
                               f"from {', '.join(FIGURES)}")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    draw = {
        "configuration": lambda: configuration_figure(robot, result, title=title,
                                                      trajectory_points=trajectory_points,
                                                      obstacles=obstacles),
        "error": lambda: error_figure(result, baseline, title=title),
        "joints": lambda: joints_figure(robot, result, title=title),
        "objective": lambda: objective_figure(result, title=title, clearance=clearance),
    }
    return {name: _save(draw[name](), out / f"{name}.png")
            for name in FIGURES if name in names}


__all__ = ["write_figures", "error_plot_data", "clearance_panel", "configuration_figure",
           "error_figure",
           "joints_figure", "velocity_panel", "objective_figure", "arm_points", "instant_indices",
           "objective_label", "ERROR_FLOOR", "FIGURES"]
