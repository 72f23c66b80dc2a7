"""The inverse kinematics: the laws, the correctors and the solvers built on them.

- :mod:`~projik.solve.pinv`: the one weighted pseudo-inverse (13), with its active
  constraint rows (the held joints).
- :mod:`~projik.solve.laws`: the velocity (6) and acceleration (8) laws.
- :mod:`~projik.solve.correctors`: the coordinate (14) and velocity (16) projections.
- :mod:`~projik.solve.objectives`: the null-space objectives (10)-(12).
- :mod:`~projik.solve.saturation`: the joint speed and acceleration limits held inside
  the laws (saturation in the null space, the task scaled).
- :mod:`~projik.solve.step`: :class:`~projik.solve.step.ProjectedIK`, one control cycle.
- :mod:`~projik.solve.tracking`: a whole path, step after step.
- :mod:`~projik.solve.ik`: one pose, from a seed or from the start table
  (:mod:`~projik.solve.starts`), one damped attempt at a time (:mod:`~projik.solve.attempt`).
- :mod:`~projik.solve.batch`: many poses, on several processes.
"""
