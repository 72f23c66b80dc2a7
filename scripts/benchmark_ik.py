#!/usr/bin/env python3
"""Benchmark single-pose IK with TRAC-IK's protocol: projik, TRAC-IK and robotics-toolbox.

Usage::

    python scripts/benchmark_ik.py                  # 10,000 poses per robot
    python scripts/benchmark_ik.py --quick          # 100 poses, small batch (the test)
    python scripts/benchmark_ik.py --poses 2000 --robots panda,ur5 --out results/bench_ik/
    python scripts/benchmark_ik.py --robots all     # every serial arm of the catalogue

Protocol (TRAC-IK's): for each robot (by default the Franka Panda, the UR5 and cobot7;
``--robots all``: cobot7 and every arm of :data:`projik.model.loading.ARMS` with five joints
or more), ``--poses`` configurations drawn uniformly within the joint limits (``[-pi,
pi]`` for an unbounded joint), their end-effector poses by Pinocchio's forward kinematics
in the arm's base frame as targets, the middle of the joint ranges as the seed, a budget
of 5 ms (``--timeout``). A solve is a success when it returns within the budget and its
configuration is verified: inside the URDF limits, and at Pinocchio's forward
kinematics (a separate ``pinocchio.Data``) ``|p_d - p(q)| <= tol`` [m] and the rotation
angle of ``R_d R(q)^T`` ``<= tol`` [rad]. Times are wall times of the Python call
(``time.perf_counter``), failures included; mean, median and 99th percentile are given.

``--repeat R`` solves each target R times in a row (each solver in its turn) and counts the
fastest solve, its time and its answer: on a machine shared with other jobs a solve is
often paused for milliseconds by the scheduler, which a 5 ms budget cannot tell from a
slow solve; the fastest of three keeps most pauses out, for every solver alike. R = 1 (the
default) is TRAC-IK's protocol as it is.

On an arm of five joints the pose task (six equations on five joints, all reachable:
the targets are poses of the arm) is followed by the position task (``--task position``,
three rows; the pose targets' positions; TRAC-IK, whose Python binding has no tolerance
per component, skips it).

Solvers, on the same targets and seed, in turn by blocks of ``--block`` consecutive targets
(100 by default; the order of the solvers rotates from one block to the next, so a drift of
the machine's speed falls on all of them alike). Target by target (``--block 1``) would
charge the solver that runs after TRAC-IK for TRAC-IK's threads: each TRAC-IK solve starts
two threads and waits for them, so the calling thread often wakes on the other core, whose
caches hold none of the next solver's code and data (measured on a 2-core machine: projik's
median time on the UR5 rose from 0.044 to 0.12 ms after a TRAC-IK solve, and from 0.045 to
0.061 ms with the process pinned to one core; ``ik_LM``'s from 0.059 to 0.082 ms). The
solvers are:

- ``projik``: :class:`projik.solve.ik.IKSolver` at tol = 1e-5 and at projik's own 1e-12;
  ``projik-cold`` the same with ``warm_start=False`` (the seed, then random restarts only,
  no table of stored poses).
- ``trac-ik``: ``pytracik`` (the ``bench`` extra), solve type Speed, its own 5 ms timeout
  and ``eps = tol / sqrt(3)`` (TRAC-IK's eps bounds every component of the error, not its
  norm). pytracik 0.0.3 reads the joint limits from ``<safety_controller>`` when there is
  one (zeros on the Panda) and stores them as float32: they are reported as read, then set
  from the URDF (on TIAGo and the PR2 it reads zeros); a solution outside the real limits is
  rejected. Its chain runs from the arm's base frame to the tool; its forward kinematics
  (``pytracik.fk``) is checked against Pinocchio's on random configurations.
- ``rtb-ik_LM``: robotics-toolbox-python's C++ ``ETS.ik_LM`` (Chan's damping, 30
  iterations x 100 searches, joint limits on), ``tol = 1/2 tol^2`` (its tolerance is on
  ``E = 1/2 e^T e``). It has no time budget: a success after 5 ms counts as a failure (both
  counts are written). Its limits, as read from the URDF, are reported. Its ETS is made of
  the links' own ETS from the base frame's first child to the tool, with the joints
  numbered 0..n-1: ``Robot.ets(start=base)`` starts with the base link's own incoming
  transform or joint (a wrong pose on the Kinova, a torso joint more on TALOS), and the C++
  ``ik_LM`` does not converge on a chain that keeps the whole robot's joint numbers
  (Baxter, TIAGo, TALOS). Its forward kinematics is checked against Pinocchio's on random
  configurations (the largest deviation of the homogeneous matrices is written; above
  :data:`FK_AGREEMENT` the robot cannot be set up). For the position task, ``mask = (1, 1,
  1, 0, 0, 0)``.

Peers that are not installed are skipped. Batch throughput: solves per second of
:func:`projik.solve.batch.solve_many` on 1 and 2 worker processes (``--batch`` poses of the
Panda, after a warm-up that starts the workers).

Writes ``bench_ik.json`` to ``--out`` (default ``results/bench_ik/``) and prints a table.
Exit codes: 0 done, 1 a robot could not be set up, 2 bad arguments (one ``error:`` line).
"""

