"""Kinematics of the underactuated finger linkage (`sec:kinematics`).

Pure functions of an immutable :class:`~device.geometry.FingerGeometry`; all broadcast over
arrays of samples except the scalar control-tick path in :mod:`device.kinematics.scalar`.
"""

from device.kinematics.analytical import FingerState, forward_analytical
from device.kinematics.calibration import calibrate_proximal
from device.kinematics.differential import (
    grasp_stability,
    jacobian,
    joint_torques,
    split_jacobian,
)
from device.kinematics.errors import (
    AssemblyError,
    ConvergenceError,
    InvalidInputError,
    KinematicsError,
    SensorRangeError,
    SingularConfigurationError,
    UnreachablePoseError,
)
from device.kinematics.loops import loop_residuals
from device.kinematics.numerical import (
    calibrate_numerical,
    forward_numerical,
    forward_numerical_scipy,
    inverse_kinematics,
)
from device.kinematics.scalar import TickPose, tick_pose

__all__ = [
    "AssemblyError",
    "ConvergenceError",
    "FingerState",
    "InvalidInputError",
    "KinematicsError",
    "SensorRangeError",
    "SingularConfigurationError",
    "TickPose",
    "UnreachablePoseError",
    "calibrate_numerical",
    "calibrate_proximal",
    "forward_analytical",
    "forward_numerical",
    "forward_numerical_scipy",
    "grasp_stability",
    "inverse_kinematics",
    "jacobian",
    "joint_torques",
    "loop_residuals",
    "split_jacobian",
    "tick_pose",
]
