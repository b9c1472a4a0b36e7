"""Differential kinematics and statics (`sec:jacobian`, `sec:statics`).

``J_A`` (`eq:jacobian`) maps measured-joint velocities ``(dl_x, dq_B)`` to finger-joint
velocities ``(dq1, dq2)``. It is built exactly as in the thesis, by eliminating the passive
velocities ``q_p = (q_K, q_D, q_G, q_N, c1, c2)`` (`eq:joint_def`) from the differentiated
loop equations (`eq:matrix_def2`). The two "R" rows are loop-1 x and loop-4 x: with these
``J_Cp`` stays invertible over the workspace (rows carrying ``c2`` make it singular at
``q1 + q2`` = 0 or 90 deg).

The actuated / passive split used by the rendering strategies (`jac_tr_general`) is
``J_a = J_A[:, 0]`` (finger motion per mm of stroke) and ``J_p = J_A[:, 1]`` (per rad of
joint B). Statics (`eq:jacob_tr`, `eq:static`): ``[F_A, tau_B] = J_A^T tau``, so with the
passive joint free (``tau_B = 0``) ``tau = J_A^{-T} [F_A, 0]``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from device.geometry import FingerGeometry
from device.kinematics.analytical import FingerState
from device.kinematics.errors import InvalidInputError, SingularConfigurationError, first_bad
from device.kinematics.inputs import as_arrays, check_finite, check_finite_rows, check_last_axes
from device.kinematics.loops import loop_jacobians

F64 = NDArray[np.float64]
R_ROWS = (0, 6)  # loop-1 x, loop-4 x
C_ROWS = (1, 2, 3, 4, 5, 7)
M_COLS = (0, 3)  # l_x, q_B
P_COLS = (6, 4, 5, 7, 1, 2)  # q_K, q_D, q_G, q_N, c1, c2 (eq:joint_def order)
MAX_CONDITION = 1e10
J_ENTRIES = ("j11", "j12", "j21", "j22")  # J_A[0, 0], J_A[0, 1], J_A[1, 0], J_A[1, 1]


def _inv_checked(M: F64, what: str) -> F64:
    """Inverse of a batch of square blocks; raises where a block is (nearly) singular."""
    cond = np.linalg.cond(M)
    bad = ~(cond < MAX_CONDITION)
    if np.any(bad):
        raise SingularConfigurationError(
            f"{what} is singular (condition number >= {MAX_CONDITION:g}) at "
            + first_bad(bad, cond, names=("cond",))
        )
    return np.linalg.inv(M)


def jacobian(geom: FingerGeometry, state: FingerState) -> F64:
    """``J_A`` (..., 2, 2) at ``state``, by passive-velocity elimination (`eq:jacobian`).

    Units: row 1 and 2 in rad; column 1 per mm of stroke, column 2 per rad of joint B.
    Raises :class:`InvalidInputError` for a state with non-finite or mismatched fields and
    :class:`SingularConfigurationError` where a block cannot be inverted.
    """
    try:
        x, q = state.x, state.q
    except ValueError as exc:
        raise InvalidInputError(f"the fields of state do not share one shape: {exc}") from None
    Jx, Jq, _ = loop_jacobians(geom, x, q)
    # dR = Jx dx + Jq dq = 0  =>  (-Jq) dq_fin = Jx_m dq_m + Jx_p dq_p  (eq:matrix_def2).
    JO = -Jq
    JOm, JOp = JO[..., R_ROWS, :], JO[..., C_ROWS, :]
    Jm, Jp = Jx[..., list(M_COLS)], Jx[..., list(P_COLS)]
    JRm, JRp = Jm[..., R_ROWS, :], Jp[..., R_ROWS, :]
    JCm, JCp = Jm[..., C_ROWS, :], Jp[..., C_ROWS, :]
    JCp_inv = _inv_checked(JCp, "constraint block J_Cp")
    lhs = JOm - JRp @ JCp_inv @ JOp
    rhs = JRm - JRp @ JCp_inv @ JCm
    return _inv_checked(lhs, "output block of eq:jacobian") @ rhs


def _checked_J_A(J_A: ArrayLike) -> F64:
    """``J_A`` as a float array (..., 2, 2) of finite entries, else :class:`InvalidInputError`."""
    (J,) = as_arrays(("J_A",), J_A)
    check_last_axes("J_A", J, (2, 2))
    check_finite_rows("J_A (rad/mm, rad/rad)", J.reshape(J.shape[:-2] + (4,)), J_ENTRIES)
    return J


def split_jacobian(J_A: F64) -> tuple[F64, F64]:
    """Actuated and passive columns ``(J_a, J_p)`` of ``J_A``, each (..., 2).

    Raises :class:`InvalidInputError` for a ``J_A`` not (..., 2, 2) or not finite.
    """
    J = _checked_J_A(J_A)
    return J[..., :, 0], J[..., :, 1]


def joint_torques(J_A: F64, F_A: ArrayLike = 1.0, tau_B: ArrayLike = 0.0) -> F64:
    """Finger-joint torques ``(tau1, tau2)`` in N*mm for actuator force ``F_A`` in N (`eq:static`).

    Solves ``J_A^T tau = [F_A, tau_B]`` (`eq:jacob_tr`); ``tau_B`` in N*mm, 0 for the free
    passive joint. Raises :class:`InvalidInputError` for a non-finite force or torque, a
    ``J_A`` not (..., 2, 2) or not finite, or batch shapes that do not broadcast, and
    :class:`SingularConfigurationError` where ``J_A`` cannot be inverted.
    """
    J = _checked_J_A(J_A)
    F_A, tau_B = as_arrays(("F_A", "tau_B"), F_A, tau_B)
    check_finite("F_A", F_A, "N", "actuator force ")
    check_finite("tau_B", tau_B, "Nmm", "joint-B torque ")
    rhs = np.stack([F_A, tau_B], -1)
    JT = np.swapaxes(J, -1, -2)
    try:
        JT, rhs = np.broadcast_arrays(JT, rhs[..., None])
    except ValueError:
        raise InvalidInputError(
            f"J_A {J.shape} and the forces F_A, tau_B {F_A.shape} do not broadcast"
        ) from None
    det = JT[..., 0, 0] * JT[..., 1, 1] - JT[..., 0, 1] * JT[..., 1, 0]
    singular = ~(det != 0)
    if np.any(singular):
        raise SingularConfigurationError(
            "J_A is singular (det = 0): the statics of eq:jacob_tr have no unique solution at "
            + first_bad(singular, det, names=("det",))
        )
    tau = np.linalg.solve(JT, rhs)[..., 0]
    bad = ~np.isfinite(tau).all(-1)
    if np.any(bad):
        raise SingularConfigurationError(
            "J_A is numerically singular: the torques of eq:jacob_tr overflow at "
            + first_bad(bad, det, names=("det",))
        )
    return tau


@dataclass(frozen=True)
class GraspStability:
    """Result of the grasp-stability check of `sec:statics` at each sample."""

    tau: F64  # (..., 2) N*mm for the given actuator force
    ratio: F64  # tau1 / tau2
    same_sign: NDArray[np.bool_]
    ratio_ok: NDArray[np.bool_]

    @property
    def stable(self) -> NDArray[np.bool_]:
        """Both phalanges pushed the same way with a balanced ratio (`eq:opt`)."""
        return self.same_sign & self.ratio_ok


def grasp_stability(geom: FingerGeometry, J_A: F64, F_A: float = 1.0) -> GraspStability:
    """Check torque sign and the ratio bounds 0.25 <= tau1/tau2 <= 7.5 (`eq:opt`).

    Refuses its inputs as :func:`joint_torques` does.
    """
    tau = joint_torques(J_A, F_A)
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = tau[..., 0] / tau[..., 1]
    same = np.sign(tau[..., 0]) == np.sign(tau[..., 1])
    same &= tau[..., 1] != 0
    lim = geom.limits
    ok = same & (ratio >= lim.tau_ratio_min) & (ratio <= lim.tau_ratio_max)
    return GraspStability(
        tau=tau, ratio=np.where(np.isfinite(ratio), ratio, 0.0), same_sign=same, ratio_ok=ok
    )
