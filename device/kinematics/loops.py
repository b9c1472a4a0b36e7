"""Loop-closure equations of the finger linkage (`eq:loop1`..`eq:loop4`).

The joint state is ``x = (l_x, c1, c2, q_B, q_D, q_G, q_K, q_N)`` (mm, rad) and the finger
pose ``q = (q1, q2)`` (MCP, PIP flexion, rad). Each loop is written as one complex equation
(two real ones) that vanishes when the linkage is assembled:

* loop 1 (`eq:loop1`): point A reached through the rocker and coupler equals A at the end of
  the actuator ``N + (l_act + l_x) e^{i q_N}``;
* loop 2 (`eq:loop2`): pin I on the coupler lies on slider 1, ``I = L + (c1 + i h1) u1``;
* loop 3 (`eq:loop3`): pin J on the distal body lies on slider 2,
  ``J = M + (c2 + i h2) u2`` with ``M = L + l_LM u1``;
* loop 4 (`eq:loop4`): pin F on the distal body equals F at the end of link G-F.

All functions broadcast over arrays of samples.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from device.geometry import FingerGeometry
from device.kinematics.inputs import check_state

STATE_NAMES: tuple[str, ...] = ("l_x", "c1", "c2", "q_B", "q_D", "q_G", "q_K", "q_N")
N_STATE = 8


@dataclass(frozen=True)
class Points:
    """Global positions (complex, mm) of the linkage points for a batch of states."""

    A: NDArray[np.complex128]
    B: NDArray[np.complex128]
    C: NDArray[np.complex128]
    D: NDArray[np.complex128]
    E: NDArray[np.complex128]
    F: NDArray[np.complex128]
    G: NDArray[np.complex128]
    H: NDArray[np.complex128]
    I: NDArray[np.complex128]  # noqa: E741 - the thesis' point name
    J: NDArray[np.complex128]
    K: NDArray[np.complex128]
    M: NDArray[np.complex128]
    N: NDArray[np.complex128]
    L: NDArray[np.complex128]


def body_points(
    geom: FingerGeometry, q_K: ArrayLike, q_B: ArrayLike, q_D: ArrayLike
) -> dict[str, NDArray[np.complex128]]:
    """Points carried by the rocker, coupler and distal body (complex mm)."""
    q_K = np.asarray(q_K, dtype=float)
    rock = np.exp(1j * q_K)
    coup = np.exp(1j * (q_K + np.asarray(q_B, dtype=float)))
    dist = coup * np.exp(1j * np.asarray(q_D, dtype=float))
    B = geom.K + rock * geom.rocker_B
    D = B + coup * geom.coupler_D
    return {
        "B": B,
        "H": geom.K + rock * geom.rocker_H,
        "G": geom.K + rock * geom.rocker_G,
        "A": B + coup * geom.coupler_A,
        "C": B + coup * geom.coupler_C,
        "D": D,
        "I": B + coup * geom.coupler_I,
        "E": D + dist * geom.distal_E,
        "J": D + dist * geom.distal_J,
        "F": D + dist * geom.distal_F,
    }


def points(
    geom: FingerGeometry, x: ArrayLike, q: ArrayLike, l_LM: ArrayLike | None = None
) -> Points:
    """All linkage points for states ``x`` (..., 8) and poses ``q`` (..., 2)."""
    x = np.asarray(x, dtype=float)
    q = np.asarray(q, dtype=float)
    lp = geom.l_proximal if l_LM is None else np.asarray(l_LM, dtype=float)
    b = body_points(geom, x[..., 6], x[..., 3], x[..., 4])
    shape = b["B"].shape
    return Points(
        K=np.full(shape, geom.K),
        N=np.full(shape, geom.N),
        L=np.zeros(shape, dtype=complex),
        M=lp * np.exp(-1j * q[..., 0]),
        **b,
    )


def loop_residuals(
    geom: FingerGeometry, x: ArrayLike, q: ArrayLike, l_LM: ArrayLike | None = None
) -> NDArray[np.float64]:
    """The 8 loop-closure residuals (mm) of `eq:loop1`..`eq:loop4`, shape (..., 8).

    Order: loop-1 x, y; loop-2 x, y; loop-3 x, y; loop-4 x, y. Zero when assembled.
    Raises :class:`~device.kinematics.InvalidInputError` for a state ``x`` not (..., 8), a
    pose ``q`` not (..., 2), non-finite entries or a non-positive ``l_LM`` (mm).
    """
    x, q, lp = check_state(x, q, l_LM, STATE_NAMES)
    return residuals(geom, x, q, l_LM=lp)


def residuals(
    geom: FingerGeometry, x: NDArray[np.float64], q: NDArray[np.float64], l_LM: ArrayLike | None
) -> NDArray[np.float64]:
    """:func:`loop_residuals` without the input checks (the solvers' inner loop)."""
    lp = geom.l_proximal if l_LM is None else l_LM
    l_x, c1, c2, q_B, q_D, q_G, q_K, q_N = np.moveaxis(x, -1, 0)
    q1, q2 = np.moveaxis(q, -1, 0)
    b = body_points(geom, q_K, q_B, q_D)
    u1 = np.exp(-1j * q1)
    u2 = np.exp(-1j * (q1 + q2))
    loops = (
        b["A"] - geom.N - (geom.l_act + l_x) * np.exp(1j * q_N),
        b["I"] - (c1 + 1j * geom.h1) * u1,
        b["J"] - lp * u1 - (c2 + 1j * geom.h2) * u2,
        b["F"] - b["G"] - geom.l_GF * np.exp(1j * (q_K + q_G)),
    )
    out = np.empty(np.shape(l_x) + (8,))
    for k, z in enumerate(loops):
        out[..., 2 * k] = z.real
        out[..., 2 * k + 1] = z.imag
    return out


def loop_jacobians(
    geom: FingerGeometry, x: ArrayLike, q: ArrayLike, l_LM: ArrayLike | None = None
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Partial derivatives of :func:`loop_residuals`.

    Returns ``(dR/dx, dR/dq, dR/dl_LM)`` with shapes (..., 8, 8), (..., 8, 2), (..., 8).
    Columns of ``dR/dx`` follow :data:`STATE_NAMES`. Refuses its inputs as
    :func:`loop_residuals` does.
    """
    x, q, lp = check_state(x, q, l_LM, STATE_NAMES)
    return jacobians(geom, x, q, l_LM=lp)


def jacobians(
    geom: FingerGeometry, x: NDArray[np.float64], q: NDArray[np.float64], l_LM: ArrayLike | None
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """:func:`loop_jacobians` without the input checks (the solvers' inner loop)."""
    lp = geom.l_proximal if l_LM is None else l_LM
    l_x, c1, c2, q_B, q_D, q_G, q_K, q_N = np.moveaxis(x, -1, 0)
    q1, q2 = np.moveaxis(q, -1, 0)
    b = body_points(geom, q_K, q_B, q_D)
    K = geom.K
    u1 = np.exp(-1j * q1)
    u2 = np.exp(-1j * (q1 + q2))
    eN = np.exp(1j * q_N)
    gf = geom.l_GF * np.exp(1j * (q_K + q_G))
    shape = np.shape(l_x)
    zero = np.zeros(shape, dtype=complex)
    one = np.ones(shape)
    # Complex partials per loop; columns l_x, c1, c2, q_B, q_D, q_G, q_K, q_N.
    dx = [
        [
            -eN * one,
            zero,
            zero,
            1j * (b["A"] - b["B"]),
            zero,
            zero,
            1j * (b["A"] - K),
            -1j * (geom.l_act + l_x) * eN,
        ],
        [zero, -u1 * one, zero, 1j * (b["I"] - b["B"]), zero, zero, 1j * (b["I"] - K), zero],
        [
            zero,
            zero,
            -u2 * one,
            1j * (b["J"] - b["B"]),
            1j * (b["J"] - b["D"]),
            zero,
            1j * (b["J"] - K),
            zero,
        ],
        [
            zero,
            zero,
            zero,
            1j * (b["F"] - b["B"]),
            1j * (b["F"] - b["D"]),
            -1j * gf,
            1j * (b["F"] - b["G"]) - 1j * gf,
            zero,
        ],
    ]
    w2 = (c2 + 1j * geom.h2) * u2
    dq = [
        [zero, zero],
        [1j * (c1 + 1j * geom.h1) * u1, zero],
        [1j * lp * u1 + 1j * w2, 1j * w2],
        [zero, zero],
    ]
    dl = [zero, zero, -u1 * one, zero]
    Jx = np.empty(shape + (8, 8))
    Jq = np.empty(shape + (8, 2))
    Jl = np.empty(shape + (8,))
    for k in range(4):
        for j in range(8):
            Jx[..., 2 * k, j] = np.real(dx[k][j])
            Jx[..., 2 * k + 1, j] = np.imag(dx[k][j])
        for j in range(2):
            Jq[..., 2 * k, j] = np.real(dq[k][j])
            Jq[..., 2 * k + 1, j] = np.imag(dq[k][j])
        Jl[..., 2 * k] = np.real(dl[k])
        Jl[..., 2 * k + 1] = np.imag(dl[k])
    return Jx, Jq, Jl