from __future__ import annotations

import os

for _variable in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_variable] = "1"  # tiny arrays: BLAS threads only add noise

import argparse  # noqa: E402
import json  # noqa: E402
import math  # noqa: E402
import platform  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
import warnings  # noqa: E402
import xml.etree.ElementTree as ET  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
import pinocchio as pin  # noqa: E402

from projik.errors import ProjikError  # noqa: E402
from projik.model.loading import ARMS, load_robot  # noqa: E402
from projik.solve.batch import solve_many  # noqa: E402
from projik.solve.ik import IKSolver  # noqa: E402
from projik.solve.starts import chain_of  # noqa: E402

ROBOTS = ("panda", "ur5", "cobot7")
#: Every name ``--robots`` accepts (``all``: those of them with five joints or more).
CATALOGUE = ("cobot7", *ARMS)
#: Fewest joints of an arm ``--robots all`` runs.
ALL_MIN_DOF = 5
#: Largest deviation [m, or 1 for a rotation entry] of a peer's forward kinematics from
#: Pinocchio's that sets it up.
FK_AGREEMENT = 1e-9
TOLERANCES = (1e-5, 1e-12)


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, exit 2
        self.exit(2, f"error: {message}\n")


def _positive_int(text):
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {value}")
    return value


def _positive_float(text):
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not (value > 0 and math.isfinite(value)):
        raise argparse.ArgumentTypeError(f"expected a positive number, got {text!r}")
    return value


def _robots(text):
    if text == "all":
        return ["all"]
    names = [n for n in text.split(",") if n]
    for n in names:
        if n not in CATALOGUE:
            raise argparse.ArgumentTypeError(f"unknown robot {n!r}; choose 'all' or from "
                                             f"{', '.join(CATALOGUE)}")
    return names


def all_arms() -> list[str]:
    """The names of ``--robots all``: cobot7 and the catalogue's arms with at least
    :data:`ALL_MIN_DOF` joints."""
    return [n for n in CATALOGUE if load_robot(n, geometry=False).dof >= ALL_MIN_DOF]


def arm_base(name: str, robot) -> str:
    """The arm's base frame (the world of its targets)."""
    if name in ARMS:
        return ARMS[name].base
    return robot.model.frames[1].name if not robot.model.existFrame("base_link") else \
        "base_link"


def tasks_of(robot) -> tuple[str, ...]:
    """The tasks benchmarked on ``robot``: the pose, and the position too on five joints."""
    return ("pose", "position") if robot.dof == 5 else ("pose",)


def build_parser():
    p = _Parser(prog="benchmark_ik.py",
                description="Single-pose IK benchmark (TRAC-IK's protocol): projik, TRAC-IK "
                            "and robotics-toolbox's ik_LM on the same targets.")
    p.add_argument("--poses", type=_positive_int, default=10000,
                   help="random reachable poses per robot (default 10000)")
    p.add_argument("--quick", action="store_true",
                   help="100 poses and a batch of 100 (overrides --poses and --batch)")
    p.add_argument("--robots", type=_robots, default=list(ROBOTS),
                   help="'all' (every catalogue arm with 5 joints or more) or a "
                        "comma-separated list of names (default: panda,ur5,cobot7)")
    p.add_argument("--timeout", type=_positive_float, default=0.005,
                   help="time budget of one solve [s] (default 0.005)")
    p.add_argument("--batch", type=_positive_int, default=4000,
                   help="Panda poses of the batch-throughput measurement (default 4000)")
    p.add_argument("--no-batch", action="store_true", help="skip the batch throughput")
    p.add_argument("--no-peers", action="store_true", help="only projik")
    p.add_argument("--block", type=_positive_int, default=100,
                   help="consecutive targets each solver solves in its turn (default 100; "
                        "1 interleaves the solvers target by target)")
    p.add_argument("--repeat", type=_positive_int, default=1,
                   help="solves of each target in a row, the fastest counted (default 1; "
                        "3 on a shared machine keeps most pauses of the process out)")
    p.add_argument("--seed", type=int, default=0, help="random seed of the targets")
    p.add_argument("--out", type=Path, default=Path("results/bench_ik"),
                   help="output folder (default results/bench_ik/)")
    p.add_argument("--scene", type=Path, default=None, metavar="FILE",
                   help="instead: the Panda's collision-aware solve against the unaware one "
                        "on collision-free targets in this scene (bench_ik_collision.json)")
    p.add_argument("--clearance", type=_positive_float, default=0.01,
                   help="with --scene: the margin [m] of every pair (default 0.01)")
    return p


