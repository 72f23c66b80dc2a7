"""Instructions per step of projik's tracking loop, counted by callgrind: a noise-free
companion to ``benchmark.py`` for comparing two versions of the code.

Timings on a shared machine move by tens of percent from run to run; the number of
instructions executed does not. This script runs each configuration under
``valgrind --tool=callgrind`` with collection switched on only around the stepping loop
(through a three-line C helper that it compiles with the valgrind client-request header),
and prints instructions per step:

- the ``Tracker`` cases: :meth:`projik.solve.tracking.Tracker.run` itself, unchanged. Collection
  starts when its ``ik.reset`` (the start projection) returns and stops at the clock
  reading that ends its loop (``loop_time``); the work done once per run (sampling the
  path, the start projection, the history) is not counted. The script checks that the
  bracket held: no step before it started, every step before it stopped.
- ``cobot7-step-api``: a user's control loop over the step API, ``ik.reset(q0,
  targets[0])`` then ``result = ik.step(targets[k], dt)`` per target (made ahead), with
  collection toggled around that loop.

``*-soft`` cases use ``TrackingConfig(limits="soft")`` (the joint ranges not held),
``*-hard`` ones ``limits="hard"`` (the speed and acceleration limits held too; on this path
none binds, so they count the tests of every step; ``"hard"`` is the default); the others
``limits="ranges"`` (the joint ranges held, the speeds only reported).
``cobot7-velocity-identity-saturated`` is ``-hard`` with one joint's speed limit set to
:data:`SLOW_JOINT`: that joint runs at its limit on most steps (saturated in the null
space, the others doing the task), and the row counts what a saturated step costs.
``panda-turning`` turns the tool by ``rotate`` = ``benchmark.PANDA_ROTATE`` [rad] over the
Panda's line (scaled like the line when the run is shorter than 5000 steps).

Needs ``valgrind`` (Debian: ``apt-get install valgrind``, which brings the header) and a C
compiler. Usage::

    python scripts/count_instructions.py            # every case
    python scripts/count_instructions.py --steps 500 cobot7-velocity-identity
"""

from __future__ import annotations

import argparse
import ctypes
import math
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time as _time
from pathlib import Path
from typing import NamedTuple

HELPER = """#include <valgrind/callgrind.h>
void projik_toggle_collect(void) { CALLGRIND_TOGGLE_COLLECT; }
"""


class Case(NamedTuple):
    """One counted configuration (both projections, manipulability objective, dt 1 ms)."""

    robot: str
    task: str
    level: str
    weight: str
    limits: str = "ranges"  # TrackingConfig.limits
    loop: str = "tracker"   # "tracker": Tracker.run; "step-api": the user's loop
    turning: bool = False   # the Panda's line with the tool turning (benchmark.PANDA_ROTATE)
    slow_joint: tuple[int, float] | None = None  # (joint, speed limit [rad/s]) set low


#: The saturated row's joint (index) and the speed limit it gets [rad/s]: a tenth of its
#: peak speed on the line, so that it runs at its limit on most steps (``*-saturated``).
SLOW_JOINT = (2, 0.05)

