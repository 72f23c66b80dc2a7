#!/usr/bin/env python3
"""Regenerate the README's figures from the default run (``run_trajectory.py --traj linear``).

Runs it into a temporary folder, copies ``configuration.png``, ``error.png``, ``joints.png``
and ``objective.png`` into ``docs/`` and writes ``docs/figures.json``: the command and the
deterministic summary numbers the figures show, so ``tests/test_docs_figures.py`` can tell
when the committed figures no longer match a fresh run.

Usage: ``python scripts/make_docs_figures.py [--docs DIR]``. Exit codes as run_trajectory.py.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import tempfile
from pathlib import Path

from projik.cli.run_trajectory import main as run_trajectory
from projik.report.plots import FIGURES

DOCS = Path(__file__).resolve().parents[1] / "docs"
#: The run the figures show, as run_trajectory.py's arguments.
ARGS = ["--traj", "linear"]
#: Summary fields that a fresh run reproduces (timings are left out).
FIELDS = ("robot", "traj", "task", "level", "weight", "objective", "projection", "alpha",
          "kd", "dt", "steps", "status", "final_time_s", "max_position_error_m",
          "rms_position_error_m", "max_velocity_residual", "min_manipulability",
          "min_joint_limit_margin_rad", "max_projection_iterations", "singular_steps",
          "unprojected_max_position_error_m")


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
              "summary": {key: summary.get(key) for key in FIELDS}}
    (args.docs / "figures.json").write_text(json.dumps(record, indent=2) + "\n")
    print(f"figures -> {args.docs}/")
    return 0


if __name__ == "__main__":
    sys.exit(main())
