"""Writers of a run's results: ``trajectory.csv`` (one row per step) and ``summary.json``.

Both are written through a temporary file and renamed, so a crash or an interrupt never
leaves half a file. :func:`remove_previous_outputs` clears what an earlier run wrote into
the same folder.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path

import numpy as np

from ..solve.tracking import TrackingResult
from .limits import clearance_summary, limit_summary


def csv_header(dof: int, joint_units: list[str] | None = None) -> list[str]:
    """``t, q1..qN, qd1..qdN, x, y, z, xd, yd, zd, err, phi, proj_iters``.

    The joint columns are in rad and rad/s; those of a prismatic joint (``joint_units[i]``
    is ``m``) are named ``qI[m]`` and ``qdI[m/s]``.
    """
    units = list(joint_units or ["rad"] * dof)
    q = [f"q{i}" + ("[m]" if units[i - 1] == "m" else "") for i in range(1, dof + 1)]
    qd = [f"qd{i}" + ("[m/s]" if units[i - 1] == "m" else "") for i in range(1, dof + 1)]
    return ["t"] + q + qd + ["x", "y", "z", "xd", "yd", "zd", "err", "phi", "proj_iters"]


#: The files a ``run_trajectory.py`` run writes into its output folder (the figures of
#: :data:`projik.report.plots.FIGURES` as PNG).
OUTPUT_FILES = ("trajectory.csv", "summary.json", "configuration.png", "error.png",
                "joints.png", "objective.png", "animation.html")


def remove_previous_outputs(out: Path) -> list[str]:
    """Remove the :data:`OUTPUT_FILES` (and their ``.tmp`` leftovers) that an earlier run
    left in ``out``, so that a run's folder never mixes two runs; other files stay.
    Returns the names removed."""
    removed = []
    for name in OUTPUT_FILES:
        for path in (Path(out) / name, Path(out) / (name + ".tmp")):
            if path.is_file() or path.is_symlink():
                path.unlink()
                removed.append(path.name)
    return removed


def _atomic_write(path: Path, text: str) -> None:
    tmp = path.with_name(path.name + ".tmp")
    try:
        tmp.write_text(text)
        os.replace(tmp, path)
    except BaseException:  # an interrupt or a full disk: no half file is left behind
        tmp.unlink(missing_ok=True)
        raise


def write_summary(path: Path, summary: dict) -> None:
    """Write ``summary`` as JSON (non-finite numbers as ``null``) through a temporary file."""
    _atomic_write(Path(path), json.dumps(_json_ready(summary), indent=2) + "\n")


def write_trajectory_csv(path: Path, result: TrackingResult,
                         joint_units: list[str] | None = None) -> None:
    """The history as CSV with a header row (units: s, rad, rad/s, m; m and m/s for the
    prismatic joints of ``joint_units``)."""
    h = result.history
    dof = h.q.shape[1]
    table = np.column_stack([h.t, h.q, h.qdot, h.x, h.x_desired, h.position_error_norm,
                             h.phi, h.projection_iterations]) if len(h) else np.empty((0, 0))
    lines = [",".join(csv_header(dof, joint_units))]
    if len(table):  # Python floats, whose repr is the shortest that reads back exactly
        iterations = table[:, -1].astype(int).tolist()
        lines += [",".join(map(repr, values)) + f",{iters}"
                  for values, iters in zip(table[:, :-1].tolist(), iterations, strict=True)]
    _atomic_write(Path(path), "\n".join(lines) + "\n")


def _json_ready(value):
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _json_ready(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_ready(v) for v in value]
    if isinstance(value, np.generic):
        return _json_ready(value.item())
    return value


def write_results(out: Path, result: TrackingResult, meta: dict, joint_names: list[str],
                  baseline: TrackingResult | None = None,
                  joint_units: list[str] | None = None, *, robot=None, obstacles=None,
                  duration: float | None = None, self_pairs=None, scene_pairs=None) -> dict:
    """Write ``trajectory.csv`` and ``summary.json`` into ``out``; return the summary.

    Args:
        out: Output folder (created).
        result: The run.
        meta: ``robot`` and ``traj`` names (and anything else to record).
        joint_names: Names of the joints, in order.
        baseline: The same run without projection; its max error joins the summary.
        joint_units: ``rad`` or ``m`` per joint (``Robot.joint_units``), for the CSV header.
        robot: The robot of the run: its limits give the fields of
            :func:`~projik.report.limits.limit_summary` (velocity ratio, range crossings,
            collision, ``stop_reason``). obstacles: The obstacle spheres, for the
            collision. duration: The path's duration [s], to tell a finished run.
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    summary = {**meta, **result.summary(), "joints": list(joint_names)}
    if robot is not None:
        summary.update(limit_summary(result, robot, obstacles, duration))
        summary.update(clearance_summary(result.history.t, result.history.q, robot,
                                         self_pairs, scene_pairs))
    if baseline is not None:
        b = baseline.summary()
        summary["unprojected_max_position_error_m"] = b["max_position_error_m"]
        summary["unprojected_max_velocity_residual"] = b["max_velocity_residual"]
    write_trajectory_csv(out / "trajectory.csv", result, joint_units)
    write_summary(out / "summary.json", summary)
    return summary
