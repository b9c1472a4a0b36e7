"""Calibration solve (`sec:forward`, "Calibration for finger sizes", `tab:unique_calib`).

With slider 2 held at a known stop ``c2`` and the stroke ``l_x`` and joint-B angle ``q_B``
measured, the proximal phalanx length ``l_LM`` is the third unknown instead of a constant.
Closed form: the analytical chain places pins I and J and the MCP angle ``q1`` without using
``l_LM``; then ``|J - l_LM u1|^2 = c2^2 + h2^2`` is a quadratic in ``l_LM`` whose smaller root
is the physical one (J lies beyond M along the proximal axis, `eq:loop3`).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from device.geometry import FingerGeometry
from device.kinematics.analytical import FingerState, forward_analytical
from device.kinematics.errors import AssemblyError, first_bad
from device.kinematics.inputs import as_arrays, check_slider2
from device.kinematics.loops import body_points

F64 = NDArray[np.float64]


def calibrate_proximal(
    geom: FingerGeometry,
    l_x: ArrayLike,
    q_B: ArrayLike,
    c2: ArrayLike | None = None,
    *,
    check_range: bool = True,
) -> tuple[F64, FingerState]:
    """Proximal length ``l_LM`` (mm) and pose from ``(l_x mm, q_B rad)`` with slider 2 at ``c2``.

    ``c2`` (mm from M) defaults to the geometry's calibration stop. Raises
    :class:`AssemblyError` naming ``c2`` for a non-finite or negative stop and, with
    ``check_range``, one beyond slider 2's travel ``c2_max`` (`eq:opt`; the quadratic below
    only sees ``c2**2``, so a negative stop would give the length of its mirror image), and
    when no proximal length makes slider 2 reach ``c2`` for these measurements;
    :class:`SensorRangeError` for readings :func:`forward_analytical` refuses;
    :class:`InvalidInputError` for inputs that do not broadcast.
    """
    l_x, q_B, c2 = as_arrays(
        ("l_x", "q_B", "c2"), l_x, q_B, geom.c2_stop if c2 is None else c2
    )
    check_slider2(geom, c2, check_range=check_range)
    # The chain up to q1 does not depend on l_LM; use any length to get I, J and q1.
    state = forward_analytical(geom, l_x, q_B, check_range=check_range)
    b = body_points(geom, state.q_K, state.q_B, state.q_D)
    J = b["J"]
    u1 = np.exp(-1j * state.q1)
    p = np.real(J * np.conj(u1))
    disc = p**2 - np.abs(J) ** 2 + c2**2 + geom.h2**2
    bad = disc < 0
    if np.any(bad):
        raise AssemblyError(
            "slider 2 cannot be at c2 for these readings at "
            + first_bad(bad, state.l_x, state.q_B, c2, names=("l_x_mm", "q_B_rad", "c2_mm"))
        )
    l_LM = p - np.sqrt(disc)
    bad = l_LM <= 0
    if np.any(bad):
        raise AssemblyError(
            "slider 2 at c2 would need a non-positive proximal length at "
            + first_bad(bad, c2, l_LM, names=("c2_mm", "l_LM_mm"))
        )
    M = l_LM * u1
    jm = J - M
    # |J - M|^2 = c2^2 + h2^2 by construction: the pin's offset along the middle phalanx is
    # c2 itself (sqrt(|jm|^2 - h2^2) rounds to NaN at c2 = 0).
    q12 = np.angle((c2 + 1j * geom.h2) * np.conj(jm))
    q2 = np.angle(np.exp(1j * (q12 - state.q1)))
    pose = FingerState(
        q1=state.q1,
        q2=q2,
        l_x=state.l_x,
        c1=state.c1,
        c2=c2.copy(),
        q_B=state.q_B,
        q_D=state.q_D,
        q_G=state.q_G,
        q_K=state.q_K,
        q_N=state.q_N,
    )
    return l_LM, pose
