"""Linkage points of a finger component for the browser's drawings (mm, degrees at this edge).

The calibration wizard draws the mechanism from these points, given what is known of the
finger: the current sensor readings (stroke and joint-B angle, solved by the analytical
forward kinematics of `sec:forward_analytical`), the calibration condition (a stroke with
slider 2 held at a stop, "Calibration for finger sizes", for a given proximal length), or
nothing (full extension). No patient data is read: the phalanx lengths come with the request.
"""

from __future__ import annotations

import math
from dataclasses import replace
from enum import StrEnum
from typing import Annotated

import numpy as np
from fastapi import APIRouter, Path, Query
from pydantic import BaseModel, Field
from scipy import optimize

from app.api.deps import CurrentCaller
from app.api.problems import ProblemError, field_error, invalid
from app.db.enums import Finger
from device.geometry import FingerGeometry, load_finger
from device.kinematics import (
    KinematicsError,
    calibrate_proximal,
    forward_analytical,
    inverse_kinematics,
)
from device.kinematics.analytical import FingerState
from device.kinematics.loops import points

router = APIRouter(prefix="/linkage", tags=["linkage"])
POINT_NAMES = tuple("ABCDEFGHIJKLMN")
Q_B_SCAN_RAD = np.radians(np.arange(-180.0, 180.0, 1.0))  # one turn of joint B, 1 deg steps


class LinkageOut(BaseModel):
    """The mechanism of one finger in one pose: every named point and the fingertip."""

    finger: Finger
    source: str = Field(description="what the pose was computed from (the pose parameter)")
    stroke_mm: float
    q_B_deg: float
    c2_mm: float = Field(description="slider-2 position along the middle phalanx, mm")
    mcp_deg: float
    pip_deg: float
    proximal_mm: float
    middle_mm: float
    points: dict[str, tuple[float, float]] = Field(description="x, y in mm; y up, L at 0")
    tip: tuple[float, float] = Field(description="middle-phalanx end T, mm")


def _geometry(finger: Finger, proximal_mm: float | None, middle_mm: float | None) -> FingerGeometry:
    try:
        geom = load_finger(finger.value)
    except FileNotFoundError:
        raise invalid(
            [
                field_error(
                    ("path", "finger"),
                    f"no linkage geometry for the {finger} finger yet",
                    "geometry.missing",
                )
            ]
        ) from None
    return replace(
        geom,
        l_proximal=geom.l_proximal if proximal_mm is None else proximal_mm,
        l_middle=geom.l_middle if middle_mm is None else middle_mm,
    )


def calibration_q_b(geom: FingerGeometry, stroke_mm: float, c2_mm: float) -> float:
    """Joint-B angle (rad) at which a finger of proximal length ``geom.l_proximal`` holds
    the calibration condition: stroke ``stroke_mm`` with slider 2 at ``c2_mm``.

    The calibration solve maps ``q_B`` to a proximal length; its root at the geometry's
    length is bracketed on a 1 deg scan and refined by Brent's method.
    """

    def excess(q_b: np.ndarray) -> np.ndarray:
        out = np.full(q_b.shape, np.nan)
        for i, q in enumerate(q_b):
            try:
                l_lm, _ = calibrate_proximal(geom, stroke_mm, q, c2_mm)
            except KinematicsError:
                continue
            out[i] = float(l_lm) - geom.l_proximal
        return out

    f = excess(Q_B_SCAN_RAD)
    sign_change = np.flatnonzero(np.isfinite(f[:-1]) & np.isfinite(f[1:]) & (f[:-1] * f[1:] <= 0))
    if sign_change.size == 0:
        raise invalid(
            [
                field_error(
                    ("query", "proximal_mm"),
                    f"a {geom.l_proximal:g} mm proximal phalanx cannot hold slider 2 at "
                    f"{c2_mm:g} mm with a {stroke_mm:g} mm stroke",
                    "calibration.unreachable",
                )
            ]
        )
    i = int(sign_change[0])
    return float(
        optimize.brentq(
            lambda q: float(excess(np.array([q]))[0]), Q_B_SCAN_RAD[i], Q_B_SCAN_RAD[i + 1]
        )
    )


