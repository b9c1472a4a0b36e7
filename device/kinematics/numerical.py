"""Numerical kinematics on the loop-closure equations (`sec:inverse`, `sec:forward`).

One damped Newton solver works on the full variable vector
``z = (l_x, c1, c2, q_B, q_D, q_G, q_K, q_N, q1, q2, l_LM)`` with a choice of 8 unknowns:

* inverse kinematics (`tab:unique_inverse`): unknowns are the 8 joint values, the pose given;
* forward kinematics (`tab:unique_forward`): unknowns are the pose and 6 passive joints,
  ``(l_x, q_B)`` given;
* calibration (`tab:unique_calib`): unknowns are the pose, ``l_LM`` and 5 passive joints,
  ``(l_x, q_B, c2)`` given.

Branch: every solve is continued from the geometry's home configuration (full extension)
along a straight path in its inputs, so all answers lie on the assembly branch that contains
the home pose. Batched over samples with ``numpy.linalg.solve``.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import optimize

from device.geometry import FingerGeometry
from device.kinematics.analytical import FingerState
from device.kinematics.errors import (
    ConvergenceError,
    InvalidInputError,
    SingularConfigurationError,
    UnreachablePoseError,
    first_bad,
)
from device.kinematics.inputs import (
    as_arrays,
    check_finite_rows,
    check_readings,
    check_slider2,
)
from device.kinematics.loops import jacobians, residuals

F64 = NDArray[np.float64]
# Indices into z.
IK_UNKNOWNS = (0, 1, 2, 3, 4, 5, 6, 7)
FK_UNKNOWNS = (8, 9, 1, 2, 4, 5, 6, 7)
CALIB_UNKNOWNS = (8, 9, 10, 1, 4, 5, 6, 7)
TOL_MM = 1e-11
MAX_STEP_RAD = np.radians(6.0)
MAX_STEP_MM = 4.0
GUESS_NAMES = ("l_x", "c1", "c2", "q_B", "q_D", "q_G", "q_K", "q_N", "q1", "q2")


def _split(z: F64) -> tuple[F64, F64, F64]:
    return z[..., :8], z[..., 8:10], z[..., 10]


def _residual_and_jacobian(
    geom: FingerGeometry, z: F64, unknowns: tuple[int, ...]
) -> tuple[F64, F64]:
    x, q, lp = _split(z)
    r = residuals(geom, x, q, lp)
    Jx, Jq, Jl = jacobians(geom, x, q, lp)
    full = np.concatenate([Jx, Jq, Jl[..., None]], axis=-1)
    return r, full[..., list(unknowns)]


def newton_masked(
    geom: FingerGeometry,
    z0: F64,
    unknowns: tuple[int, ...],
    *,
    max_iter: int = 30,
    tol: float = TOL_MM,
) -> tuple[F64, NDArray[np.bool_]]:
    """Like :func:`newton` but never raises: returns ``(z, converged)`` per sample."""
    z = np.array(z0, dtype=float, copy=True)
    idx = list(unknowns)
    for _ in range(max_iter):
        r, J = _residual_and_jacobian(geom, z, unknowns)
        ok = np.max(np.abs(r), axis=-1) < tol
        if np.all(ok):
            break
        bad_det = ~(np.abs(np.linalg.det(J)) > 1e-300)
        J = np.where(bad_det[..., None, None], np.eye(len(idx)), J)
        step = np.linalg.solve(J, r[..., None])[..., 0]
        step = np.where((ok | bad_det)[..., None], 0.0, step)
        z[..., idx] -= step
        z = np.where(np.isfinite(z), z, 0.0)
    r, _ = _residual_and_jacobian(geom, z, unknowns)
    return z, np.max(np.abs(r), axis=-1) < tol


def newton(
    geom: FingerGeometry,
    z0: F64,
    unknowns: tuple[int, ...],
    *,
    max_iter: int = 30,
    tol: float = TOL_MM,
) -> F64:
    """Solve the loop equations for ``unknowns`` of ``z`` (batched), starting at ``z0``.

    Raises :class:`SingularConfigurationError` when the unknowns' Jacobian is singular and
    :class:`ConvergenceError` when the residual does not fall below ``tol`` mm.
    """
    z = np.array(z0, dtype=float, copy=True)
    idx = list(unknowns)
    for _ in range(max_iter):
        r, J = _residual_and_jacobian(geom, z, unknowns)
        err = np.max(np.abs(r), axis=-1)
        if np.all(err < tol):
            return z
        try:
            step = np.linalg.solve(J, r[..., None])[..., 0]
        except np.linalg.LinAlgError:
            step = np.full(r.shape, np.nan)
        if not np.all(np.isfinite(step)):
            cond = np.linalg.cond(J)
            raise SingularConfigurationError(
                "loop-closure Jacobian is singular at "
                + first_bad(~np.isfinite(step).all(-1), cond, names=("cond",))
            )
        z[..., idx] -= step
    r, _ = _residual_and_jacobian(geom, z, unknowns)
    err = np.max(np.abs(r), axis=-1)
    bad = ~(err < tol)
    if np.any(bad):
        raise ConvergenceError(
            f"loop closure did not converge below {tol:g} mm in {max_iter} iterations at "
            + first_bad(bad, err, names=("residual_mm",))
        )
    return z


@lru_cache(maxsize=256)
def home_state(geom: FingerGeometry) -> tuple[float, ...]:
    """Joint state at full extension (q1 = q2 = 0) refined from the geometry's hint."""
    z0 = np.array([*geom.home_hint, 0.0, 0.0, geom.l_proximal])
    z = newton(geom, z0, IK_UNKNOWNS)
    return tuple(float(v) for v in z)


