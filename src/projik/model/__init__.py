"""The robot: its description, its URDF, and the Pinocchio model that gives its kinematics.

- :mod:`~projik.model.description`: the DH table of a robot file (TOML) and its checks.
- :mod:`~projik.model.urdf`: the DH table compiled to a URDF (the paper's Table 1 to a model).
- :mod:`~projik.model.robot`: :class:`~projik.model.robot.Robot`, the Pinocchio model with the
  frame kinematics, J, J̇ and the mass matrix M(q), and the kinematic state it computes.
- :mod:`~projik.model.loading`: robots by name (bundled, example-robot-data) or by URDF path.
- :mod:`~projik.model.limits`: the joint limits, read one way for every part of projik.
- :mod:`~projik.model.scene`: the world the robot moves in, a scene of named objects read
  from a TOML or YAML file.
- :mod:`~projik.model.collision`: distances by coal between the robot and itself (the SRDF's
  pairs) or the scene, at a posture and along a recorded path.
"""
