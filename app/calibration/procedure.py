"""Finger-size calibration driven through the device ("Calibration for finger sizes").

Two steps, because a person guides the patient's finger between them:

1. :meth:`CalibrationRuns.begin`: the device brings the finger to the calibration
   condition's stroke (``POSITION`` ramp at :data:`APPROACH_SPEED_MM_S`) and holds it there
   (the self-locking actuator keeps the stroke). The therapist inserts slider 2's pin and
   guides the finger along its free motion until the slider rests on the pin, and the
   patient holds the pose.
2. :meth:`CalibrationRuns.capture`: the service reads the stroke and joint-B sensors through
   the device layer over the hold window (``hold_s``), releases the finger (IDLE) and hands
   the readings to :func:`app.calibration.evaluate.evaluate_calibration`.

The condition is the finger geometry's: the one locked ``calibration_stroke`` and the pin
hole that ``device.design.fit.stop_for`` names for the manual measurement
(:func:`condition_for`). The request may name the stroke and pin actually used (the
therapist's choice on the hardware). While the finger is held, the run keeps the last
:data:`WINDOW_S` of stroke and joint-B readings (:meth:`CalibrationRun.live`) so the
therapist sees them and when they are steady enough to capture. The finger
is driven with the device envelope's limits (:class:`~device.contract.FingerLimits`): the
patient's own limits are what this procedure derives.

Safe limits from the design tools: :func:`derived_limits` runs ``device.design.fit`` on the
estimated finger and takes its safe stroke and joint limits (the largest reachable range of
motion from full extension); the force limit is kept from the patient's current limits, or
the device envelope's when there are none (an assumption, ``docs/service-design.md``).
"""

from __future__ import annotations

import contextlib
import itertools
import math
import threading
import time
from collections import deque
from collections.abc import Callable
from concurrent.futures import TimeoutError as FutureTimeout
from dataclasses import dataclass, field, replace
from typing import Any

from app.calibration.evaluate import CalibrationCriteria
from app.sessions.devices import DeviceHub
from app.sessions.manager import enter_range
from app.sessions.programs import toward
from device.contract import FINGER_IDS, FingerConfig, FingerLimits, Mode
from device.geometry import FingerGeometry
from device.interface import ControlProbe, Device, DeviceError, HostSample

APPROACH_SPEED_MM_S = 10.0
STEP_S = 0.05
SETTLE_TOLERANCE_MM = 0.3
SETTLE_TIMEOUT_S = 15.0
DECODE_LAG_S = 0.5  # at most this long past a hold window for its last frames (20 Hz nominal)
ACK_TIMEOUT_S = 3.0
RUN_TTL_S = 600.0  # an abandoned run releases its device after this long


class CalibrationRunError(RuntimeError):
    """The device could not perform a step of the calibration (reason in the message)."""


class DesignFitUnavailableError(RuntimeError):
    """``device.design.fit`` is not available: limits cannot be derived."""


@dataclass(frozen=True)
class Condition:
    """The calibration condition: actuator stroke and slider-2 stop, mm; for a pin of the
    geometry's set, the proximal lengths it serves (``None`` for a therapist's own pin)."""

    stroke_mm: float
    c2_stop_mm: float
    pin: str  # where the stop came from (for the therapist)
    proximal_range_mm: tuple[float, float] | None = None


class NoPinError(ValueError):
    """No calibration pin of the finger component serves the measured proximal length."""


def condition_for(
    geom: FingerGeometry,
    manual_proximal_mm: float | None,
    stroke_mm: float | None = None,
    c2_stop_mm: float | None = None,
) -> Condition:
    """The stroke and pin to use; explicit values (the therapist's, on the hardware) win.

    The stroke is the finger component's one locked calibration stroke; the pin is the hole
    of slider 2's rail that ``device.design.fit.stop_for`` names for the manual proximal
    length (docs/device-model.md, "Design" and "Procedure"; the design hand's length when
    none is given). A geometry without a pin set has one stop, ``c2_stop``. Raises
    :class:`NoPinError` (stop_for's reason) when no pin serves the length.
    """
    stroke = geom.calibration_stroke if stroke_mm is None else stroke_mm
    if c2_stop_mm is not None:
        return Condition(stroke, c2_stop_mm, "chosen by the therapist")
    if not geom.calibration_stops:
        return Condition(stroke, geom.c2_stop, "the geometry's calibration stop")
    from device.design.fit import UnservedSizeError, stop_for

    guess = geom.l_proximal if manual_proximal_mm is None else manual_proximal_mm
    try:
        pin = stop_for(geom, guess)
    except UnservedSizeError as err:
        raise NoPinError(str(err)) from err
    return Condition(
        stroke, pin.c2, f"pin for proximal {pin.proximal_min:g}..{pin.proximal_max:g} mm",
        (pin.proximal_min, pin.proximal_max),
    )  # fmt: skip


