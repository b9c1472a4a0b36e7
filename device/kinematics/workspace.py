"""Workspace of the device on a finger (`sec:optimization`, `tab:properties`: 95 %).

A pose is *reachable* when the linkage assembles on its home branch with stroke and slider
travel inside `eq:opt`'s ranges and the grasp is stable (torques of one sign, ratio within
0.25..7.5). Poses are solved row by row with continuation from full extension; a row stops
at the first pose where the loop closure fails (the branch ends there).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from device.geometry import FingerGeometry
from device.kinematics.analytical import FingerState
from device.kinematics.differential import grasp_stability, jacobian
from device.kinematics.errors import InvalidInputError, UnreachablePoseError, first_bad
from device.kinematics.inputs import as_arrays, positive_step
from device.kinematics.numerical import IK_UNKNOWNS, home_state, newton_masked

F64 = NDArray[np.float64]


@dataclass(frozen=True)
class GridSolution:
    """IK over a pose grid: state where solved, masks of what holds (shape n1 x n2)."""

    q1: F64
    q2: F64
    state: FingerState
    assembled: NDArray[np.bool_]
    within_limits: NDArray[np.bool_]
    stable: NDArray[np.bool_]
    tau: F64  # (n1, n2, 2) N*mm per N of actuator force

    @property
    def reachable(self) -> NDArray[np.bool_]:
        return self.assembled & self.within_limits & self.stable


def solve_grid(
    geom: FingerGeometry, q1_deg: F64, q2_deg: F64, step_deg: float = 5.0
) -> GridSolution:
    """Solve IK on the grid ``q1_deg x q2_deg`` (degrees at this edge) with masks.

    Raises :class:`UnreachablePoseError` for a non-finite grid angle and
    :class:`InvalidInputError` for an axis that is not a non-empty 1-D array or a
    ``step_deg`` that is not finite and positive.
    """
    step_deg = positive_step("step_deg", step_deg)
    q1, q2 = (np.radians(_grid_axis(n, v)) for n, v in (("q1_deg", q1_deg), ("q2_deg", q2_deg)))
    Q1, Q2 = np.meshgrid(q1, q2, indexing="ij")
    home = np.array(home_state(geom))
    z = np.broadcast_to(home, Q1.shape + (home.size,)).copy()
    ok = np.zeros(Q1.shape, bool)
    # March q1 along the q2 = q2[0] column from home, then every row along q2.
    col = np.broadcast_to(home, (q1.size, home.size)).copy()
    col_ok = np.ones(q1.size, bool)
    prev = np.array([0.0, 0.0])
    for i in range(q1.size):
        target = np.array([q1[i], q2[0]])
        n = max(1, int(np.ceil(np.max(np.abs(target - prev)) / np.radians(step_deg))))
        zi = col[i - 1].copy() if i else home.copy()
        good = bool(col_ok[i - 1]) if i else True
        for k in range(1, n + 1):
            zi[8:10] = prev + (target - prev) * k / n
            zi, conv = newton_masked(geom, zi, IK_UNKNOWNS)
            good &= bool(conv)
        col[i], col_ok[i] = zi, good
        prev = target
    z[:, 0], ok[:, 0] = col, col_ok
    alive = col_ok.copy()
    for j in range(1, q2.size):
        zj = z[:, j - 1].copy()
        n = max(1, int(np.ceil(abs(q2[j] - q2[j - 1]) / np.radians(step_deg))))
        for k in range(1, n + 1):
            zj[:, 9] = q2[j - 1] + (q2[j] - q2[j - 1]) * k / n
            zj, conv = newton_masked(geom, zj, IK_UNKNOWNS)
            alive &= conv
        z[:, j], ok[:, j] = zj, alive
    state = FingerState(
        q1=z[..., 8],
        q2=z[..., 9],
        l_x=z[..., 0],
        c1=z[..., 1],
        c2=z[..., 2],
        q_B=z[..., 3],
        q_D=z[..., 4],
        q_G=z[..., 5],
        q_K=z[..., 6],
        q_N=z[..., 7],
    )
    lim = geom.limits
    eps = 1e-6
    within = (
        (state.l_x >= -eps)
        & (state.l_x <= lim.l_max + eps)
        & (state.c1 >= -eps)
        & (state.c1 <= lim.c1_max + eps)
        & (state.c2 >= -eps)
        & (state.c2 <= lim.c2_max + eps)
    )
    J = jacobian_safe(geom, state, ok)
    gs = grasp_stability(geom, J)
    return GridSolution(
        q1=Q1,
        q2=Q2,
        state=state,
        assembled=ok,
        within_limits=within & ok,
        stable=gs.stable & ok,
        tau=np.where(ok[..., None], gs.tau, 0.0),
    )


def _grid_axis(name: str, values: F64) -> F64:
    (axis,) = as_arrays((name,), values)
    axis = np.atleast_1d(axis)
    if axis.ndim != 1 or axis.size == 0:
        raise InvalidInputError(f"{name} must be a non-empty 1-D array, got shape {axis.shape}")
    bad = ~np.isfinite(axis)
    if np.any(bad):
        raise UnreachablePoseError(
            f"non-finite grid angle {name} at " + first_bad(bad, axis, names=(name,))
        )
    return axis


def jacobian_safe(geom: FingerGeometry, state: FingerState, ok: NDArray[np.bool_]) -> F64:
    """``J_A`` where ``ok``; identity elsewhere (those samples are masked out by the caller)."""
    J = np.broadcast_to(np.eye(2), ok.shape + (2, 2)).copy()
    if np.any(ok):
        sub = FingerState(*(getattr(state, f)[ok] for f in FingerState.__dataclass_fields__))
        J[ok] = jacobian(geom, sub)
    return J


def natural_rom_deg(finger: str) -> tuple[float, float]:
    """Mean natural flexion RoM (MCP, PIP) in degrees of ``finger`` (`tab:fingerrom`)."""
    from device.geometry.anatomy import FINGER_ROM_DEG

    rom = FINGER_ROM_DEG[finger]
    return rom["MCP_mean"], rom["PIP_mean"]


def workspace_coverage(geom: FingerGeometry, step_deg: float = 1.0) -> float:
    """Share of the natural MCP x PIP workspace (`tab:fingerrom` means) the device reaches."""
    step_deg = positive_step("step_deg", step_deg)
    mcp, pip = natural_rom_deg(geom.finger)
    sol = solve_grid(
        geom, np.arange(0.0, mcp + 1e-9, step_deg), np.arange(0.0, pip + 1e-9, step_deg)
    )
    return float(np.mean(sol.reachable))
