"""projik's step API inside a control loop whose target moves while the loop runs.

A part rides a conveyor past cobot7 and sways sideways; every millisecond the loop reads
where the part is now (position and velocity, as a tracking camera would give them), asks
projik for one step towards it, and sends the commanded joint velocity on. Nothing about
the motion is known in advance: each target is made from the current reading.

    python examples/closed_loop.py                 # 3 s at 1 kHz
    python examples/closed_loop.py --duration 0.5 --dt 0.002
"""

from __future__ import annotations

import argparse
import math
import sys
import time

import numpy as np

import projik

#: The conveyor: the part starts here [m] and moves along +y at this speed [m/s], swaying
#: sideways (along x) with this amplitude [m] and frequency [Hz].
START = np.array([0.52, -0.15, 0.30])
SPEED = 0.06
SWAY, SWAY_HZ = 0.02, 0.5


def read_part(t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The part's position [m], velocity [m/s] and acceleration [m/s^2] at time t [s]:
    the 'sensor' of this example."""
    w = 2.0 * math.pi * SWAY_HZ
    position = START + np.array([SWAY * math.sin(w * t), SPEED * t, 0.0])
    velocity = np.array([SWAY * w * math.cos(w * t), SPEED, 0.0])
    acceleration = np.array([-SWAY * w * w * math.sin(w * t), 0.0, 0.0])
    return position, velocity, acceleration


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--duration", type=float, default=3.0, help="[s] (default 3)")
    parser.add_argument("--dt", type=float, default=1e-3, help="control period [s]")
    parser.add_argument("--level", choices=("velocity", "acceleration"), default="velocity")
    args = parser.parse_args(argv)
    if not (args.duration > 0 and args.dt > 0):
        sys.stderr.write("error: --duration and --dt must be positive\n")
        return 2

    robot = projik.load_robot("cobot7")
    config = projik.TrackingConfig(task="position", level=args.level, weight="mass")
    ik = projik.ProjectedIK(robot, config, projik.Manipulability())

    x, v, a = read_part(0.0)
    result = ik.reset(robot.nominal, projik.Target(x, velocity=v, acceleration=a))
    worst, t, cycles = result.position_error, 0.0, 0
    start = time.perf_counter()
    while t < args.duration - 1e-12:
        t += args.dt
        x, v, a = read_part(t)  # the new reading, made only now
        try:
            result = ik.step(projik.Target(x, velocity=v, acceleration=a), args.dt)
        except projik.StepError as exc:
            sys.stderr.write(f"error: {exc}\n")
            return 1
        worst = max(worst, result.position_error)
        cycles += 1
        # here a real loop would send result.qdot (or result.q) to the robot
    elapsed = time.perf_counter() - start
    print(f"{cycles} cycles of {args.dt * 1e3:g} ms, {args.level} level: "
          f"max |x_part - x_tool| = {worst:.2e} m, "
          f"{1e6 * elapsed / max(cycles, 1):.1f} us per cycle (target made and step)")
    print(f"final joint velocities [rad/s]: {np.round(result.qdot, 4).tolist()}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
