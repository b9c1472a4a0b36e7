"""Scalar fast path for the control tick: pose and ``J_A`` from raw measurements.

The one implementation of the per-tick pose estimate (`sec:pose_estimation`): the chain of
:func:`device.kinematics.analytical.forward_analytical` (`sec:forward_analytical`) and the
Jacobian of :func:`device.kinematics.differential.jacobian` (`eq:jacobian`), obtained here by
differentiating each closed-form step (velocity of every point for a unit rate of ``l_x``
and of ``q_B``) instead of eliminating the 6 passive velocities numerically. Tests pin the
paths to each other.

:func:`pose_status` is written in the subset of Python that numba compiles (complex
arithmetic on a :class:`Linkage` record, ``math``/``cmath`` calls, a status code instead of
exceptions, no calls to other Python functions) and imports nothing beyond the standard
library, so the same source serves three uses:

* the host (:func:`tick_pose`, interpreted, typed exceptions; no numba needed);
* the emulator's DSP twin and plant, which compile it with numba
  (:data:`device.emulator.linkage.pose_jacobian`);
* the reference the board's firmware ports (``docs/protocol.md`` §7).

Units: mm, rad.
"""

from __future__ import annotations

import cmath
import math
from dataclasses import dataclass
from typing import NamedTuple

from device.geometry import FingerGeometry
from device.kinematics.analytical import assembly_signs
from device.kinematics.errors import (
    AssemblyError,
    KinematicsError,
    SensorRangeError,
    SingularConfigurationError,
)

# Status codes of :func:`pose_status` (0 = valid pose).
FK_OK = 0
FK_RANGE = 1  # stroke outside 0..l_max or non-finite input
FK_TRIANGLE = 2  # actuator triangle A-K-N cannot close
FK_FOURBAR = 3  # four-bar D-F-G cannot close
FK_PIN_I = 4  # pin I below slider-1 height
FK_PIN_J = 5  # pin J below slider-2 height
FK_SINGULAR = 6  # actuator perpendicular to the rocker motion
FK_TOGGLE = 7  # four-bar D-F-G at toggle

FK_REASONS = {
    FK_RANGE: "stroke outside its range or non-finite reading",
    FK_TRIANGLE: "actuator triangle A-K-N cannot close",
    FK_FOURBAR: "four-bar D-F-G cannot close",
    FK_PIN_I: "pin I below slider-1 height",
    FK_PIN_J: "pin J below slider-2 height",
    FK_SINGULAR: "actuator is perpendicular to the rocker motion",
    FK_TOGGLE: "four-bar D-F-G at toggle",
}

_FK_ERRORS: dict[int, type[KinematicsError]] = {
    FK_RANGE: SensorRangeError,
    FK_TRIANGLE: AssemblyError,
    FK_FOURBAR: AssemblyError,
    FK_PIN_I: AssemblyError,
    FK_PIN_J: AssemblyError,
    FK_SINGULAR: SingularConfigurationError,
    FK_TOGGLE: SingularConfigurationError,
}


class Linkage(NamedTuple):
    """Constants of one finger linkage, packed for the tick (mm, rad; points complex)."""

    K: complex
    N: complex
    rocker_B: complex
    rocker_G: complex
    coupler_A: complex
    coupler_D: complex
    coupler_I: complex
    distal_F: complex
    distal_J: complex
    l_act: float
    l_KN: float
    q_KN: float
    l_DF: float
    l_GF: float
    h1: float
    h2: float
    l_proximal: float
    l_max: float
    c1_max: float
    c2_max: float
    s_akn: float
    s_dfg: float
    phase_distal_F: float
    qb_pot_zero: float  # q_B at joint-B pot reading 0 (sensor mounting)


class Pose(NamedTuple):
    """Pose and ``J_A`` of one finger; ``status`` is ``FK_OK`` or the failure code."""

    status: int
    q1: float
    q2: float
    c1: float
    c2: float
    j11: float  # dq1/dl_x, rad/mm
    j12: float  # dq1/dq_B
    j21: float  # dq2/dl_x, rad/mm
    j22: float  # dq2/dq_B


