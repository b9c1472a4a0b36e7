"""Device-driven finger-size calibration: start (hold at the stroke), capture, cancel."""

from __future__ import annotations

from typing import Any

from pydantic import BaseModel, Field

from app.db.enums import Finger
from app.schemas.common import Boolean, DbId, In, Number
from app.schemas.patients import CalibrationOut, LimitsOut


class CalibrationRunCreate(In):
    finger: Finger
    device_id: DbId
    measurement_id: DbId = Field(
        description="manual measurement: compared with the estimate; its middle phalanx is used"
    )
    calibration_stroke_mm: Number | None = Field(
        None, ge=0.0, le=50.0, description="stroke used; default: the finger geometry's"
    )
    c2_stop_mm: Number | None = Field(
        None, gt=0.0, le=100.0, description="slider-2 pin used; default: chosen from the geometry"
    )


class LiveReadingsOut(BaseModel):
    """The held finger's newest readings and their stability over the last second."""

    samples: int = Field(description="samples in the stability window")
    stroke_mm: float | None
    q_B_deg: float | None
    stroke_spread_mm: float | None = Field(description="peak to peak over the window")
    q_B_spread_deg: float | None = Field(description="peak to peak over the window")
    stroke_error_mm: float | None = Field(description="window mean vs commanded stroke")
    stable: bool = Field(description="the evaluator's stability criteria hold: capture now")
    unstable_because: list[str]


class CalibrationRunOut(BaseModel):
    """A calibration waiting for the finger to be guided onto the slider-2 stop."""

    run_id: int
    patient_id: int
    finger: Finger
    device_id: int
    calibration_stroke_mm: float
    c2_stop_mm: float
    pin: str = Field(description="where the stop position came from")
    pin_proximal_range_mm: tuple[float, float] | None = Field(
        None, description="proximal lengths the pin serves (a pin of the geometry's set)"
    )
    stroke_reached_mm: float
    instructions: str
    state: str = Field("holding", description="holding | captured | accepted")
    calibration_id: int | None = Field(None, description="the stored calibration, once captured")
    readings: LiveReadingsOut | None = Field(None, description="while holding")


class CalibrationCapture(In):
    hold_s: Number = Field(1.0, ge=0.2, le=10.0, description="hold window read, s")
    apply_limits: Boolean = Field(
        True, description="replace the finger's safe limits by the ones derived from the fit"
    )


class CalibrationResultOut(BaseModel):
    """The stored calibration; for an accepted one the design fit and the derived limits."""

    calibration: CalibrationOut
    design_fit: dict[str, Any] | None
    limits: LimitsOut | None = Field(description="the finger's limits now, if derived")
