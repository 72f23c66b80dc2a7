#!/usr/bin/env python3
"""The SRDF of a robot's self-collision pairs, found by sampling its postures.

Examples::

    python scripts/make_srdf.py                               # cobot7: robots/cobot7.srdf
    python scripts/make_srdf.py --robot my_arm.urdf --ee tool0   # my_arm.srdf beside it
    python scripts/make_srdf.py --robot so101 --out so101.srdf --samples 20000

``--help`` lists the options. Exit codes: 0 written, 2 bad input (one ``error:`` line).
"""

import sys

from projik.cli.make_srdf import main

if __name__ == "__main__":
    sys.exit(main())
