"""Instructions per step of projik's tracking loop, counted by callgrind: a noise-free
companion to ``benchmark.py`` for comparing two versions of the code.

Timings on a shared machine move by tens of percent from run to run; the number of
instructions executed does not. This script runs each configuration under
``valgrind --tool=callgrind``, collecting only between the two clock readings that bracket
the loop in :meth:`projik.tracking.Tracker.run` (through a three-line C helper that it
compiles with the valgrind client-request header), and prints instructions per step.

Needs ``valgrind`` (Debian: ``apt-get install valgrind``, which brings the header) and a C
compiler. Usage::

    python scripts/count_instructions.py            # the three rows of the targets
    python scripts/count_instructions.py --steps 500 cobot7-velocity-identity
"""

from __future__ import annotations

import argparse
import ctypes
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time as _time
from pathlib import Path

HELPER = """#include <valgrind/callgrind.h>
void projik_toggle_collect(void) { CALLGRIND_TOGGLE_COLLECT; }
"""
#: name -> (robot, task, level, weight): the rows the issue sets targets for
CASES = {
    "cobot7-velocity-identity": ("cobot7", "position", "velocity", "identity"),
    "cobot7-acceleration-mass": ("cobot7", "position", "acceleration", "mass"),
    "panda-velocity-identity": ("panda", "pose", "velocity", "identity"),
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


def _child(case: str, steps: int, helper: str) -> None:
    """Inside valgrind: one warm-up run, then one run with collection toggled around the
    loop; prints the number of steps."""
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    import benchmark as bench

    import projik.tracking as tracking
    from projik import load_robot
    from projik.objectives import Manipulability
    from projik.tracking import Tracker, TrackingConfig

    toggle = ctypes.CDLL(helper).projik_toggle_collect

    class Clock:  # Tracker.run reads the clock at t0, after the loop, and at the end
        armed, calls = False, 0

        def __getattr__(self, name):
            return getattr(_time, name)

        def perf_counter(self):
            if self.armed:
                if self.calls % 3 < 2:
                    toggle()
                self.calls += 1
            return _time.perf_counter()

    clock = Clock()
    tracking.time = clock
    robot_name, task, level, weight = CASES[case]
    robot = load_robot(robot_name)
    if robot_name == "panda":
        trajectory = bench._from_nominal("p", robot, task, bench.PANDA_OFFSET, steps).trajectory
    else:
        trajectory = bench._line(bench.POINT_A, bench.POINT_B, steps)
    config = TrackingConfig(task=task, level=level, weight=weight, projection="both",
                            alpha=bench.ALPHA, dt=bench.DT)
    Tracker(robot, trajectory, config, Manipulability(task)).run()
    clock.armed = True
    result = Tracker(robot, trajectory, config, Manipulability(task)).run()
    clock.armed = False
    if clock.calls != 3:  # the toggles would not bracket the loop: the count means nothing
        raise SystemExit(f"error: Tracker.run read the clock {clock.calls} times, not 3 "
                         "(start, end of loop, end of run); update this script")
    print(f"STEPS {result.steps} ERROR {result.summary()['max_position_error_m']:.2e}")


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
        print(f"{'case':<28} {'instructions/step':>18} {'max |e| [m]':>12}")
        for case in args.cases or list(CASES):
            out = subprocess.run(
                ["valgrind", "--tool=callgrind", "--collect-atstart=no",
                 f"--callgrind-out-file={tmp}/callgrind.out", sys.executable, __file__,
                 "--child", case, str(args.steps), str(helper)],
                capture_output=True, text=True, env=env)
            collected = re.search(r"Collected : (\d+)", out.stderr)
            steps = re.search(r"STEPS (\d+) ERROR (\S+)", out.stdout)
            if out.returncode or not (collected and steps):
                line = (out.stderr.strip().splitlines() or ["no output"])[-1]
                sys.stderr.write(f"error: {case}: valgrind run failed: {line}\n")
                return 1
            per_step = int(collected.group(1)) / int(steps.group(1))
            print(f"{case:<28} {per_step:>18,.0f} {steps.group(2):>12}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
