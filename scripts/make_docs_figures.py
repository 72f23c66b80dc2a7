#!/usr/bin/env python3
"""Regenerate the README's figures from the default run (``run_trajectory.py --traj linear``).

Runs it into a temporary folder, copies ``configuration.png``, ``error.png``, ``joints.png``
and ``objective.png`` into ``docs/`` and writes ``docs/figures.json``: the command and the
deterministic summary numbers the figures show, so ``tests/test_docs_figures.py`` can tell
when the committed figures no longer match a fresh run.

It also draws ``speed_limits.png`` for the limits page: the paper's line in 0.4 s on cobot7
three ways, the speed and acceleration limits held in the step (``--limits hard``), the
same limits met by toppra's timing (``--limits hard --retime``) and the paper's law
literally (``--limits soft``): each joint's speed over its limit (the larger of the command
and the recorded motion) and the path's rate :math:`s = d\tau / dt`. Its durations go to
``figures.json`` (``speed_limits``).

Usage: ``python scripts/make_docs_figures.py [--docs DIR]``. Exit codes as run_trajectory.py.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import tempfile
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from projik import load_robot
from projik.cli.run_trajectory import main as run_trajectory
from projik.model.limits import velocity_limits
from projik.paths.retiming import retime, retime_and_track
from projik.paths.trajectories import LinearTrajectory
from projik.report.limits import recorded_speeds
from projik.report.plots import FIGURES
from projik.solve.objectives import Manipulability
from projik.solve.saturation import MotionLimits
from projik.solve.step import TrackingConfig
from projik.solve.tracking import track

DOCS = Path(__file__).resolve().parents[1] / "docs"
#: The run the figures show, as run_trajectory.py's arguments.
ARGS = ["--traj", "linear"]
#: Summary fields that a fresh run reproduces (timings are left out).
FIELDS = ("robot", "traj", "task", "level", "weight", "objective", "projection", "alpha",
          "kd", "dt", "steps", "status", "final_time_s", "max_position_error_m",
          "rms_position_error_m", "max_velocity_residual", "min_manipulability",
          "min_joint_limit_margin_rad", "max_projection_iterations", "singular_steps",
          "unprojected_max_position_error_m")
#: The fast line of ``speed_limits.png`` [s].
FAST_LINE = 0.4


def _speed_runs(robot):
    """The fast line three ways, as ``(title, history, s(t), duration [s])``, and toppra's
    time-optimal duration [s] within the same limits (margin 1)."""
    path = LinearTrajectory(duration=FAST_LINE)

    def run(limits, p=path):
        return track(robot, p, TrackingConfig(limits=limits), Manipulability("position"))

    accel = MotionLimits.from_robot(robot).acceleration
    hard, free, soft = run("hard"), run("ranges"), run("soft")
    timed = retime_and_track(robot, path, lambda p: run("hard", p), geometric=free,
                             acceleration_limit=accel)
    optimal = retime(robot, path, free.history.t, free.history.q, margin=1.0,
                     acceleration_limit=accel).duration
    rate = timed.path.warp(timed.result.history.t)[1]
    runs = [("limits in the step (--limits hard)", hard.history, hard.history.scale),
            ("toppra's timing (--limits hard --retime)", timed.result.history, rate),
            ("the paper's law (--limits soft)", soft.history, np.ones(len(soft.history)))]
    return [(title, h, s, float(h.t[-1])) for title, h, s in runs], optimal


def speed_figure(robot, out: Path) -> dict:
    """Draw ``speed_limits.png`` into ``out``; returns its numbers (durations [s])."""
    runs, optimal = _speed_runs(robot)
    limit = velocity_limits(robot)
    fig = Figure(figsize=(11.0, 5.2), dpi=110)
    FigureCanvasAgg(fig)
    axes = fig.subplots(2, 3, sharex=True, sharey="row", height_ratios=[2.2, 1.0])
    end = max(duration for *_, duration in runs)
    for column, (title, h, s, duration) in enumerate(runs):
        top, bottom = axes[0, column], axes[1, column]
        ratio = np.abs(recorded_speeds(h.t, h.qdot, h.q)) / limit
        for j in range(ratio.shape[1]):
            top.plot(h.t, ratio[:, j], lw=1.0, label=f"q{j + 1}")
        top.axhline(1.0, color="k", ls="--", lw=0.8)
        top.set_title(f"{title}\n{duration:.3f} s = {duration / optimal:.2f} x toppra's "
                      f"{optimal:.3f} s", fontsize=9)
        bottom.plot(h.t, s, color="tab:red", lw=1.2)
        bottom.set_xlabel("t [s]")
        bottom.set_xlim(0.0, end)
    axes[0, 0].set_ylabel("|joint speed| / limit")
    axes[1, 0].set_ylabel("path rate s = dτ/dt")
    axes[0, 2].legend(fontsize=7, ncol=2, loc="upper right")
    fig.suptitle(f"cobot7, the paper's line in {FAST_LINE:g} s: joint speeds and the path's "
                 "rate", fontsize=10)
    fig.subplots_adjust(left=0.07, right=0.99, bottom=0.09, top=0.84, wspace=0.08,
                        hspace=0.1)
    fig.savefig(out / "speed_limits.png")
    record = {"robot": "cobot7", "duration_nominal_s": FAST_LINE,
              "duration_toppra_s": float(optimal)}
    for key, (_, h, _, duration) in zip(("hard", "retime", "soft"), runs, strict=True):
        record[f"duration_{key}_s"] = duration
        record[f"max_speed_ratio_{key}"] = float(np.max(
            np.abs(recorded_speeds(h.t, h.qdot, h.q)) / limit))
    return record


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--docs", type=Path, default=DOCS,
                        help=f"folder to write the figures into (default: {DOCS})")
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        code = run_trajectory([*ARGS, "--out", tmp, "--no-html"])
        if code != 0:
            return code
        summary = json.loads((Path(tmp) / "summary.json").read_text())
        args.docs.mkdir(parents=True, exist_ok=True)
        for name in FIGURES:
            shutil.copyfile(Path(tmp) / f"{name}.png", args.docs / f"{name}.png")
    record = {"command": "python scripts/run_trajectory.py " + " ".join(ARGS),
              "figures": [f"{name}.png" for name in FIGURES],
              "summary": {key: summary.get(key) for key in FIELDS},
              "speed_limits": speed_figure(load_robot("cobot7"), args.docs)}
    (args.docs / "figures.json").write_text(json.dumps(record, indent=2) + "\n")
    print(f"figures -> {args.docs}/")
    return 0


if __name__ == "__main__":
    sys.exit(main())
