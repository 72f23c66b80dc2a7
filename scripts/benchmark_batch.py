#!/usr/bin/env python3
"""Batch throughput: :func:`projik.solve.batch.solve_many` and ``solve_ik.py --targets`` on
1 and 2 worker processes, on the same Panda poses.

Usage::

    python scripts/benchmark_batch.py                   # 20,000 poses, 3 rounds
    python scripts/benchmark_batch.py --poses 2000 --rounds 1
    python scripts/benchmark_batch.py --ray             # also Ray: local, and two nodes
    python scripts/benchmark_batch.py --loky            # also loky's workers

The poses are those of configurations drawn uniformly within the joint limits (seed 7), the
seed the middle of the ranges, 1e-5 m and rad, 5 ms per solve. ``solve_many``: solves per
second of a batch after a first small one (which starts the workers and builds their
tables). ``solve_ik.py``: solves per second of the whole run as a user starts it (the
process start, the robot, the workers and their tables included). Each round runs every
case once; the medians over the rounds are printed. The solver's own rate is the inverse of
its mean time per solve (:class:`~projik.solve.ik.IKSolver` in this process, on the same
poses): a batch cannot be faster per worker, and the ratio to it is the batch's overhead.
The same two in CPU time per solve (``1 / CPU time``) give that ratio with less of the
noise of a shared machine; ``1 / parent CPU`` is the calling process's CPU time per solve
on two workers, the ceiling of a batch's rate however many workers there are.

The CPU view: the CPU time per solve [µs] of the calling process and its workers
together (the workers read from ``/proc`` on Linux; the whole command's from the
operating system's accounting of the finished command and the workers it reaped), on 1
and 2 workers. When two workers cost about what one does, two free cores run them at
about twice the rate, whatever a shared machine's load lets the wall clock show.

``--ray`` adds the Ray backend on two workers: on a local Ray started with two CPUs, and on a local
cluster of two nodes of one CPU each (``ray.cluster_utils.Cluster``), which is how a
cluster of two machines schedules the chunks. Writes ``bench_batch.json`` to ``--out``.
Exit codes: 0 done, 2 bad arguments.
"""

from __future__ import annotations

import os

for _variable in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_variable] = "1"  # tiny arrays: BLAS threads only add noise (as in workers)

import argparse  # noqa: E402
import csv  # noqa: E402
import json  # noqa: E402
import statistics  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
import pinocchio as pin  # noqa: E402

from projik.model.loading import load_robot  # noqa: E402
from projik.solve.batch import solve_many  # noqa: E402
from projik.solve.ik import IKSolver  # noqa: E402

OPTIONS = dict(position_tolerance=1e-5, orientation_tolerance=1e-5, timeout=0.005)
SOLVE_IK = Path(__file__).with_name("solve_ik.py")


def poses(count: int):
    robot = load_robot("panda")
    q = np.random.default_rng(7).uniform(robot.lower, robot.upper, (count, robot.dof))
    return [robot.ee_pose(qi) for qi in q], 0.5 * (robot.lower + robot.upper)


#: The calling process's CPU time per solve [s] of the last batch on workers, by backend:
#: what it spends sending targets and receiving solutions, the ceiling of a batch's rate
#: however many workers there are.
PARENT_CPU: dict[str, float] = {}
#: CPU time per solve [s] of the last solver run and of the last batch on one worker (in
#: this process): on a shared machine a steadier ratio than the wall-clock rates.
CPU: dict[str, float] = {}


#: CPU time per solve [µs] of the calling process and its workers together, by case, one
#: value per round.
TOTAL_CPU: dict[str, list[float]] = {}


def workers_cpu() -> float:
    """CPU time [s] of this process's live children (Linux's ``/proc``; 0 elsewhere)."""
    total, tick = 0.0, os.sysconf("SC_CLK_TCK") if hasattr(os, "sysconf") else 100
    for entry in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = entry.read_text().rsplit(")", 1)[1].split()
        except (OSError, IndexError):
            continue
        if int(fields[1]) == os.getpid():
            total += (int(fields[11]) + int(fields[12])) / tick
    return total


def batch_rate(targets, seed, workers: int, backend: str = "processes") -> float:
    solve_many("panda", targets[:16 * workers], seed, workers=workers, backend=backend,
               **OPTIONS)
    start, cpu, children = time.perf_counter(), time.process_time(), workers_cpu()
    solve_many("panda", targets, seed, workers=workers, backend=backend, **OPTIONS)
    wall = time.perf_counter() - start
    parent = time.process_time() - cpu
    if workers > 1:
        PARENT_CPU[backend] = parent / len(targets)
    else:
        CPU["solve_many, 1 worker, 1 / CPU time"] = parent / len(targets)
    if backend != "ray":  # Ray's workers are not this process's children
        TOTAL_CPU.setdefault(f"solve_many {backend}, {workers} worker(s)", []).append(
            1e6 * (parent + workers_cpu() - children) / len(targets))
    return len(targets) / wall


