"""Analytical forward kinematics (`sec:forward_analytical`): closed form, vectorised.

Inputs are the two measurements, actuator stroke ``l_x`` (mm) and joint-B angle ``q_B`` (rad);
outputs the finger pose and every passive joint. The chain follows the thesis:

1. cosine law in triangle A-B-K gives ``l_AK`` from ``q_B``; cosine law in triangle A-K-N
   with ``l_AN = l_act + l_x`` gives ``q_K`` and ``q_N`` (`eq:analytical_qK`, `eq:analytical_qN`);
2. with the rocker placed, D and G are known; the four-bar D-F-G closes by the cosine law
   and gives ``q_G`` and ``q_D`` (`eq:analytical_qG`, `eq:analytical_qD`);
3. Pythagoras on pin I over slider 1 gives ``c1`` and ``q1`` (`eq:analytical_c1`,
   `eq:analytical_qo1`);
4. Pythagoras on pin J over slider 2 gives ``c2`` and ``q2`` (`eq:analytical_c2`,
   `eq:analytical_qo2`).

The two circle intersections (steps 1 and 2) have two solutions each; the assembly branch
is fixed once per geometry from its home configuration (:func:`assembly_signs`). No
iteration anywhere.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from numpy.typing import ArrayLike, NDArray

from device.geometry import FingerGeometry
from device.kinematics.errors import AssemblyError, first_bad
from device.kinematics.inputs import as_arrays, check_readings, positive_count
from device.kinematics.loops import body_points

F64 = NDArray[np.float64]


@dataclass(frozen=True)
class FingerState:
    """Finger pose and full joint state for a batch of samples (mm, rad)."""

    q1: F64
    q2: F64
    l_x: F64
    c1: F64
    c2: F64
    q_B: F64
    q_D: F64
    q_G: F64
    q_K: F64
    q_N: F64

    @property
    def x(self) -> F64:
        """Joint state stacked as (..., 8) in the order of ``loops.STATE_NAMES``."""
        return np.stack(
            [self.l_x, self.c1, self.c2, self.q_B, self.q_D, self.q_G, self.q_K, self.q_N], -1
        )

    @property
    def q(self) -> F64:
        """Finger pose stacked as (..., 2): (MCP, PIP) flexion, rad."""
        return np.stack([self.q1, self.q2], -1)


TWO_PI = 2.0 * np.pi
BLOCK = 4096  # samples per block: a block's temporaries stay in the core's L2 cache
_OUTPUTS = ("q1", "q2", "c1", "c2", "q_D", "q_G", "q_K", "q_N")


def _wrap(a: F64) -> F64:
    """Angle ``a`` (rad) wrapped to [-pi, pi]."""
    return a - TWO_PI * np.round(a / TWO_PI)


def _cos_angle(adj1: F64, adj2: float, opp: F64 | float) -> F64:
    """Cosine of the angle between sides ``adj1`` and ``adj2`` opposite ``opp`` (cosine law)."""
    return (adj1 * adj1 + (adj2 * adj2 - opp * opp)) / ((2.0 * adj2) * adj1)


def _abs2(z: NDArray[np.complex128]) -> F64:
    return z.real * z.real + z.imag * z.imag


def _closes(bad: NDArray[np.bool_], what: str, l_x: F64, q_B: F64) -> None:
    if np.any(bad):
        raise AssemblyError(
            f"{what} at " + first_bad(bad, l_x, q_B, names=("l_x_mm", "q_B_rad"))
        )


@lru_cache(maxsize=256)
def assembly_signs(geom: FingerGeometry) -> tuple[float, float]:
    """Branch signs (triangle A-K-N, four-bar D-F-G) of the geometry's home configuration."""
    l_x, _c1, _c2, q_B, q_D, _q_G, q_K, q_N = geom.home_hint
    b = body_points(geom, q_K, q_B, q_D)
    kn = geom.N - geom.K
    s1 = np.sign(np.angle((b["A"] - geom.K) / kn))
    dg = b["G"] - b["D"]
    s2 = np.sign(np.angle((b["F"] - b["D"]) / dg))
    return float(s1 or 1.0), float(s2 or 1.0)


