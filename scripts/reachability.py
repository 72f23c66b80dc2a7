#!/usr/bin/env python3
"""Reachability map of a robot on a plane: success and manipulability of the IK (PNG).

Examples::

    python scripts/reachability.py                                  # cobot7, plane xz
    python scripts/reachability.py --robot panda --plane xy --offset 0.4 --rpy 3.1416,0,0
    python scripts/reachability.py --resolution 81 --workers 2 --out docs/reach.png

``--help`` lists the options. Exit codes: 0 done, 2 bad input (one ``error:`` line).
"""

import sys

from projik.cli.reachability import main

if __name__ == "__main__":
    sys.exit(main())
