"""Load-cell tare from telemetry at rest (``docs/safety.md``, "Load-cell tare").

The DSP subtracts a configured offset from every load-cell reading (``FingerConfig.
load_offset_n``) before its supervisor and force loops use it. The host measures that offset
at the start of a session: with the finger IDLE (PWM 0, the self-locking screw holds it) and
the patient relaxed, the load cell should read 0 N; what it reads instead, averaged over
half a second of telemetry, is the offset. Telemetry reports the force already tared by the
offset configured so far, so the new offset is the old one plus the mean reading.

:func:`evaluate` decides on one finger's readings; :meth:`SerialDevice.tare
<device.driver.SerialDevice.tare>` sets the fingers IDLE, collects the readings and sends the
offsets. Units: N, s.
"""

from __future__ import annotations

import math
import statistics
from collections.abc import Sequence

from device.contract import LOAD_OFFSET_MAX_N, FaultCode, FingerRaw, Mode
from device.interface import TareError, TareResult

MIN_SHARE = 0.8  # telemetry frames needed, as a share of the frames the window should hold


def check_bounds(duration_s: float, max_std_n: float, max_offset_n: float) -> None:
    """Refuse tare parameters outside what the board and the method allow."""
    if not (math.isfinite(duration_s) and 0.1 <= duration_s <= 5.0):
        raise ValueError(f"tare duration {duration_s!r} s not in 0.1..5 s")
    if not (math.isfinite(max_std_n) and max_std_n > 0.0):
        raise ValueError(f"tare spread bound {max_std_n!r} N must be positive")
    if not (math.isfinite(max_offset_n) and 0.0 < max_offset_n <= LOAD_OFFSET_MAX_N):
        raise ValueError(
            f"tare offset bound {max_offset_n!r} N not in (0, {LOAD_OFFSET_MAX_N}] "
            "(the board refuses larger offsets)"
        )


def evaluate(
    finger: int,
    readings: Sequence[FingerRaw],
    previous_offset_n: float,
    expected_samples: int,
    max_std_n: float,
    max_offset_n: float,
) -> TareResult:
    """The tare of one finger from its telemetry ``readings`` at rest; raises :class:`TareError`.

    ``previous_offset_n`` is the offset the board applied while the readings were taken;
    ``expected_samples`` the telemetry frames the window should hold.
    """
    need = max(3, math.ceil(MIN_SHARE * expected_samples))
    if len(readings) < need:
        raise TareError(
            finger,
            f"only {len(readings)} telemetry frames in the tare window (needs {need}): "
            "the link drops too much to measure",
        )
    for raw in readings:
        if raw.fault != FaultCode.NONE:
            raise TareError(finger, f"fault {raw.fault.name} latched: clear it first")
        if raw.mode != Mode.IDLE or raw.pwm != 0.0:
            raise TareError(
                finger,
                f"not at rest ({raw.mode.name}, PWM {raw.pwm:+.3f}): a tare needs the finger "
                "IDLE with no drive",
            )
    forces = [raw.force_n for raw in readings]
    mean = statistics.fmean(forces)
    std = statistics.pstdev(forces, mean)
    if not (math.isfinite(mean) and math.isfinite(std)):
        raise TareError(finger, "the load cell gave a non-finite reading")
    if std > max_std_n:
        raise TareError(
            finger,
            f"load cell unstable at rest: spread {std:.3f} N over {len(forces)} readings "
            f"exceeds {max_std_n:g} N (the patient is not relaxed, or the cell is noisy)",
        )
    offset = previous_offset_n + mean
    if abs(offset) > max_offset_n:
        raise TareError(
            finger,
            f"load cell reads {offset:+.2f} N with the finger at rest, beyond the "
            f"+/-{max_offset_n:g} N a sound cell can be off zero (damaged, overloaded, "
            "mounted under preload, or the patient is pushing)",
        )
    return TareResult(finger, offset, mean, std, len(forces))
