#!/usr/bin/env python3
"""Track the paper's straight line (``--traj linear``) or circle (``--traj curve``).

Prints a summary table and writes ``trajectory.csv``, ``summary.json``, figures and an
offline Meshcat animation to ``--out`` (default ``results/<traj>/``). ``--help`` lists the
options. Exit codes: 0 done, 1 the run stopped (e.g. unreachable target), 2 bad input,
130/143 interrupted by SIGINT/SIGTERM (the history so far is written).
"""

import sys

from projik.cli.run_trajectory import main

if __name__ == "__main__":
    sys.exit(main())