@dataclass(frozen=True, slots=True)
class TickPose:
    """Pose estimate of one finger for one control tick (rad, mm, rad/mm, rad/rad)."""

    q1: float
    q2: float
    c1: float
    c2: float
    # J_A = [[dq1/dl_x, dq1/dq_B], [dq2/dl_x, dq2/dq_B]]
    j11: float
    j12: float
    j21: float
    j22: float

    @property
    def J_a(self) -> tuple[float, float]:
        """Actuated column of ``J_A`` (rad per mm of stroke)."""
        return (self.j11, self.j21)

    @property
    def J_p(self) -> tuple[float, float]:
        """Passive column of ``J_A`` (rad per rad of joint B)."""
        return (self.j12, self.j22)


def pack_linkage(geom: FingerGeometry) -> Linkage:
    """Pack the constants of ``geom`` (including its assembly branch) for :func:`pose_status`."""
    s_akn, s_dfg = assembly_signs(geom)
    return Linkage(
        K=complex(geom.K),
        N=complex(geom.N),
        rocker_B=complex(geom.rocker_B),
        rocker_G=complex(geom.rocker_G),
        coupler_A=complex(geom.coupler_A),
        coupler_D=complex(geom.coupler_D),
        coupler_I=complex(geom.coupler_I),
        distal_F=complex(geom.distal_F),
        distal_J=complex(geom.distal_J),
        l_act=float(geom.l_act),
        l_KN=float(geom.l_KN),
        q_KN=float(geom.q_KN),
        l_DF=float(geom.l_DF),
        l_GF=float(geom.l_GF),
        h1=float(geom.h1),
        h2=float(geom.h2),
        l_proximal=float(geom.l_proximal),
        l_max=float(geom.limits.l_max),
        c1_max=float(geom.limits.c1_max),
        c2_max=float(geom.limits.c2_max),
        s_akn=float(s_akn),
        s_dfg=float(s_dfg),
        phase_distal_F=cmath.phase(complex(geom.distal_F)),
        qb_pot_zero=float(geom.q_B_pot_zero),
    )