@dataclass(frozen=True)
class Readings:
    """Sensor readings over the hold window (mm, rad, s of the device clock)."""

    stroke_mm: list[float]
    q_B: list[float]
    t_s: list[float]


def _stroke(dev: Device, channel: int) -> float | None:
    s = dev.latest()
    return None if s is None else s.fingers[channel].raw.stroke_mm


def move_to(dev: Device, channel: int, target_mm: float) -> float:
    """Ramp the finger's stroke reference to ``target_mm`` and wait until it is there;
    returns the stroke reached. Raises :class:`CalibrationRunError` on timeout."""
    start = _stroke(dev, channel)
    ref = 0.0 if start is None else start
    deadline = dev.now() + SETTLE_TIMEOUT_S
    while dev.now() < deadline:
        ref = toward(ref, target_mm, APPROACH_SPEED_MM_S * STEP_S)
        dev.set_mode(channel, Mode.POSITION, ref)
        dev.sleep(STEP_S)
        now = _stroke(dev, channel)
        if ref == target_mm and now is not None and abs(now - target_mm) <= SETTLE_TOLERANCE_MM:
            return now
    reached = _stroke(dev, channel)
    raise CalibrationRunError(
        f"the finger did not reach the calibration stroke {target_mm:g} mm within "
        f"{SETTLE_TIMEOUT_S:g} s (at {reached if reached is not None else float('nan'):.2f} mm)"
    )


def read_hold(dev: Device, channel: int, hold_s: float) -> Readings:
    """Every telemetry sample of ``channel`` over ``hold_s`` seconds of the device clock."""
    got: list[HostSample] = []
    unsubscribe = dev.subscribe(got.append)
    try:
        end = dev.now() + hold_s
        dev.sleep(hold_s)
        # Frames of the window's end may still be in the driver (a loaded host decodes late;
        # over sim:// the clock can run ahead of the reader): wait for them, briefly.
        while (not got or got[-1].host_time_s < end) and dev.now() < end + DECODE_LAG_S:
            dev.sleep(STEP_S)
    finally:
        unsubscribe()
    samples = [s.fingers[channel].raw for s in got]
    if not samples:
        raise CalibrationRunError("no telemetry arrived during the hold window")
    return Readings(
        [r.stroke_mm for r in samples], [r.q_B for r in samples], [s.host_time_s for s in got]
    )


def derived_limits(
    finger: str, proximal_mm: float, middle_mm: float, force_max_n: float
) -> tuple[FingerLimits, dict[str, Any]]:
    """Safe limits of the estimated finger from the design fit, and the fit's summary.

    Raises :class:`DesignFitUnavailableError` when the design tools are not installed.
    """
    try:
        from device.design.fit import fit_finger  # the design tools load scipy grids on use
    except ImportError as err:
        raise DesignFitUnavailableError(f"the design tools cannot be loaded: {err}") from err

    report = fit_finger(finger, proximal_mm, middle_mm)
    lim = replace(report.limits, force_max_n=force_max_n)
    summary = {
        "served": report.served,
        "reasons": list(report.reasons),
        "assisted_mcp_deg": report.assisted_mcp_deg,
        "assisted_pip_deg": report.assisted_pip_deg,
        "coverage": report.coverage,
        "proximal_mm": proximal_mm,
        "middle_mm": middle_mm,
        "limits": {
            "stroke_min_mm": lim.stroke_min_mm,
            "stroke_max_mm": lim.stroke_max_mm,
            "mcp_max_deg": math.degrees(lim.q1_max),
            "pip_max_deg": math.degrees(lim.q2_max),
            "force_max_n": lim.force_max_n,
        },
    }
    return lim, summary


