"""The paper's inverse-kinematics laws: velocity law (6) and acceleration law (8), with the
null-space term :math:`(I - J_W^+ J) z_0` (9).

Both go through one :class:`~projik.solve.pinv.WeightedPseudoInverse` (13), built once per
configuration (:mod:`projik.solve.pinv`: the factorization, the singularity fallback, the
active constraint rows).
"""

from __future__ import annotations

import numpy as np

from .pinv import (
    DAMPING,
    SINGULAR_THRESHOLD,
    WeightedPseudoInverse,
    weighted_pseudoinverse,
)


def velocity_law(pinv: WeightedPseudoInverse, xdot: np.ndarray,
                 z0: np.ndarray | None = None) -> np.ndarray:
    """Velocity law (6) with a null-space term: :math:`\\dot q = J_W^+ \\dot x + (I - J_W^+ J) z_0`.

    Args:
        pinv: :math:`J_W^+` at the current configuration.
        xdot: Desired task velocity [m/s] (and [rad/s] for the pose rows).
        z0: Null-space vector [rad/s], e.g. :math:`\\alpha\\, \\partial\\phi/\\partial q` (9).

    Returns:
        Joint velocities :math:`\\dot q` [rad/s].
    """
    return pinv.solve(xdot, z0)


def acceleration_law(pinv: WeightedPseudoInverse, xddot: np.ndarray, jdot_qdot: np.ndarray,
                     z0: np.ndarray | None = None) -> np.ndarray:
    """Acceleration law (8).

    .. math:: \\ddot q = J_W^+(\\ddot x - \\dot J \\dot q) + (I - J_W^+J) z_0

    With :math:`z_0 = \\alpha\\, \\partial\\phi/\\partial q - k_d \\dot q` the self-motion is
    damped; ``k_d = 0`` is the paper's law literally (``docs/paper-notes.md``).

    Args:
        pinv: :math:`J_W^+` at the current configuration.
        xddot: Desired task acceleration [m/s^2].
        jdot_qdot: :math:`\\dot J \\dot q` at the current state [m/s^2].
        z0: Null-space vector [rad/s^2].

    Returns:
        Joint accelerations :math:`\\ddot q` [rad/s^2].
    """
    return pinv.solve(xddot - jdot_qdot, z0)


__all__ = ["DAMPING", "SINGULAR_THRESHOLD", "WeightedPseudoInverse", "acceleration_law",
           "velocity_law", "weighted_pseudoinverse"]
