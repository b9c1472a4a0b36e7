"""Patients and the per-finger data measured on them (angles in degrees at this edge)."""

from __future__ import annotations

import math
from datetime import datetime
from typing import Annotated, Any

from pydantic import Field, model_validator

from app.db.enums import CalibrationStatus, Finger, Hand, LimitsSource
from app.db.models import FingerCalibration, Patient, PatientFingerLimits
from app.schemas.common import DbId, In, Integer, Number, Out, Text, UtcDatetime
from device.contract import FingerLimits

Identifier = Annotated[
    str,
    Field(
        min_length=1,
        max_length=64,
        pattern=r"^[A-Za-z0-9._-]+$",
        description="the clinic's pseudonymous patient code",
    ),
]
Length = Annotated[Number, Field(gt=0.0, le=150.0, description="mm")]


class PatientCreate(In):
    identifier: Identifier
    affected_hand: Hand
    diagnosis: Annotated[str, Field(max_length=500)] = ""
    notes: Text = ""


class PatientUpdate(In):
    identifier: Identifier | None = None
    affected_hand: Hand | None = None
    diagnosis: Annotated[str, Field(max_length=500)] | None = None
    notes: Text | None = None


class PatientOut(Out):
    id: int
    identifier: str
    affected_hand: Hand
    diagnosis: str
    notes: str
    account_user_id: int | None
    therapist_ids: list[int]
    created_at: datetime
    updated_at: datetime

    @classmethod
    def of(cls, p: Patient) -> PatientOut:
        """``p`` as output (its therapists' ids from ``p``; the list builds its items from
        columns, ``app/api/routes/patients.py``)."""
        return cls.model_validate(
            {
                **{k: getattr(p, k) for k in cls.model_fields if k != "therapist_ids"},
                "therapist_ids": [t.id for t in p.therapists],
            }
        )


class AccountLink(In):
    user_id: DbId | None = Field(description="a patient-role user, or null to unlink")


class MeasurementCreate(In):
    """Manual phalanx lengths; ``proximal_mm`` is the model length (web height + bone)."""

    finger: Finger
    proximal_mm: Length
    middle_mm: Length
    distal_mm: Length | None = None
    notes: Text = ""
    measured_at: UtcDatetime | None = None


class MeasurementOut(Out):
    id: int
    patient_id: int
    finger: Finger
    proximal_mm: float
    middle_mm: float
    distal_mm: float | None
    notes: str
    measured_by_id: int | None
    measured_at: datetime


class RawSamples(In):
    """Readings at the calibration condition, one entry per telemetry sample."""

    stroke_mm: list[Annotated[Number, Field(ge=-5.0, le=55.0)]] = Field(
        min_length=1, max_length=2000
    )
    q_B_deg: list[Annotated[Number, Field(ge=-360.0, le=360.0)]] = Field(
        min_length=1, max_length=2000
    )

    @model_validator(mode="after")
    def _same_length(self) -> RawSamples:
        if len(self.stroke_mm) != len(self.q_B_deg):
            raise ValueError("stroke_mm and q_B_deg must have one value per sample each")
        return self


class CalibrationCreate(In):
    """A calibration to evaluate: the service solves the length and accepts or rejects."""

    finger: Finger
    device_id: DbId | None = None
    measurement_id: DbId | None = Field(None, description="manual measurement to compare with")
    calibration_stroke_mm: Number = Field(ge=0.0, le=50.0, description="commanded stroke, mm")
    c2_stop_mm: Number | None = Field(
        None, gt=0.0, le=100.0, description="slider-2 stop; default: the finger geometry's"
    )
    samples: RawSamples