# ----------------------------------------------------------------------------- set-up
def _urdf_text(robot) -> str:
    text = robot.urdf or ""
    if text.lstrip().startswith("<"):
        return text
    return Path(text).read_text()


def kinematic_urdf(robot, folder: Path) -> Path:
    """The robot's URDF without visual and collision elements (the peers need no meshes
    and cannot resolve ``package://``) nor transmissions (TALOS's arm file has some for
    joints it does not hold, which robotics-toolbox refuses), written to ``folder``."""
    root = ET.fromstring(_urdf_text(robot))
    for element in root.findall("transmission"):
        root.remove(element)
    for link in root.iter("link"):
        for tag in ("visual", "collision"):
            for element in link.findall(tag):
                link.remove(element)
    path = folder / f"{robot.name}_kinematic.urdf"
    path.write_text(ET.tostring(root, encoding="unicode"))
    return path


def base_link(urdf: Path) -> str:
    """The URDF's root link."""
    root = ET.parse(urdf).getroot()
    children = {j.find("child").get("link") for j in root.findall("joint")}
    roots = [link.get("name") for link in root.iter("link") if link.get("name") not in children]
    return roots[0]


def sample_configurations(robot, count: int, rng) -> np.ndarray:
    """``count`` configurations uniform within the limits (``[-pi, pi]`` for an unbounded
    joint), (count, n) [rad or m]."""
    chain = chain_of(robot)
    return chain.sample_low + chain.sample_span * rng.random((count, chain.n))


def seed_configuration(robot) -> np.ndarray:
    """The seed of every solve: the middle of the joint ranges (0 for an unbounded joint)."""
    return chain_of(robot).middle.copy()


def fk_deviation(fk, robot, count: int = 50, seed: int = 1) -> float:
    """Largest entry of ``|fk(q) - T(q)|`` over ``count`` random configurations, ``T``
    Pinocchio's end-effector placement as a (4, 4) matrix."""
    worst = 0.0
    for q in sample_configurations(robot, count, np.random.default_rng(seed)):
        T = robot.ee_pose(q).homogeneous
        worst = max(worst, float(np.abs(np.asarray(fk(q), dtype=float) - T).max()))
    return worst


def _check_fk(label: str, deviation: float) -> None:
    if not deviation <= FK_AGREEMENT:
        raise SetupError(f"{label}'s forward kinematics differs from Pinocchio's by "
                         f"{deviation:.3g}")


class SetupError(Exception):
    """A peer cannot be set up so that it solves the same problem."""


def make_targets(robot, count: int, seed: int):
    """``count`` configurations uniform within the limits and their poses (Pinocchio FK)."""
    model = robot.model
    data = model.createData()
    qs = sample_configurations(robot, count, np.random.default_rng(seed))
    poses = []
    for q in qs:
        pin.framesForwardKinematics(model, data, q)
        poses.append(data.oMf[robot.ee_frame_id].copy())
    return qs, poses


class Verifier:
    """Pinocchio forward kinematics on its own ``Data``, and the URDF limits."""

    def __init__(self, robot, task="pose"):
        self.task = task
        self.model = robot.model
        self.data = robot.model.createData()
        self.frame = robot.ee_frame_id
        self.lower = robot.model.lowerPositionLimit.copy()
        self.upper = robot.model.upperPositionLimit.copy()

    def residuals(self, q, target):
        """(position error [m], rotation angle [rad], inside the limits)."""
        q = np.asarray(q, dtype=float)
        if q.shape != (self.model.nq,) or not np.all(np.isfinite(q)):
            return math.inf, math.inf, False
        pin.framesForwardKinematics(self.model, self.data, q)
        M = self.data.oMf[self.frame]
        dp = float(np.linalg.norm(target.translation - M.translation))
        dr = (0.0 if self.task == "position"
              else float(np.linalg.norm(pin.log3(target.rotation @ M.rotation.T))))
        inside = bool(np.all(q >= self.lower) and np.all(q <= self.upper))
        return dp, dr, inside


