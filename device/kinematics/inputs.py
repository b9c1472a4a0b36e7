"""Refusal of bad input at the kinematics layer's public functions (issue 11).

Every check here is one vectorised pass over the whole batch (``numpy.isfinite`` and
comparisons), never a per-sample loop, so the hot paths (the analytical FK of
`sec:forward_analytical`, the IK grid) keep their speed. Each refusal is a typed error of
:mod:`device.kinematics.errors` naming the input, its value at the first bad sample and the
valid range. Units: mm, rad, N, N*mm.
"""

from __future__ import annotations

import math
import operator
from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from device.geometry import FingerGeometry
from device.kinematics.errors import (
    AssemblyError,
    InvalidInputError,
    SensorRangeError,
    first_bad,
)

F64 = NDArray[np.float64]
# Stroke tolerance at the ends of the actuator's travel (mm): rounding of the stored geometry
# and of solved home states (l_x = 0 at full extension).
STROKE_EPS_MM = 1e-9
# Slider tolerance (mm), as ``numerical.check_limits``.
SLIDER_EPS_MM = 1e-6


def as_arrays(names: Sequence[str], *values: ArrayLike) -> tuple[F64, ...]:
    """``values`` as float arrays broadcast to one shape.

    Raises :class:`InvalidInputError` naming the input that is not real-valued, or every
    input's shape when they do not broadcast.
    """
    arrays = []
    for name, v in zip(names, values, strict=True):
        try:
            arrays.append(np.asarray(v, dtype=float))
        except (TypeError, ValueError) as exc:
            raise InvalidInputError(f"{name} is not a real number or array: {exc}") from None
    try:
        return tuple(np.broadcast_arrays(*arrays))
    except ValueError:
        shapes = ", ".join(f"{n} {a.shape}" for n, a in zip(names, arrays, strict=True))
        raise InvalidInputError(f"inputs do not broadcast to one shape: {shapes}") from None


def check_readings(
    geom: FingerGeometry, l_x: F64, q_B: F64, *, check_range: bool = True
) -> None:
    """Refuse non-finite readings and (``check_range``) strokes outside ``0..l_max`` mm.

    ``l_x`` is the actuator stroke (mm, the L16's 0..50 mm travel, `eq:opt`), ``q_B`` the
    joint-B angle (rad); both already broadcast. Raises :class:`SensorRangeError` naming the
    first bad sample, the count and the valid range.
    """
    hi = geom.limits.l_max
    if check_range:
        # NaN and +/-inf fail the comparisons: one mask covers both refusals.
        ok = np.isfinite(q_B) & (l_x >= -STROKE_EPS_MM) & (l_x <= hi + STROKE_EPS_MM)
    else:
        ok = np.isfinite(l_x) & np.isfinite(q_B)
    if np.all(ok):
        return
    non_finite = ~(np.isfinite(l_x) & np.isfinite(q_B))
    if np.any(non_finite):
        raise SensorRangeError(
            "non-finite reading (stroke l_x mm, joint-B angle q_B rad) at "
            + first_bad(non_finite, l_x, q_B, names=("l_x_mm", "q_B_rad"))
        )
    raise SensorRangeError(
        f"stroke l_x outside the actuator's travel 0..{hi:g} mm (eq:opt) at "
        + first_bad(~ok, l_x, q_B, names=("l_x_mm", "q_B_rad"))
    )


def check_slider2(geom: FingerGeometry, c2: F64, *, check_range: bool = True) -> None:
    """Refuse a slider-2 stop ``c2`` (mm from M, `tab:unique_calib`) that is non-finite,
    negative or, with ``check_range``, beyond slider 2's travel ``c2_max`` (`eq:opt`).

    Loop 3 (`eq:loop3`) cannot close with pin J there: :class:`AssemblyError`, as for
    readings no proximal length fits, naming ``c2`` at the first bad sample.
    """
    hi = geom.limits.c2_max
    if check_range:
        ok = (c2 >= -SLIDER_EPS_MM) & (c2 <= hi + SLIDER_EPS_MM)  # NaN fails both
    else:
        ok = np.isfinite(c2) & (c2 >= -SLIDER_EPS_MM)
    if np.all(ok):
        return
    if not np.all(np.isfinite(c2)):
        raise AssemblyError(
            "slider 2 cannot be at a non-finite stop c2 at "
            + first_bad(~np.isfinite(c2), c2, names=("c2_mm",))
        )
    span = f"0..{hi:g} mm" if check_range else "c2 >= 0 mm"
    raise AssemblyError(
        f"slider 2 cannot be at stop c2 outside its travel {span} (eq:opt) at "
        + first_bad(~ok, c2, names=("c2_mm",))
    )


