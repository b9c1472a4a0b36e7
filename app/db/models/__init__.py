"""All ORM models; importing this package registers every table on ``Base.metadata``."""

from app.db.models.audit import AuditEvent, AuditEventPatient
from app.db.models.devices import Device
from app.db.models.patients import (
    EmgCalibration,
    FingerCalibration,
    FingerMeasurement,
    Patient,
    PatientFingerLimits,
    PatientTherapist,
)
from app.db.models.protocols import Prescription, ProtocolTemplate
from app.db.models.sessions import SessionEvent, TelemetryChunk, TherapySession
from app.db.models.users import AuthToken, User

__all__ = [
    "AuditEvent",
    "AuditEventPatient",
    "AuthToken",
    "Device",
    "EmgCalibration",
    "FingerCalibration",
    "FingerMeasurement",
    "Patient",
    "PatientFingerLimits",
    "PatientTherapist",
    "Prescription",
    "ProtocolTemplate",
    "SessionEvent",
    "TelemetryChunk",
    "TherapySession",
    "User",
]
