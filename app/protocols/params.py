"""Parameter documents of the four protocol families, as the API accepts and stores them.

Field names carry units (mm, s, N, deg at this edge, N*mm/rad). These models check
structure and the device envelope only; :mod:`app.protocols.validation` checks a document
against one patient's limits. Bounds and their sources:

* strokes in [0, 50] mm: actuator stroke (`tab:properties_actuator`);
* speeds up to 32 mm/s: the actuator's maximum output-shaft velocity (`tab:properties_actuator`);
* forces up to 18 N: the load-cell range (`sec:sensors`, ``FingerLimits.force_max_n``);
* joint stiffness up to 2000 N*mm/rad, EMG gain up to 5, set/rest/duration bounds: service
  assumptions documented in ``docs/service-design.md``.
"""

from __future__ import annotations

import math
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, model_validator

from app.db.enums import Finger, ProtocolKind, Strategy, Trajectory
from app.schemas.common import DbId, Integer, Number

STROKE_MAX_MM = 50.0  # tab:properties_actuator
SPEED_MAX_MM_S = 32.0  # tab:properties_actuator
FORCE_MAX_N = 18.0  # load-cell range, sec:sensors
JOINT_STIFFNESS_MAX_NMM_PER_RAD = 2000.0  # assumption (docs/service-design.md)

Stroke = Annotated[Number, Field(ge=0.0, le=STROKE_MAX_MM, description="actuator stroke, mm")]
Speed = Annotated[Number, Field(gt=0.0, le=SPEED_MAX_MM_S, description="stroke speed, mm/s")]
Hold = Annotated[Number, Field(ge=0.0, le=120.0, description="hold time at a target, s")]


def _tag_required(schema: dict[str, Any]) -> None:
    """List the discriminator (``kind``, ``trajectory``) as required in the JSON schema: it
    selects the model, so a document without it is refused whatever the Python default."""
    for tag in ("kind", "trajectory"):
        if tag in schema.get("properties", {}) and tag not in schema.get("required", []):
            schema["required"] = [tag, *schema.get("required", [])]


class _Doc(BaseModel):
    model_config = ConfigDict(extra="forbid", json_schema_extra=_tag_required)


class RampFinger(_Doc):
    """Move from ``from_stroke_mm`` to ``to_stroke_mm`` at ``speed_mm_s``, hold, and back."""

    trajectory: Literal[Trajectory.RAMP] = Trajectory.RAMP
    from_stroke_mm: Stroke
    to_stroke_mm: Stroke
    speed_mm_s: Speed
    hold_s: Hold = 1.0


class SinusoidFinger(_Doc):
    """Oscillate between the two strokes with period ``period_s`` (peak speed is checked)."""

    trajectory: Literal[Trajectory.SINUSOID] = Trajectory.SINUSOID
    from_stroke_mm: Stroke
    to_stroke_mm: Stroke
    period_s: Number = Field(gt=0.0, le=120.0, description="one full cycle, s")

    @model_validator(mode="after")
    def _peak_speed(self) -> SinusoidFinger:
        if self.peak_speed_mm_s > SPEED_MAX_MM_S:
            raise ValueError(
                f"peak speed {self.peak_speed_mm_s:.1f} mm/s exceeds the actuator's "
                f"{SPEED_MAX_MM_S:g} mm/s: lengthen period_s or reduce the amplitude"
            )
        return self

    @property
    def peak_speed_mm_s(self) -> float:
        """pi * (peak-to-peak amplitude) / period, mm/s."""
        return math.pi * abs(self.to_stroke_mm - self.from_stroke_mm) / self.period_s


class StepsFinger(_Doc):
    """Visit each stroke of ``steps_mm`` in turn at ``speed_mm_s``, holding at each."""

    trajectory: Literal[Trajectory.STEPS] = Trajectory.STEPS
    steps_mm: list[Stroke] = Field(min_length=1, max_length=32)
    speed_mm_s: Speed
    hold_s: Hold = 1.0