class ProjikSolver:
    name = "projik"

    def __init__(self, robot, tol, timeout, warm_start=True, task="pose"):
        self.position = task == "position"
        if not warm_start:
            self.name = "projik-cold"
        self.solver = IKSolver(robot, position_tolerance=tol, orientation_tolerance=tol,
                               timeout=timeout, warm_start=warm_start)
        self.limits = {"lower": robot.model.lowerPositionLimit.tolist(),
                       "upper": robot.model.upperPositionLimit.tolist(),
                       "source": "Pinocchio model of the URDF (the reference)"}
        self.settings = {"position_tolerance": tol, "orientation_tolerance": tol,
                         "timeout_s": timeout, "warm_start": warm_start, "task": task}
        self.index = 0

    def solve(self, target, seed):
        self.index += 1
        if self.position:
            target = target.translation.copy()
        sol = self.solver.solve(target, seed, random_state=self.index)
        return sol.success, sol.q


class TracIKSolver:
    name = "trac-ik"

    def __init__(self, robot, urdf: Path, tol, timeout, base=None):
        import pytracik

        self._ik = pytracik.ik
        self.eps = tol / math.sqrt(3.0)
        self.solver = pytracik.TRAC_IK(base or base_link(urdf), robot.ee_frame,
                                       urdf.read_text(), timeout, self.eps,
                                       pytracik.SolveType.Speed)
        if pytracik.get_num_joints(self.solver) != robot.dof:
            raise SetupError(f"TRAC-IK's chain has {pytracik.get_num_joints(self.solver)} "
                             f"joints, the arm {robot.dof}")
        lower = robot.model.lowerPositionLimit
        upper = robot.model.upperPositionLimit
        read = (list(pytracik.get_joint_lower_bounds(self.solver)),
                list(pytracik.get_joint_upper_bounds(self.solver)))
        pytracik.set_joint_limits(self.solver, lower.tolist(), upper.tolist())
        after = (np.array(pytracik.get_joint_lower_bounds(self.solver)),
                 np.array(pytracik.get_joint_upper_bounds(self.solver)))
        self.limits = {
            "read_lower": read[0], "read_upper": read[1],
            "set_lower": after[0].tolist(), "set_upper": after[1].tolist(),
            "max_abs_difference_after_set": float(max(_finite_difference(after[0], lower),
                                                      _finite_difference(after[1], upper))),
            "fk_difference_vs_pinocchio": fk_deviation(
                lambda q: pytracik.fk(self.solver, q), robot),
        }
        _check_fk("TRAC-IK", self.limits["fk_difference_vs_pinocchio"])
        self.settings = {"eps": self.eps, "timeout_s": timeout, "solve_type": "Speed"}

    def solve(self, target, seed):
        p = target.translation
        x, y, z, w = pin.Quaternion(target.rotation).coeffs().tolist()
        out = np.asarray(self._ik(self.solver, seed, p[0], p[1], p[2], x, y, z, w))
        return bool(out[0] > 0), out[1:]


def _finite_difference(a, b) -> float:
    """Largest ``|a - b|`` over the entries where ``b`` (the URDF's limit) is finite."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    finite = np.isfinite(b)
    return float(np.abs(a[finite] - b[finite]).max()) if finite.any() else 0.0


def arm_ets(model, base: str, tool: str):
    """The ETS from link ``base`` to link ``tool`` of a robotics-toolbox robot: the links' own
    ETS from ``base``'s child on the path to ``tool``, the joints numbered 0..n-1."""
    from roboticstoolbox import ETS  # imported with the peer (lazy: an optional one)

    links, link = [], model.link_dict[tool]
    while link is not None and link.name != base:
        links.append(link)
        link = link.parent
    if link is None:
        raise SetupError(f"link {base!r} is not on the path from the root to {tool!r}")
    ets = ETS()
    for link in reversed(links):
        ets = ets * link.ets
    elements = list(ets)
    j = 0
    for e in elements:
        if e.isjoint:
            e.jindex = j
            j += 1
    return ETS(elements)