def forward_analytical(
    geom: FingerGeometry,
    l_x: ArrayLike,
    q_B: ArrayLike,
    *,
    check_range: bool = True,
    block: int = BLOCK,
) -> FingerState:
    """Finger pose from actuator stroke ``l_x`` (mm) and joint-B angle ``q_B`` (rad).

    Broadcasts over arrays; a large batch is computed ``block`` samples at a time (the
    same result, twice as fast as one pass whose temporaries overflow the cache). Raises
    :class:`SensorRangeError` for a non-finite reading or a stroke outside ``[0, l_max]``
    (when ``check_range``), :class:`InvalidInputError` for inputs that do not broadcast, and
    :class:`AssemblyError` when a triangle of the chain cannot close, naming the first such
    sample of the whole batch; never returns NaN.
    """
    l_x, q_B = as_arrays(("l_x", "q_B"), l_x, q_B)
    check_readings(geom, l_x, q_B, check_range=check_range)
    block = positive_count("block", block)
    flat_l, flat_q = l_x.ravel(), q_B.ravel()
    n = flat_l.size
    if n <= block:
        out = _forward_block(geom, flat_l, flat_q)
    else:
        out = tuple(np.empty(n) for _ in _OUTPUTS)
        try:
            for k in range(0, n, block):
                part = _forward_block(geom, flat_l[k : k + block], flat_q[k : k + block])
                for whole, piece in zip(out, part, strict=True):
                    whole[k : k + block] = piece
        except AssemblyError:
            _forward_block(geom, flat_l, flat_q)  # raises again, naming the batch's sample
            raise
    joints = {name: a.reshape(l_x.shape) for name, a in zip(_OUTPUTS, out, strict=True)}
    return FingerState(l_x=l_x, q_B=q_B, **joints)


def _forward_block(geom: FingerGeometry, l_x: F64, q_B: F64) -> tuple[F64, ...]:
    """The four steps of the module doc on 1-D inputs; returns the joints of ``_OUTPUTS``."""
    s_akn, s_dfg = assembly_signs(geom)
    K, rocker_B, coupler_A = geom.K, geom.rocker_B, geom.coupler_A

    # Step 1 (eq:analytical_qK, eq:analytical_qN). In the rocker frame A sits at
    # B_loc + exp(i q_B) A_loc from K (cosine law in triangle A-B-K gives l_AK).
    turn_B = np.exp(1j * q_B)
    KA_in_rocker = rocker_B + turn_B * coupler_A
    l_AK = np.abs(KA_in_rocker)
    cos_K = _cos_angle(l_AK, geom.l_KN, geom.l_act + l_x)
    _closes(np.abs(cos_K) > 1.0, "actuator triangle A-K-N cannot close (|cos| > 1)", l_x, q_B)
    q_K = _wrap(geom.q_KN + s_akn * np.arccos(cos_K) - np.angle(KA_in_rocker))
    rocker = np.exp(1j * q_K)
    coupler = rocker * turn_B  # exp(i (q_K + q_B))
    B = K + rocker * rocker_B
    q_N = np.angle(B + coupler * coupler_A - geom.N)

    # Step 2 (eq:analytical_qG, eq:analytical_qD): four-bar D-F-G.
    D = B + coupler * geom.coupler_D
    G = K + rocker * geom.rocker_G
    dg = G - D
    l_DG = np.abs(dg)
    cos_D = _cos_angle(l_DG, geom.l_DF, geom.l_GF)
    _closes((np.abs(cos_D) > 1.0) | (l_DG < 1e-9), "four-bar D-F-G cannot close (|cos| > 1)",
            l_x, q_B)  # fmt: skip
    toward_F = np.exp(1j * (np.angle(dg) + s_dfg * np.arccos(cos_D)))
    F = D + geom.l_DF * toward_F
    distal = toward_F * (abs(geom.distal_F) / geom.distal_F)  # exp(i (q_K + q_B + q_D))
    q_D = np.angle(distal * np.conj(coupler))
    q_G = _wrap(np.angle(F - G) - q_K)
    J = D + distal * geom.distal_J

    # Step 3 (eq:analytical_c1, eq:analytical_qo1): pin I over slider 1.
    I = B + coupler * geom.coupler_I  # noqa: E741 - the thesis' point name
    c1_sq = _abs2(I) - geom.h1**2
    _closes(c1_sq < 0, "pin I is closer to the MCP axis than its slider height h1", l_x, q_B)
    c1 = np.sqrt(c1_sq)
    q1 = np.angle((c1 + 1j * geom.h1) * np.conj(I))

    # Step 4 (eq:analytical_c2, eq:analytical_qo2): pin J over slider 2.
    jm = J - geom.l_proximal * np.exp(-1j * q1)
    c2_sq = _abs2(jm) - geom.h2**2
    _closes(c2_sq < 0, "pin J is closer to the PIP axis than its slider height h2", l_x, q_B)
    c2 = np.sqrt(c2_sq)
    q2 = _wrap(np.angle((c2 + 1j * geom.h2) * np.conj(jm)) - q1)
    return q1, q2, c1, c2, q_D, q_G, q_K, q_N