def pose_status(g: Linkage, l_x: float, q_B: float) -> Pose:
    """Pose ``(q1, q2, c1, c2)`` and ``J_A`` from stroke ``l_x`` (mm) and joint-B angle (rad).

    Never raises: a failure returns ``Pose(status, nan, ...)`` with the ``FK_*`` code.
    Written for numba's nopython mode as well as plain Python (see the module docstring).
    """
    nan = math.nan
    if not (-1e-9 <= l_x <= g.l_max + 1e-9) or not math.isfinite(q_B):
        return Pose(FK_RANGE, nan, nan, nan, nan, nan, nan, nan, nan)
    eB = cmath.exp(1j * q_B)
    w = g.rocker_B + eB * g.coupler_A  # K->A in the rocker frame
    l_AK = abs(w)
    l_AN = g.l_act + l_x
    cos_K = (l_AK * l_AK + g.l_KN * g.l_KN - l_AN * l_AN) / (2.0 * l_AK * g.l_KN)
    if not -1.0 <= cos_K <= 1.0:
        return Pose(FK_TRIANGLE, nan, nan, nan, nan, nan, nan, nan, nan)
    q_K = g.q_KN + g.s_akn * math.acos(cos_K) - cmath.phase(w)
    eK = cmath.exp(1j * q_K)
    eC = eK * eB
    B = g.K + eK * g.rocker_B
    A = B + eC * g.coupler_A
    G = g.K + eK * g.rocker_G
    D = B + eC * g.coupler_D
    I = B + eC * g.coupler_I  # noqa: E741 - the thesis' point name
    dg = G - D
    l_DG = abs(dg)
    cos_D = (l_DG * l_DG + g.l_DF * g.l_DF - g.l_GF * g.l_GF) / (2.0 * l_DG * g.l_DF)
    if not -1.0 <= cos_D <= 1.0:
        return Pose(FK_FOURBAR, nan, nan, nan, nan, nan, nan, nan, nan)
    F = D + g.l_DF * cmath.exp(1j * (cmath.phase(dg) + g.s_dfg * math.acos(cos_D)))
    eD = (F - D) / g.l_DF / cmath.exp(1j * g.phase_distal_F)
    J = D + eD * g.distal_J
    c1_sq = abs(I) ** 2 - g.h1 * g.h1
    if c1_sq <= 0.0:
        return Pose(FK_PIN_I, nan, nan, nan, nan, nan, nan, nan, nan)
    c1 = math.sqrt(c1_sq)
    e1 = (c1 + 1j * g.h1) / I  # = exp(i q1)
    q1 = cmath.phase(e1)
    M = g.l_proximal / e1
    jm = J - M
    c2_sq = abs(jm) ** 2 - g.h2 * g.h2
    if c2_sq <= 0.0:
        return Pose(FK_PIN_J, nan, nan, nan, nan, nan, nan, nan, nan)
    c2 = math.sqrt(c2_sq)
    e12 = (c2 + 1j * g.h2) / jm
    q2 = cmath.phase(e12 / e1)

    # Velocities for unit rates of (l_x, q_B). Rocker rate from |A - N| = l_act + l_x.
    u = (A - g.N) / abs(A - g.N)
    alpha = (u.conjugate() * 1j * (A - g.K)).real
    beta = (u.conjugate() * 1j * (A - B)).real
    if abs(alpha) < 1e-12:
        return Pose(FK_SINGULAR, nan, nan, nan, nan, nan, nan, nan, nan)
    # Four-bar: vD + i(F-D) wd = vG + i(F-G) wg; solved for the distal body rate wd by
    # Cramer's rule with the 2-D cross product a x b = a.re b.im - a.im b.re.
    a1 = 1j * (F - D)
    a2 = -1j * (F - G)
    det = a1.real * a2.imag - a1.imag * a2.real
    if abs(det) < 1e-12:
        return Pose(FK_TOGGLE, nan, nan, nan, nan, nan, nan, nan, nan)
    jac = [0.0, 0.0, 0.0, 0.0]
    for k in range(2):
        dl = 1.0 if k == 0 else 0.0
        dqb = 1.0 - dl
        wK = (dl - beta * dqb) / alpha
        vD = 1j * (D - g.K) * wK + 1j * (D - B) * dqb
        vG = 1j * (G - g.K) * wK
        vI = 1j * (I - g.K) * wK + 1j * (I - B) * dqb
        rhs = vG - vD
        wd = (rhs.real * a2.imag - rhs.imag * a2.real) / det
        vJ = vD + 1j * (J - D) * wd
        dq1 = -(vI * e1).imag / c1
        vM = -1j * M * dq1
        dq12 = -((vJ - vM) * e12).imag / c2
        jac[k] = dq1
        jac[2 + k] = dq12 - dq1
    return Pose(FK_OK, q1, q2, c1, c2, jac[0], jac[1], jac[2], jac[3])


# Packed linkages by geometry identity: hashing a FingerGeometry (35 fields) would cost more
# than the tick. The geometry is kept in the entry so its id cannot be reused while cached.
_PACKED: dict[int, tuple[FingerGeometry, Linkage]] = {}
_PACKED_MAX = 256


def packed(geom: FingerGeometry) -> Linkage:
    """:func:`pack_linkage` of ``geom``, cached per geometry object."""
    hit = _PACKED.get(id(geom))
    if hit is not None and hit[0] is geom:
        return hit[1]
    if len(_PACKED) >= _PACKED_MAX:
        _PACKED.clear()
    lk = pack_linkage(geom)
    _PACKED[id(geom)] = (geom, lk)
    return lk


def tick_pose(geom: FingerGeometry, l_x: float, q_B: float) -> TickPose:
    """Pose and ``J_A`` of one finger from stroke ``l_x`` (mm) and joint-B angle ``q_B`` (rad).

    Raises :class:`SensorRangeError`, :class:`AssemblyError` or
    :class:`SingularConfigurationError` naming the inputs; never returns NaN.
    """
    p = pose_status(packed(geom), l_x, q_B)
    if p.status != FK_OK:
        raise _FK_ERRORS[p.status](_describe(p.status, geom, l_x, q_B))
    return TickPose(p.q1, p.q2, p.c1, p.c2, p.j11, p.j12, p.j21, p.j22)


def _describe(status: int, geom: FingerGeometry, l_x: float, q_B: float) -> str:
    if status == FK_RANGE:
        return f"stroke l_x={l_x!r} mm outside 0..{geom.limits.l_max:g} or bad q_B={q_B!r}"
    return f"{FK_REASONS[status]} at l_x={l_x:.6g} mm, q_B={q_B:.6g} rad"