def _out(
    finger: Finger, geom: FingerGeometry, state: FingerState, l_lm: float, source: str
) -> LinkageOut:
    pts = points(geom, state.x, state.q, l_lm)
    named = {n: complex(np.asarray(getattr(pts, n)).item()) for n in POINT_NAMES}
    tip = named["M"] + geom.l_middle * complex(np.exp(-1j * float(state.q1 + state.q2)))
    return LinkageOut(
        finger=finger,
        source=source,
        stroke_mm=float(state.l_x),
        q_B_deg=math.degrees(float(state.q_B)),
        c2_mm=float(state.c2),
        mcp_deg=math.degrees(float(state.q1)),
        pip_deg=math.degrees(float(state.q2)),
        proximal_mm=l_lm,
        middle_mm=geom.l_middle,
        points={n: (p.real, p.imag) for n, p in named.items()},
        tip=(tip.real, tip.imag),
    )


def _bad_query(name: str, message: str, code: str) -> ProblemError:
    return invalid([field_error(("query", name), message, code)])


def _no_pose(given: dict[str, float | None], what: str, exc: Exception) -> ProblemError:
    """422 for a pose the mechanism cannot take with the query's values: names the first
    parameter the caller set (they made the linkage unsolvable), else ``pose``."""
    name = next((k for k, v in given.items() if v is not None), "pose")
    return _bad_query(name, f"the linkage admits no pose at {what}: {exc}", "pose")


class PoseSource(StrEnum):
    """What the pose is computed from."""

    EXTENSION = "extension"  # full extension, MCP = PIP = 0
    READINGS = "readings"  # stroke and joint-B angle (forward kinematics)
    CALIBRATION = "calibration"  # stroke held with slider 2 at a stop (calibration solve)


def calibration_stop_mm(geom: FingerGeometry) -> float:
    """Slider-2 stop (mm) for the geometry's proximal length: the pin position of
    ``calibration_stops`` that serves it, else the single ``c2_stop``."""
    for stop in geom.calibration_stops:
        if stop.proximal_min <= geom.l_proximal <= stop.proximal_max:
            return stop.c2
    return geom.c2_stop


@router.get("/{finger}", response_model=LinkageOut)
def linkage_points(
    finger: Annotated[Finger, Path()],
    caller: CurrentCaller,
    pose: Annotated[PoseSource, Query(description="what the pose is computed from")] = (
        PoseSource.EXTENSION
    ),
    stroke_mm: Annotated[float | None, Query(ge=-5.0, le=55.0, description="stroke, mm")] = None,
    q_B_deg: Annotated[
        float | None, Query(ge=-360.0, le=360.0, description="joint-B reading, deg")
    ] = None,
    c2_mm: Annotated[
        float | None, Query(gt=0.0, le=100.0, description="slider-2 stop held, mm")
    ] = None,
    proximal_mm: Annotated[float | None, Query(gt=0.0, le=150.0, description="mm")] = None,
    middle_mm: Annotated[float | None, Query(gt=0.0, le=150.0, description="mm")] = None,
) -> LinkageOut:
    """Points of the mechanism at full extension, at the pose of sensor readings
    (``stroke_mm`` and ``q_B_deg``), or at the calibration condition (``stroke_mm`` and
    ``c2_mm``, defaulting to the geometry's calibration stroke and the stop serving the
    proximal length). Phalanx lengths default to the finger geometry's.
    """
    geom = _geometry(finger, proximal_mm, middle_mm)
    given = {"proximal_mm": proximal_mm, "middle_mm": middle_mm}
    if pose is PoseSource.EXTENSION:
        try:
            state = inverse_kinematics(geom, 0.0, 0.0)
        except KinematicsError as exc:  # phalanx lengths the linkage cannot be fitted to
            raise _no_pose(given, "full extension", exc) from exc
        return _out(finger, geom, state, geom.l_proximal, pose)
    if pose is PoseSource.CALIBRATION:
        stroke = geom.calibration_stroke if stroke_mm is None else stroke_mm
        c2 = calibration_stop_mm(geom) if c2_mm is None else c2_mm
        q_b = calibration_q_b(geom, stroke, c2)
        try:
            l_lm, state = calibrate_proximal(geom, stroke, q_b, c2)
        except KinematicsError as exc:
            raise _no_pose({**given, "stroke_mm": stroke_mm, "c2_mm": c2_mm},
                           "the calibration condition", exc) from exc  # fmt: skip
        return _out(finger, geom, state, float(l_lm), pose)
    if stroke_mm is None or q_B_deg is None:
        missing = "stroke_mm" if stroke_mm is None else "q_B_deg"
        raise _bad_query(missing, "readings need stroke_mm and q_B_deg", "pose.readings")
    try:
        state = forward_analytical(geom, stroke_mm, math.radians(q_B_deg))
    except KinematicsError as exc:
        raise _bad_query("q_B_deg", f"the readings admit no pose: {exc}", "pose") from exc
    return _out(finger, geom, state, geom.l_proximal, pose)
