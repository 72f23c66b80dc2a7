"""``scripts/make_srdf.py``: the self-collision pairs of a robot without an SRDF, by sampling.

It samples the robot's postures within its joint ranges and writes the SRDF that leaves out
the link pairs that are adjacent, in contact at the nominal posture, in contact at every
posture, or at none (:mod:`projik.model.srdf`), as MoveIt's setup assistant does. The
self-collision check of ``run_trajectory.py`` then reads it from beside the robot's file.

Exit codes: 0 written, 2 bad input (one ``error:`` line), 130 or 143 interrupted (nothing
written: the file is written whole at the end).
"""

from __future__ import annotations

import time
import warnings
from pathlib import Path

from ..errors import ProjikError
from ..model.loading import load_robot
from ..model.srdf import REASONS, SAMPLES, generate_srdf, robot_file, write_srdf
from .interrupts import run_whole
from .parsing import Parser, integer_at_least


def build_parser() -> Parser:
    p = Parser(prog="make_srdf.py",
               description="Write the SRDF of a robot's self-collision pairs, found by "
                           "sampling its postures within the joint ranges.")
    p.add_argument("--robot", default="cobot7",
                   help="cobot7, a catalogue name, a .toml or a .urdf (with --ee) "
                        "(default cobot7)")
    p.add_argument("--ee", default=None, help="end-effector frame of a .urdf robot")
    p.add_argument("--samples", type=integer_at_least(100), default=SAMPLES,
                   help=f"postures to sample (default {SAMPLES})")
    p.add_argument("--seed", type=integer_at_least(0), default=0,
                   help="seed of the postures (default 0)")
    p.add_argument("--out", type=Path, default=None, metavar="FILE",
                   help="SRDF to write (default: NAME.srdf beside the robot's own file)")
    p.add_argument("--force", action="store_true", help="overwrite an existing --out")
    return p


def _run(args) -> int:
    spec = args.robot if args.ee is None else (args.robot, args.ee)
    robot = load_robot(spec)
    out = args.out
    if out is None:
        source = robot_file(robot)
        if source is None:
            raise ProjikError(f"robot '{robot.name}' has no file to write beside: give --out")
        out = source.with_suffix(".srdf")
    if out.exists() and not args.force:
        raise ProjikError(f"{out} exists: --force overwrites it")
    started = time.perf_counter()
    generated = generate_srdf(robot, args.samples, args.seed)
    write_srdf(generated, out)
    counts = generated.counts()
    left = ", ".join(f"{counts[r]} {r.lower()}" for r in REASONS)
    print(f"{out}: {counts['kept']} link pairs kept, left out {left} "
          f"({args.samples} postures, {time.perf_counter() - started:.1f} s)")
    return 0


def main(argv=None) -> int:
    """Entry point of ``scripts/make_srdf.py`` (exit codes: see the module docstring)."""
    warnings.filterwarnings("ignore", category=UserWarning)
    return run_whole(_run, build_parser().parse_args(argv))