class RtbSolver:
    name = "rtb-ik_LM"

    def __init__(self, robot, urdf: Path, tol, base=None, task="pose"):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            import roboticstoolbox as rtb

            model = rtb.Robot.URDF(str(urdf))
        self.ets = arm_ets(model, base or base_link(urdf), robot.ee_frame)
        if self.ets.n != robot.dof:
            raise SetupError(f"ik_LM's chain has {self.ets.n} joints, the arm {robot.dof}")
        self.tol = 0.5 * tol * tol
        self.mask = np.array([1.0, 1.0, 1.0, 0.0, 0.0, 0.0]) if task == "position" else None
        qlim = np.asarray(self.ets.qlim)
        lower, upper = robot.model.lowerPositionLimit, robot.model.upperPositionLimit
        self.limits = {"read_lower": qlim[0].tolist(), "read_upper": qlim[1].tolist(),
                       "max_abs_difference": max(_finite_difference(qlim[0], lower),
                                                 _finite_difference(qlim[1], upper)),
                       "fk_difference_vs_pinocchio": fk_deviation(
                           lambda q: self.ets.fkine(q).A, robot)}
        _check_fk("ik_LM", self.limits["fk_difference_vs_pinocchio"])
        self.settings = {"tol_E": self.tol, "ilimit": 30, "slimit": 100, "method": "chan",
                         "joint_limits": True, "timeout": "none (cannot be stopped)",
                         "mask": None if self.mask is None else self.mask.tolist()}

    def solve(self, target, seed):
        sol = self.ets.ik_LM(target.homogeneous, q0=seed, tol=self.tol, joint_limits=True,
                             mask=self.mask)
        return bool(sol.success), np.asarray(sol.q, dtype=float)


# ----------------------------------------------------------------------------- running
def _verify(rec, residuals, tol, in_time):
    """Count one claimed solution: outside the limits, verified (in time or late), or not."""
    dp, dr, inside = residuals
    rec["claimed"] += 1
    if not inside:
        rec["outside_limits"] += 1
    elif dp <= tol and dr <= tol:
        rec["verified"] += 1
        rec["successes" if in_time else "verified_late"] += 1


def run_robot(name, poses, seed_q, solvers, verifier, tol, timeout, block=100, repeat=1):
    """Every solver on every target, in turn by blocks of ``block`` targets (the order of
    the solvers rotating from block to block); returns one record per solver. With
    ``repeat`` > 1 each target is solved that many times in a row and the fastest solve
    counts (its time and its answer)."""
    records = {s.name: {"times": [], "claimed": 0, "verified": 0, "successes": 0,
                        "outside_limits": 0, "verified_late": 0} for s in solvers}
    perf = time.perf_counter
    for b, first in enumerate(range(0, len(poses), block)):
        k = b % len(solvers)
        for solver in solvers[k:] + solvers[:k]:
            rec = records[solver.name]
            for target in poses[first:first + block]:
                best = None
                for _ in range(repeat):
                    t0 = perf()
                    answer = solver.solve(target, seed_q)
                    elapsed = perf() - t0
                    if best is None or elapsed < best[0]:
                        best = (elapsed, answer)
                elapsed, (claimed, q) = best
                rec["times"].append(elapsed)
                if claimed:
                    _verify(rec, verifier.residuals(q, target), tol, elapsed <= timeout)
    out = []
    n = len(poses)
    for solver in solvers:
        rec = records[solver.name]
        t = np.array(rec.pop("times")) * 1e3
        out.append({"robot": name, "solver": solver.name, "tolerance": tol, "poses": n,
                    **rec, "success_rate": rec["successes"] / n,
                    "mean_ms": float(t.mean()), "median_ms": float(np.median(t)),
                    "p99_ms": float(np.percentile(t, 99)), "max_ms": float(t.max()),
                    "settings": solver.settings, "limits": solver.limits})
    return out


def batch_throughput(count, timeout, seed):
    robot = load_robot("panda")
    qs, poses = make_targets(robot, count, seed + 7)
    mid = 0.5 * (robot.model.lowerPositionLimit + robot.model.upperPositionLimit)
    out = []
    for workers in (1, 2):
        opts = dict(position_tolerance=1e-5, orientation_tolerance=1e-5, timeout=timeout)
        solve_many("panda", poses[:8 * workers], mid, workers=workers, **opts)  # warm-up
        t0 = time.perf_counter()
        sols = solve_many("panda", poses, mid, workers=workers, **opts)
        wall = time.perf_counter() - t0
        out.append({"workers": workers, "poses": count, "wall_s": wall,
                    "solves_per_s": count / wall,
                    "successes": int(sum(s.success for s in sols))})
    return out


