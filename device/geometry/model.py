"""Finger-linkage geometry: the constants of one finger component.

Conventions (see ``docs/device-model.md``):

* Plane frame with the MCP joint L at the origin, the extended finger along +x and the
  dorsal side (back of the hand) along +y. Points are complex numbers ``x + iy`` in mm.
* Flexion is positive: the proximal phalanx points along ``u1 = exp(-i q1)``, the middle
  phalanx along ``u2 = exp(-i (q1 + q2))``; the dorsal normals are ``n = i u``.
* Three rigid bodies carry local frames:

  - the *rocker* K-B-H-G turns about the ground pivot K; frame origin K, x axis toward B;
    its absolute angle is ``q_K``;
  - the *coupler* A-B-C-D(-I) turns about B; frame origin B, x axis toward C; its angle
    relative to the rocker is ``q_B`` (what the joint-B potentiometer reads);
  - the *distal body* D-E-J-F turns about D; frame origin D, x axis toward E; its angle
    relative to the coupler is ``q_D``.

  The binary link G-F has angle ``q_G`` relative to the rocker, the actuator N-A has the
  absolute angle ``q_N`` and length ``l_act + l_x``.
* A fixed angle inside a body is a *signed vertex angle*: point P attached at vertex V with
  the angle from the direction V->(previous vertex) to V->P, counter-clockwise positive.

Lengths in mm, angles in rad inside the object; the data files store degrees in fields named
``*_deg``.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field, replace
from importlib import resources
from typing import Any

from device.geometry.errors import (
    GeometryError,
    LinkLengthError,
    PhalanxLengthError,
    UnknownFingerError,
)

FINGERS: tuple[str, ...] = ("index", "middle", "ring", "little")
# The link lengths (mm) of tab:constants_* and tab:results_* that ``with_links`` replaces.
LINK_LENGTHS: tuple[str, ...] = (
    "l_KH", "l_KB", "l_GH", "l_AB", "l_GF", "l_EJ", "l_ED", "l_CI", "l_EF", "l_CD", "l_BC",
)  # fmt: skip


def _positive_mm(what: str, value: object, error: type[GeometryError]) -> float:
    """``value`` as a finite, positive float (mm), else ``error`` naming ``what``."""
    if isinstance(value, str | bytes | bool):
        raise error(f"{what} must be a number of mm, got {value!r}")
    try:
        v = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise error(f"{what} must be a number of mm, got {value!r}") from None
    if not (math.isfinite(v) and v > 0):
        raise error(f"{what} must be finite and positive, got {value!r} mm")
    return v


def _polar(length: float, angle: float) -> complex:
    return complex(length * math.cos(angle), length * math.sin(angle))


def _attach(vertex: complex, previous: complex, length: float, angle: float) -> complex:
    """Point at ``length`` from ``vertex``, ``angle`` CCW from the direction vertex->previous."""
    direction = previous - vertex
    return vertex + _polar(length, math.atan2(direction.imag, direction.real) + angle)


@dataclass(frozen=True)
class Limits:
    """Physical limits of the finger component (`eq:opt`), mm."""

    l_max: float = 50.0
    c1_max: float = 50.0
    c2_max: float = 40.0
    tau_ratio_min: float = 0.25
    tau_ratio_max: float = 7.5


@dataclass(frozen=True)
class CalibrationStop:
    """One pin position of slider 2's calibration stop (docs/device-model.md, mm).

    With the stroke locked at the finger's ``calibration_stroke``, the locked-stroke motion
    of every proximal length in ``proximal_min..proximal_max`` meets the pin at ``c2``
    inside the design grid.
    """

    c2: float
    proximal_min: float
    proximal_max: float


@dataclass(frozen=True)
class FingerGeometry:
    """All constants of one finger linkage (mm, rad). Immutable; see module docstring."""

    finger: str
    # Fixed lengths, identical for all fingers (tab:constants_*).
    l_KH: float
    l_KB: float
    l_GH: float
    l_AB: float
    l_GF: float
    # Optimised lengths (tab:results_*).
    l_EJ: float
    l_ED: float
    l_CI: float
    l_EF: float
    l_CD: float
    l_BC: float
    # Assumptions carried by the thesis' missing figures (docs/device-model.md).
    K: complex
    N: complex
    l_act: float
    ang_BKH: float
    ang_KHG: float
    ang_ABC: float
    ang_BCD: float
    ang_BCI: float
    ang_DEJ: float
    ang_DEF: float
    h1: float
    h2: float
    # Phalanx lengths of the hand this instance is built for.
    l_proximal: float
    l_middle: float
    # Assembly hint: the joint values at full extension (q1 = q2 = 0) of the branch in use,
    # order (l_x, c1, c2, q_B, q_D, q_G, q_K, q_N); refined by the solvers.
    home_hint: tuple[float, ...]
    limits: Limits = field(default_factory=Limits)
    # Calibration stop of slider 2 (mm from M; the design hand's pin of
    # ``calibration_stops``) and the actuator stroke locked to reach it.
    c2_stop: float = 40.0
    calibration_stroke: float = 42.0
    # Joint-B potentiometer mounting (sec:sensors: Bourns 3382, 0-330 deg): q_B at reading 0,
    # chosen so the working range of q_B sits inside the pot's span with margin both sides.
    q_B_pot_zero: float = -4.974188368183839  # -285 deg
    # Pin positions of the calibration stop, each with the proximal lengths it serves; and
    # the proximal lengths (mm) the hardware serves on the whole design grid (verified).
    calibration_stops: tuple[CalibrationStop, ...] = ()
    served_proximal: tuple[float, float] | None = None

    # Local coordinates of the body points, derived from the lengths and vertex angles.
    @property
    def rocker_B(self) -> complex:
        return complex(self.l_KB, 0.0)

    @property
    def rocker_H(self) -> complex:
        return _polar(self.l_KH, self.ang_BKH)

    @property
    def rocker_G(self) -> complex:
        return _attach(self.rocker_H, 0j, self.l_GH, self.ang_KHG)

    @property
    def coupler_C(self) -> complex:
        return complex(self.l_BC, 0.0)

    @property
    def coupler_A(self) -> complex:
        return _polar(self.l_AB, self.ang_ABC)

    @property
    def coupler_D(self) -> complex:
        return _attach(self.coupler_C, 0j, self.l_CD, self.ang_BCD)

    @property
    def coupler_I(self) -> complex:
        return _attach(self.coupler_C, 0j, self.l_CI, self.ang_BCI)

    @property
    def distal_E(self) -> complex:
        return complex(self.l_ED, 0.0)

    @property
    def distal_J(self) -> complex:
        return _attach(self.distal_E, 0j, self.l_EJ, self.ang_DEJ)

    @property
    def distal_F(self) -> complex:
        return _attach(self.distal_E, 0j, self.l_EF, self.ang_DEF)

    @property
    def l_KN(self) -> float:
        return abs(self.N - self.K)

    @property
    def q_KN(self) -> float:
        d = self.N - self.K
        return math.atan2(d.imag, d.real)

    @property
    def l_LK(self) -> float:
        return abs(self.K)

    @property
    def q_LK(self) -> float:
        return math.atan2(self.K.imag, self.K.real)

    @property
    def l_DF(self) -> float:
        return abs(self.distal_F)

    def with_phalanges(self, proximal: float, middle: float) -> FingerGeometry:
        """The same hardware fitted to a patient with the given phalanx lengths (mm).

        Raises :class:`PhalanxLengthError` naming the length that is not a finite, positive
        number (``sec:anatomy``: the model proximal phalanx is web height + bone).
        """
        return replace(
            self,
            l_proximal=_positive_mm("proximal phalanx length", proximal, PhalanxLengthError),
            l_middle=_positive_mm("middle phalanx length", middle, PhalanxLengthError),
        )

    def with_links(self, **lengths: float) -> FingerGeometry:
        """A copy with some link lengths replaced (design search), e.g. ``l_EJ=40``.

        Raises :class:`LinkLengthError` for a name that is not one of :data:`LINK_LENGTHS`
        (`tab:constants_*`, `tab:results_*`) or a length that is not finite and positive.
        """
        unknown = sorted(set(lengths) - set(LINK_LENGTHS))
        if unknown:
            raise LinkLengthError(
                f"not link lengths: {', '.join(unknown)}; expected some of "
                + ", ".join(LINK_LENGTHS)
            )
        checked = {
            k: _positive_mm(f"link length {k}", v, LinkLengthError) for k, v in lengths.items()
        }
        return replace(self, **checked)

    @property
    def optimised_lengths(self) -> dict[str, float]:
        """The six lengths of the thesis' optimisation, mm, keyed EJ, ED, CI, EF, CD, BC."""
        return {k: getattr(self, "l_" + k) for k in ("EJ", "ED", "CI", "EF", "CD", "BC")}

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> FingerGeometry:
        """Build from the JSON layout of ``device/geometry/data/<finger>.json``."""
        fixed = data["fixed_lengths_mm"]
        opt = data["optimised_lengths_mm"]
        asm = data["assumed"]
        hint = data["home_hint"]
        rad = math.radians
        return cls(
            finger=data["finger"],
            **{"l_" + k: float(v) for k, v in fixed.items()},
            **{"l_" + k: float(v) for k, v in opt.items()},
            K=complex(*asm["K_mm"]),
            N=complex(*asm["N_mm"]),
            l_act=float(asm["l_act_mm"]),
            ang_BKH=rad(asm["BKH_deg"]),
            ang_KHG=rad(asm["KHG_deg"]),
            ang_ABC=rad(asm["ABC_deg"]),
            ang_BCD=rad(asm["BCD_deg"]),
            ang_BCI=rad(asm["BCI_deg"]),
            ang_DEJ=rad(asm["DEJ_deg"]),
            ang_DEF=rad(asm["DEF_deg"]),
            h1=float(asm["h1_mm"]),
            h2=float(asm["h2_mm"]),
            l_proximal=float(data["design_hand_mm"]["proximal"]),
            l_middle=float(data["design_hand_mm"]["middle"]),
            home_hint=(
                float(hint["l_x_mm"]),
                float(hint["c1_mm"]),
                float(hint["c2_mm"]),
                rad(hint["q_B_deg"]),
                rad(hint["q_D_deg"]),
                rad(hint["q_G_deg"]),
                rad(hint["q_K_deg"]),
                rad(hint["q_N_deg"]),
            ),
            c2_stop=float(data.get("calibration", {}).get("c2_stop_mm", 40.0)),
            calibration_stroke=float(data.get("calibration", {}).get("stroke_mm", 42.0)),
            q_B_pot_zero=rad(float(data.get("sensors", {}).get("joint_B_pot_zero_deg", -285.0))),
            calibration_stops=tuple(
                CalibrationStop(float(p["c2_stop_mm"]), *map(float, p["proximal_mm"]))
                for p in data.get("calibration", {}).get("stops", ())
            ),
            served_proximal=(
                (float(served[0]), float(served[1]))
                if (served := data.get("served_mm", {}).get("proximal")) is not None
                else None
            ),
        )


def load_finger(finger: str) -> FingerGeometry:
    """Load the geometry of ``finger`` (index, middle, ring, little) for its design hand.

    Raises :class:`UnknownFingerError` for another name.
    """
    if finger not in FINGERS:
        raise UnknownFingerError(
            f"unknown finger {finger!r}; expected one of {', '.join(FINGERS)}"
        )
    text = resources.files("device.geometry").joinpath(f"data/{finger}.json").read_text()
    return FingerGeometry.from_dict(json.loads(text))
