"""Evaluate one finger's calibration readings: solve the proximal length, judge plausibility.

The thesis' procedure ("Calibration for finger sizes", `tab:unique_calib`): with the actuator
at a known stroke and slider 2 at its stop, the stroke and joint-B readings determine the
proximal phalanx length (:func:`device.kinematics.calibrate_proximal`). Each sample is
solved; their mean is the estimate and their RMS spread the fit quality. The result is
rejected, with every reason, when the readings are unstable or off the commanded stroke,
when no length fits, when the fit is poor, when the length is outside the population range
of `tab:fingersize` (mean +/- ``population_sds`` SD of the model proximal length) or when it
disagrees with the manual measurement. Thresholds are assumptions (docs/service-design.md).
Units: mm, rad.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from device.geometry import FingerGeometry
from device.geometry.anatomy import model_proximal_mm
from device.kinematics import calibrate_proximal
from device.kinematics.errors import KinematicsError


@dataclass(frozen=True)
class CalibrationCriteria:
    """Acceptance thresholds of a calibration."""

    population_sds: float = 3.0
    max_fit_rms_mm: float = 0.5
    max_stroke_spread_mm: float = 0.6  # 2x the actuator's 300 um position error
    max_q_b_spread_rad: float = math.radians(1.5)
    stroke_tolerance_mm: float = 1.0  # mean reading vs commanded stroke
    max_manual_deviation_mm: float = 8.0
    pin_band_margin_mm: float = 0.25  # as device.design.fit.calibrate_patient


@dataclass(frozen=True)
class CalibrationResult:
    """The estimate (None when no length fits), its quality and the decision."""

    estimated_proximal_mm: float | None
    fit_rms_mm: float | None
    stroke_spread_mm: float
    q_b_spread_rad: float
    reasons: tuple[str, ...]

    @property
    def accepted(self) -> bool:
        return not self.reasons

    @property
    def rejection_reason(self) -> str | None:
        return "; ".join(self.reasons) if self.reasons else None


def evaluate_calibration(
    geom: FingerGeometry,
    stroke_mm: ArrayLike,
    q_B: ArrayLike,
    commanded_stroke_mm: float,
    c2_stop_mm: float,
    manual_proximal_mm: float | None = None,
    criteria: CalibrationCriteria = CalibrationCriteria(),
    pin_range_mm: tuple[float, float] | None = None,
) -> CalibrationResult:
    """Solve and judge one finger's readings (``stroke_mm`` mm, ``q_B`` rad, same length).

    ``pin_range_mm``: the proximal lengths the pin used serves (a pin of the geometry's
    set); an estimate outside it means the wrong pin (or the carriage not on it), and the
    reason names the pin ``device.design.fit.stop_for`` gives for the estimate."""
    lx = np.asarray(stroke_mm, dtype=float)
    qb = np.asarray(q_B, dtype=float)
    if lx.shape != qb.shape or lx.ndim != 1 or lx.size == 0:
        raise ValueError("stroke_mm and q_B must be non-empty 1-D arrays of equal length")
    stroke_spread = float(np.ptp(lx))
    q_b_spread = float(np.ptp(qb))
    reasons: list[str] = []
    mean_stroke = float(lx.mean())
    if abs(mean_stroke - commanded_stroke_mm) > criteria.stroke_tolerance_mm:
        reasons.append(
            f"stroke readings average {mean_stroke:.2f} mm, not the commanded "
            f"{commanded_stroke_mm:.2f} mm"
        )
    if stroke_spread > criteria.max_stroke_spread_mm:
        reasons.append(
            f"unstable readings: stroke varied by {stroke_spread:.2f} mm "
            f"(limit {criteria.max_stroke_spread_mm:g} mm)"
        )
    if q_b_spread > criteria.max_q_b_spread_rad:
        reasons.append(
            f"unstable readings: joint-B angle varied by {math.degrees(q_b_spread):.2f} deg "
            f"(limit {math.degrees(criteria.max_q_b_spread_rad):g} deg)"
        )
    try:
        lengths, _ = calibrate_proximal(geom, lx, qb, c2=c2_stop_mm)
    except KinematicsError as exc:
        reasons.append(f"no proximal length fits the readings: {exc}")
        return CalibrationResult(None, None, stroke_spread, q_b_spread, tuple(reasons))
    estimate = float(np.mean(lengths))
    fit_rms = float(np.sqrt(np.mean((lengths - estimate) ** 2)))
    if fit_rms > criteria.max_fit_rms_mm:
        reasons.append(
            f"poor fit: per-sample estimates spread {fit_rms:.2f} mm RMS "
            f"(limit {criteria.max_fit_rms_mm:g} mm)"
        )
    k = criteria.population_sds
    lo, hi = model_proximal_mm(geom.finger, -k), model_proximal_mm(geom.finger, k)
    if not lo <= estimate <= hi:
        reasons.append(
            f"implausible length {estimate:.1f} mm: outside the population range "
            f"[{lo:.1f}, {hi:.1f}] mm (tab:fingersize, mean +/- {k:g} SD)"
        )
    if (
        manual_proximal_mm is not None
        and abs(estimate - manual_proximal_mm) > criteria.max_manual_deviation_mm
    ):
        reasons.append(
            f"estimate {estimate:.1f} mm disagrees with the manual measurement "
            f"{manual_proximal_mm:.1f} mm by more than {criteria.max_manual_deviation_mm:g} mm"
        )
    if pin_range_mm is not None:
        lo_pin, hi_pin = pin_range_mm
        margin = criteria.pin_band_margin_mm
        if not lo_pin - margin <= estimate <= hi_pin + margin:
            reasons.append(
                f"estimate {estimate:.1f} mm lies outside the {lo_pin:g}..{hi_pin:g} mm the pin "
                f"at c2 = {c2_stop_mm:g} mm serves: {_better_pin(geom, estimate)}"
            )
    return CalibrationResult(estimate, fit_rms, stroke_spread, q_b_spread, tuple(reasons))


def _better_pin(geom: FingerGeometry, proximal_mm: float) -> str:
    """What to do instead: the pin ``stop_for`` names for ``proximal_mm``, or why none."""
    from device.design.fit import UnservedSizeError, stop_for

    try:
        return f"repeat with the pin at c2 = {stop_for(geom, proximal_mm).c2:g} mm"
    except UnservedSizeError as err:
        return str(err)