def table(rows) -> str:
    head = (f"{'robot':<11} {'task':<8} {'tol':>6} {'solver':<11} {'success':>16} "
            f"{'mean ms':>8} "
            f"{'median':>7} {'p99':>7}  notes")
    lines = [head, "-" * len(head)]
    for r in rows:
        notes = []
        if r["outside_limits"]:
            notes.append(f"{r['outside_limits']} outside limits rejected")
        if r["verified_late"]:
            notes.append(f"{r['verified_late']} verified after the budget")
        if r["claimed"] - r["verified"] - r["outside_limits"]:
            notes.append(f"{r['claimed'] - r['verified'] - r['outside_limits']} claims "
                         "above tol")
        lines.append(f"{r['robot']:<11} {r.get('task', 'pose'):<8} {r['tolerance']:>6.0e} "
                     f"{r['solver']:<11} "
                     f"{r['successes']:>6}/{r['poses']:<5} {100 * r['success_rate']:6.2f}% "
                     f"{r['mean_ms']:8.3f} {r['median_ms']:7.3f} {r['p99_ms']:7.3f}  "
                     + "; ".join(notes))
    return "\n".join(lines)


def summary(rows) -> str:
    """A Markdown table, one line per robot and task: the success rates of projik (at 1e-5
    and 1e-12), ``ik_LM`` and TRAC-IK at 1e-5, and projik's mean and median times over
    theirs (the ratios of the same run)."""
    by = {(r["robot"], r.get("task", "pose"), r["solver"], r["tolerance"]): r for r in rows}
    lines = ["| arm (dof), task | projik 1e-5 | projik 1e-12 | `ik_LM` | TRAC-IK | mean / "
             "`ik_LM` | median / `ik_LM` | mean / TRAC-IK | median / TRAC-IK |",
             "|---|---|---|---|---|---|---|---|---|"]
    keys = dict.fromkeys((r["robot"], r.get("task", "pose")) for r in rows)
    for robot, task in keys:
        ours = by.get((robot, task, "projik", 1e-5))
        if ours is None:
            continue
        cells = [f"{robot} ({ours['dof']}), {task}" if "dof" in ours else f"{robot}, {task}"]
        for solver, tol in (("projik", 1e-5), ("projik", 1e-12), ("rtb-ik_LM", 1e-5),
                            ("trac-ik", 1e-5)):
            r = by.get((robot, task, solver, tol))
            cells.append("-" if r is None else f"{100 * r['success_rate']:.2f} %")
        for solver in ("rtb-ik_LM", "trac-ik"):
            r = by.get((robot, task, solver, 1e-5))
            for stat in ("mean_ms", "median_ms"):
                cells.append("-" if r is None else f"{ours[stat] / r[stat]:.2f}")
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def peers() -> dict[str, bool]:
    """Which peer solvers are installed, by label."""
    available = {}
    for module, label in (("pytracik", "trac-ik"), ("roboticstoolbox", "rtb-ik_LM")):
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                __import__(module)
            available[label] = True
        except ImportError:
            available[label] = False
    return available


def package_versions() -> dict:
    """The versions of the packages measured (``None``: not installed)."""
    try:
        import importlib.metadata as md

        versions = {p: md.version(p) for p in ("pin", "numpy", "scipy", "joblib")}
        for p in ("pytracik", "roboticstoolbox-python"):
            try:
                versions[p] = md.version(p)
            except md.PackageNotFoundError:
                versions[p] = None
    except Exception:  # noqa: BLE001 - versions are informative only
        versions = {}
    return versions


# ----------------------------------------------------------------------------- collision-free
COLLISION_TOLERANCE = 1e-12  # projik's own tolerance [m, rad] in the collision comparison


class ClearanceCheck:
    """The smallest distance [m] over the Panda's self pairs (SRDF) and the scene's pairs,
    on the collision meshes, with pairs and a Pinocchio data of its own (not the solver's:
    the solver computes its distances on the meshes' convex hulls, in its own data)."""

    def __init__(self, robot, scene):
        from projik.model.collision import scene_pairs, self_collision_pairs

        self.robot = robot
        self.parts = (scene_pairs(robot, scene), self_collision_pairs(robot))

    def distance(self, q, at_least=-math.inf) -> float:
        """The smallest distance; stops at the first part below ``at_least``."""
        best = math.inf
        for part in self.parts:
            best = min(best, part.closest(self.robot, q).distance)
            if best < at_least:
                break
        return best