@dataclass(frozen=True)
class LiveReadings:
    """The newest readings of a held finger and their spreads over the last window.

    ``stable``: the evaluator's criteria hold over the window (stroke and joint-B spreads,
    mean stroke near the commanded one, and at least :data:`MIN_WINDOW_SAMPLES` samples).
    Units: mm, rad, s (device host clock).
    """

    samples: int
    t_s: float | None
    stroke_mm: float | None
    q_B: float | None
    stroke_spread_mm: float | None
    q_B_spread: float | None
    stroke_error_mm: float | None
    stable: bool
    unstable_because: tuple[str, ...]


CRITERIA = CalibrationCriteria()  # the evaluator's defaults
WINDOW_S = 1.0  # stability window, as the hold window read by default
MIN_WINDOW_SAMPLES = 15  # of the 20 a 20 Hz link sends in a second


@dataclass
class CalibrationRun:
    """A calibration in progress: the finger held at the condition's stroke (``holding``),
    then ``captured`` (finger IDLE, device released, the result waiting for the therapist's
    accept) and ``accepted``."""

    id: int
    patient_id: int
    finger: str
    device_id: int
    channel: int
    condition: Condition
    measurement_id: int | None
    manual_proximal_mm: float | None
    middle_mm: float
    device: Device
    holder: str
    started_at: float
    stroke_reached_mm: float
    state: str = "holding"
    calibration_id: int | None = None
    derived: FingerLimits | None = None  # limits from the design fit of an accepted estimate
    window: deque[tuple[float, float, float]] = field(default_factory=lambda: deque(maxlen=200))
    unsubscribe: Callable[[], None] | None = None

    def on_sample(self, sample: HostSample) -> None:
        """Keep the channel's reading (device thread: one deque append, no lock needed)."""
        raw = sample.fingers[self.channel].raw
        self.window.append((sample.host_time_s, raw.stroke_mm, raw.q_B))

    def live(self, criteria: CalibrationCriteria = CRITERIA) -> LiveReadings:
        """The newest reading and the stability of the last :data:`WINDOW_S`."""
        rows = list(self.window)
        if not rows:
            return LiveReadings(0, None, None, None, None, None, None, False,
                                ("no readings yet",))  # fmt: skip
        t_end = rows[-1][0]
        last = [r for r in rows if r[0] > t_end - WINDOW_S]
        strokes = [r[1] for r in last]
        angles = [r[2] for r in last]
        s_spread = max(strokes) - min(strokes)
        q_spread = max(angles) - min(angles)
        error = abs(sum(strokes) / len(strokes) - self.condition.stroke_mm)
        why = []
        if len(last) < MIN_WINDOW_SAMPLES:
            why.append(f"{len(last)} samples in the last {WINDOW_S:g} s")
        if s_spread > criteria.max_stroke_spread_mm:
            why.append(f"stroke varies by {s_spread:.2f} mm")
        if q_spread > criteria.max_q_b_spread_rad:
            why.append(f"joint B varies by {math.degrees(q_spread):.2f} deg")
        if error > criteria.stroke_tolerance_mm:
            why.append(f"stroke {error:.2f} mm from the commanded one")
        return LiveReadings(
            len(last), t_end, rows[-1][1], rows[-1][2], s_spread, q_spread, error, not why,
            tuple(why),
        )  # fmt: skip


_ids = itertools.count(1)


