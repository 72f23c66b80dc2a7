#!/usr/bin/env python3
"""Batch throughput: :func:`projik.solve.batch.solve_many` and ``solve_ik.py --targets`` on
1 and 2 worker processes, on the same Panda poses.

Usage::

    python scripts/benchmark_batch.py                   # 20,000 poses, 3 rounds
    python scripts/benchmark_batch.py --poses 2000 --rounds 1

The poses are those of configurations drawn uniformly within the joint limits (seed 7), the
seed the middle of the ranges, 1e-5 m and rad, 5 ms per solve. ``solve_many``: solves per
second of a batch after a first small one (which starts the workers and builds their
tables). ``solve_ik.py``: solves per second of the whole run as a user starts it (the
process start, the robot, the workers and their tables included). Each round runs every
case once; the medians over the rounds are printed. Exit codes: 0 done, 2 bad arguments.
"""

from __future__ import annotations

import argparse
import csv
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pinocchio as pin

from projik.model.loading import load_robot
from projik.solve.batch import solve_many

OPTIONS = dict(position_tolerance=1e-5, orientation_tolerance=1e-5, timeout=0.005)
SOLVE_IK = Path(__file__).with_name("solve_ik.py")


def poses(count: int):
    robot = load_robot("panda")
    q = np.random.default_rng(7).uniform(robot.lower, robot.upper, (count, robot.dof))
    return [robot.ee_pose(qi) for qi in q], 0.5 * (robot.lower + robot.upper)


def batch_rate(targets, seed, workers: int) -> float:
    solve_many("panda", targets[:16 * workers], seed, workers=workers, **OPTIONS)
    start = time.perf_counter()
    solve_many("panda", targets, seed, workers=workers, **OPTIONS)
    return len(targets) / (time.perf_counter() - start)


def script_rate(path: Path, count: int, workers: int) -> float:
    command = [sys.executable, str(SOLVE_IK), "--robot", "panda", "--targets", str(path),
               "--out", str(path.with_name(f"solved_{workers}.csv")), "--force",
               "--workers", str(workers), "--tol", "1e-5", "--timeout", "0.005",
               "--no-progress"]
    start = time.perf_counter()
    subprocess.run(command, capture_output=True, check=False)
    return count / (time.perf_counter() - start)


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--poses", type=int, default=20000)
    p.add_argument("--rounds", type=int, default=3)
    args = p.parse_args()
    if args.poses < 32 or args.rounds < 1:
        p.exit(2, "error: --poses must be at least 32 and --rounds at least 1\n")
    targets, seed = poses(args.poses)
    rates: dict[str, list[float]] = {}
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "targets.csv"
        with path.open("w", newline="") as fh:
            writer = csv.writer(fh)
            writer.writerow(["x", "y", "z", "qw", "qx", "qy", "qz"])
            for T in targets:
                x, y, z, w = pin.Quaternion(T.rotation).coeffs()
                writer.writerow([*T.translation, w, x, y, z])
        for _ in range(args.rounds):
            for workers in (1, 2):
                rates.setdefault(f"solve_many, {workers} worker(s)", []).append(
                    batch_rate(targets, seed, workers))
                rates.setdefault(f"solve_ik.py, {workers} worker(s)", []).append(
                    script_rate(path, args.poses, workers))
    print(f"Panda, {args.poses} poses, median of {args.rounds} round(s) [solves/s]:")
    for name, values in rates.items():
        print(f"  {name:<26} {statistics.median(values):8.0f}   "
              f"({', '.join(f'{v:.0f}' for v in values)})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
