"""Immutable per-finger linkage parameters loaded from data files."""

from device.geometry.errors import (
    GeometryError,
    LinkLengthError,
    PhalanxLengthError,
    UnknownFingerError,
)
from device.geometry.model import FINGERS, FingerGeometry, load_finger

__all__ = [
    "FINGERS",
    "FingerGeometry",
    "GeometryError",
    "LinkLengthError",
    "PhalanxLengthError",
    "UnknownFingerError",
    "load_finger",
]