class CalibrationRuns:
    """Calibrations in progress, each holding its device's lease (at most one per device)
    while ``holding``; captured ones are kept (without the device) until accepted, cancelled
    or :data:`RUN_TTL_S` old."""

    def __init__(
        self, hub: DeviceHub, guard: Callable[[str], ControlProbe] | None = None
    ) -> None:
        self.hub = hub
        # The stall guard of a run's hold (docs/safety.md "Host stall guard"): the finger is
        # held between requests, so only the event loop's progress is watched.
        self.guard = guard
        self._lock = threading.Lock()
        self._runs: dict[int, CalibrationRun] = {}

    def begin(
        self,
        patient_id: int,
        finger: str,
        device_row: Any,
        condition: Condition,
        middle_mm: float,
        manual_proximal_mm: float | None,
        measurement_id: int | None,
    ) -> CalibrationRun:
        """Lease the device, configure the finger, bring it to the calibration stroke."""
        self.expire()
        run_id = next(_ids)
        holder = f"calibration {run_id}"
        conn = self.hub.acquire(device_row.id, device_row.connection_url, device_row.baudrate,
                                holder)  # fmt: skip
        dev = conn.device
        if self.guard is not None:
            dev.guard(self.guard(f"calibration run {run_id}"))
        try:
            info = dev.info
            channel = FINGER_IDS.index(finger)
            if info is None or channel >= info.n_fingers:
                raise CalibrationRunError(f"the board has no channel for the {finger} finger")
            guess = manual_proximal_mm if manual_proximal_mm is not None else 50.0
            config = FingerConfig(finger, guess, middle_mm, FingerLimits())
            dev.clear_faults(channel).result(ACK_TIMEOUT_S)
            enter_range(dev, channel, config)
            reached = move_to(dev, channel, condition.stroke_mm)
        except BaseException:
            try:
                dev.set_mode(FINGER_IDS.index(finger), Mode.IDLE)
            finally:
                dev.guard(None)
                self.hub.release(device_row.id, holder)
            raise
        run = CalibrationRun(
            run_id, patient_id, finger, device_row.id, channel, condition, measurement_id,
            manual_proximal_mm, middle_mm, dev, holder, time.monotonic(), reached,
        )  # fmt: skip
        run.unsubscribe = dev.subscribe(run.on_sample)
        with self._lock:
            self._runs[run_id] = run
        return run

    def get(self, run_id: int) -> CalibrationRun | None:
        with self._lock:
            return self._runs.get(run_id)

    def capture(self, run: CalibrationRun, hold_s: float) -> Readings:
        """Read the hold window, then release the finger (IDLE) and the device."""
        if run.state != "holding":
            raise CalibrationRunError(f"calibration run {run.id} is {run.state}, not holding")
        try:
            return read_hold(run.device, run.channel, hold_s)
        finally:
            self._release(run, "captured")

    def captured(
        self, run: CalibrationRun, calibration_id: int, derived: FingerLimits | None
    ) -> None:
        """Keep the stored calibration and, if accepted by the checks, its derived limits
        until the therapist accepts them."""
        run.calibration_id, run.derived = calibration_id, derived

    def accepted(self, run: CalibrationRun) -> None:
        run.state = "accepted"

    def _release(self, run: CalibrationRun, state: str) -> None:
        """Finger IDLE and device released, once (the run stays known in ``state``)."""
        with self._lock:
            if run.state != "holding":
                return
            run.state = state
        if run.unsubscribe is not None:
            run.unsubscribe()
        try:  # a failure still ends the lease; the finger then holds by its gearbox
            with contextlib.suppress(DeviceError, FutureTimeout):
                run.device.set_mode(run.channel, Mode.IDLE).result(ACK_TIMEOUT_S)
        finally:
            run.device.guard(None)
            self.hub.release(run.device_id, run.holder)

    def end(self, run: CalibrationRun) -> None:
        """Finger IDLE, device released, run forgotten (idempotent)."""
        self._release(run, "ended")
        with self._lock:
            self._runs.pop(run.id, None)

    def end_on_device(self, device_id: int) -> int | None:
        """End the calibration holding ``device_id`` (after an e-stop); its id or None."""
        with self._lock:
            run = next((r for r in self._runs.values()
                        if r.device_id == device_id and r.state == "holding"), None)  # fmt: skip
        if run is None:
            return None
        self.end(run)
        return run.id

    def expire(self) -> None:
        """End runs abandoned for longer than :data:`RUN_TTL_S`."""
        now = time.monotonic()
        with self._lock:
            old = [r for r in self._runs.values() if now - r.started_at > RUN_TTL_S]
        for r in old:
            self.end(r)

    def close(self) -> None:
        with self._lock:
            runs = list(self._runs.values())
        for r in runs:
            self.end(r)