class GraspFinger(_Doc):
    """Close on an object of ``object_diameter_mm`` until contact, hold at ``grip_force_n``.

    ``max_stroke_mm`` bounds the closing in case the object is missed.
    """

    trajectory: Literal[Trajectory.GRASP] = Trajectory.GRASP
    object_diameter_mm: Number = Field(gt=0.0, le=150.0)
    max_stroke_mm: Stroke
    grip_force_n: Number = Field(gt=0.0, le=FORCE_MAX_N)
    speed_mm_s: Speed
    hold_s: Hold = 2.0


PassiveFinger = Annotated[
    RampFinger | SinusoidFinger | StepsFinger | GraspFinger, Field(discriminator="trajectory")
]


class _Repeated(_Doc):
    repetitions: Integer = Field(ge=1, le=500, description="repetitions per set")
    sets: Integer = Field(1, ge=1, le=20)
    rest_between_sets_s: Number = Field(30.0, ge=0.0, le=900.0)


class PassiveProtocol(_Repeated):
    """Device-driven motion, per finger a trajectory."""

    kind: Literal[ProtocolKind.PASSIVE] = ProtocolKind.PASSIVE
    fingers: dict[Finger, PassiveFinger] = Field(min_length=1)


class EmgMirroredProtocol(_Doc):
    """The fingers follow the patient's EMG (mapped by ``device.emg`` with ``gain``)."""

    kind: Literal[ProtocolKind.EMG_MIRRORED] = ProtocolKind.EMG_MIRRORED
    emg_calibration_id: DbId
    gain: Number = Field(gt=0.0, le=5.0)
    fingers: list[Finger] = Field(min_length=1, max_length=4)
    max_stroke_mm: Stroke | None = Field(None, description="cap below the patient's limit")
    duration_s: Number = Field(gt=0.0, le=3600.0)

    @model_validator(mode="after")
    def _distinct(self) -> EmgMirroredProtocol:
        if len(set(self.fingers)) != len(self.fingers):
            raise ValueError("fingers must be distinct")
        return self


class BackdriveFinger(_Doc):
    """Force control: 0 = transparent (backdriveable), 1 = the device doubles the effort."""

    assistance: Number = Field(ge=0.0, le=1.0)
    target_stroke_mm: Stroke | None = Field(None, description="stroke the patient aims for")


class BackdriveProtocol(_Repeated):
    """Active exercise with force control and an assistance level per finger."""

    kind: Literal[ProtocolKind.BACKDRIVE] = ProtocolKind.BACKDRIVE
    fingers: dict[Finger, BackdriveFinger] = Field(min_length=1)


class HapticFinger(_Doc):
    """A virtual object on the joints: contact angles and stiffness per joint."""

    strategy: Strategy = Strategy.PROXY_TORQUE
    contact_mcp_deg: Number = Field(description="MCP angle where contact begins, deg")
    contact_pip_deg: Number = Field(description="PIP angle where contact begins, deg")
    stiffness_mcp_nmm_per_rad: Number = Field(gt=0.0, le=JOINT_STIFFNESS_MAX_NMM_PER_RAD)
    stiffness_pip_nmm_per_rad: Number = Field(gt=0.0, le=JOINT_STIFFNESS_MAX_NMM_PER_RAD)


class HapticProtocol(_Repeated):
    """Grasping a virtual object rendered by one of the stiffness strategies."""

    kind: Literal[ProtocolKind.HAPTIC] = ProtocolKind.HAPTIC
    fingers: dict[Finger, HapticFinger] = Field(min_length=1)


ProtocolDoc = PassiveProtocol | EmgMirroredProtocol | BackdriveProtocol | HapticProtocol
Protocol = Annotated[ProtocolDoc, Field(discriminator="kind")]


def protocol_fingers(protocol: ProtocolDoc) -> list[Finger]:
    """The fingers a protocol moves, in device order."""
    used = set(protocol.fingers)
    return [f for f in Finger if f in used]