def solver_rate(targets, seed) -> float:
    """The inverse of the solver's mean time per solve [1/s], in this process."""
    solver = IKSolver(load_robot("panda"), **OPTIONS)
    solver.solve(targets[0], seed)  # its table of stored starts
    start, cpu = time.perf_counter(), time.process_time()
    for target in targets:
        solver.solve(target, seed)
    CPU["solver, 1 / CPU time"] = (time.process_time() - cpu) / len(targets)
    return len(targets) / (time.perf_counter() - start)


def ray_rates(targets, seed) -> dict[str, float]:
    """Ray's rates on 2 workers of a local Ray, and on 2 workers of a local cluster of two
    one-CPU nodes (one worker is the calling process, whatever the backend)."""
    import ray
    from ray.cluster_utils import Cluster

    rates = {}
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        rates["solve_many ray, 2 worker(s)"] = batch_rate(targets, seed, 2, "ray")
    finally:
        ray.shutdown()
    cluster = Cluster(initialize_head=True, head_node_args=dict(num_cpus=1,
                                                                include_dashboard=False))
    try:
        cluster.add_node(num_cpus=1)
        ray.init(address=cluster.address, log_to_driver=False)
        cluster.wait_for_nodes()
        rates["solve_many ray, 2 nodes x 1"] = batch_rate(targets, seed, 2, "ray")
    finally:
        ray.shutdown()
        cluster.shutdown()
    return rates


def script_rate(path: Path, count: int, workers: int) -> float:
    command = [sys.executable, str(SOLVE_IK), "--robot", "panda", "--targets", str(path),
               "--out", str(path.with_name(f"solved_{workers}.csv")), "--force",
               "--workers", str(workers), "--tol", "1e-5", "--timeout", "0.005",
               "--no-progress"]
    start = time.perf_counter()
    run = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    if hasattr(os, "wait4"):  # its CPU time with its workers', none of this process's others
        _, status, usage = os.wait4(run.pid, 0)
        run.returncode = os.waitstatus_to_exitcode(status)
        TOTAL_CPU.setdefault(f"solve_ik.py, {workers} worker(s)", []).append(
            1e6 * (usage.ru_utime + usage.ru_stime) / count)
    else:
        run.wait()
    return count / (time.perf_counter() - start)


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--poses", type=int, default=20000)
    p.add_argument("--rounds", type=int, default=3)
    p.add_argument("--loky", action="store_true", help="also loky's workers (each a fresh "
                   "interpreter) on 2 workers")
    p.add_argument("--ray", action="store_true", help="also the Ray backend")
    p.add_argument("--out", type=Path, default=Path("results/bench_batch"))
    args = p.parse_args()
    if args.poses < 32 or args.rounds < 1:
        p.exit(2, "error: --poses must be at least 32 and --rounds at least 1\n")
    load = os.getloadavg()[0]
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
            rates.setdefault("solver, 1 / mean time", []).append(solver_rate(targets, seed))
            for workers in (1, 2):
                rates.setdefault(f"solve_many, {workers} worker(s)", []).append(
                    batch_rate(targets, seed, workers))
                rates.setdefault(f"solve_ik.py, {workers} worker(s)", []).append(
                    script_rate(path, args.poses, workers))
            if args.loky:
                rates.setdefault("solve_many loky, 2 worker(s)", []).append(
                    batch_rate(targets, seed, 2, "loky"))
            if args.ray:
                for name, value in ray_rates(targets, seed).items():
                    rates.setdefault(name, []).append(value)
            for backend, cpu in PARENT_CPU.items():
                rates.setdefault(f"ceiling {backend}, 1 / parent CPU", []).append(1.0 / cpu)
            for name, cpu in CPU.items():
                rates.setdefault(name, []).append(1.0 / cpu)
    medians = {name: statistics.median(values) for name, values in rates.items()}
    print(f"Panda, {args.poses} poses, median of {args.rounds} round(s) [solves/s], "
          f"load average {load:.1f} before, {os.getloadavg()[0]:.1f} after:")
    for name, values in rates.items():
        print(f"  {name:<36} {medians[name]:8.0f}   ({', '.join(f'{v:.0f}' for v in values)})")
    cpu = {name: statistics.median(values) for name, values in TOTAL_CPU.items()}
    print("CPU time per solve of the calling process and its workers together [µs], "
          "median (each round), and 2 workers / 1:")
    for name, values in TOTAL_CPU.items():
        one = cpu.get(name.replace("2 worker(s)", "1 worker(s)"))
        ratio = f"   {cpu[name] / one:.3f}" if one and name.endswith("2 worker(s)") else ""
        print(f"  {name:<36} {cpu[name]:8.1f}   ({', '.join(f'{v:.1f}' for v in values)})"
              f"{ratio}")
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "bench_batch.json").write_text(json.dumps(
        {"poses": args.poses, "rounds": args.rounds, "rates": rates, "medians": medians,
         "cpu_per_solve_us": TOTAL_CPU, "cpus": os.cpu_count()}, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
