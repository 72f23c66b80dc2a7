"""The three commands behind ``scripts/``: ``run_trajectory.py``, ``solve_ik.py`` and
``reachability.py``, with their shared argument parsing and the checks before a run.

- :mod:`~projik.cli.parsing`: the argument parser and value types they share.
- :mod:`~projik.cli.preflight`: what a run will cost, checked before it starts.
- :mod:`~projik.cli.progress`: the one progress reporter (on tqdm).
- :mod:`~projik.cli.figures`: the figure process and the live viewer.
- :mod:`~projik.cli.interrupts`: SIGINT and SIGTERM as one interruption, the output locks.
- :mod:`~projik.cli.run_trajectory`, :mod:`~projik.cli.solve_ik`,
  :mod:`~projik.cli.reachability`: the commands.
"""
