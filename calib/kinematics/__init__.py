"""Kinematics of shape/pair chains in SI: model, transforms, forward kinematics, Jacobians.

:func:`site_positions` and :func:`site_jacobian` are the package's one
forward-kinematics and one parameter-Jacobian entry point (numpy only).
"""

from calib.kinematics.chain import site_positions
from calib.kinematics.jacobian import site_jacobian

__all__ = ["site_jacobian", "site_positions"]