def collision_free_targets(robot, check, count, seed, clearance):
    """``count`` configurations uniform within the limits that keep ``clearance`` [m] on
    every pair, and their poses."""
    rng = np.random.default_rng(seed)
    lo, hi = robot.model.lowerPositionLimit, robot.model.upperPositionLimit
    qs, drawn = [], 0
    while len(qs) < count:
        q = lo + (hi - lo) * rng.random(robot.dof)
        drawn += 1
        if check.distance(q, clearance) >= clearance:
            qs.append(q)
    return qs, [robot.ee_pose(q) for q in qs], drawn


def _collision_solvers(robot, spec, clearance, timeout):
    """The collision-unaware and the collision-aware solver, by name."""
    options = dict(position_tolerance=COLLISION_TOLERANCE,
                   orientation_tolerance=COLLISION_TOLERANCE, timeout=timeout)
    return {"unaware": IKSolver(robot, **options),
            "aware": IKSolver(robot, **options, collisions=spec, clearance=clearance)}


def collision_benchmark(args) -> int:
    """``--scene FILE``: the Panda's collision-aware solve against the unaware one on the
    same collision-free targets, by blocks in turn; writes ``bench_ik_collision.json``."""
    from projik.model.collision import CollisionSpec
    from projik.model.scene import load_scene

    try:
        robot, scene = load_robot("panda"), load_scene(args.scene)
        check = ClearanceCheck(robot, scene)
        solvers = _collision_solvers(robot, CollisionSpec(scene), args.clearance,
                                     args.timeout)
    except ProjikError as exc:
        sys.stderr.write(f"error: {exc}\n")
        return 2
    n = 100 if args.quick else args.poses
    _, poses, drawn = collision_free_targets(robot, check, n, args.seed, args.clearance)
    mid = 0.5 * (robot.model.lowerPositionLimit + robot.model.upperPositionLimit)
    verifier, tol, perf = Verifier(robot), COLLISION_TOLERANCE, time.perf_counter
    names = list(solvers)
    for name in names:  # warm-up
        for target in poses[:5]:
            solvers[name].solve(target, mid)
    times = {name: [] for name in names}
    found = {name: [] for name in names}  # (index, q, in time, claimed status)
    for b, first in enumerate(range(0, n, args.block)):
        for name in names[b % 2:] + names[:b % 2]:
            for i in range(first, min(first + args.block, n)):
                t0 = perf()
                sol = solvers[name].solve(poses[i], mid, random_state=i)
                elapsed = perf() - t0
                times[name].append(elapsed)
                found[name].append((i, sol.q.copy(), sol.success, elapsed <= args.timeout,
                                    sol.status))
    rows = [_collision_row(name, found[name], times[name], poses, verifier, check, tol,
                           args.clearance, n) for name in names]
    ratio = rows[1]["mean_ms"] / rows[0]["mean_ms"]
    result = {"protocol": {"robot": "panda", "scene": str(args.scene), "poses": n,
                           "configurations_drawn": drawn, "clearance_m": args.clearance,
                           "tolerance": tol, "timeout_s": args.timeout, "seed": args.seed,
                           "block": args.block, "seed_configuration":
                               "middle of the joint ranges",
                           "targets": "poses of configurations drawn uniformly within the "
                                      "limits that keep the clearance on every pair",
                           "verified": "Pinocchio FK at tol, inside the limits, returned "
                                       "within the budget, and every pair at least the "
                                       "clearance apart on the meshes (own pairs and data)"},
              "rows": rows, "mean_ratio_aware_to_unaware": ratio,
              "machine": {"python": platform.python_version(), "cpu_count": os.cpu_count(),
                          "platform": platform.platform(), "versions": package_versions()}}
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "bench_ik_collision.json").write_text(json.dumps(result, indent=2))
    for r in rows:
        print(f"panda {r['solver']:<8} collision-free verified {r['collision_free']:>6}/{n} "
              f"({100 * r['collision_free_rate']:6.2f} %), solved {r['solved']:>6}, "
              f"in collision {r['in_collision']:>4}; mean {r['mean_ms']:.3f} ms, median "
              f"{r['median_ms']:.3f} ms, p99 {r['p99_ms']:.3f} ms")
    print(f"mean time aware / unaware: {ratio:.2f}; wrote "
          f"{args.out / 'bench_ik_collision.json'}")
    return 0


