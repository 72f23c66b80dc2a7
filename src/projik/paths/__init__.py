"""What the end effector should do: targets and the paths that give them in time.

- :mod:`~projik.paths.targets`: :class:`~projik.paths.targets.Target` (pose, twist and
  acceleration at one instant) and the path protocol.
- :mod:`~projik.paths.trajectories`: the paper's line and circle, with the motion law (17).
- :mod:`~projik.paths.tables`: the one reader of CSV tables of numbers (waypoints, targets).
- :mod:`~projik.paths.targetfiles`: targets files, one target per row.
- :mod:`~projik.paths.waypoints`: paths through waypoints read from a CSV file.
- :mod:`~projik.paths.retiming`: a path slowed down so that the joints keep their speed limits.
"""
