"""Typed errors of the geometry layer. Each message names the input and the valid range.

Subclasses of :class:`ValueError`, as the plain errors they replace (callers catching
``ValueError`` keep working). The geometry layer sits below the kinematics layer and does not
import it; these are not :class:`~device.kinematics.KinematicsError` subclasses.
"""

from __future__ import annotations


class GeometryError(ValueError):
    """Base class: a finger geometry cannot be built or adapted from the given values."""


class PhalanxLengthError(GeometryError):
    """A phalanx length (mm) is not a finite, positive number."""


class LinkLengthError(GeometryError):
    """A link-length replacement names no link length or is not a finite, positive mm value."""


class UnknownFingerError(GeometryError):
    """The finger name is not one of ``FINGERS``."""