def _collision_row(name, found, times, poses, verifier, check, tol, clearance, n) -> dict:
    """One solver's record: solved (pose verified, in time), collision-free (and every
    pair at ``clearance``), reported in collision, and the times [ms]."""
    solved = free = collided = 0
    for i, q, success, in_time, status in found:
        collided += status == "in collision"
        dp, dr, inside = verifier.residuals(q, poses[i])
        if success and in_time and inside and dp <= tol and dr <= tol:
            solved += 1
            free += check.distance(q, clearance) >= clearance
    t = np.array(times) * 1e3
    return {"solver": name, "poses": n, "solved": solved, "collision_free": free,
            "collision_free_rate": free / n, "in_collision": collided,
            "mean_ms": float(t.mean()), "median_ms": float(np.median(t)),
            "p99_ms": float(np.percentile(t, 99)), "max_ms": float(t.max())}


def bench_robot(name, args, poses_n, peers_available, folder: Path) -> list[dict]:
    """Every solver on ``name``'s targets, for each of its tasks and tolerances (rows of
    :func:`run_robot`, with their task); :class:`SetupError`, ``ProjikError``, ``OSError``
    when the robot or a peer cannot be set up."""
    robot = load_robot(name, geometry=False)
    urdf = kinematic_urdf(robot, folder)
    base = arm_base(name, robot)
    _, poses = make_targets(robot, poses_n, args.seed)
    mid = seed_configuration(robot)
    rows = []
    for task in tasks_of(robot):
        verifier = Verifier(robot, task)
        for tol in TOLERANCES:
            solvers = [ProjikSolver(robot, tol, args.timeout, task=task),
                       ProjikSolver(robot, tol, args.timeout, warm_start=False, task=task)]
            if peers_available.get("trac-ik") and task == "pose":
                solvers.append(TracIKSolver(robot, urdf, tol, args.timeout, base))
            if peers_available.get("rtb-ik_LM"):
                solvers.append(RtbSolver(robot, urdf, tol, base, task))
            for s in solvers:  # warm-up: first calls load code and caches
                for target in poses[:5]:
                    s.solve(target, mid)
            new = run_robot(name, poses, mid, solvers, verifier, tol, args.timeout,
                            args.block, args.repeat)
            for r in new:
                r["task"], r["dof"] = task, robot.dof
            print(table(new), flush=True)
            rows += new
    return rows


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    if args.scene is not None:
        warnings.filterwarnings("ignore", category=UserWarning)
        return collision_benchmark(args)
    poses_n = 100 if args.quick else args.poses
    batch_n = 100 if args.quick else args.batch
    warnings.filterwarnings("ignore", category=UserWarning)
    peers_available = {} if args.no_peers else peers()
    names = all_arms() if args.robots == ["all"] else args.robots
    rows = []
    started = time.time()
    with tempfile.TemporaryDirectory() as tmp:
        for name in names:
            try:
                rows += bench_robot(name, args, poses_n, peers_available, Path(tmp))
            except (SetupError, ProjikError, OSError, ET.ParseError) as exc:
                sys.stderr.write(f"error: cannot set up {name}: {exc}\n")
                return 1
    batch = [] if args.no_batch else batch_throughput(batch_n, args.timeout, args.seed)
    versions = package_versions()
    result = {"protocol": {"poses": poses_n, "robots": names, "timeout_s": args.timeout,
                           "seed": args.seed, "block": args.block,
                           "repeat": args.repeat,
                           "seed_configuration": "middle of the joint ranges",
                           "success": "verified by Pinocchio FK at tol (m, rad), inside "
                                      "the URDF limits, returned within the budget"},
              "machine": {"python": platform.python_version(), "cpu_count": os.cpu_count(),
                          "platform": platform.platform(), "versions": versions},
              "rows": rows, "batch": batch, "wall_s": time.time() - started,
              "peers_installed": peers_available}
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "bench_ik.json").write_text(json.dumps(result, indent=2))
    print()
    print(table(rows))
    print()
    print(summary(rows))
    for b in batch:
        print(f"batch (Panda, {b['poses']} poses, 1e-5): {b['workers']} worker(s): "
              f"{b['solves_per_s']:.0f} solves/s ({b['successes']} solved)")
    print(f"wrote {args.out / 'bench_ik.json'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