def check_finite(name: str, value: F64, unit: str, what: str = "") -> None:
    """Refuse a non-finite ``value`` of the input ``name`` (:class:`InvalidInputError`);
    ``what`` says what it is (e.g. ``"actuator force "``)."""
    ok = np.isfinite(value)
    if not np.all(ok):
        raise InvalidInputError(
            f"non-finite {what}{name} at " + first_bad(~ok, value, names=(f"{name}_{unit}",))
        )


def check_last_axes(name: str, value: F64, shape: tuple[int, ...]) -> None:
    """Refuse an array whose trailing axes are not ``shape`` (:class:`InvalidInputError`)."""
    if value.ndim < len(shape) or value.shape[value.ndim - len(shape) :] != shape:
        want = "(..., " + ", ".join(map(str, shape)) + ")"
        raise InvalidInputError(f"{name} must have shape {want}, got {value.shape}")


def positive_step(name: str, value: float) -> float:
    """``value`` as a finite, positive float, else :class:`InvalidInputError` naming it."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise InvalidInputError(f"{name} must be a real number, got {value!r}") from None
    if not (math.isfinite(v) and v > 0):
        raise InvalidInputError(f"{name} must be finite and positive, got {value!r}")
    return v



def positive_count(name: str, value: int) -> int:
    """``value`` as a positive int (e.g. a block size), else :class:`InvalidInputError`."""
    try:
        n = operator.index(value)
    except TypeError:
        raise InvalidInputError(f"{name} must be an integer, got {value!r}") from None
    if n < 1:
        raise InvalidInputError(f"{name} must be at least 1, got {n}")
    return n


def check_finite_rows(name: str, arr: F64, labels: Sequence[str]) -> None:
    """Refuse non-finite entries of ``arr`` (..., len(labels)), naming the component and the
    first sample (:class:`InvalidInputError`)."""
    ok = np.isfinite(arr)
    if np.all(ok):
        return
    n = len(labels)
    rows_ok = ok.reshape(-1, n)
    bad_rows = np.flatnonzero(~rows_ok.all(-1))
    i = int(bad_rows[0])
    k = int(np.argmin(rows_ok[i]))
    value = float(arr.reshape(-1, n)[i, k])
    where = f"sample {i}, {bad_rows.size} of {rows_ok.shape[0]} samples affected" if (
        rows_ok.shape[0] > 1
    ) else "input"
    raise InvalidInputError(f"non-finite {name}: {labels[k]}={value!r} at {where}")


def check_state(
    x: ArrayLike, q: ArrayLike, l_LM: ArrayLike | None, x_labels: Sequence[str]
) -> tuple[F64, F64, F64 | None]:
    """A joint state ``x`` (..., 8), pose ``q`` (..., 2) and optional proximal length ``l_LM``
    as float arrays whose batch shapes broadcast, all finite (``l_LM`` positive).

    Raises :class:`InvalidInputError` naming the input (one pass of ``isfinite`` each).
    """
    x_a, q_a = as_arrays(("x",), x)[0], as_arrays(("q",), q)[0]
    check_last_axes("joint state x", x_a, (len(x_labels),))
    check_last_axes("pose q", q_a, (2,))
    lp = None if l_LM is None else as_arrays(("l_LM",), l_LM)[0]
    try:
        np.broadcast_shapes(x_a.shape[:-1], q_a.shape[:-1], () if lp is None else lp.shape)
    except ValueError:
        raise InvalidInputError(
            f"batch shapes do not broadcast: x {x_a.shape}, q {q_a.shape}"
            + ("" if lp is None else f", l_LM {lp.shape}")
        ) from None
    check_finite_rows("joint state x (mm, rad)", x_a, x_labels)
    check_finite_rows("pose q (rad)", q_a, ("q1", "q2"))
    if lp is not None:
        ok = np.isfinite(lp) & (lp > 0)
        if not np.all(ok):
            raise InvalidInputError(
                "proximal length l_LM must be finite and positive at "
                + first_bad(~ok, lp, names=("l_LM_mm",))
            )
    return x_a, q_a, lp