def _continue(
    geom: FingerGeometry,
    targets: F64,
    given: tuple[int, ...],
    unknowns: tuple[int, ...],
    max_step: F64,
) -> F64:
    """Continue the home solution along straight paths to ``targets`` of the ``given`` vars."""
    home = np.array(home_state(geom))
    start = home[list(given)]
    span = np.max(np.abs(targets - start) / max_step, axis=tuple(range(targets.ndim - 1)) or None)
    n_steps = max(1, int(np.ceil(np.max(span))))
    z = np.broadcast_to(home, targets.shape[:-1] + (home.size,)).copy()
    for k in range(1, n_steps + 1):
        z[..., list(given)] = start + (targets - start) * (k / n_steps)
        z = newton(geom, z, unknowns)
    return z


def _state(z: F64) -> FingerState:
    return FingerState(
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


def check_limits(geom: FingerGeometry, state: FingerState, what: str = "pose") -> None:
    """Raise :class:`UnreachablePoseError` where stroke or sliders leave their ranges (`eq:opt`)."""
    lim = geom.limits
    eps = 1e-6  # mm: tolerance for rounding of the stored geometry
    for name, value, hi in (
        ("l_x", state.l_x, lim.l_max),
        ("c1", state.c1, lim.c1_max),
        ("c2", state.c2, lim.c2_max),
    ):
        bad = (value < -eps) | (value > hi + eps)
        if np.any(bad):
            raise UnreachablePoseError(
                f"{what} needs {name} outside 0..{hi:g} mm at "
                + first_bad(
                    bad,
                    np.degrees(state.q1),
                    np.degrees(state.q2),
                    value,
                    names=("q1_deg", "q2_deg", name + "_mm"),
                )
            )


def inverse_kinematics(
    geom: FingerGeometry, q1: ArrayLike, q2: ArrayLike, *, enforce_limits: bool = True
) -> FingerState:
    """Joint state ``(l_x, c1, c2, q_B, q_D, q_G, q_K, q_N)`` for finger pose ``(q1, q2)`` rad.

    Numerical solve of `eq:loop1`..`eq:loop4` (8 equations, 8 unknowns). With
    ``enforce_limits`` a pose whose stroke or slider travel leaves `eq:opt`'s ranges raises
    :class:`UnreachablePoseError`.
    """
    q1, q2 = as_arrays(("q1", "q2"), q1, q2)
    bad = ~np.isfinite(q1) | ~np.isfinite(q2)
    if np.any(bad):
        raise UnreachablePoseError(
            "non-finite pose at " + first_bad(bad, q1, q2, names=("q1", "q2"))
        )
    targets = np.stack([q1, q2], -1)
    try:
        z = _continue(geom, targets, (8, 9), IK_UNKNOWNS, np.array([MAX_STEP_RAD] * 2))
    except (ConvergenceError, SingularConfigurationError) as exc:
        raise UnreachablePoseError(f"linkage cannot reach the pose: {exc}") from exc
    state = _state(z)
    if enforce_limits:
        check_limits(geom, state)
    return state


def forward_numerical(
    geom: FingerGeometry, l_x: ArrayLike, q_B: ArrayLike, *, check_range: bool = True
) -> FingerState:
    """Finger pose from ``(l_x mm, q_B rad)`` by Newton on the loop equations (batched).

    The readings are refused as by :func:`~device.kinematics.forward_analytical`:
    :class:`SensorRangeError` for a non-finite reading or (``check_range``) a stroke outside
    the actuator's travel ``0..l_max`` mm (`eq:opt`), naming the first such sample.
    """
    l_x, q_B = as_arrays(("l_x", "q_B"), l_x, q_B)
    check_readings(geom, l_x, q_B, check_range=check_range)
    targets = np.stack([l_x, q_B], -1)
    z = _continue(geom, targets, (0, 3), FK_UNKNOWNS, np.array([MAX_STEP_MM, MAX_STEP_RAD]))
    return _state(z)


def forward_numerical_scipy(
    geom: FingerGeometry,
    l_x: float,
    q_B: float,
    guess: FingerState | None = None,
    *,
    check_range: bool = True,
) -> FingerState:
    """Scalar numerical FK with ``scipy.optimize.root`` (the thesis' host-side approach).

    ``guess`` is a nearby state (e.g. the previous sample of a stream). Without it the solve
    is continued from the home state in steps of at most 4 mm / 6 deg, because a far initial
    guess converges to another assembly branch (the thesis: "the initial guess and the
    finger pose should be close"). The readings are refused as by :func:`forward_numerical`
    (:class:`SensorRangeError`); non-scalar readings or a guess that is not one finite state
    raise :class:`InvalidInputError`.
    """
    lx_a, qb_a = as_arrays(("l_x", "q_B"), l_x, q_B)
    if lx_a.shape != ():
        raise InvalidInputError(
            f"forward_numerical_scipy takes one reading (scalar l_x, q_B), got shape {lx_a.shape}"
        )
    check_readings(geom, lx_a, qb_a, check_range=check_range)
    l_x, q_B = float(lx_a), float(qb_a)
    z = np.array(home_state(geom))
    if guess is not None:
        gx, gq = np.asarray(guess.x, dtype=float), np.asarray(guess.q, dtype=float)
        if gx.shape != (8,) or gq.shape != (2,):
            raise InvalidInputError(f"guess must be one state, got x {gx.shape}, q {gq.shape}")
        check_finite_rows("guess", np.concatenate([gx, gq]), GUESS_NAMES)
        z[:8] = gx
        z[8:10] = gq
        n_steps = 1
    else:
        n_steps = max(
            1, int(np.ceil(max(abs(l_x - z[0]) / MAX_STEP_MM, abs(q_B - z[3]) / MAX_STEP_RAD)))
        )
    idx = list(FK_UNKNOWNS)
    start = (z[0], z[3])
    for k in range(1, n_steps + 1):
        z[0] = start[0] + (l_x - start[0]) * k / n_steps
        z[3] = start[1] + (q_B - start[1]) * k / n_steps

        def fun(y: F64, z: F64 = z) -> tuple[F64, F64]:
            zz = z.copy()
            zz[idx] = y
            return _residual_and_jacobian(geom, zz, FK_UNKNOWNS)

        sol = optimize.root(fun, z[idx], jac=True, method="hybr", options={"xtol": 1e-13})
        r, _ = fun(sol.x)
        if not np.all(np.abs(r) < 1e-9):
            raise ConvergenceError(
                f"scipy root did not close the loops (max residual {np.max(np.abs(r)):.3g} mm) "
                f"at l_x={l_x:.6g} mm, q_B={q_B:.6g} rad: {sol.message}"
            )
        z[idx] = sol.x
    return _state(z)


def calibrate_numerical(
    geom: FingerGeometry,
    l_x: ArrayLike,
    q_B: ArrayLike,
    c2: ArrayLike,
    *,
    check_range: bool = True,
) -> tuple[F64, FingerState]:
    """Proximal length ``l_LM`` (mm) and pose from ``(l_x, q_B, c2)`` (`tab:unique_calib`).

    Refuses its inputs as :func:`~device.kinematics.calibrate_proximal` does: readings with
    :class:`SensorRangeError`, a non-finite or negative ``c2`` or (``check_range``) one
    beyond slider 2's travel ``c2_max`` mm with :class:`AssemblyError`.
    """
    l_x, q_B, c2 = as_arrays(("l_x", "q_B", "c2"), l_x, q_B, c2)
    check_readings(geom, l_x, q_B, check_range=check_range)
    check_slider2(geom, c2, check_range=check_range)
    targets = np.stack([l_x, q_B, c2], -1)
    z = _continue(
        geom, targets, (0, 3, 2), CALIB_UNKNOWNS, np.array([MAX_STEP_MM, MAX_STEP_RAD, MAX_STEP_MM])
    )
    return z[..., 10], _state(z)
