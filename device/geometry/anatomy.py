"""Population hand anatomy from the thesis (`tab:fingersize`, `tab:fingerrom`), mm and deg.

The project's own copy of the numbers it uses (the thesis' data file is not shipped).
The model proximal phalanx of a finger is the web height plus the proximal bone
(`sec:anatomy`).
"""

from __future__ import annotations

import math

from device.geometry.errors import GeometryError, UnknownFingerError

# tab:fingersize (Buryanov): mm.
FINGER_SIZE_MM: dict[str, dict[str, float]] = {
    "index": {
        "web_height": 15.52,
        "proximal_mean": 39.78,
        "proximal_sd": 4.94,
        "middle_mean": 22.38,
        "middle_sd": 2.51,
    },
    "middle": {
        "web_height": 15.33,
        "proximal_mean": 44.63,
        "proximal_sd": 3.81,
        "middle_mean": 26.33,
        "middle_sd": 3.00,
    },
    "ring": {
        "web_height": 18.49,
        "proximal_mean": 41.37,
        "proximal_sd": 3.87,
        "middle_mean": 25.65,
        "middle_sd": 3.29,
    },
    "little": {
        "web_height": 24.72,
        "proximal_mean": 32.74,
        "proximal_sd": 2.77,
        "middle_mean": 18.11,
        "middle_sd": 2.54,
    },
}

# tab:fingerrom (Becker): flexion RoM, deg.
FINGER_ROM_DEG: dict[str, dict[str, float]] = {
    "index": {"MCP_mean": 70.83, "MCP_sd": 11.09, "PIP_mean": 103.87, "PIP_sd": 7.79},
    "middle": {"MCP_mean": 85.30, "MCP_sd": 9.87, "PIP_mean": 103.98, "PIP_sd": 8.98},
    "ring": {"MCP_mean": 85.09, "MCP_sd": 14.46, "PIP_mean": 107.15, "PIP_sd": 13.49},
    "little": {"MCP_mean": 85.58, "MCP_sd": 18.09, "PIP_mean": 98.95, "PIP_sd": 11.20},
}


def model_proximal_mm(finger: str, sds: float = 0.0) -> float:
    """Model proximal phalanx length (web height + bone) at ``sds`` standard deviations, mm.

    Raises :class:`UnknownFingerError` for a finger without a `tab:fingersize` row and
    :class:`GeometryError` for a non-finite ``sds``.
    """
    if finger not in FINGER_SIZE_MM:
        raise UnknownFingerError(
            f"unknown finger {finger!r}; expected one of {', '.join(FINGER_SIZE_MM)}"
        )
    if isinstance(sds, str | bytes) or not math.isfinite(sds):
        raise GeometryError(f"sds must be a finite number of standard deviations, got {sds!r}")
    s = FINGER_SIZE_MM[finger]
    return s["web_height"] + s["proximal_mean"] + sds * s["proximal_sd"]
