"""Compiled pose estimation of one finger linkage: analytical FK and ``J_A`` per tick.

The DSP computes the finger pose from its two measurements at 1 kHz (`sec:pose_estimation`);
the emulator's plant needs the same map to move the finger. Both use
:func:`device.kinematics.scalar.pose_status`, the one implementation of the tick pose (the
host's :func:`~device.kinematics.scalar.tick_pose` runs the same function interpreted),
compiled here with numba. Failures come back as a status code (``FK_*``). Units: mm, rad.
"""

from __future__ import annotations

from device.control._jit import kernel
from device.kinematics.scalar import (
    FK_FOURBAR,
    FK_OK,
    FK_PIN_I,
    FK_PIN_J,
    FK_RANGE,
    FK_REASONS,
    FK_SINGULAR,
    FK_TOGGLE,
    FK_TRIANGLE,
    Linkage,
    Pose,
    pack_linkage,
    pose_status,
)

pose_jacobian = kernel(pose_status)

__all__ = [
    "FK_FOURBAR",
    "FK_OK",
    "FK_PIN_I",
    "FK_PIN_J",
    "FK_RANGE",
    "FK_REASONS",
    "FK_SINGULAR",
    "FK_TOGGLE",
    "FK_TRIANGLE",
    "Linkage",
    "Pose",
    "pack_linkage",
    "pose_jacobian",
]
