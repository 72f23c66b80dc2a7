#!/usr/bin/env python3
"""Joint angles for one end-effector pose (flags) or for a CSV file of targets.

Examples::

    python scripts/solve_ik.py --robot panda --position 0.4,-0.1,0.5 --rpy 3.1416,0,0
    python scripts/solve_ik.py --position -0.1,0.3,0.4            # cobot7, position only
    python scripts/solve_ik.py --robot ur5 --targets poses.csv --workers 2 --out solved.csv

``--help`` lists the options. Exit codes: 0 solved, 1 not solved (best residual reported;
a batch writes every row), 2 bad input (one ``error:`` line), 130/143 interrupted by
SIGINT/SIGTERM (the rows solved so far are written; ``--resume`` solves the rest).
"""

import sys

from projik.cli.solve_ik import main

if __name__ == "__main__":
    sys.exit(main())