#: name -> case: the rows with targets, the step API, the ranges not held, a turning tool
CASES = {
    "cobot7-velocity-identity": Case("cobot7", "position", "velocity", "identity"),
    "cobot7-acceleration-mass": Case("cobot7", "position", "acceleration", "mass"),
    "panda-velocity-identity": Case("panda", "pose", "velocity", "identity"),
    "cobot7-step-api": Case("cobot7", "position", "velocity", "identity", loop="step-api"),
    "cobot7-velocity-identity-soft": Case("cobot7", "position", "velocity", "identity",
                                          limits="soft"),
    "cobot7-acceleration-mass-soft": Case("cobot7", "position", "acceleration", "mass",
                                          limits="soft"),
    "panda-turning": Case("panda", "pose", "velocity", "identity", turning=True),
    "cobot7-velocity-identity-hard": Case("cobot7", "position", "velocity", "identity",
                                          limits="hard"),
    "cobot7-acceleration-mass-hard": Case("cobot7", "position", "acceleration", "mass",
                                          limits="hard"),
    "cobot7-velocity-identity-saturated": Case("cobot7", "position", "velocity", "identity",
                                               limits="hard", slow_joint=SLOW_JOINT),
}


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, exit 2
        self.exit(2, f"error: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(description=__doc__.split("\n\n")[0])
    parser.add_argument("cases", nargs="*", metavar="CASE",
                        help=f"one of {', '.join(CASES)} (default: all)")
    parser.add_argument("--steps", type=int, default=2000, help="steps of 1 ms (default 2000)")
    return parser


def _child(name: str, steps: int, helper: str) -> None:
    """Inside valgrind: one warm-up run, then one run with collection toggled around the
    loop; prints the number of steps and the largest errors."""
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    import benchmark as bench

    import projik.solve.tracking as tracking
    from projik import load_robot
    from projik.solve.objectives import Manipulability
    from projik.solve.step import ProjectedIK
    from projik.solve.tracking import Tracker, TrackingConfig

    toggle = ctypes.CDLL(helper).projik_toggle_collect
    case = CASES[name]
    robot = load_robot(case.robot)
    if case.slow_joint is not None:
        joint, limit = case.slow_joint
        robot.model.velocityLimit[joint] = limit
    if case.robot == "panda":
        rotate = bench.PANDA_ROTATE if case.turning else None
        bench_case = bench._from_nominal("p", robot, case.task, bench.PANDA_OFFSET, steps,
                                         rotate)
    else:
        line = bench._line(bench.POINT_A, bench.POINT_B, steps)
        bench_case = bench.Case("c", robot, case.task, line, steps)
    config = TrackingConfig(task=case.task, level=case.level, weight=case.weight,
                            projection="both", alpha=bench.ALPHA, dt=bench.DT,
                            limits=case.limits)

    if case.loop == "step-api":
        targets = bench.step_api_targets(bench_case, robot.nominal)
        dt = bench.DT

        def user_loop(collect: bool):
            ik = ProjectedIK(robot, config, Manipulability(case.task))
            results = [ik.reset(robot.nominal, targets[0])]
            if collect:
                toggle()
            for k in range(1, len(targets)):
                result = ik.step(targets[k], dt)
                results.append(result)
            if collect:
                toggle()
            return results

        user_loop(False)
        results = user_loop(True)
        position = max(r.position_error for r in results)
        orientation = max(r.orientation_error for r in results)
        print(f"STEPS {len(results) - 1} ERROR {position:.2e} ORIENTATION "
              f"{orientation if case.task == 'pose' else math.nan:.2e}")
        return

    class Bracket:
        """On when ``ik.reset`` returns, off at the next clock reading (the loop's end);
        records the time of the tracker's last result at both ends."""

        collecting, reads = False, 0
        on_at = off_at = None

        def __getattr__(self, attribute):  # the rest of the time module
            return getattr(_time, attribute)

        def perf_counter(self):
            if self.collecting:
                toggle()
                self.collecting = False
                self.off_at = self.ik.last.t
            self.reads += 1
            return _time.perf_counter()

        def arm(self, tracker):
            self.ik = tracker.ik
            reset = tracker.ik.reset

            def collecting_reset(*args, **kwargs):
                result = reset(*args, **kwargs)
                if self.on_at is None:
                    self.on_at = result.t
                    self.collecting = True
                    toggle()
                return result

            tracker.ik.reset = collecting_reset  # the instance's: Tracker.run calls ik.reset

    tracking.time = bracket = Bracket()
    Tracker(robot, bench_case.trajectory, config, Manipulability(case.task)).run()
    tracker = Tracker(robot, bench_case.trajectory, config, Manipulability(case.task))
    bracket.arm(tracker)
    result = tracker.run()
    tracking.time = _time
    t_end = float(result.history.t[-1]) if len(result.history) else math.nan
    if bracket.collecting:
        toggle()
    # the count means something only if no step came before the bracket and all after it
    if (result.status not in ("ok", "singular") or bracket.on_at != 0.0
            or bracket.off_at != t_end):
        raise SystemExit(f"error: the collection did not bracket Tracker.run's loop (status "
                         f"{result.status}, on at t = {bracket.on_at}, off at t = "
                         f"{bracket.off_at}, last step at t = {t_end}); update this script")
    summary = result.summary()
    orientation = summary["max_orientation_error_rad"]
    print(f"STEPS {result.steps} ERROR {summary['max_position_error_m']:.2e} ORIENTATION "
          f"{math.nan if orientation is None else orientation:.2e}")


def main(argv=None) -> int:
    if argv is None and len(sys.argv) > 1 and sys.argv[1] == "--child":
        _child(sys.argv[2], int(sys.argv[3]), sys.argv[4])
        return 0
    args = build_parser().parse_args(argv)
    if args.steps < 1:
        sys.stderr.write("error: --steps must be a positive integer\n")
        return 2
    unknown = [c for c in args.cases if c not in CASES]
    if unknown:
        sys.stderr.write(f"error: unknown case {unknown[0]!r}; choose from {', '.join(CASES)}\n")
        return 2
    for tool in ("valgrind", "cc"):
        if shutil.which(tool) is None:
            sys.stderr.write(f"error: {tool} is not installed (apt-get install valgrind gcc)\n")
            return 2
    with tempfile.TemporaryDirectory() as tmp:
        source, helper = Path(tmp, "toggle.c"), Path(tmp, "libtoggle.so")
        source.write_text(HELPER)
        built = subprocess.run(["cc", "-O2", "-shared", "-fPIC", "-o", str(helper), str(source)],
                               capture_output=True, text=True)
        if built.returncode:
            line = (built.stderr.strip().splitlines() or ["cc failed"])[0]
            sys.stderr.write(f"error: cannot build the callgrind helper: {line}\n")
            return 2
        env = dict(os.environ, PYTHONHASHSEED="0", OMP_NUM_THREADS="1",
                   OPENBLAS_NUM_THREADS="1", MKL_NUM_THREADS="1")
        print(f"{'case':<30} {'instructions/step':>18} {'max |e| [m]':>12} "
              f"{'max |eR| [rad]':>15}")
        for case in args.cases or list(CASES):
            out = subprocess.run(
                ["valgrind", "--tool=callgrind", "--collect-atstart=no",
                 f"--callgrind-out-file={tmp}/callgrind.out", sys.executable, __file__,
                 "--child", case, str(args.steps), str(helper)],
                capture_output=True, text=True, env=env)
            collected = re.search(r"Collected : (\d+)", out.stderr)
            steps = re.search(r"STEPS (\d+) ERROR (\S+) ORIENTATION (\S+)", out.stdout)
            if out.returncode or not (collected and steps):
                lines = out.stderr.strip().splitlines() or ["no output"]
                ours = [x.removeprefix("error: ") for x in lines if x.startswith("error: ")]
                line = (ours or lines)[-1]  # the child's own error line, else valgrind's last
                sys.stderr.write(f"error: {case}: valgrind run failed: {line}\n")
                return 1
            per_step = int(collected.group(1)) / int(steps.group(1))
            orientation = "-" if steps.group(3) == "nan" else steps.group(3)
            print(f"{case:<30} {per_step:>18,.0f} {steps.group(2):>12} {orientation:>15}",
                  flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
