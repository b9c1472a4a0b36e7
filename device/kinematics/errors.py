"""Typed errors of the kinematics layer. Each message names the input and the reason."""

from __future__ import annotations


class KinematicsError(ValueError):
    """Base class: a kinematic computation could not produce a valid, finite answer."""


class UnreachablePoseError(KinematicsError):
    """The requested finger pose is outside what the linkage can reach within its limits."""


class SensorRangeError(KinematicsError):
    """A measurement lies outside the range its sensor can report."""


class AssemblyError(KinematicsError):
    """The linkage cannot close its loops for the given inputs (a triangle inequality fails)."""


class SingularConfigurationError(KinematicsError):
    """The configuration is (numerically) singular: a Jacobian block cannot be inverted."""


class ConvergenceError(KinematicsError):
    """An iterative solve did not converge to the requested tolerance."""


class InvalidInputError(KinematicsError):
    """An argument is refused before any computation: non-finite, of the wrong shape or
    outside its domain, where it is neither a sensor reading (:class:`SensorRangeError`) nor
    a pose or slider position (:class:`UnreachablePoseError`): a force, a Jacobian, a joint
    state handed in, a grid step, or inputs that do not broadcast to one shape."""


def first_bad(mask, *arrays, names: tuple[str, ...] = ()) -> str:  # type: ignore[no-untyped-def]
    """Describe the first flagged sample of a vectorised call, e.g. ``sample 3 (l_x=51.0)``."""
    import numpy as np

    flat = np.flatnonzero(np.ravel(mask))
    if flat.size == 0:
        return ""
    i = int(flat[0])
    parts = []
    for name, arr in zip(names, arrays, strict=False):
        a = np.ravel(np.broadcast_to(arr, np.shape(mask)))
        parts.append(f"{name}={a[i]:.6g}")
    where = f"sample {i}" if np.size(mask) > 1 else "input"
    count = f"; {flat.size} of {np.size(mask)} samples affected" if np.size(mask) > 1 else ""
    return f"{where} ({', '.join(parts)}){count}"