class CalibrationOut(Out):
    id: int
    patient_id: int
    finger: Finger
    device_id: int | None
    measurement_id: int | None
    calibration_stroke_mm: float
    c2_stop_mm: float
    samples: RawSamples
    estimated_proximal_mm: float | None
    manual_proximal_mm: float | None
    deviation_from_manual_mm: float | None
    fit_rms_mm: float | None
    stroke_spread_mm: float
    q_B_spread_deg: float
    status: CalibrationStatus
    rejection_reason: str | None
    performed_by_id: int | None
    performed_at: datetime

    @classmethod
    def of(cls, c: FingerCalibration) -> CalibrationOut:
        manual = c.measurement.proximal_mm if c.measurement else None
        est = c.estimated_proximal_mm
        data: dict[str, Any] = {
            k: getattr(c, k)
            for k in cls.model_fields
            if k
            not in {"samples", "manual_proximal_mm", "deviation_from_manual_mm", "q_B_spread_deg"}
        }
        data.update(
            samples={
                "stroke_mm": c.raw_samples["stroke_mm"],
                "q_B_deg": [math.degrees(v) for v in c.raw_samples["q_B_rad"]],
            },
            manual_proximal_mm=manual,
            deviation_from_manual_mm=None if manual is None or est is None else est - manual,
            q_B_spread_deg=math.degrees(c.q_b_spread_rad),
        )
        return cls.model_validate(data)


ENVELOPE = FingerLimits()  # the device's own limits bound every patient's (tab:properties)


class LimitsIn(In):
    """Safe limits of one finger; must lie inside the device envelope."""

    stroke_min_mm: Number = Field(ge=ENVELOPE.stroke_min_mm, le=ENVELOPE.stroke_max_mm)
    stroke_max_mm: Number = Field(ge=ENVELOPE.stroke_min_mm, le=ENVELOPE.stroke_max_mm)
    mcp_min_deg: Number = Field(ge=math.degrees(ENVELOPE.q1_min), le=math.degrees(ENVELOPE.q1_max))
    mcp_max_deg: Number = Field(ge=math.degrees(ENVELOPE.q1_min), le=math.degrees(ENVELOPE.q1_max))
    pip_min_deg: Number = Field(ge=math.degrees(ENVELOPE.q2_min), le=math.degrees(ENVELOPE.q2_max))
    pip_max_deg: Number = Field(ge=math.degrees(ENVELOPE.q2_min), le=math.degrees(ENVELOPE.q2_max))
    force_max_n: Number = Field(gt=0.0, le=ENVELOPE.force_max_n)
    calibration_id: DbId | None = Field(None, description="accepted calibration they derive from")

    @model_validator(mode="after")
    def _ordered(self) -> LimitsIn:
        for lo, hi in (
            ("stroke_min_mm", "stroke_max_mm"),
            ("mcp_min_deg", "mcp_max_deg"),
            ("pip_min_deg", "pip_max_deg"),
        ):
            if getattr(self, lo) >= getattr(self, hi):
                raise ValueError(f"{lo} must be below {hi}")
        return self


class LimitsOut(Out):
    finger: Finger
    stroke_min_mm: float
    stroke_max_mm: float
    mcp_min_deg: float
    mcp_max_deg: float
    pip_min_deg: float
    pip_max_deg: float
    force_max_n: float
    source: LimitsSource
    calibration_id: int | None
    set_by_id: int | None
    set_at: datetime

    @classmethod
    def of(cls, lim: PatientFingerLimits) -> LimitsOut:
        deg = math.degrees
        return cls(
            finger=lim.finger,
            stroke_min_mm=lim.stroke_min_mm,
            stroke_max_mm=lim.stroke_max_mm,
            mcp_min_deg=deg(lim.mcp_min_rad),
            mcp_max_deg=deg(lim.mcp_max_rad),
            pip_min_deg=deg(lim.pip_min_rad),
            pip_max_deg=deg(lim.pip_max_rad),
            force_max_n=lim.force_max_n,
            source=lim.source,
            calibration_id=lim.calibration_id,
            set_by_id=lim.set_by_id,
            set_at=lim.set_at,
        )


class EmgCalibrationCreate(In):
    channel_count: Integer = Field(ge=1, le=16)
    data: dict[str, Any] = Field(description="calibration document of device.emg")
    quality_score: Number = Field(ge=0.0, le=1.0)
    notes: Text = ""


class EmgCalibrationOut(Out):
    id: int
    patient_id: int
    channel_count: int
    data: dict[str, Any]
    quality_score: float
    notes: str
    recorded_by_id: int | None
    recorded_at: datetime
